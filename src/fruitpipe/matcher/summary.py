"""Fruit summaries: the fruit table's size, point count and mean colour, as matcher features.

Week to week a strawberry grows and only ever ripens, and a picked fruit's place is often
taken by a new one that is small and green. A learned support descriptor has to find that
out from a few hundred labelled fruit; the fruit table states it directly. So each
candidate row of the matcher also carries ``[s_q ‖ s_j ‖ s_q − s_j]`` of the features below
(config ``matcher.network.fruit_summary``), and the network learns how far to trust them.

Features are chosen to survive what changes between scans: log size (growth is a ratio),
log point count (how much to believe the other two), and colour as two chromaticity
ratios, which a brightness change leaves alone.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import torch

#: Fruit-table columns a summary is made of, in this order.
SUMMARY_COLUMNS = ["radius", "n_points", "red", "green", "blue"]
#: Features per fruit made by :func:`summary_features`.
FEATURES = 4


def fruit_summary(fruits: pd.DataFrame) -> np.ndarray:
    """(K, 5) float32 ``radius, n_points, red, green, blue`` of a fruit table."""
    return fruits[SUMMARY_COLUMNS].to_numpy(dtype=np.float32).reshape(-1, len(SUMMARY_COLUMNS))


def summary_features(summary: torch.Tensor) -> torch.Tensor:
    """(..., 5) summaries -> (..., 4): log radius / 1 cm, log point count, (R−G)/(R+G), (G−B)/(G+B)."""
    radius, count, red, green, blue = summary.unbind(-1)
    return torch.stack(
        [
            torch.log(radius.clamp_min(1e-3) / 0.01),
            torch.log1p(count.clamp_min(0.0)) / 5.0,
            (red - green) / (red + green).clamp_min(1.0),
            (green - blue) / (green + blue).clamp_min(1.0),
        ],
        dim=-1,
    )


def pair_features(query: torch.Tensor, candidates: torch.Tensor) -> torch.Tensor:
    """Row features ``[f_q ‖ f_j ‖ f_q − f_j]`` for queries (A, 5) and candidates (A, k, 5)."""
    f_q = summary_features(query)[:, None, :].expand(-1, candidates.shape[1], -1)
    f_j = summary_features(candidates)
    return torch.cat([f_q, f_j, f_q - f_j], dim=-1)


def relit(summary: np.ndarray, light: np.ndarray) -> np.ndarray:
    """The summaries as a scan under colour gain ``light`` (3,) would give them."""
    out = summary.copy()
    out[:, 2:5] = np.clip(out[:, 2:5] * light, 0.0, 255.0)
    return out
