"""Support clouds: the scan points around each fruit, the input of the descriptor encoder.

The support of fruit *i* is every scan point within ``radius`` of its centre (fruit,
leaves, neighbours alike — the context is part of what identifies a fruit), as centred
xyz in metres and RGB in [0, 1]. ``max_points`` caps very dense supports by a seeded
random subset, so one fruit cannot dominate memory or time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass
class Support:
    """One fruit's neighbourhood: offsets from the centre (n, 3) and colours (n, 3)."""

    offsets: np.ndarray  # float32 metres, relative to the fruit centre
    rgb: np.ndarray  # float32 in [0, 1]


def extract_supports(
    xyz: np.ndarray, rgb: np.ndarray, centres: np.ndarray, radius: float, max_points: int, seed: int
) -> list[Support]:
    """Support of every centre (K, 3) in the scan ``xyz`` (N, 3) / ``rgb`` (N, 3) uint8."""
    if len(centres) == 0:
        return []
    tree = cKDTree(xyz)
    rng = np.random.default_rng(seed)
    supports = []
    for centre, members in zip(centres, tree.query_ball_point(centres, r=radius)):
        members = np.asarray(members, dtype=np.int64)
        if len(members) > max_points:
            members = np.sort(rng.choice(members, size=max_points, replace=False))
        supports.append(
            Support(
                offsets=(xyz[members] - centre).astype(np.float32),
                rgb=rgb[members].astype(np.float32) / 255.0,
            )
        )
    return supports
