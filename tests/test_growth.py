"""Tracks, traits and growth tables on hand-made seasons."""

import numpy as np
import pandas as pd
import pytest

from fruitpipe.growth.tables import FRUIT_COLUMNS, WEEKLY_COLUMNS
from fruitpipe.growth.tracks import GapRule, chain_tracks
from fruitpipe.growth.traits import fit_sphere, ripeness_index, sphere_volume_cm3
from fruitpipe.growth.write import SessionFiles, write_growth
from fruitpipe.io.fruits import fruits_from_points, write_fruits
from fruitpipe.io.matches import matches_frame, write_matches
from fruitpipe.io.points import PointTable, write_points


def fruit_frame(ids, centres):
    centres = np.asarray(centres, float)
    return pd.DataFrame({"fruit_id": ids, "x": centres[:, 0], "y": centres[:, 1], "z": centres[:, 2]})


def link_frame(pairs):
    return pd.DataFrame(
        {
            "fruit_id": [a for a, _, _ in pairs],
            "previous_fruit_id": pd.array([b for _, b, _ in pairs], dtype="Int64"),
            "probability": [p for _, _, p in pairs],
        }
    )


def test_links_are_followed_and_new_fruit_get_new_tracks():
    fruits = {
        "a": fruit_frame([1, 2], [[0, 0, 0], [1, 0, 0]]),
        "b": fruit_frame([10, 11, 12], [[0, 0, 0], [1, 0, 0], [5, 0, 0]]),
    }
    links = {"b": link_frame([(10, 2, 0.9), (11, 1, 0.8), (12, None, 0.7)])}
    tracks = chain_tracks(["a", "b"], fruits, links)
    by = {(r.session, r.fruit_id): r.track_id for r in tracks.itertuples()}
    assert by[("a", 1)] == 1 and by[("a", 2)] == 2
    assert by[("b", 10)] == 2 and by[("b", 11)] == 1 and by[("b", 12)] == 3
    assert tracks.loc[tracks["fruit_id"] == 10, "probability"].item() == pytest.approx(0.9)


def test_a_fruit_missed_for_one_session_keeps_its_track_within_the_gate():
    fruits = {
        "a": fruit_frame([1, 2], [[0, 0, 0], [1, 0, 0]]),
        "b": fruit_frame([5], [[1, 0, 0]]),
        "c": fruit_frame([7, 8], [[1, 0, 0], [0.01, 0, 0]]),
    }
    links = {"b": link_frame([(5, 2, 0.9)]), "c": link_frame([(7, 5, 0.9), (8, None, 0.5)])}
    tracks = chain_tracks(["a", "b", "c"], fruits, links, GapRule(max_gap=1, gap_distance=0.03))
    assert tracks.query("session == 'c' and fruit_id == 8")["track_id"].item() == 1
    too_far = chain_tracks(["a", "b", "c"], fruits, links, GapRule(max_gap=1, gap_distance=0.005))
    assert too_far.query("session == 'c' and fruit_id == 8")["track_id"].item() == 3
    no_gap = chain_tracks(["a", "b", "c"], fruits, links, GapRule(max_gap=0, gap_distance=0.03))
    assert no_gap.query("session == 'c' and fruit_id == 8")["track_id"].item() == 3


def test_sphere_fit_recovers_a_partial_view():
    rng = np.random.default_rng(1)
    direction = rng.normal(size=(400, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    cap = direction[direction[:, 2] > 0.2]  # the side a scanner above sees
    centre = np.array([0.3, -0.1, 0.5])
    centre_fit, radius = fit_sphere(centre + 0.012 * cap)
    assert radius == pytest.approx(0.012, rel=1e-6)
    np.testing.assert_allclose(centre_fit, centre, atol=1e-8)
    assert sphere_volume_cm3(0.01) == pytest.approx(4 / 3 * np.pi)
    assert np.isnan(fit_sphere(centre + 0.012 * cap[:3])[1])  # too few points to measure


def test_ripeness_index_ignores_brightness():
    np.testing.assert_allclose(
        ripeness_index([200, 100, 40], [20, 100, 200]), [(1 + 180 / 220) / 2, 0.5, (1 - 160 / 240) / 2]
    )
    np.testing.assert_allclose(ripeness_index([200], [20]), ripeness_index([100], [10]))


def write_session(tmp_path, name, fruit_specs, rng):
    """A labelled point table of spheres: fruit_specs = [(id, centre, radius, rgb)]."""
    xyz, rgb, inst = [], [], []
    for fruit_id, centre, radius, colour in fruit_specs:
        d = rng.normal(size=(200, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        xyz.append(np.asarray(centre) + radius * d)
        rgb.append(np.tile(colour, (200, 1)))
        inst.append(np.full(200, fruit_id))
    xyz, rgb, inst = np.concatenate(xyz), np.concatenate(rgb).astype(np.uint8), np.concatenate(inst)
    points = tmp_path / f"{name}.points.parquet"
    fruits = tmp_path / f"{name}.fruits.parquet"
    write_points(points, PointTable(xyz, rgb, instance=inst.astype(np.uint32)))
    write_fruits(fruits, fruits_from_points(xyz, rgb, inst))
    return points, fruits


def test_growth_tables_end_to_end(tmp_path):
    rng = np.random.default_rng(0)
    p1, f1 = write_session(
        tmp_path, "w1", [(1, [0, 0, 0], 0.010, [60, 160, 40]), (2, [0.1, 0, 0], 0.015, [220, 30, 30])], rng
    )
    p2, f2 = write_session(tmp_path, "w2", [(1, [0, 0, 0.01], 0.012, [200, 60, 40])], rng)
    links = tmp_path / "w2.matches.parquet"
    write_matches(links, matches_frame([1], [1], [0.95]))
    files = [
        SessionFiles("w2", "2026-03-09", f2, p2, None, links),
        SessionFiles("w1", "2026-03-02", f1, p1, None, None),
    ]
    out = tmp_path / "growth"
    write_growth(files, out, "nn", "ground_truth")
    fruits = pd.read_csv(out / "fruits.csv")
    assert list(fruits.columns) == [c.name for c in FRUIT_COLUMNS]
    assert fruits["status"].tolist() == ["new", "new", "tracked"]  # new wins over last_seen
    grown = fruits.iloc[2]
    assert grown["radius_mm"] == pytest.approx(12.0, abs=1e-3)
    assert grown["days_since_previous"] == 7
    assert grown["radius_growth_mm_per_day"] == pytest.approx(2.0 / 7, abs=1e-3)
    weekly = pd.read_csv(out / "weekly.csv")
    assert list(weekly.columns) == [c.name for c in WEEKLY_COLUMNS]
    assert weekly[["fruit_count", "new", "disappeared", "ripe_count"]].values.tolist() == [
        [2, 2, 0, 1],
        [1, 0, 1, 1],
    ]
    observations = pd.read_csv(out / "observations.csv")
    assert len(observations) == 3 * 6 and set(observations["unit"]) >= {"mm", "cm3"}
    dictionary = (out / "README.md").read_text()
    assert all(f"`{c.name}`" in dictionary for c in FRUIT_COLUMNS + WEEKLY_COLUMNS)
    first = {name: (out / name).read_bytes() for name in ("fruits.csv", "weekly.csv", "observations.csv")}
    write_growth(files, out, "nn", "ground_truth")
    assert first == {name: (out / name).read_bytes() for name in first}
