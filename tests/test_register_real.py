"""Registration on a real two-day tomato pair that its source publishes already registered:
``icp`` must not make it fit worse than it came. Skipped when the folder is absent (the
files are never copied here)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fruitpipe.geometry.register import RegistrationSettings, estimate_transform, transform_error
from fruitpipe.io.points import PointTable
from fruitpipe.io.read import read_scan

REAL_SEASONS = Path(
    os.environ.get(
        "FRUITPIPE_REAL_SEASONS",
        Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real_seasons",
    )
)
TOMATO = REAL_SEASONS / "tomato_pheno4d"
pytestmark = pytest.mark.skipif(not TOMATO.is_dir(), reason=f"no real seasons folder at {TOMATO}")
MILLIMETRE = 0.001  # the files' unit


def in_metres(path: Path) -> PointTable:
    table = read_scan(path)
    return PointTable(np.ascontiguousarray(table.xyz * MILLIMETRE), table.rgb)


def share_within(source: np.ndarray, reference: cKDTree, matrix: np.ndarray, distance: float) -> float:
    """Share of the moved source points with a reference point within ``distance``."""
    moved = source @ matrix[:3, :3].T + matrix[:3, 3]
    gap, _ = reference.query(moved, distance_upper_bound=distance)
    return float(np.isfinite(gap).mean())


@pytest.fixture(scope="module")
def tomato():
    return in_metres(TOMATO / "tomato_2020-03-10.ply"), in_metres(TOMATO / "tomato_2020-03-08.ply")


@pytest.mark.parametrize(
    "settings",
    [
        RegistrationSettings(),
        RegistrationSettings(voxel_size=0.001, coarse_voxel_size=0.004, max_correspondence=0.003),
    ],
    ids=["auto", "fixed"],
)
def test_icp_on_the_registered_tomato_pair_fits_at_least_as_well_as_given(tomato, settings):
    source, reference = tomato
    tree = cKDTree(reference.xyz)
    as_given = share_within(source.xyz, tree, np.eye(4), 0.004)
    assert as_given == pytest.approx(0.47, abs=0.01)
    result = estimate_transform(source, reference, settings)
    assert share_within(source.xyz, tree, result.matrix, 0.004) >= as_given
    assert result.fitness >= result.identity_fitness
    moved, _ = transform_error(result.matrix, np.eye(4), reference.xyz)
    assert moved < 0.02, moved  # nothing ran off: at most half the plant's size over the whole plant
