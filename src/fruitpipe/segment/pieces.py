"""Touching segments that lie on one sphere are pieces of one fruit, joined again.

Mean shift cuts a fruit in two when the network's predicted centres for its two sides fall
farther apart than the bandwidth: on rows whose fruit are larger than any the network trained
on, half the well-seen fruit came out in pieces (docs/experiments.md). A piece of a fruit is a
patch of that fruit's surface, so the pieces of one fruit lie on one sphere; two touching
fruit do not, since each bulges off the sphere fitted to both. So two segments that touch are
joined when every piece's points lie on the sphere fitted to their union, within
``max_residual`` of its radius (root mean square). A strawberry is not a sphere: on the tune
members, of two touching segments the one farther off their union's sphere is off by 0.11 of its
radius (median) when both are pieces of one fruit, by 0.26 when they are two fruit. The default
was chosen on the tune members' rows (docs/segmentation.md).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: A piece within 12 % of the union's radius lies on it: the best of 0.06-0.2 on the tune members.
DEFAULT_MAX_RESIDUAL = 0.12
#: Segments whose points come this close (m) touch.
DEFAULT_REACH = 0.006


def fit_sphere(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares sphere ``(centre, radius)`` through ``pts`` (algebraic fit, n ≥ 4)."""
    pts = np.asarray(pts, np.float64)
    design = np.c_[2.0 * pts, np.ones(len(pts))]
    solution, *_ = np.linalg.lstsq(design, np.square(pts).sum(axis=1), rcond=None)
    centre = solution[:3]
    return centre, float(np.sqrt(max(solution[3] + centre @ centre, 0.0)))


def piece_residual(pieces: list[np.ndarray]) -> float:
    """The largest relative RMS distance of any piece's points to the sphere fitted to all of
    them (inf when the sphere is degenerate)."""
    centre, radius = fit_sphere(np.concatenate(pieces))
    if radius <= 0:
        return float("inf")
    worst = 0.0
    for pts in pieces:
        off = np.linalg.norm(pts - centre, axis=1) - radius
        worst = max(worst, float(np.sqrt(np.mean(np.square(off)))) / radius)
    return worst


def touching_pairs(xyz: np.ndarray, instance: np.ndarray, reach: float) -> set[tuple[int, int]]:
    """Pairs ``(a, b)``, a < b, of segment ids with points within about ``reach`` of each other
    (measured on each segment's points thinned to one per half-reach cell)."""
    fruit = instance > 0
    labels = instance[fruit]
    cells = np.floor(np.asarray(xyz, np.float64)[fruit] / (reach / 2)).astype(np.int64)
    keys, inverse = np.unique(np.c_[cells, labels], axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse, minlength=len(keys))
    centres = np.zeros((len(keys), 3))
    np.add.at(centres, inverse, np.asarray(xyz, np.float64)[fruit])
    centres /= counts[:, None]
    found = cKDTree(centres).query_pairs(reach, output_type="ndarray")
    a, b = keys[found[:, 0], 3], keys[found[:, 1], 3]
    differ = a != b
    low, high = np.minimum(a, b)[differ], np.maximum(a, b)[differ]
    return set(zip(low.tolist(), high.tolist()))


def merge_pieces(
    xyz: np.ndarray,
    instance: np.ndarray,
    max_residual: float,
    reach: float = DEFAULT_REACH,
    min_points: int = 4,
) -> tuple[np.ndarray, int]:
    """``instance`` with touching segments joined, the best-fitting pair first, while some pair's
    pieces lie on their union's sphere within ``max_residual``; returns it and the number of
    joins (0 leaves every segment as it is). Segments of fewer than ``min_points`` are left alone."""
    if not 0 <= max_residual < 1:
        raise ValueError(f"max_residual must be in [0, 1), got {max_residual}")
    labels = np.asarray(instance).astype(np.int64, copy=False)
    if max_residual == 0 or not (labels > 0).any():
        return instance, 0
    xyz = np.asarray(xyz, np.float64)
    order = np.argsort(labels, kind="stable")
    ids, starts, counts = np.unique(labels[order], return_index=True, return_counts=True)
    members = {
        int(i): [order[s : s + n]] for i, s, n in zip(ids, starts, counts) if i > 0 and n >= min_points
    }
    neighbours: dict[int, set[int]] = {i: set() for i in members}
    for a, b in touching_pairs(xyz, labels, reach):
        if a in members and b in members:
            neighbours[a].add(b)
            neighbours[b].add(a)

    def residual(a: int, b: int) -> float:
        return piece_residual([xyz[np.concatenate(members[a])], xyz[np.concatenate(members[b])]])

    scores = {(a, b): residual(a, b) for a in neighbours for b in neighbours[a] if a < b}
    out = np.array(instance, copy=True)
    joins = 0
    while scores:
        (a, b), best = min(scores.items(), key=lambda item: (item[1], item[0]))
        if best > max_residual:
            break
        members[a] += members.pop(b)
        out[np.concatenate(members[a])] = a
        joins += 1
        for c in neighbours.pop(b):
            if c != a:
                neighbours[c].discard(b)
                neighbours[c].add(a)
                neighbours[a].add(c)
        neighbours[a].discard(b)
        scores = {pair: s for pair, s in scores.items() if a not in pair and b not in pair}
        for c in neighbours[a]:
            scores[(min(a, c), max(a, c))] = residual(a, c)
    return out, joins
