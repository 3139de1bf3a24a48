"""Scan units: coordinates to metres at ingest, and a check that the declared unit fits the scan.

Every table after ingest is in metres. PLY and LAS files carry no unit, so the sessions
sheet says which one a file uses; E57 stores metres by its standard. A wrong unit scales
the whole scan by 100 or 1000, which shows in its size: a scan this pipeline can use (a
seedling to a crop row) spans 1 cm to 1 km and its points lie 10 µm to 2 cm apart (fruit
cannot be resolved more coarsely). When the declared unit misses those ranges and another
unit meets them, the declared one is most likely wrong.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

METRES = "m"
PER_METRE = {"m": 1.0, "cm": 100.0, "mm": 1000.0}  # file units in one metre
SPAN_M = (0.01, 1000.0)  # largest side of the bounding box, metres
SPACING_M = (1e-5, 0.02)  # median distance to the nearest other point, metres
SAMPLE = 100_000  # points the spacing is measured on (a larger scan is subsampled)
QUERIES = 2_000  # points whose nearest neighbour is looked up
MIN_POINTS = 10  # fewer points say nothing about spacing
SEED = 0


def to_metres(xyz: np.ndarray, units: str) -> np.ndarray:
    """Divide coordinates in ``units`` into metres, in place (division keeps whole
    millimetres and centimetres as close to metres as float64 allows)."""
    if units != METRES:
        np.divide(xyz, PER_METRE[units], out=xyz)
    return xyz


@dataclass(frozen=True)
class Scale:
    """How big a scan is (metres): bounding-box span and median point spacing."""

    span: float
    spacing: float | None  # None: too few distinct points to tell

    def fits(self, factor: float = 1.0) -> bool:
        """Whether the scan, multiplied by ``factor``, looks like a plant or crop-row scan."""
        spacing_ok = self.spacing is None or SPACING_M[0] <= self.spacing * factor <= SPACING_M[1]
        return spacing_ok and SPAN_M[0] <= self.span * factor <= SPAN_M[1]


def measure(xyz: np.ndarray) -> Scale:
    """Span and median nearest-neighbour spacing of a scan.

    A large scan is measured on a random subsample whose spacing is scaled back by
    sqrt(sample / total), as for points spread over surfaces; that estimate is within a
    few tens of percent, plenty to tell units that differ a hundredfold.
    """
    from scipy.spatial import cKDTree

    n = len(xyz)
    span = float(np.max(xyz.max(axis=0) - xyz.min(axis=0))) if n else 0.0
    if n < MIN_POINTS:
        return Scale(span, None)
    rng = np.random.default_rng(SEED)
    sample = xyz if n <= SAMPLE else xyz[np.sort(rng.choice(n, SAMPLE, replace=False))]
    queries = sample[rng.choice(len(sample), min(QUERIES, len(sample)), replace=False)]
    tree = cKDTree(sample, balanced_tree=False, compact_nodes=False)  # builds ~2x faster
    distances, _ = tree.query(queries, k=2)
    nearest = distances[:, 1][distances[:, 1] > 0]  # duplicates say nothing about spacing
    if nearest.size == 0:
        return Scale(span, None)
    return Scale(span, float(np.median(nearest) * np.sqrt(len(sample) / n)))


def _length(metres: float) -> str:
    """A length in metres from 1 m up, else in millimetres, to three figures."""
    if metres >= 1000:
        return f"{metres:.0f} m"
    return f"{metres:.3g} m" if metres >= 1 else f"{metres * 1000:.3g} mm"


def unit_mismatch(xyz: np.ndarray, units: str) -> str | None:
    """Why the scan (already in metres, read from a file in ``units``) looks like its file
    uses another unit, or None when it looks right or no other unit looks better."""
    scale = measure(xyz)
    if scale.span == 0 or scale.fits():
        return None
    fitting = [
        other for other in PER_METRE if other != units and scale.fits(PER_METRE[units] / PER_METRE[other])
    ]
    if not fitting:
        return None
    spacing = "" if scale.spacing is None else f" with points {_length(scale.spacing)} apart"
    return (
        f"read as {units}, the scan spans {_length(scale.span)}{spacing}, unlike a plant or crop-row scan "
        f"({SPAN_M[0]:g}-{SPAN_M[1]:g} m across, points {SPACING_M[0] * 1000:g}-{SPACING_M[1] * 1000:g} mm "
        f"apart); if its coordinates are in {' or '.join(fitting)}, give that unit in the units column "
        "of the sessions sheet"
    )
