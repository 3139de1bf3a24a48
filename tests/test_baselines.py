"""Baselines on hand-made scenes: nearest neighbour (+ Optuna epsilon) and the Riccardi histogram."""

import json

import numpy as np
import pandas as pd
import pytest

from fruitpipe.assign import NO_MATCH
from fruitpipe.baselines.nearest import match_nearest, nearest_neighbour_assign
from fruitpipe.baselines.riccardi import RiccardiParams, match_riccardi, riccardi_assign, sector_histograms
from fruitpipe.baselines.tune import pooled_mf1, read_threshold, tune_threshold
from fruitpipe.errors import FruitpipeError


def fruit_table(ids, centres):
    centres = np.asarray(centres, dtype=float).reshape(-1, 3)
    n = len(centres)
    return pd.DataFrame(
        {
            "fruit_id": np.asarray(ids, dtype=np.uint32),
            "x": centres[:, 0],
            "y": centres[:, 1],
            "z": centres[:, 2],
            "radius": np.full(n, 0.015),
            "n_points": np.full(n, 100),
            "red": np.zeros(n, np.float32),
            "green": np.zeros(n, np.float32),
            "blue": np.zeros(n, np.float32),
            "confidence": np.ones(n, np.float32),
        }
    )


def test_nearest_is_greedy_closest_first():
    previous = [[0.0, 0, 0], [0.05, 0, 0]]
    current = [
        [0.03, 0, 0],  # 0.03 from p0, 0.02 from p1
        [0.06, 0, 0],
    ]  # 0.01 from p1: the closest pair, taken first
    choice, dist = nearest_neighbour_assign(previous, current, threshold=0.04)
    np.testing.assert_array_equal(choice, [0, 1])
    np.testing.assert_allclose(dist, [0.03, 0.01])


def test_nearest_leaves_fruit_beyond_threshold_unmatched():
    choice, dist = nearest_neighbour_assign([[0.0, 0, 0]], [[0.05, 0, 0], [0.5, 0, 0]], threshold=0.1)
    np.testing.assert_array_equal(choice, [0, NO_MATCH])
    assert np.isnan(dist[1])
    matches = match_nearest(
        fruit_table([7], [[0, 0, 0]]), fruit_table([1, 2], [[0.05, 0, 0], [0.5, 0, 0]]), 0.1
    )
    assert matches["previous_fruit_id"].tolist()[0] == 7 and pd.isna(matches["previous_fruit_id"].iloc[1])
    assert matches["probability"].iloc[0] == pytest.approx(0.5)


def test_nearest_with_empty_sides():
    assert len(match_nearest(fruit_table([], []), fruit_table([1], [[0, 0, 0]]), 0.1)) == 1
    assert len(match_nearest(fruit_table([1], [[0, 0, 0]]), fruit_table([], []), 0.1)) == 0


def gap_scene(seed=0):
    """Fruit 0.10 m apart move <= 0.012 m; 5 are picked and 5 new ones appear 0.05 m from a picked one.

    Epsilon below 0.012 loses true links, above 0.05 links new fruit to picked ones, so the
    right epsilon lies in the gap (0.012, 0.05).
    """
    rng = np.random.default_rng(seed)
    grid = np.array([[0.1 * i, 0.1 * j, 0.0] for i in range(6) for j in range(5)])
    previous = fruit_table(np.arange(1, 31), grid)
    kept = np.arange(5, 30)
    step = rng.normal(size=(25, 3))
    step *= rng.uniform(0.004, 0.012, size=(25, 1)) / np.linalg.norm(step, axis=1, keepdims=True)
    new = grid[:5] + np.array([0.0, 0.0, 0.05])
    current = fruit_table(
        np.concatenate([kept + 1, np.arange(100, 105)]), np.vstack([grid[kept] + step, new])
    )
    return previous, current


def test_pooled_mf1_is_perfect_only_in_the_gap():
    pairs = [gap_scene()]
    assert pooled_mf1(pairs, 0.03) == pytest.approx(1.0)
    assert pooled_mf1(pairs, 0.003) < 1.0
    assert pooled_mf1(pairs, 0.08) < 1.0


