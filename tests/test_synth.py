"""The synthetic strawberry row: determinism, ground truth, dynamics, files, misalignment."""

from __future__ import annotations

import json
from pathlib import Path

import laspy
import numpy as np
import pyarrow.parquet as pq
import pye57
import pytest
from plyfile import PlyData
from scipy.spatial import cKDTree

from fruitpipe.cli import main
from fruitpipe.errors import FruitpipeError
from fruitpipe.synth import generate_season, make_params, write_season
from fruitpipe.synth.scanner import to_frame
from fruitpipe.synth.scene import simulate
from fruitpipe.synth.shapes import fruit_local_surface, inside_fruit

SEED = 7


@pytest.fixture(scope="module")
def season():
    return generate_season(make_params("tiny"), SEED)


@pytest.fixture(scope="module")
def written(season, tmp_path_factory):
    out = tmp_path_factory.mktemp("season")
    write_season(season, out, sheet=out / "sessions.tsv")
    return out


def read_written(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(xyz in the file frame, rgb, intensity, instance) read back with each format's library."""
    if path.suffix == ".e57":
        e57 = pye57.E57(str(path))
        xyz, rgb, inten = [], [], []
        for i in range(e57.scan_count):
            data = e57.read_scan_raw(i)
            header = e57.get_header(i)
            local = np.stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]], axis=1)
            xyz.append(local @ header.rotation_matrix.T + header.translation)
            rgb.append(np.stack([data["colorRed"], data["colorGreen"], data["colorBlue"]], axis=1))
            inten.append(data["intensity"])
        e57.close()
        labels = pq.read_table(path.with_name(path.stem + ".labels.parquet")).column("instance").to_numpy()
        return np.concatenate(xyz), np.concatenate(rgb), np.concatenate(inten), labels
    if path.suffix == ".ply":
        v = PlyData.read(str(path))["vertex"].data
        return (
            np.stack([v["x"], v["y"], v["z"]], axis=1),
            np.stack([v["red"], v["green"], v["blue"]], axis=1),
            v["intensity"],
            v["instance"],
        )
    las = laspy.read(str(path))
    rgb = np.stack([las.red, las.green, las.blue], axis=1) // 257
    return np.stack([las.x, las.y, las.z], axis=1), rgb, las.intensity / 65535.0, np.asarray(las.instance)


# ------------------------------------------------------------------------------ determinism
def test_same_seed_same_season_and_bytes(season, written, tmp_path):
    again = generate_season(make_params("tiny"), SEED)
    for a, b in zip(season.sessions, again.sessions):
        pa, pb = a.points(), b.points()
        assert np.array_equal(pa.xyz, pb.xyz) and np.array_equal(pa.rgb, pb.rgb)
        assert np.array_equal(pa.instance, pb.instance) and np.array_equal(pa.intensity, pb.intensity)
    write_season(again, tmp_path)
    for name in ("week1.labels.parquet", "week2.ply", "week3.las", "week4.laz", "week1.truth.json"):
        assert (tmp_path / name).read_bytes() == (written / name).read_bytes(), name
    other = generate_season(make_params("tiny"), SEED + 1)
    assert len(other.sessions[0].points()) != len(season.sessions[0].points()) or not np.array_equal(
        other.sessions[0].points().xyz, season.sessions[0].points().xyz
    )


# ------------------------------------------------------------------------------ ground truth
def test_fruit_counts_and_sizes(season):
    params = season.params
    first = season.sessions[0]
    assert len(first.fruits) == round(params.fruit_per_metre * params.row_length)
    for session in season.sessions:
        for fruit in session.fruits:
            assert 0.005 <= fruit.shape.radius <= 0.025
            assert fruit.shape.max_radius < fruit.shape.radius  # conical, longer than wide
            assert 0.0 <= fruit.ripeness <= 1.0


