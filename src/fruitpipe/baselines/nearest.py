"""Nearest-neighbour baseline: link each current fruit to the closest previous centre.

One-to-one, closest pairs first (greedy by distance), and only within the threshold
epsilon; a fruit with no free previous fruit within epsilon is new. Epsilon comes from
:mod:`fruitpipe.baselines.tune` (Optuna on the training pairs).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from fruitpipe.assign import NO_MATCH, greedy_pairs
from fruitpipe.io.matches import matches_from_choice


def nearest_neighbour_assign(
    previous: np.ndarray, current: np.ndarray, threshold: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per current centre, the index of its previous centre (or ``NO_MATCH``) and the distance.

    Only pairs within ``threshold`` are considered (a k-d tree query, never all pairs).
    """
    previous = np.asarray(previous, dtype=np.float64).reshape(-1, 3)
    current = np.asarray(current, dtype=np.float64).reshape(-1, 3)
    n = len(current)
    if n == 0 or len(previous) == 0 or threshold <= 0:
        return np.full(n, NO_MATCH, dtype=np.int64), np.full(n, np.nan)
    pairs = cKDTree(current).sparse_distance_matrix(cKDTree(previous), threshold, output_type="ndarray")
    order = np.lexsort((pairs["j"], pairs["i"]))  # fixed pair order, so ties break the same way every run
    pairs = pairs[order]
    choice, score = greedy_pairs(pairs["i"], pairs["j"], -pairs["v"], n)
    return choice, -score


def match_nearest(
    previous_fruits: pd.DataFrame, current_fruits: pd.DataFrame, threshold: float
) -> pd.DataFrame:
    """Matches table; probability = 1 - distance / threshold (1 at the same spot, 0 at epsilon)."""
    centres = lambda f: f[["x", "y", "z"]].to_numpy(dtype=np.float64)  # noqa: E731
    choice, distance = nearest_neighbour_assign(centres(previous_fruits), centres(current_fruits), threshold)
    return matches_from_choice(
        previous_fruits["fruit_id"].to_numpy(),
        current_fruits["fruit_id"].to_numpy(),
        choice,
        1.0 - distance / threshold,
    )
