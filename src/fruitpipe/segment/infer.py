"""Whole-row inference: the network per tile, mean shift per tile, stitching across tiles.

Network outputs are kept per tile (:class:`TileOutput`), so that clustering can be re-run
with other bandwidths without the network (the bandwidth grid of training).

The bandwidth is in metres (the paper's), or a multiple of a scale measured on the row at hand
without labels: ``centre_spread``, how far apart the network puts the centres of neighbouring
fruit points, or ``centre_extent``, how far one fruit's predicted centres lie from their mode
once clustered at a few spreads. Mean shift must bridge one fruit's scatter and no more; it
differs from row to row with the scan's density and noise and the fruit's size (0.006 to
0.0125 m best on held-out seasons, docs/models.md), which one bandwidth in metres cannot
follow. The spread sees only a point's neighbours, so it misses the scatter across a large
fruit; the extent sees whole fruit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree

from fruitpipe.geometry.tiles import Tile, make_tiles, row_axis, stitch
from fruitpipe.segment.data import bbox_middle
from fruitpipe.segment.meanshift import mean_shift
from fruitpipe.segment.model import PanopticNet
from fruitpipe.segment.pieces import merge_pieces
from fruitpipe.segment.settings import InferConfig
from fruitpipe.segment.shape import drop_sheets
from fruitpipe.segment.unsure import drop_unsure

CENTRE_NEIGHBOURS = 8  # fruit points whose predicted centres a point's is compared with
MIN_BANDWIDTH = 1e-4  # (m) keeps mean shift defined on a row whose fruit points all agree
FIRST_PASS_SPREADS = 2.5  # the clustering whose fruit the centre extent is measured on


@dataclass
class TileOutput:
    """The network's per-point output on one tile."""

    tile: Tile
    fruit_prob: np.ndarray  # (n,) float32
    centre: np.ndarray  # (n, 3) predicted fruit centre (point + offset), row frame
    xyz: np.ndarray  # (n, 3) the points themselves, row frame


@dataclass
class RowPrediction:
    """Per point of the row: instance id (0 = background) and fruit probability."""

    instance: np.ndarray  # (N,) uint32
    confidence: np.ndarray  # (N,) float32
    bandwidth_m: float  # the row's mean-shift bandwidth (m)
    network_seconds: float = 0.0
    clustering_seconds: float = 0.0
    sheets_dropped: int = 0  # segments made background as leaf blades (segment/shape.py)
    pieces_joined: int = 0  # joins of touching segments on one sphere (segment/pieces.py)
    unsure_dropped: int = 0  # segments made background for a low mean fruit probability (segment/unsure.py)


def row_tiles(xyz: np.ndarray, cfg: InferConfig) -> tuple[np.ndarray, list[Tile]]:
    """The row coordinate of every point and the tiles over it."""
    u = xyz[:, row_axis(xyz)]
    return u, make_tiles(u, cfg.tile_width, cfg.tile_overlap)


def turn_matrices(turns: int) -> list[np.ndarray]:
    """Rotations about the vertical axis by ``k · 360° / turns``, k = 0 … turns - 1 (3 × 3)."""
    angles = 2.0 * np.pi * np.arange(turns) / turns
    cos, sin = np.round(np.cos(angles), 12), np.round(np.sin(angles), 12)
    return [np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) for c, s in zip(cos, sin)]


def grid_shifts(shifts: int, voxel_size: float) -> list[np.ndarray]:
    """Offsets of the voxel grid, ``j / shifts`` of a voxel along each axis, j = 0 … shifts - 1 (m)."""
    return [np.full(3, voxel_size * j / shifts) for j in range(shifts)]


@torch.no_grad()
def predict_tiles(
    net: PanopticNet, xyz: np.ndarray, rgb: np.ndarray, tiles: list[Tile], turns: int = 1, shifts: int = 1
) -> list[TileOutput]:
    """Run the network on every tile (centred like the training crops).

    With ``turns`` > 1 the network also sees each tile turned about the vertical axis (views it
    was trained on: yaw is an augmentation), and the fruit probability and the centre offsets,
    turned back, are averaged over the views. A sparse network is not rotation invariant (the
    voxel grid is not), so the views disagree where it is unsure; averaging them steadies the
    predicted centres that mean shift clusters. With ``shifts`` > 1 each view is also seen on
    voxel grids moved by fractions of a voxel (training crops fall on the grid anywhere): every
    point, one near a voxel's face most of all, is judged with other neighbours each time."""
    net.eval()
    outputs = []
    rotations = turn_matrices(turns)
    offsets = grid_shifts(shifts, net.cfg.voxel_size)
    views = len(rotations) * len(offsets)
    for tile in tiles:
        pts = xyz[tile.points]
        if len(pts) == 0:
            outputs.append(TileOutput(tile, np.zeros(0, np.float32), np.zeros((0, 3)), np.zeros((0, 3))))
            continue
        local = pts - bbox_middle(pts)
        colour = torch.from_numpy(rgb[tile.points].astype(np.float32) / 255.0)
        prob = np.zeros(len(pts))
        offset = np.zeros((len(pts), 3))
        for rotation in rotations:
            turned = local @ rotation.T
            for shift in offsets:
                logits, moves = net(torch.from_numpy((turned + shift).astype(np.float32)), colour)
                prob += torch.softmax(logits, dim=1)[:, 1].numpy()
                offset += moves.numpy().astype(np.float64) @ rotation
        outputs.append(TileOutput(tile, (prob / views).astype(np.float32), pts + offset / views, pts))
    return outputs