def test_ids_follow_the_same_fruit(season):
    previous = None
    gone: set[int] = set()
    for session in season.sessions:
        by_id = {f.id: f for f in session.fruits}
        seen = set(np.unique(session.points().instance)) - {0}
        assert seen <= set(by_id)  # every labelled point belongs to a fruit of this session
        assert len(seen) >= 0.5 * len(by_id)  # most fruit are visible despite occlusion
        assert not (set(by_id) & gone)  # a harvested fruit never comes back
        if previous is not None:
            assert set(session.new_ids) == set(by_id) - set(previous)
            assert set(session.harvested_ids) == set(previous) - set(by_id)
            assert min(session.new_ids, default=10**9) > max(previous)
            kept = sorted(set(by_id) & set(previous))
            move = [np.linalg.norm(by_id[i].centre - previous[i].centre) for i in kept]
            assert 0.005 < np.median(move) < 0.06  # fruit move typically 1-3 cm, not far
            assert all(by_id[i].shape.radius >= previous[i].shape.radius for i in kept)  # they grow
            assert all(by_id[i].ripeness >= previous[i].ripeness for i in kept)
            gone |= set(session.harvested_ids)
        previous = by_id


@pytest.mark.parametrize("mixed, slack", [(0.0, 0.002), (0.25, 0.012)])
def test_gt_points_lie_on_their_fruit(mixed, slack):
    """Labelled points are on their fruit; mixed pixels only within 1 cm of it."""
    session = generate_season(
        make_params("tiny", {"n_sessions": 1, "mixed_pixel_fraction": mixed}), SEED
    ).sessions[0]
    points = session.points()
    xyz = to_frame(session.to_row, points.xyz)
    for fruit in session.fruits:
        mine = xyz[points.instance == fruit.id]
        if len(mine):
            assert np.linalg.norm(mine - fruit.centre, axis=1).max() < fruit.shape.radius * 1.2 + slack


def test_no_fruit_interpenetrates_another_or_the_gutter():
    params = make_params("tiny", {"fruit_per_metre": 160})  # denser than the demo: more contacts
    scenes = simulate(params, np.random.default_rng(3))
    rng = np.random.default_rng(0)
    touching = 0
    for scene in scenes:
        surfaces = []
        for f in scene.fruits:
            body, _ = fruit_local_surface(f.shape, f.ripeness, f.blush_phase, 0.0015, rng, f.id)
            surfaces.append(body.xyz @ f.rotation.T + f.calyx)
        for i, a in enumerate(scene.fruits):
            for j, b in enumerate(scene.fruits):
                if i == j or np.linalg.norm(a.centre - b.centre) > a.shape.radius + b.shape.radius + 0.01:
                    continue
                local = (surfaces[i] - b.calyx) @ b.rotation
                assert not inside_fruit(local, b.shape).any(), (a.id, b.id)
                touching += cKDTree(surfaces[j]).query(surfaces[i])[0].min() < 0.004
            body = surfaces[i]
            in_gutter = (
                (np.abs(body[:, 1]) < params.gutter_width / 2)
                & (body[:, 2] > params.gutter_height - params.gutter_depth)
                & (body[:, 2] < params.gutter_height)
            )
            assert not in_gutter.any()
    assert touching > 10  # fruit often touch each other


def test_leaflet_roll_twists_the_blades_and_nothing_else():
    def blades(roll: float):
        scenes = simulate(make_params("tiny", {"leaflet_roll_deg": roll}), np.random.default_rng(5))
        frames = np.array([frame for leaf in scenes[0].leaves for _, frame, *_ in leaf.leaflets])
        return scenes, frames

    flat_scenes, flat = blades(0.0)
    twisted_scenes, twisted = blades(70.0)
    assert np.abs(flat[:, 1, 2]).max() < 1e-12  # untwisted: every blade's lateral axis is level
    tilt = np.degrees(np.arcsin(np.abs(twisted[:, 1, 2])))
    assert tilt.max() > 50 and np.median(tilt) > 15  # twisted: up to near edge-on, per leaflet
    gram = np.einsum("nij,nkj->nik", twisted, twisted)
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(3), gram.shape), atol=1e-9)  # still a frame
    np.testing.assert_array_equal(flat[:, 0], twisted[:, 0])  # same midribs, same leaves ...
    for a, b in zip(flat_scenes, twisted_scenes):  # ... and the same fruit, week by week
        np.testing.assert_array_equal([f.calyx for f in a.fruits], [f.calyx for f in b.fruits])


