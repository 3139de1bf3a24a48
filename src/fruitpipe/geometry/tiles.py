"""Overlapping tiles along a crop row, and stitching their instances into one row.

A row is far longer than what the network sees at once, so inference runs on tiles of
``width`` along the row axis overlapping by at least ``overlap``. Every tile owns a *core*:
the cores split the row at the middle of each overlap, the first and last reaching to the
row's ends. An instance found in a tile is kept only when (a) the mean of its points lies
in that tile's core and (b) it keeps ``margin`` away from the tile's cut edges (edges that
are not the row's ends). A fruit of radius up to ``overlap / 2 - margin`` lies whole, and
clear of the cuts, in the tile whose core holds its centre, and (a) admits it in that
tile only: so no fruit is lost or duplicated at seams, and the row's ends are cores like
any other (the reference dropped fruit at seams and in the last 0.3 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Tile:
    """One tile: ``[start, end]`` along the row axis, its core, and its points."""

    index: int
    start: float
    end: float
    core_start: float
    core_end: float
    cut_start: bool  # False at the row's first end
    cut_end: bool  # False at the row's last end
    points: np.ndarray  # indices into the row's points


def row_axis(xyz: np.ndarray) -> int:
    """The horizontal axis (0 = x, 1 = y) along which the points extend furthest."""
    extent = xyz[:, :2].max(axis=0) - xyz[:, :2].min(axis=0)
    return int(np.argmax(extent))


def make_tiles(u: np.ndarray, width: float, overlap: float) -> list[Tile]:
    """Tiles of ``width`` covering all of ``u`` (positions along the row) evenly.

    Tiles are spread so that neighbours overlap by ``overlap`` or a little more and the
    last tile ends exactly at the row's end.
    """
    if not 0 <= overlap < width:
        raise ValueError(f"tile overlap {overlap} must be in [0, width={width})")
    lo, hi = float(u.min()), float(u.max())
    length = hi - lo
    n = 1 if length <= width else math.ceil((length - overlap) / (width - overlap))
    stride = (length - width) / (n - 1) if n > 1 else 0.0
    starts = [lo + k * stride for k in range(n)]
    ends = [s + width for s in starts] if n > 1 else [hi]
    bounds = [-math.inf] + [(ends[k] + starts[k + 1]) / 2 for k in range(n - 1)] + [math.inf]
    order = np.argsort(u, kind="stable")
    su = u[order]
    tiles = []
    for k in range(n):
        a = np.searchsorted(su, starts[k], side="left")
        b = np.searchsorted(su, ends[k], side="right") if k < n - 1 else len(su)
        tiles.append(
            Tile(k, starts[k], ends[k], bounds[k], bounds[k + 1], k > 0, k < n - 1, np.sort(order[a:b]))
        )
    return tiles


def kept_instances(tile: Tile, u: np.ndarray, instance: np.ndarray, margin: float) -> np.ndarray:
    """Ids of the tile's instances it owns (rule of the module doc); ``u``, ``instance`` per tile point."""
    fruit = instance > 0
    ids, inverse = np.unique(instance[fruit], return_inverse=True)
    if len(ids) == 0:
        return ids
    uf = u[fruit]
    mean = np.bincount(inverse, uf, len(ids)) / np.bincount(inverse, minlength=len(ids))
    lo = np.full(len(ids), np.inf)
    hi = np.full(len(ids), -np.inf)
    np.minimum.at(lo, inverse, uf)
    np.maximum.at(hi, inverse, uf)
    keep = (mean >= tile.core_start) & (mean < tile.core_end)
    if tile.cut_start:
        keep &= lo >= tile.start + margin
    if tile.cut_end:
        keep &= hi <= tile.end - margin
    return ids[keep]


def stitch(
    u: np.ndarray, tiles: list[Tile], instances: list[np.ndarray], scores: list[np.ndarray], margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Row-wide ``(instance uint32, score float32)`` from per-tile instance ids and scores.

    Kept instances get new ids 1..K in tile order. A point claimed by two kept instances
    (neighbouring fruit in an overlap) goes to the one from the tile whose core holds it;
    every other point takes its score from the tile whose core holds it.
    """
    n = len(u)
    claim_point, claim_id, claim_rank, claim_score = [], [], [], []
    out_score = np.zeros(n, np.float32)
    next_id = 1
    for tile, inst, score in zip(tiles, instances, scores):
        pu = u[tile.points]
        in_core = (pu >= tile.core_start) & (pu < tile.core_end)
        out_score[tile.points[in_core]] = score[in_core]
        keep = kept_instances(tile, pu, inst, margin)
        if len(keep) == 0:
            continue
        sel = np.isin(inst, keep)
        new_ids = np.searchsorted(keep, inst[sel]) + next_id
        next_id += len(keep)
        distance = np.maximum(tile.core_start - pu[sel], 0) + np.maximum(pu[sel] - tile.core_end, 0)
        claim_point.append(tile.points[sel])
        claim_id.append(new_ids)
        claim_rank.append(distance)
        claim_score.append(score[sel])
    instance = np.zeros(n, np.uint32)
    if claim_point:
        point = np.concatenate(claim_point)
        order = np.lexsort((np.concatenate(claim_rank), point))
        point = point[order]
        first = np.ones(len(point), bool)
        first[1:] = point[1:] != point[:-1]
        instance[point[first]] = np.concatenate(claim_id)[order][first]
        out_score[point[first]] = np.concatenate(claim_score)[order][first]
    return relabel_consecutive(instance), out_score


def relabel_consecutive(instance: np.ndarray) -> np.ndarray:
    """Renumber non-zero ids to 1..K in order of first id, dropping ids that lost all points."""
    if instance.size == 0:
        return instance.astype(np.uint32)
    ids, inverse = np.unique(instance, return_inverse=True)
    new = np.arange(len(ids), dtype=np.uint32) + (0 if ids[0] == 0 else 1)
    return new[inverse].astype(np.uint32).reshape(instance.shape)