def test_tuned_epsilon_sits_in_the_gap_and_the_study_is_reused(tmp_path):
    pairs = [gap_scene(0), gap_scene(1)]
    storage = tmp_path / "optuna" / "nn.sqlite"
    result = tune_threshold(pairs, storage, low=0.002, high=0.2, n_trials=30, seed=0)
    assert 0.012 < result.threshold < 0.05
    assert result.mF1 == pytest.approx(1.0)
    again = tune_threshold(pairs, storage, low=0.002, high=0.2, n_trials=30, seed=0)
    assert (
        again.n_trials == 30 and again.threshold == result.threshold and again.study_name == result.study_name
    )


def test_sector_histogram_by_hand():
    params = RiccardiParams(radius=0.25, n_azimuth=8, n_elevation=4, n_shells=2)
    hist = sector_histograms([[0, 0, 0], [0.1, 0, 0], [0, 0, 0.2], [1.0, 1.0, 1.0]], params)
    # from the origin: +x is azimuth 0 -> slice 4, elevation 0 -> band 2, 0.1 m -> shell 0: bin 20;
    # +z is sin(elevation) = 1 -> band 3, any azimuth (0 -> slice 4), 0.2 m -> shell 1: bin (1*4+3)*8+4 = 60.
    assert np.flatnonzero(hist[0]).tolist() == [20, 60]
    # from (0.1, 0, 0) the origin lies at azimuth pi -> the last slice 7: bin 23.
    assert 23 in np.flatnonzero(hist[1])
    assert hist[3].sum() == 0  # nothing within the radius
    assert hist.sum() == 6  # three neighbouring pairs, counted from both ends


def test_riccardi_invariant_to_translating_the_scene():
    rng = np.random.default_rng(5)
    previous = rng.uniform(0, 0.6, size=(40, 3))
    current = previous[5:] + rng.normal(scale=0.004, size=(35, 3))
    params = RiccardiParams()
    shift = np.array([12.5, -3.25, 7.0])
    np.testing.assert_array_equal(
        sector_histograms(previous, params), sector_histograms(previous + shift, params)
    )
    a, da = riccardi_assign(previous, current, params)
    b, db = riccardi_assign(previous + shift, current + shift, params)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(da, db)


def test_riccardi_recovers_a_moved_scene_and_has_no_no_match():
    rng = np.random.default_rng(6)
    previous = rng.uniform(0, 0.6, size=(40, 3))
    current = np.vstack(
        [previous[:35] + rng.normal(scale=0.003, size=(35, 3)), previous[35:] + [0.0, 0.0, 0.02]]
    )  # 5 "new" fruit right where picked ones were
    choice, _ = riccardi_assign(previous, current, RiccardiParams())
    assert (choice[:35] == np.arange(35)).mean() > 0.9
    assert (choice[35:] != NO_MATCH).all()  # without a no-match decision they are matched anyway


def test_riccardi_gate_leaves_far_fruit_unmatched():
    matches = match_riccardi(
        fruit_table([1], [[0, 0, 0]]),
        fruit_table([5, 6], [[0.01, 0, 0], [1.0, 0, 0]]),
        RiccardiParams(gate=0.05),
    )
    assert matches["previous_fruit_id"].iloc[0] == 1 and pd.isna(matches["previous_fruit_id"].iloc[1])


@pytest.mark.parametrize("bad", [{"radius": 0}, {"gate": -1}, {"n_azimuth": 0}, {"tie_weight": -0.1}])
def test_riccardi_rejects_bad_parameters(bad):
    with pytest.raises(ValueError):
        RiccardiParams(**bad)


def test_read_threshold_reads_the_tuned_epsilon(tmp_path):
    path = tmp_path / "nn_threshold.json"
    path.write_text(json.dumps({"threshold": 0.031, "mF1": 0.9}))
    assert read_threshold(path) == 0.031


@pytest.mark.parametrize(
    "text, problem",
    [(None, "no such file"), ("{}", "not a threshold file"), ('{"threshold": 0}', "threshold must be > 0")],
)
def test_read_threshold_names_the_file_and_the_problem(tmp_path, text, problem):
    path = tmp_path / "nn_threshold.json"
    if text is not None:
        path.write_text(text)
    with pytest.raises(FruitpipeError, match=problem) as raised:
        read_threshold(path)
    assert str(path) in str(raised.value)