def test_the_growing_system_colours_recolour_their_parts_and_nothing_else():
    def first_session(overrides: dict):
        params = make_params("tiny", {"n_sessions": 1, **overrides})
        session = generate_season(params, 3).sessions[0]
        xyz = np.concatenate([to_frame(s.pose, s.local) for s in session.scans])
        rgb = np.concatenate([s.rgb for s in session.scans]).astype(float)
        return params, to_frame(session.to_row, xyz), rgb, np.concatenate([s.instance for s in session.scans])

    params, xyz, grey, instance = first_session({})
    _, xyz_again, dark, instance_again = first_session(
        {"gutter_colour": (0.05, 0.05, 0.05), "floor_colour": (0.1, 0.08, 0.05)}
    )
    np.testing.assert_array_equal(xyz, xyz_again)  # the same returns, only other colours
    np.testing.assert_array_equal(instance, instance_again)
    wall = (np.abs(np.abs(xyz[:, 1]) - params.gutter_width / 2) < 0.003) & (
        np.abs(xyz[:, 2] - (params.gutter_height - params.gutter_depth / 2)) < params.gutter_depth / 3
    )
    floor = xyz[:, 2] < 0.01
    assert wall.sum() > 100 and floor.sum() > 100
    assert np.median(dark[wall]) < 0.2 * np.median(grey[wall])  # black walls where they were grey
    assert np.median(dark[floor]) < 0.25 * np.median(grey[floor])
    np.testing.assert_array_equal(grey[instance > 0], dark[instance > 0])  # fruit keep their colour


def test_harvest_and_new_fruit_rates():
    params = make_params("demo", {"row_length": 1.0})
    new_rates, counts = [], []
    for seed in range(3):
        scenes = simulate(params, np.random.default_rng(seed))
        counts.append([len(s.fruits) for s in scenes])
        for k in range(1, len(scenes)):
            before = len(scenes[k - 1].fruits)
            rate = params.harvest_rates[min(k - 1, len(params.harvest_rates) - 1)]
            assert len(scenes[k].harvested_ids) == round(rate * before)
            new_rates.append(len(scenes[k].new_ids) / before)
            ripeness = {f.id: f.ripeness for f in scenes[k - 1].fruits}
            picked = [ripeness[i] for i in scenes[k].harvested_ids]
            left = [r for i, r in ripeness.items() if i not in set(scenes[k].harvested_ids)]
            assert np.mean(picked) > np.mean(left)  # the ripest go first
    assert 0.06 < np.mean(new_rates) < 0.14
    assert all(c[2] < 0.5 * c[1] for c in counts)  # week 3 loses most to harvest, as in the paper's season


# ------------------------------------------------------------------------------ the scanner
def test_scanner_returns_one_point_per_bin_with_submm_noise(season):
    for scan in season.sessions[0].scans:
        bins = scan.row.astype(np.int64) * 65536 + scan.column
        assert len(np.unique(bins)) == len(bins)
    session = season.sessions[0]
    xyz = to_frame(session.to_row, session.points().xyz)
    half = season.params.gutter_width / 2
    wall = (
        (np.abs(np.abs(xyz[:, 1]) - half) < 0.004)
        & (xyz[:, 2] < season.params.gutter_height - 0.02)
        & (xyz[:, 2] > season.params.gutter_height - season.params.gutter_depth + 0.02)
    )
    residual = np.abs(xyz[wall, 1]) - half
    assert wall.sum() > 200
    assert 0.0001 < residual.std() < 0.001


def test_density_falls_with_range(season):
    scan = season.sessions[0].scans[0]
    distance = np.linalg.norm(scan.local, axis=1)
    spacing = cKDTree(scan.local).query(scan.local, k=2)[0][:, 1]
    near, far = distance < np.percentile(distance, 25), distance > np.percentile(distance, 75)
    assert np.median(spacing[far]) > 1.3 * np.median(spacing[near])


def test_the_gutter_hides_the_far_side(season):
    """A scanner on one side sees the fruit on its side of the gutter, few on the other."""
    session = season.sessions[0]
    half = season.params.gutter_width / 2
    for scan in session.scans:
        pose = session.to_row @ scan.pose
        xyz = to_frame(pose, scan.local)
        side = np.sign(pose[1, 3])
        fruit = scan.instance > 0
        near = fruit & (side * xyz[:, 1] > half)
        far = fruit & (side * xyz[:, 1] < -half)
        assert near.sum() > 50 and far.sum() < 0.2 * near.sum()


