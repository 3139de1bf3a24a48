"""A terrestrial laser scanner looking at one session's scene.

The scanner steps azimuth and elevation by ``angular_step_deg``; each angular bin returns
the nearest surface along its ray (a z-buffer over stratified surface samples), so density
falls with the square of the range and everything behind a leaf, a fruit or the gutter is
missing. Returns are lost at grazing incidence, single-bin leaks through the front surface
are removed, and the range gets sub-millimetre noise. Colour is the albedo under the
session's light (ambient + sun with cast shadows, gain and white balance) with per-point
noise; intensity follows near-infrared reflectance, incidence and range. Finally the whole
session can be misaligned by a random rigid motion, as an unregistered scan would be.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from fruitpipe.synth.params import SynthParams
from fruitpipe.synth.scene import SessionScene, rotation_about
from fruitpipe.synth.shapes import (
    Surface,
    concat,
    flower_surface,
    fruit_local_surface,
    fruit_proxies,
    inside_fruit,
    leaflet_surface,
    rect_surface,
    skin_colours,
    tube_surface,
)


@dataclass
class Scan:
    """One scanner position's returns, in the scanner's own frame, with its pose."""

    local: np.ndarray  # (n, 3) float64, scanner frame
    pose: np.ndarray  # 4x4: scanner frame -> session file frame
    rgb: np.ndarray  # (n, 3) uint8
    intensity: np.ndarray  # (n,) float32 in [0, 1]
    instance: np.ndarray  # (n,) uint32
    row: np.ndarray  # (n,) elevation index
    column: np.ndarray  # (n,) azimuth index


@dataclass
class Light:
    direction: np.ndarray  # unit vector towards the sun
    ambient: float
    gain: float
    tint: np.ndarray  # per-channel white balance


def scanner_poses(params: SynthParams, rng: np.random.Generator) -> list[np.ndarray]:
    """This session's tripod positions (both sides of the row), as 4x4 scanner -> row frame."""
    n_along = max(1, int(np.ceil(params.row_length / params.scanner_spacing)))
    poses = []
    for side in (-1, 1):
        for k in range(n_along):
            origin = np.array(
                [(k + 0.5) * params.row_length / n_along, side * params.scanner_offset, params.scanner_height]
            ) + rng.normal(0, params.scanner_jitter, 3) * [1, 1, 0.3]
            pose = np.eye(4)
            pose[:3, :3] = rotation_about([0, 0, 1], rng.uniform(-np.pi, np.pi))
            pose[:3, 3] = origin
            poses.append(pose)
    return poses


def session_light(params: SynthParams, rng: np.random.Generator) -> Light:
    elevation, azimuth = np.deg2rad(rng.uniform(*params.sun_elevation_deg)), rng.uniform(-np.pi, np.pi)
    direction = np.array(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
    )
    return Light(
        direction,
        rng.uniform(*params.ambient),
        rng.uniform(*params.light_gain),
        1.0 + rng.uniform(-params.light_tint, params.light_tint, 3),
    )


def misalignment(params: SynthParams, rng: np.random.Generator) -> np.ndarray:
    """4x4 file frame -> row frame: a random rotation and translation within the configured bounds."""
    matrix = np.eye(4)
    if params.misalign_rotation_deg > 0:
        matrix[:3, :3] = rotation_about(
            rng.normal(size=3), np.deg2rad(rng.uniform(0, params.misalign_rotation_deg))
        )
    if params.misalign_translation_m > 0:
        direction = rng.normal(size=3)
        matrix[:3, 3] = direction / np.linalg.norm(direction) * rng.uniform(0, params.misalign_translation_m)
    return matrix


# ------------------------------------------------------------------------------ samples
class _Sampler:
    """Chooses each part's sample spacing from its distance to the nearest scanner."""

    def __init__(self, params: SynthParams, origins: np.ndarray, rng: np.random.Generator):
        self.step = np.deg2rad(params.angular_step_deg) / np.sqrt(params.oversampling)
        self.origins = origins
        self.rng = rng

    def spacing(self, where: np.ndarray) -> float:
        distance = float(np.min(np.linalg.norm(self.origins - where, axis=1)))
        return max(distance, 0.2) * self.step


