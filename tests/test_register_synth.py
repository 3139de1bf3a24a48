"""Registration on misaligned synthetic seasons, against the generator's true transforms."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fruitpipe.baselines.nearest import match_nearest
from fruitpipe.geometry.register import (
    RegistrationSettings,
    apply_transform,
    check_quality,
    estimate_transform,
    read_transform,
    rotation_angle_deg,
    transform_error,
)
from fruitpipe.io.fruits import fruits_from_points
from fruitpipe.metrics.reid import chosen_previous, reid_counts
from fruitpipe.synth.params import make_params
from fruitpipe.synth.season import generate_season
from fruitpipe.synth.writers import truth_record

MISALIGNED = {"misalign_translation_m": 0.5, "misalign_rotation_deg": 20.0}
# The generator also gives each scanner position a small registration error of its own
# (position_error_*); no rigid transform of the whole session can undo that, so these
# seasons leave it out where the transform alone is judged.
EXACT_POSITIONS = {"position_error_m": 0.0, "position_error_deg": 0.0}


@pytest.fixture(scope="module", params=[(0, EXACT_POSITIONS), (1, {})], ids=["exact-positions", "realistic"])
def season(request):
    seed, extra = request.param
    return generate_season(make_params("tiny", {**MISALIGNED, **extra}), seed=seed)


@pytest.fixture(scope="module")
def exact_season():
    return generate_season(make_params("tiny", {**MISALIGNED, **EXACT_POSITIONS}), seed=2)


def test_every_session_lands_on_the_first_within_2_mm_and_a_tenth_of_a_degree(season):
    reference = season.sessions[0]
    reference_points = reference.points()
    settings = RegistrationSettings()
    for session in season.sessions[1:]:
        # The truth maps both files onto the row; registering onto the first session's file
        # frame must therefore recover (first -> row)^-1 (session -> row).
        truth = np.linalg.inv(reference.to_row) @ session.to_row
        assert (
            np.linalg.norm(truth[:3, 3]) > 0.05 or rotation_angle_deg(truth[:3, :3]) > 2.0
        )  # really misaligned
        result = estimate_transform(session.points(), reference_points, settings)
        check_quality(result, settings, session.name, reference.name)
        displacement, degrees = transform_error(result.matrix, truth, reference_points.xyz)
        assert displacement < 0.002 and degrees < 0.1, (session.name, displacement, degrees)


def test_the_generators_truth_file_is_a_valid_transform_file(season, tmp_path):
    session = season.sessions[1]
    path = tmp_path / f"{session.name}.truth.json"
    path.write_text(json.dumps(truth_record(session)))
    np.testing.assert_allclose(read_transform(path), session.to_row, atol=1e-12)


def nearest_neighbour_counts(tables) -> list[dict[str, int]]:
    """Re-id outcome counts of the nearest-neighbour baseline (5 cm) on ground-truth fruit, per pair."""
    fruits = [fruits_from_points(t.xyz, t.rgb, t.instance) for t in tables]
    counts = []
    for previous, current in zip(fruits, fruits[1:]):
        matches = match_nearest(previous, current, threshold=0.05)
        ids = current["fruit_id"].to_numpy(np.int64)
        truth = np.where(np.isin(ids, previous["fruit_id"].to_numpy(np.int64)), ids, 0)
        counts.append(reid_counts(truth, chosen_previous(ids, matches)))
    return counts


def test_reid_on_the_registered_season_equals_the_aligned_season(exact_season):
    settings = RegistrationSettings()
    scanned = [session.points() for session in exact_season.sessions]
    aligned = [
        apply_transform(points, session.to_row) for points, session in zip(scanned, exact_season.sessions)
    ]
    registered = [scanned[0]] + [
        apply_transform(points, estimate_transform(points, scanned[0], settings).matrix)
        for points in scanned[1:]
    ]
    expected = nearest_neighbour_counts(aligned)
    assert nearest_neighbour_counts(registered) == expected
    # ...and the check has teeth: without registration almost nothing is matched right.
    unregistered = nearest_neighbour_counts(scanned)
    assert sum(c["CM"] for c in unregistered) < 0.5 * sum(c["CM"] for c in expected)