# ------------------------------------------------------------------------------ files
def test_files_read_back_with_their_libraries(season, written):
    for session in season.sessions:
        path = written / f"{session.name}.{session.format}"
        xyz, rgb, intensity, instance = read_written(path)
        expected = session.points()
        assert len(instance) == len(expected) == len(xyz)
        tolerance = 1e-4 if path.suffix in (".las", ".laz") else 2e-6
        assert np.abs(xyz - expected.xyz).max() < tolerance
        assert np.array_equal(rgb, expected.rgb)
        assert np.abs(intensity - expected.intensity).max() < 1e-4
        assert np.array_equal(instance, expected.instance)
    sheet = (written / "sessions.tsv").read_text().splitlines()
    assert sheet[0].split("\t") == ["session", "date", "scan", "labels", "role", "transform"]
    rows = [line.split("\t") for line in sheet[1:]]
    assert [r[0] for r in rows] == ["week1", "week2", "week3", "week4"]
    assert [r[4] for r in rows] == ["train", "val", "test", "test"]
    assert rows[0][3].endswith("week1.labels.parquet") and rows[1][3] == "embedded"
    assert all(Path(r[2]).exists() for r in rows)


def test_misalignment_truth_maps_written_points_onto_the_row(tmp_path):
    aligned = generate_season(make_params("tiny", {"n_sessions": 2}), SEED)
    params = make_params(
        "tiny", {"n_sessions": 2, "misalign_translation_m": 0.5, "misalign_rotation_deg": 20}
    )
    moved = generate_season(params, SEED)
    write_season(moved, tmp_path)
    for a, m in zip(aligned.sessions, moved.sessions):
        truth = json.loads((tmp_path / f"{m.name}.truth.json").read_text())
        matrix = np.array(truth["matrix"])
        xyz, *_ = read_written(tmp_path / f"{m.name}.{m.format}")
        assert np.abs(to_frame(matrix, xyz) - a.points().xyz).max() < 1e-5
        angle = np.degrees(np.arccos(np.clip((np.trace(matrix[:3, :3]) - 1) / 2, -1, 1)))
        assert 0 < angle <= 20 and 0 < np.linalg.norm(matrix[:3, 3]) <= 0.5
        assert np.abs(xyz - a.points().xyz).max() > 0.01  # really misaligned
        assert np.array_equal(m.points().instance, a.points().instance)


# ------------------------------------------------------------------------------ CLI
def test_cli_writes_season_and_sheet_from_config(tmp_path, monkeypatch):
    config = tmp_path / "config.yaml"
    config.write_text("seed: 3\nsynth:\n  preset: tiny\n  out_dir: demo\n  overrides: {n_sessions: 2}\n")
    monkeypatch.chdir(tmp_path)
    assert main(["synth", "--config", str(config), "--set", "row_length=0.3", "--sheet", "sessions.tsv"]) == 0
    rows = (tmp_path / "sessions.tsv").read_text().splitlines()
    assert rows[1].split("\t")[2] == "demo/week1.e57" and len(rows) == 3
    assert (tmp_path / "demo" / "week2.ply").exists()
    direct = generate_season(make_params("tiny", {"n_sessions": 2, "row_length": 0.3}), 3)
    _, _, _, instance = read_written(tmp_path / "demo" / "week2.ply")
    assert np.array_equal(instance, direct.sessions[1].points().instance)


def test_bad_parameters_are_one_line_errors(tmp_path, capsys):
    assert main(["synth", "--preset", "tiny", "--out-dir", str(tmp_path), "--set", "no_such_knob=1"]) == 2
    assert "unknown synth parameter 'no_such_knob'" in capsys.readouterr().err
    assert main(["synth", "--preset", "tiny", "--out-dir", str(tmp_path), "--set", "row_length=long"]) == 2
    assert not list(tmp_path.iterdir())
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert (
        main(["synth", "--preset", "tiny", "--out-dir", str(blocker / "sub"), "--set", "n_sessions=1"]) == 2
    )
    assert "cannot write" in capsys.readouterr().err
    too_far = ["synth", "--preset", "tiny", "--out-dir", str(tmp_path), "--set", "leaflet_roll_deg=95"]
    assert main(too_far) == 2
    assert "leaflet_roll_deg in [0, 90]" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [blocker]  # nothing written beside the blocker
    with pytest.raises(FruitpipeError, match="harvest_rates"):
        make_params("tiny", {"harvest_rates": [1.5]})
    assert make_params("tiny", {"harvest_rates": "[0.1, 0.2]"}).harvest_rates == (0.1, 0.2)