def _static_parts(params: SynthParams, sampler: _Sampler) -> list[Surface]:
    """Gutter walls, substrate bag, support posts and floor, tiled so density follows range."""
    rng = sampler.rng
    x0, x1 = -0.1, params.row_length + 0.1
    half, top, depth = params.gutter_width / 2, params.gutter_height, params.gutter_depth
    tile = 0.1
    parts = []
    xs = np.arange(x0, x1, tile)
    for x in xs:
        u = np.array([min(tile, x1 - x), 0.0, 0.0])
        for side in (-1, 1):
            wall_origin = np.array([x, side * half, top - depth])
            v = np.array([0.0, 0.0, depth])
            if side > 0:
                wall_origin, v = wall_origin + v, -v  # keep the normal pointing away from the row
            h = sampler.spacing(wall_origin + u / 2 + v / 2)
            parts.append(rect_surface(wall_origin, u, v, h, rng, params.gutter_colour, 0.55))
        bag_origin = np.array([x, -half, top - 0.005])
        h = sampler.spacing(bag_origin + u / 2 + [0, half, 0])
        parts.append(
            rect_surface(
                bag_origin, u, np.array([0.0, 2 * half, 0.0]), h, rng, params.bag_colour, 0.65, bulge=0.02
            )
        )
        for y in np.arange(-params.floor_half_width, params.floor_half_width, tile):
            origin = np.array([x, y, 0.0])
            v = np.array([0.0, min(tile, params.floor_half_width - y), 0.0])
            parts.append(
                rect_surface(
                    origin, u, v, sampler.spacing(origin + u / 2 + v / 2), rng, params.floor_colour, 0.5
                )
            )
    for x in np.arange(0.0, params.row_length + 1e-9, 1.0):
        path = np.array([[x, 0.0, 0.0], [x, 0.0, top - depth]])
        parts.append(
            tube_surface(path, 0.015, sampler.spacing(path.mean(axis=0)), rng, params.post_colour, 0.5)
        )
    return parts


def _fruit_parts(
    scene: SessionScene, sampler: _Sampler, skin: np.ndarray
) -> tuple[list[Surface], list[Surface]]:
    bodies, calyxes = [], []
    for pose in scene.fruits:
        h = sampler.spacing(pose.centre)
        body, calyx = fruit_local_surface(
            pose.shape, pose.ripeness, pose.blush_phase, h, sampler.rng, pose.id, skin
        )
        for part, out in ((body, bodies), (calyx, calyxes)):
            part.xyz = part.xyz @ pose.rotation.T + pose.calyx
            part.normal = part.normal @ pose.rotation.T
            out.append(part)
    return bodies, calyxes


def _leaf_parts(scene: SessionScene, sampler: _Sampler) -> tuple[list[Surface], list[Surface]]:
    blades, stems = [], []
    for leaf in scene.leaves:
        front, back = leaf.colour
        for base, frame, length, width, droop, cup in leaf.leaflets:
            h = sampler.spacing(base + frame[0] * length / 2)
            blades.append(
                leaflet_surface(base, frame, length, width, droop, cup, h, sampler.rng, front, back)
            )
        h = sampler.spacing(leaf.petiole[-1])
        stems.append(tube_surface(leaf.petiole, 0.0015, h, sampler.rng, (0.38, 0.50, 0.22)))
    return blades, stems


def _keep_out_of_fruit(scene: SessionScene, blades: Surface, others: Surface) -> tuple[Surface, Surface]:
    """Leaves drape over fruit (pushed onto the fruit's proxy spheres); stems inside fruit are cut."""
    if not scene.fruits:
        return blades, others
    proxies = [fruit_proxies(p.shape) for p in scene.fruits]
    reach = np.array([p.shape.radius * 2 + r.max() for p, (_, r) in zip(scene.fruits, proxies)])
    centres = np.stack([p.calyx for p in scene.fruits])
    for which in ("blades", "others"):
        surf = blades if which == "blades" else others
        if not len(surf):
            continue
        near = cKDTree(surf.xyz).query_ball_point(centres, reach)
        drop = np.zeros(len(surf), bool)
        for pose, (c_loc, radii), idx in zip(scene.fruits, proxies, near):
            if not idx:
                continue
            idx = np.asarray(idx)
            local = (surf.xyz[idx] - pose.calyx) @ pose.rotation
            inside = inside_fruit(local, pose.shape)
            if not inside.any():
                continue
            idx, local = idx[inside], local[inside]
            if which == "others":
                drop[idx] = True
                continue
            k = np.argmin(np.linalg.norm(local[:, None, :] - c_loc[None], axis=2), axis=1)
            ray = local - c_loc[k]
            ray /= np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-9)
            moved = c_loc[k] + ray * radii[k][:, None]
            surf.xyz[idx] = moved @ pose.rotation.T + pose.calyx
            still = inside_fruit(moved, pose.shape)
            drop[idx[still]] = True
        surf = surf.subset(~drop)
        if which == "blades":
            blades = surf
        else:
            others = surf
    return blades, others


