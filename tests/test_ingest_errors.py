"""Bad input: one line on stderr naming the file and the problem, exit 2, nothing written."""

from __future__ import annotations

from pathlib import Path

import laspy
import numpy as np
import pandas as pd
import pytest
from plyfile import PlyData, PlyElement

from fruitpipe.cli import main


def write_ply(path: Path, n: int = 20, nan: bool = False, instance: bool = True) -> Path:
    dtype = [("x", "f4"), ("y", "f4"), ("z", "f4")] + ([("instance", "u4")] if instance else [])
    vertex = np.zeros(n, dtype)
    vertex["x"] = np.nan if nan else np.arange(n)
    PlyData([PlyElement.describe(vertex, "vertex")], text=False).write(str(path))
    return path


def write_las(path: Path, n: int = 2000) -> Path:
    las = laspy.LasData(laspy.LasHeader(point_format=3, version="1.2"))
    las.x = np.linspace(0, 10, n)
    las.y = np.linspace(0, 5, n)
    las.z = np.zeros(n)
    las.write(str(path))
    return path


def write_e57(path: Path, n: int = 500) -> Path:
    import pye57

    with pye57.E57(str(path), mode="w") as e57:
        if n:
            e57.write_scan_raw({f"cartesian{c}": np.linspace(0, 1, n) for c in "XYZ"})
    return path


def truncate(path: Path, keep: float = 0.6) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    return path


def run_ingest(tmp_path: Path, capsys, scan: Path, *extra: str) -> str:
    out = tmp_path / "out" / "points.parquet"
    status = main(["ingest", str(scan), "--out", str(out), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert not out.exists()
    assert not any(out.parent.glob("*")) if out.parent.exists() else True
    errors = [line for line in err if line.startswith("fruitpipe ingest: error: ")]
    assert len(errors) == 1, err
    assert all(" INFO fruitpipe: " in line for line in err if line not in errors)
    return errors[0]


def test_missing_file(tmp_path, capsys):
    scan = tmp_path / "nothere.las"
    line = run_ingest(tmp_path, capsys, scan)
    assert f"{scan}: no such file" in line


def test_unknown_extension(tmp_path, capsys):
    scan = tmp_path / "scan.xyz"
    scan.write_text("0 0 0\n")
    line = run_ingest(tmp_path, capsys, scan)
    assert str(scan) in line and "unknown scan file extension '.xyz'" in line


@pytest.mark.parametrize(
    "make",
    [
        lambda d: truncate(write_las(d / "scan.las")),
        lambda d: truncate(write_las(d / "scan.laz")),
        lambda d: truncate(write_e57(d / "scan.e57", 5000)),
        lambda d: truncate(write_ply(d / "scan.ply", 500)),
    ],
    ids=["las", "laz", "e57", "ply"],
)
def test_truncated_file(tmp_path, capsys, make):
    scan = make(tmp_path)
    line = run_ingest(tmp_path, capsys, scan)
    assert str(scan) in line and ("truncated" in line or "not a readable" in line)


@pytest.mark.parametrize("suffix", [".e57", ".ply", ".las", ".laz"])
def test_corrupt_file(tmp_path, capsys, suffix):
    scan = tmp_path / f"scan{suffix}"
    scan.write_bytes(np.random.default_rng(1).bytes(4096))
    line = run_ingest(tmp_path, capsys, scan)
    assert str(scan) in line and ("corrupt" in line or "not a readable" in line)


@pytest.mark.parametrize(
    "make",
    [
        lambda d: write_las(d / "scan.las", 0),
        lambda d: write_e57(d / "scan.e57", 0),
        lambda d: write_ply(d / "scan.ply", 0),
    ],
    ids=["las", "e57", "ply"],
)
def test_no_points(tmp_path, capsys, make):
    scan = make(tmp_path)
    line = run_ingest(tmp_path, capsys, scan)
    assert f"{scan}: the file holds no points" in line


def test_all_nan_coordinates(tmp_path, capsys):
    scan = write_ply(tmp_path / "scan.ply", nan=True)
    line = run_ingest(tmp_path, capsys, scan)
    assert f"{scan}: all 20 points are invalid" in line and "20 with NaN/inf" in line


def test_label_length_mismatch(tmp_path, capsys):
    scan = write_ply(tmp_path / "scan.ply", 20, instance=False)
    labels = tmp_path / "labels.parquet"
    pd.DataFrame({"instance": np.zeros(19, np.uint32)}).to_parquet(labels)
    line = run_ingest(tmp_path, capsys, scan, "--labels", str(labels))
    assert f"{labels}: 19 labels, but {scan} holds 20 points" in line


def test_labels_without_instance_column(tmp_path, capsys):
    scan = write_ply(tmp_path / "scan.ply", 20, instance=False)
    labels = tmp_path / "labels.parquet"
    pd.DataFrame({"label": np.zeros(20, np.uint32)}).to_parquet(labels)
    line = run_ingest(tmp_path, capsys, scan, "--labels", str(labels))
    assert f"{labels}: labels file has no 'instance' column (columns: label)" in line


def test_labels_file_missing_or_not_parquet(tmp_path, capsys):
    scan = write_ply(tmp_path / "scan.ply", 20, instance=False)
    labels = tmp_path / "labels.parquet"
    assert f"{labels}: no such labels file" in run_ingest(tmp_path, capsys, scan, "--labels", str(labels))
    labels.write_text("instance\n1\n")
    assert f"{labels}: not a readable Parquet labels file" in run_ingest(
        tmp_path, capsys, scan, "--labels", str(labels)
    )


def test_negative_labels(tmp_path, capsys):
    scan = write_ply(tmp_path / "scan.ply", 3, instance=False)
    labels = tmp_path / "labels.parquet"
    pd.DataFrame({"instance": [0, -1, 2]}).to_parquet(labels)
    line = run_ingest(tmp_path, capsys, scan, "--labels", str(labels))
    assert f"{labels}: 'instance' values must lie in 0..4294967295, found -1..2" in line


def test_embedded_labels_absent(tmp_path, capsys):
    scan = write_las(tmp_path / "scan.las", 10)
    line = run_ingest(tmp_path, capsys, scan, "--labels", "embedded")
    assert f"{scan}: no per-point 'instance' field in the file" in line
    e57 = write_e57(tmp_path / "scan.e57", 10)
    assert f"{e57}: E57 has no per-point instance field" in run_ingest(
        tmp_path, capsys, e57, "--labels", "embedded"
    )


def test_failed_ingest_keeps_an_earlier_output(tmp_path, capsys):
    out = tmp_path / "points.parquet"
    out.write_bytes(b"previous")
    assert main(["ingest", str(tmp_path / "missing.ply"), "--out", str(out)]) == 2
    assert out.read_bytes() == b"previous"
    assert "missing.ply: no such file" in capsys.readouterr().err
