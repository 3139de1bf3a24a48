"""Training samples: random crops along the row that hold fruit, and the paper's augmentation.

A crop is every point whose row coordinate lies in a window of ``crop_width`` (paper
0.3 m), like an inference tile, so the network trains on what it will see. Points are
centred on the crop's bounding-box middle (the same centring inference uses per tile),
then turned by a random yaw, flipped in x and y, scaled in x and y, and jittered. The
offset targets are the instance centres moved by the same transform, so they point to the
centre of the *augmented* fruit. The network sees the augmented points too: their colour and,
per ``model.position``, their tile position or their place in their voxel (the reference fed
the un-augmented xyz).

Beyond the paper, a crop may keep only a random share of its points and see its colours under
a random light: a model shipped to other rows meets other scan resolutions and other weather,
and must not learn the density and the light of the seasons it trained on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitpipe.geometry.tiles import row_axis
from fruitpipe.io.points import PointTable
from fruitpipe.lighting import random_light
from fruitpipe.settings import from_schema, preset_defaults


@dataclass
@from_schema(lambda: preset_defaults("train")["augment"])
class SegmenterAugmentation:
    """SegmenterAugmentation knobs (paper: yaw, x/y flips, x/y scale in [0.97, 1.03], jitter; beyond
    it: point thinning and a random light)."""

    yaw: bool
    flip: bool
    scale: tuple[float, float]
    jitter_sigma: float  # metres
    jitter_clip: float
    keep: tuple[float, float]  # share of a crop's points kept, U(low, high) per crop
    light_gain: float  # per crop: colours x U(1 - this, 1 + this) ...
    light_tint: float  # ... times (1 + N(0, this)) per channel


@dataclass
class Scene:
    """One labelled session, ready for sampling crops."""

    xyz: np.ndarray  # (N, 3) float64, metres
    rgb: np.ndarray  # (N, 3) float32 in [0, 1]
    instance: np.ndarray  # (N,) int64
    centre: np.ndarray  # (N, 3) centre of each point's instance (0 for background)
    u: np.ndarray  # (N,) position along the row
    order: np.ndarray  # argsort of u
    fruit_u: np.ndarray  # u of the fruit points


def instance_centres(xyz: np.ndarray, instance: np.ndarray) -> np.ndarray:
    """Per point, the mean of its instance's points (the fruit table's centre); 0 on background."""
    ids, inverse = np.unique(instance, return_inverse=True)
    counts = np.bincount(inverse, minlength=len(ids)).astype(np.float64)
    means = np.stack([np.bincount(inverse, xyz[:, d], len(ids)) for d in range(3)], axis=1) / counts[:, None]
    centre = means[inverse]
    centre[instance == 0] = 0.0
    return centre


def scene_from_points(table: PointTable) -> Scene:
    """Prepare a labelled point table (``instance`` required) for training."""
    if table.instance is None:
        raise ValueError("a training session needs per-point instance labels")
    instance = table.instance.astype(np.int64)
    u = table.xyz[:, row_axis(table.xyz)]
    return Scene(
        xyz=table.xyz,
        rgb=table.rgb.astype(np.float32) / 255.0,
        instance=instance,
        centre=instance_centres(table.xyz, instance),
        u=u,
        order=np.argsort(u, kind="stable"),
        fruit_u=u[instance > 0],
    )


def crop_indices(scene: Scene, width: float, rng: np.random.Generator) -> np.ndarray:
    """Points of a random ``width`` window along the row that contains fruit."""
    if len(scene.fruit_u) == 0:
        start = rng.uniform(scene.u.min(), max(scene.u.min(), scene.u.max() - width))
    else:
        anchor = scene.fruit_u[rng.integers(len(scene.fruit_u))]
        start = anchor - rng.uniform(0.0, width)
    su = scene.u[scene.order]
    a, b = np.searchsorted(su, [start, start + width])
    return np.sort(scene.order[a:b])


def bbox_middle(xyz: np.ndarray) -> np.ndarray:
    """Middle of the bounding box: the origin every tile and crop is centred on."""
    return (xyz.min(axis=0) + xyz.max(axis=0)) / 2


def augment(
    xyz: np.ndarray, centre: np.ndarray, aug: SegmenterAugmentation, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Apply one random similarity (yaw, flips, x/y scale) to points and centres, then jitter
    the points only. Inputs are already centred."""
    m = np.eye(3)
    if aug.yaw:
        a = rng.uniform(0, 2 * np.pi)
        m = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) @ m
    if aug.flip:
        m = np.diag([rng.choice([-1.0, 1.0]), rng.choice([-1.0, 1.0]), 1.0]) @ m
    lo, hi = aug.scale
    m = np.diag([rng.uniform(lo, hi), rng.uniform(lo, hi), 1.0]) @ m
    out_xyz = xyz @ m.T
    out_centre = centre @ m.T
    if aug.jitter_sigma > 0:
        out_xyz = out_xyz + np.clip(
            rng.normal(0, aug.jitter_sigma, out_xyz.shape), -aug.jitter_clip, aug.jitter_clip
        )
    return out_xyz, out_centre


def thinned(idx: np.ndarray, keep: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """A random subset of ``idx`` (order kept) holding a share U(*keep) of it: another density."""
    lo, hi = keep
    if lo >= 1.0:
        return idx
    share = rng.uniform(lo, hi)
    return idx[rng.random(len(idx)) < share]


@dataclass
class Batch:
    """Concatenated crops: per-point inputs and targets, and each point's sample index."""

    xyz: np.ndarray  # (N, 3) float32, centred + augmented
    rgb: np.ndarray  # (N, 3) float32
    batch: np.ndarray  # (N,) int64
    semantic: np.ndarray  # (N,) int64, 1 = fruit
    offset: np.ndarray  # (N, 3) float32, centre - point on fruit points


def sample_batch(
    scenes: list[Scene], batch_size: int, width: float, aug: SegmenterAugmentation, rng: np.random.Generator
) -> Batch:
    """``batch_size`` augmented crops from randomly chosen scenes."""
    parts = []
    for b in range(batch_size):
        scene = scenes[rng.integers(len(scenes))]
        idx = thinned(crop_indices(scene, width, rng), aug.keep, rng)
        origin = bbox_middle(scene.xyz[idx])
        xyz, centre = augment(scene.xyz[idx] - origin, scene.centre[idx] - origin, aug, rng)
        fruit = scene.instance[idx] > 0
        rgb = scene.rgb[idx]
        if aug.light_gain > 0 or aug.light_tint > 0:
            rgb = np.clip(rgb * random_light(aug.light_gain, aug.light_tint, rng), 0.0, 1.0)
        parts.append((xyz, rgb, np.full(len(idx), b), fruit, np.where(fruit[:, None], centre - xyz, 0.0)))
    xyz, rgb, batch, fruit, offset = (np.concatenate(p) for p in zip(*parts))
    return Batch(
        xyz.astype(np.float32),
        rgb.astype(np.float32),
        batch.astype(np.int64),
        fruit.astype(np.int64),
        offset.astype(np.float32),
    )
