"""``fruitpipe register`` end to end: files in, aligned points and a report out."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_register import as_scanned, random_motion, rigid, row_scene

from fruitpipe.cli import main
from fruitpipe.geometry.register import transform_error
from fruitpipe.io.points import read_points, write_points


@pytest.fixture(scope="module")
def season(tmp_path_factory):
    """week0 in the row frame; week1 as a scanner 0.5 m / 20 deg off wrote it."""
    root = tmp_path_factory.mktemp("season")
    truth = random_motion(11, 0.5, 20.0)
    write_points(root / "week0.parquet", row_scene(week=0))
    write_points(root / "week1.parquet", as_scanned(row_scene(week=1), truth))
    return root, truth


def register(root, *args: str) -> int:
    return main(
        [
            "register",
            str(root / "week1.parquet"),
            "--out-points",
            str(root / "out" / "week1.parquet"),
            "--out-json",
            str(root / "out" / "week1.json"),
            *args,
        ]
    )


def test_icp_writes_aligned_points_and_report(season):
    root, truth = season
    assert register(root, "--transform", "icp", "--reference", str(root / "week0.parquet")) == 0
    report = json.loads((root / "out" / "week1.json").read_text())
    assert report["session"] == "week1" and report["reference"] == "week0" and report["method"] == "icp"
    matrix = np.array(report["matrix"])
    reference = read_points(root / "week0.parquet")
    displacement, degrees = transform_error(matrix, truth, reference.xyz)
    assert displacement < 0.002 and degrees < 0.1
    assert report["fitness"] >= 0.8 and report["inlier_rmse"] <= 0.006 and report["coarse_run"] is True
    # As given, the scanner frame is 0.5 m off: almost nothing is within reach.
    assert report["identity_fitness"] < 0.2 and report["identity_inlier_rmse"] <= report["max_correspondence"]
    assert (
        0.004 <= report["voxel_size"] <= 0.006 and report["rejected_levels"] >= 0
    )  # auto scales, as derived

    scanned = read_points(root / "week1.parquet")
    aligned = read_points(root / "out" / "week1.parquet")
    np.testing.assert_allclose(aligned.xyz, scanned.xyz @ matrix[:3, :3].T + matrix[:3, 3], atol=1e-12)
    np.testing.assert_array_equal(aligned.instance, scanned.instance)
    np.testing.assert_array_equal(aligned.rgb, scanned.rgb)
    np.testing.assert_allclose(json.loads(aligned.metadata["transform"]), matrix)
    assert aligned.metadata["registration_method"] == "icp"
    assert aligned.metadata["registration_reference"] == "week0"
    assert aligned.metadata["units"] == "m"


def test_matrix_file_none_and_reference_session(season, tmp_path):
    root, truth = season
    matrix_file = tmp_path / "week1.txt"
    np.savetxt(matrix_file, truth)
    scanned = read_points(root / "week1.parquet")

    assert register(root, "--transform", str(matrix_file)) == 0
    aligned = read_points(root / "out" / "week1.parquet")
    np.testing.assert_allclose(aligned.xyz, row_scene(week=1).xyz, atol=1e-9)
    assert json.loads((root / "out" / "week1.json").read_text())["method"] == "file"

    for transform, method in (("none", "identity"), ("icp", "reference")):
        assert register(root, "--transform", transform) == 0
        report = json.loads((root / "out" / "week1.json").read_text())
        assert report == {
            "session": "week1",
            "transform": transform,
            "reference": None,
            "method": method,
            "matrix": np.eye(4).tolist(),
        }  # no estimate, so no scales: the report does not depend on the settings
        np.testing.assert_array_equal(read_points(root / "out" / "week1.parquet").xyz, scanned.xyz)


def test_poor_registration_fails_with_figures_and_writes_nothing(season, tmp_path, capsys):
    root, _ = season
    out = tmp_path / "out"
    code = main(
        [
            "register",
            str(root / "week1.parquet"),
            "--transform",
            "icp",
            "--reference",
            str(root / "week0.parquet"),
            "--session",
            "w1",
            "--settings",
            '{"registration": {"coarse": "never"}}',
            "--out-points",
            str(out / "w1.parquet"),
            "--out-json",
            str(out / "w1.json"),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]  # the log lines come first
    assert err.startswith("fruitpipe register: error: session w1: registration onto week0 is poor: fitness ")
    assert not (out / "w1.parquet").exists() and not (out / "w1.json").exists()


def test_bad_transform_file_is_a_one_line_error(season, tmp_path, capsys):
    root, _ = season
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2 3\n")
    out = tmp_path / "out"
    code = main(
        [
            "register",
            str(root / "week1.parquet"),
            "--transform",
            str(bad),
            "--out-points",
            str(out / "p.parquet"),
            "--out-json",
            str(out / "r.json"),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]  # the log lines come first
    assert err == f"fruitpipe register: error: {bad}: transform must be 4x4, got shape (1, 3)"
    assert not out.exists() or not any(out.iterdir())


def test_given_translation_only_matrix_moves_points_exactly(season, tmp_path):
    root, _ = season
    shift = rigid([0, 0, 1], 0.0, [0.25, -1.0, 2.0])
    path = tmp_path / "shift.npy"
    np.save(path, shift)
    assert register(root, "--transform", str(path)) == 0
    scanned = read_points(root / "week1.parquet")
    np.testing.assert_allclose(
        read_points(root / "out" / "week1.parquet").xyz - scanned.xyz,
        np.broadcast_to([0.25, -1.0, 2.0], scanned.xyz.shape),
        atol=1e-12,
    )


def test_fixed_scales_in_the_settings_are_used_and_reported(season, tmp_path):
    root, _ = season
    settings = tmp_path / "settings.yaml"
    settings.write_text(
        "registration:\n  voxel_size: 0.006\n  coarse_voxel_size: auto\n  max_correspondence: 0.012\n"
    )
    args = ["--transform", "icp", "--reference", str(root / "week0.parquet"), "--settings", str(settings)]
    assert register(root, *args) == 0
    report = json.loads((root / "out" / "week1.json").read_text())
    assert (report["voxel_size"], report["max_correspondence"]) == (0.006, 0.012)
    assert report["fitness"] >= report["identity_fitness"]


def test_the_config_file_itself_is_valid_settings(season):
    root, _ = season
    config = Path(__file__).resolve().parents[1] / "config" / "config.yaml"
    assert register(root, "--transform", "none", "--settings", str(config)) == 0


@pytest.mark.parametrize(
    ("registration", "problem"),
    [
        ({"voxel_size": "fine"}, "registration.voxel_size: 'fine' is not valid"),
        ({"coarse": "sometimes"}, "registration.coarse: 'sometimes' is not one of"),
        ({"voxel_size": 0.1, "coarse_voxel_size": 0.05}, "need voxel_size <= coarse_voxel_size"),
        ({"ransac": 5}, "Additional properties are not allowed ('ransac' was unexpected)"),
    ],
)
def test_bad_settings_are_a_one_line_error_and_write_nothing(season, tmp_path, capsys, registration, problem):
    root, _ = season
    out = tmp_path / "out"
    settings = json.dumps({"registration": registration})
    code = main(
        [
            "register",
            str(root / "week1.parquet"),
            "--transform",
            "none",
            "--settings",
            settings,
            "--out-points",
            str(out / "p.parquet"),
            "--out-json",
            str(out / "r.json"),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fruitpipe register: error: ") and problem in err[0], err
    assert not out.exists()
