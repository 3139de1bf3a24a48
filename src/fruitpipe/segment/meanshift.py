"""Mean shift with a flat kernel and bin seeding: scikit-learn's algorithm, vectorised.

Same seeds (grid bins of side ``bandwidth`` holding at least ``min_bin_freq`` points), same
iteration (a seed moves to the mean of the points within ``bandwidth`` until it moves less
than ``1e-3 * bandwidth``), same de-duplication (centres sorted by how many points they
hold, a centre within ``bandwidth`` of a stronger one dropped) and same labelling (nearest
centre). scikit-learn moves one seed at a time through joblib; here every active seed
moves at once with one KD-tree pair query per iteration, which is what makes clustering
the offsets of a whole tile cheap (``benchmarks/segment.py`` measures both).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def bin_seeds(points: np.ndarray, bandwidth: float, min_bin_freq: int = 1) -> np.ndarray:
    """Centres of the occupied grid bins (side ``bandwidth``), as scikit-learn seeds them."""
    bins, counts = np.unique(np.round(points / bandwidth), axis=0, return_counts=True)
    seeds = bins[counts >= min_bin_freq] * bandwidth
    return points.copy() if len(seeds) == len(points) else seeds


def mean_shift(
    points: np.ndarray, bandwidth: float, max_iter: int = 300, min_bin_freq: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Cluster ``points (N, D)``; returns ``(labels (N,), centres (K, D))``.

    Labels index ``centres``, which are ordered by decreasing support like scikit-learn's
    ``cluster_centers_``. An empty input gives no centres.
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) == 0:
        return np.zeros(0, np.int64), np.zeros((0, points.shape[1]))
    tree = cKDTree(points)
    seeds = bin_seeds(points, bandwidth, min_bin_freq)
    stop = 1e-3 * bandwidth
    centre = seeds.copy()
    support = np.zeros(len(seeds), np.int64)
    active = np.arange(len(seeds))
    for iteration in range(max_iter):
        pairs = cKDTree(centre[active]).sparse_distance_matrix(tree, bandwidth, output_type="ndarray")
        seed_of, point_of = pairs["i"], pairs["j"]
        count = np.bincount(seed_of, minlength=len(active))
        sums = np.stack(
            [np.bincount(seed_of, points[point_of, d], len(active)) for d in range(points.shape[1])], axis=1
        )
        empty = count == 0
        new = sums / np.maximum(count, 1)[:, None]
        new[empty] = centre[active][empty]
        moved = np.linalg.norm(new - centre[active], axis=1)
        centre[active] = new
        support[active] = count
        done = empty | (moved <= stop) | (iteration == max_iter - 1)
        active = active[~done]
        if len(active) == 0:
            break
    keep = support > 0
    centre, support = centre[keep], support[keep]
    # scikit-learn sorts (centre tuple, support) pairs by support then tuple, descending.
    order = np.lexsort(tuple(centre[:, d] for d in reversed(range(centre.shape[1]))) + (support,))[::-1]
    centre = centre[order]
    unique = np.ones(len(centre), bool)
    centre_tree = cKDTree(centre)
    for i in range(len(centre)):
        if unique[i]:
            unique[centre_tree.query_ball_point(centre[i], bandwidth)] = False
            unique[i] = True
    centres = centre[unique]
    labels = cKDTree(centres).query(points)[1].astype(np.int64)
    return labels, centres
