"""The Riccardi et al. (ICRA 2023) baseline: neighbourhood sector histograms + Hungarian.

Our reading of the method (the paper's code is not public): a fruit is described by
where the other fruit of its session lie around it. The ball of radius ``radius`` about
its centre is cut into sectors: ``n_azimuth`` equal azimuth slices x ``n_elevation``
bands of equal solid angle (uniform in sin(elevation)) x ``n_shells`` radial shells of
equal width, and the descriptor counts neighbouring fruit centres per sector. Being
built from centre differences it is invariant to translating the whole scene; it is
not rotation invariant, since the sessions share one metric frame.

Fruit of consecutive sessions are matched one-to-one by the L1 distance between
descriptors, minimised over all pairs with the Hungarian method and restricted to
pairs whose centres are at most ``gate`` apart. There is no explicit no-match
decision: a fruit is left unmatched only by the gate or the one-to-one constraint.
``tie_weight`` x (centre distance / gate) is added to the cost so that fruit with equal
descriptors (e.g. isolated fruit, all-zero histograms) go to the closest candidate
instead of an arbitrary one (our addition; 0 disables it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from fruitpipe.assign import NO_MATCH, hungarian_pairs
from fruitpipe.io.matches import matches_from_choice
from fruitpipe.settings import from_schema


@dataclass(frozen=True)
@from_schema("baselines.riccardi")
class RiccardiParams:
    """Descriptor and matching parameters (config section ``baselines.riccardi``)."""

    radius: float  # m, neighbourhood counted in the descriptor
    n_azimuth: int  # azimuth slices
    n_elevation: int  # elevation bands of equal solid angle
    n_shells: int  # radial shells (1 = angular sectors only)
    gate: float  # m, largest centre distance a match may span
    tie_weight: float  # cost per gate of centre distance, breaks descriptor ties

    def __post_init__(self) -> None:
        for name in ("radius", "gate"):
            if not getattr(self, name) > 0:
                raise ValueError(f"riccardi {name} must be > 0, got {getattr(self, name)}")
        for name in ("n_azimuth", "n_elevation", "n_shells"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"riccardi {name} must be >= 1, got {getattr(self, name)}")
        if self.tie_weight < 0:
            raise ValueError(f"riccardi tie_weight must be >= 0, got {self.tie_weight}")

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def sector_histograms(centres: np.ndarray, params: RiccardiParams) -> np.ndarray:
    """(N, n_shells * n_elevation * n_azimuth) counts of neighbouring centres per sector."""
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    n_bins = params.n_shells * params.n_elevation * params.n_azimuth
    hist = np.zeros((len(centres), n_bins))
    if len(centres) < 2:
        return hist
    pairs = cKDTree(centres).query_pairs(params.radius, output_type="ndarray")
    if len(pairs) == 0:
        return hist
    owner = np.concatenate([pairs[:, 0], pairs[:, 1]])
    other = np.concatenate([pairs[:, 1], pairs[:, 0]])
    offset = centres[other] - centres[owner]
    dist = np.linalg.norm(offset, axis=1)
    keep = dist > 0  # a coincident centre has no direction
    owner, offset, dist = owner[keep], offset[keep], dist[keep]
    azimuth = np.arctan2(offset[:, 1], offset[:, 0])  # [-pi, pi]
    a_bin = np.minimum(
        ((azimuth + np.pi) / (2 * np.pi) * params.n_azimuth).astype(np.int64), params.n_azimuth - 1
    )
    sin_elev = np.clip(offset[:, 2] / dist, -1.0, 1.0)
    e_bin = np.minimum(((sin_elev + 1.0) / 2.0 * params.n_elevation).astype(np.int64), params.n_elevation - 1)
    s_bin = np.minimum((dist / params.radius * params.n_shells).astype(np.int64), params.n_shells - 1)
    flat = (s_bin * params.n_elevation + e_bin) * params.n_azimuth + a_bin
    np.add.at(hist, (owner, flat), 1.0)
    return hist


def riccardi_assign(
    previous: np.ndarray, current: np.ndarray, params: RiccardiParams
) -> tuple[np.ndarray, np.ndarray]:
    """Per current centre, the index of its previous centre (or ``NO_MATCH``) and the descriptor distance."""
    previous = np.asarray(previous, dtype=np.float64).reshape(-1, 3)
    current = np.asarray(current, dtype=np.float64).reshape(-1, 3)
    n = len(current)
    if n == 0 or len(previous) == 0:
        return np.full(n, NO_MATCH, dtype=np.int64), np.full(n, np.nan)
    d_prev = sector_histograms(previous, params)
    d_cur = sector_histograms(current, params)
    gated = cKDTree(current).sparse_distance_matrix(cKDTree(previous), params.gate, output_type="ndarray")
    gated = gated[np.lexsort((gated["j"], gated["i"]))]
    i, j = gated["i"].astype(np.int64), gated["j"].astype(np.int64)
    descriptor_dist = np.abs(d_cur[i] - d_prev[j]).sum(axis=1)
    cost = descriptor_dist + params.tie_weight * gated["v"] / params.gate
    choice = hungarian_pairs(i, j, cost, n, len(previous))
    distance = np.full(n, np.nan)
    rows = np.flatnonzero(choice != NO_MATCH)
    distance[rows] = np.abs(d_cur[rows] - d_prev[choice[rows]]).sum(axis=1)
    return choice, distance


def match_riccardi(
    previous_fruits: pd.DataFrame, current_fruits: pd.DataFrame, params: RiccardiParams
) -> pd.DataFrame:
    """Matches table; probability = 1 / (1 + descriptor L1 distance), a monotone score, not calibrated."""
    centres = lambda f: f[["x", "y", "z"]].to_numpy(dtype=np.float64)  # noqa: E731
    choice, distance = riccardi_assign(centres(previous_fruits), centres(current_fruits), params)
    return matches_from_choice(
        previous_fruits["fruit_id"].to_numpy(),
        current_fruits["fruit_id"].to_numpy(),
        choice,
        1.0 / (1.0 + distance),
    )