def scene_surfaces(
    scene: SessionScene, params: SynthParams, origins: np.ndarray, rng: np.random.Generator
) -> Surface:
    """Stratified samples of every surface in the session, dense enough for the z-buffer."""
    sampler = _Sampler(params, origins, rng)
    bodies, calyxes = _fruit_parts(scene, sampler, skin_colours(params.ripe_colour, params.overripe_colour))
    blades, petioles = _leaf_parts(scene, sampler)
    tubes = [
        tube_surface(path, radius, sampler.spacing(path[len(path) // 2]), rng, colour)
        for path, radius, colour in scene.tubes
    ]
    flowers = [flower_surface(c, up, r, sampler.spacing(c), rng) for c, up, r in scene.flowers]
    blades_s, others_s = _keep_out_of_fruit(
        scene, concat(blades), concat(calyxes + petioles + tubes + flowers)
    )
    plant = concat([blades_s, others_s])
    return concat(
        bodies + [plant.subset(~_inside_gutter(plant.xyz, params))] + _static_parts(params, sampler)
    )


def _inside_gutter(xyz: np.ndarray, params: SynthParams) -> np.ndarray:
    """Samples of leaves and stems that would lie inside the gutter or under the bag's skin."""
    half = params.gutter_width / 2
    across = np.clip(xyz[:, 1] / half, -1, 1)
    bag_top = params.gutter_height - 0.005 + 0.02 * (1 - across**2)
    return (
        (np.abs(xyz[:, 1]) < half)
        & (xyz[:, 2] > params.gutter_height - params.gutter_depth)
        & (xyz[:, 2] < bag_top)
    )


# ------------------------------------------------------------------------------ scanning
def _lit(surface: Surface, light: Light, cell: float = 0.004, tolerance: float = 0.006) -> np.ndarray:
    """Cast shadows: an orthographic depth buffer seen from the sun."""
    d = light.direction
    e1 = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    depth = surface.xyz @ d
    ij = np.floor(np.stack([surface.xyz @ e1, surface.xyz @ e2], axis=1) / cell).astype(np.int64)
    ij -= ij.min(axis=0)
    key = ij[:, 0] * (ij[:, 1].max() + 1) + ij[:, 1]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    starts = np.flatnonzero(np.r_[True, sorted_key[1:] != sorted_key[:-1]])
    top = np.maximum.reduceat(depth[order], starts)
    cell_top = np.empty(len(key))
    cell_top[order] = np.repeat(top, np.diff(np.r_[starts, len(key)]))
    return depth >= cell_top - tolerance


def _visible(xyz: np.ndarray, pose: np.ndarray, step: float, mixed_fraction: float, rng: np.random.Generator):
    """The nearest sample in each angular bin: (sample index, range, row, column, label index).

    Bins are in the scanner's own frame (``pose``: scanner -> row), as its head turns. At a
    depth edge the beam footprint straddles two surfaces; a share ``mixed_fraction`` of edge
    bins returns a range between the two (a mixed pixel), labelled as the nearer surface of
    the two in range when within 1 cm of it, else as background (label -1), as an annotator
    would leave a point floating between a fruit and the wall behind it.
    """
    v = (xyz - pose[:3, 3]) @ pose[:3, :3]
    rng_ = np.linalg.norm(v, axis=1)
    az = np.arctan2(v[:, 1], v[:, 0])
    el = np.arcsin(np.clip(v[:, 2] / rng_, -1, 1))
    n_rows = int(np.ceil(np.pi / step)) + 1
    col = np.floor((az + np.pi) / step).astype(np.int64)
    row = np.floor((el + np.pi / 2) / step).astype(np.int64)
    key = col * n_rows + row  # column-major: the head turns, the mirror sweeps each column
    order = np.argsort(key * 64.0 + rng_)  # by bin, then by range (ranges are < 64 m)
    first = np.r_[True, key[order][1:] != key[order][:-1]]
    win = order[first]
    win_key, win_range = key[win], rng_[win]
    nearer = np.zeros(len(win), int)
    jump = np.zeros(len(win))
    jump_to = np.arange(len(win))
    for dc in (-1, 0, 1):
        for dr in (-1, 0, 1):
            if dc == 0 and dr == 0:
                continue
            nk = win_key + dc * n_rows + dr
            j = np.clip(np.searchsorted(win_key, nk), 0, len(win_key) - 1)
            found = win_key[j] == nk
            nearer += found & (win_range[j] < win_range - 0.01)
            if dc == 0 or dr == 0:
                diff = np.where(found, win_range[j] - win_range, 0.0)
                bigger = np.abs(diff) > np.abs(jump)
                jump[bigger], jump_to[bigger] = diff[bigger], j[bigger]
    # a bin whose winner is far behind nearly all its neighbours saw through a sampling gap
    keep = nearer < 6
    distance, label = win_range.copy(), win.copy()
    mixed = (np.abs(jump) > 0.02) & (rng.random(len(win)) < mixed_fraction)
    share = rng.random(len(win))
    distance[mixed] += share[mixed] * jump[mixed]
    swap = mixed & (share > 0.5)
    label[swap] = win[jump_to[swap]]
    label[mixed & (np.minimum(share, 1 - share) * np.abs(jump) > 0.01)] = -1
    return win[keep], distance[keep], row[win[keep]], col[win[keep]], label[keep]


def scan_session(
    scene: SessionScene, params: SynthParams, rng: np.random.Generator, to_row: np.ndarray
) -> tuple[list[Scan], Light]:
    """All scans of one session, their poses in the file frame given by ``to_row`` (file -> row)."""
    poses_row = scanner_poses(params, rng)
    light = session_light(params, rng)
    origins = np.stack([p[:3, 3] for p in poses_row])
    surface = scene_surfaces(scene, params, origins, rng)
    lit = _lit(surface, light) if params.shadows else np.ones(len(surface), bool)
    to_file = np.linalg.inv(to_row)
    step = np.deg2rad(params.angular_step_deg)
    cos_cut = np.cos(np.deg2rad(params.grazing_cutoff_deg))
    scans = []
    for position, pose in enumerate(poses_row):
        origin = pose[:3, 3]
        # the back of a closed surface is never the first hit along a ray: skip it
        facing_scanner = np.einsum("ij,ij->i", surface.normal, origin - surface.xyz) > 0
        candidates = np.flatnonzero(surface.two_sided | facing_scanner)
        idx, distance, row, col, label = _visible(
            surface.xyz[candidates], pose, step, params.mixed_pixel_fraction, rng
        )
        idx = candidates[idx]
        label = np.where(label >= 0, candidates[np.maximum(label, 0)], -1)
        ray = (surface.xyz[idx] - origin) / np.linalg.norm(surface.xyz[idx] - origin, axis=1, keepdims=True)
        normal = surface.normal[idx]
        facing = -np.sum(normal * ray, axis=1)
        two = surface.two_sided[idx]
        keep = (np.abs(facing) > cos_cut) & (two | (facing > 0))
        idx, distance, row, col, label, ray, normal, facing = (
            a[keep] for a in (idx, distance, row, col, label, ray, normal, facing)
        )
        back = facing < 0
        normal = np.where(back[:, None], -normal, normal)
        albedo = np.where(back[:, None], surface.albedo_back[idx], surface.albedo[idx])
        sun = normal @ light.direction
        sun = np.where(surface.two_sided[idx] & (sun < 0), -0.5 * sun, np.maximum(sun, 0.0)) * lit[idx]
        shade = light.ambient + (1 - light.ambient) * sun
        colour = 255 * albedo * (shade * light.gain)[:, None] * light.tint
        colour += rng.normal(0, params.colour_noise, albedo.shape)
        rgb = np.clip(np.round(colour), 0, 255).astype(np.uint8)
        incidence = np.abs(facing)
        intensity = surface.reflectance[idx] * (0.35 + 0.65 * incidence) / (1 + 0.15 * distance**2)
        intensity = np.clip(intensity + rng.normal(0, 0.01, len(idx)), 0, 1).astype(np.float32)
        noisy = distance + rng.normal(0, 1, len(idx)) * (
            params.range_noise + params.range_noise_per_m * distance
        )
        xyz_row = origin + ray * noisy[:, None]
        local = (xyz_row - origin) @ pose[:3, :3]
        # the scanner's software registers each further position onto the first one: well,
        # but not perfectly (the first position defines the session's frame)
        error = np.eye(4)
        angle = np.deg2rad(rng.normal(0, params.position_error_deg))
        shift = rng.normal(0, params.position_error_m, 3)
        if position > 0:
            error[:3, :3] = rotation_about(rng.normal(size=3), angle)
            error[:3, 3] = shift
        instance = np.where(label >= 0, surface.instance[label], 0).astype(np.uint32)
        scans.append(
            Scan(
                local,
                to_file @ error @ pose,
                rgb,
                intensity,
                instance,
                row.astype(np.uint16),
                col.astype(np.uint16),
            )
        )
    return scans, light


def to_frame(pose: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Apply a 4x4 rigid transform to (n, 3) points."""
    return local @ pose[:3, :3].T + pose[:3, 3]


def quaternion_wxyz(rotation: np.ndarray) -> np.ndarray:
    """E57 stores pose rotations as unit quaternions (w, x, y, z)."""
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return np.array([w, x, y, z])