def cluster_tile(out: TileOutput, bandwidth: float, min_points: int) -> np.ndarray:
    """Tile-local instance ids: mean shift on the predicted centres of points predicted fruit."""
    instance = np.zeros(len(out.fruit_prob), np.uint32)
    fruit = np.flatnonzero(out.fruit_prob > 0.5)
    if len(fruit) == 0:
        return instance
    labels, _ = mean_shift(out.centre[fruit], bandwidth)
    sizes = np.bincount(labels)
    keep = sizes >= min_points
    new_id = (np.cumsum(keep) * keep).astype(np.uint32)
    instance[fruit] = new_id[labels]
    return instance


def centre_spread(outputs: list[TileOutput]) -> float:
    """Median over the row's fruit points of the mean distance between a point's predicted
    centre and those of its nearest fruit points (m); 0 without two fruit points in a tile.

    Neighbouring surface points nearly always lie on one fruit, so this is the scatter of one
    fruit's predicted centres, measured without labels on the row at hand."""
    spreads = []
    for out in outputs:
        fruit = out.fruit_prob > 0.5
        k = min(CENTRE_NEIGHBOURS, int(fruit.sum()) - 1)
        if k < 1:
            continue
        _, near = cKDTree(out.xyz[fruit]).query(out.xyz[fruit], k=k + 1)
        centre = out.centre[fruit]
        spreads.append(np.linalg.norm(centre[near[:, 1:]] - centre[:, None], axis=2).mean(axis=1))
    return float(np.median(np.concatenate(spreads))) if spreads else 0.0


def centre_extent(outputs: list[TileOutput], min_points: int) -> float:
    """Median over the row's fruit of the root mean square distance of a fruit's predicted
    centres to their mode (m); the fruit are mean-shift clusters of at least ``min_points``
    points at ``FIRST_PASS_SPREADS`` centre spreads. The centre spread without such a fruit."""
    spread = centre_spread(outputs)
    first = max(FIRST_PASS_SPREADS * spread, MIN_BANDWIDTH)
    extents = []
    for out in outputs:
        centre = out.centre[out.fruit_prob > 0.5]
        if len(centre) == 0:
            continue
        labels, modes = mean_shift(centre, first)
        size = np.bincount(labels, minlength=len(modes))
        square = np.bincount(labels, ((centre - modes[labels]) ** 2).sum(axis=1), minlength=len(modes))
        fruit = size >= min_points
        extents.append(np.sqrt(square[fruit] / size[fruit]))
    extents = np.concatenate(extents) if extents else np.zeros(0)
    return float(np.median(extents)) if len(extents) else spread


def unit_metres(outputs: list[TileOutput], cfg: InferConfig) -> float:
    """Metres per unit of ``cfg.bandwidth_unit`` on this row."""
    if cfg.bandwidth_unit == "m":
        return 1.0
    if cfg.bandwidth_unit == "centre_spread":
        return centre_spread(outputs)
    return centre_extent(outputs, cfg.min_cluster_points)


def row_bandwidth(
    outputs: list[TileOutput], bandwidth: float, cfg: InferConfig, metres_per_unit: float | None = None
) -> float:
    """The mean-shift bandwidth in metres for this row (``bandwidth`` in ``cfg``'s unit; pass
    ``metres_per_unit`` when it is known, to spare measuring the row again)."""
    if cfg.bandwidth_unit == "m":
        return bandwidth
    scale = unit_metres(outputs, cfg) if metres_per_unit is None else metres_per_unit
    return max(bandwidth * scale, MIN_BANDWIDTH)


def cluster_and_stitch(
    u: np.ndarray,
    outputs: list[TileOutput],
    bandwidth: float,
    cfg: InferConfig,
    metres_per_unit: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Row-wide ``(instance, confidence)`` from cached network outputs (``bandwidth`` in the
    unit of ``cfg``)."""
    metres = row_bandwidth(outputs, bandwidth, cfg, metres_per_unit)
    instances = [cluster_tile(o, metres, cfg.min_cluster_points) for o in outputs]
    return stitch(u, [o.tile for o in outputs], instances, [o.fruit_prob for o in outputs], cfg.seam_margin)


def segment_row(
    net: PanopticNet,
    xyz: np.ndarray,
    rgb: np.ndarray,
    cfg: InferConfig,
    bandwidth: float,
    min_thickness: float = 0.0,
    max_piece_residual: float = 0.0,
    min_confidence: float = 0.0,
) -> RowPrediction:
    """Instances of a whole row, with the time split between network and clustering; segments
    thinner than ``min_thickness`` are leaf blades and become background (:mod:`.shape`), then
    touching segments on one sphere within ``max_piece_residual`` are joined (:mod:`.pieces`),
    and segments whose mean fruit probability is under ``min_confidence`` dropped (:mod:`.unsure`)."""
    u, tiles = row_tiles(xyz, cfg)
    start = time.perf_counter()
    outputs = predict_tiles(net, xyz, rgb, tiles, cfg.turns, cfg.shifts)
    mid = time.perf_counter()
    scale = unit_metres(outputs, cfg)  # measured once, for the clustering and the report
    instance, confidence = cluster_and_stitch(u, outputs, bandwidth, cfg, scale)
    instance, sheets = drop_sheets(xyz, instance, min_thickness)
    instance, joins = merge_pieces(xyz, instance, max_piece_residual)
    instance, unsure = drop_unsure(instance, confidence, min_confidence)
    metres = row_bandwidth(outputs, bandwidth, cfg, scale)
    seconds = time.perf_counter() - mid
    return RowPrediction(instance, confidence, metres, mid - start, seconds, sheets, joins, unsure)
