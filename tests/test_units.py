"""Scan units: cm and mm files ingest to the same metre table as a metre file, a scan whose
size suggests other units gets a warning naming the session, and a bad or impossible
`units` value stops the workflow before any job."""

from __future__ import annotations

import os
from pathlib import Path

import laspy
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from plyfile import PlyData, PlyElement
from test_workflow_sheet import HEADER, failure, snakemake_in_process, workdir_with_sheet

from fruitpipe.cli import main
from fruitpipe.errors import FruitpipeError
from fruitpipe.io.points import read_points

PER_METRE = {"m": 1, "cm": 100, "mm": 1000}
REAL_SEASONS = Path(
    os.environ.get(
        "FRUITPIPE_REAL_SEASONS",
        Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real_seasons",
    )
)
TOMATO = sorted((REAL_SEASONS / "tomato_pheno4d").glob("*.ply"))


def plant_mm(seed: int = 0) -> np.ndarray:
    """Whole-millimetre points of a 60 x 40 cm leafy patch, 5 mm apart (a plausible crop scan)."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(0, 600, 5), np.arange(0, 400, 5))
    z = np.round(50 * np.sin(x / 90.0) * np.cos(y / 70.0)) + rng.integers(0, 3, x.shape)
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1).astype(np.float64)


def write_ply(path: Path, xyz: np.ndarray) -> Path:
    vertex = np.zeros(
        len(xyz), [("x", "f8"), ("y", "f8"), ("z", "f8"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    )
    for i, c in enumerate("xyz"):
        vertex[c] = xyz[:, i]
    vertex["red"] = np.arange(len(xyz)) % 256
    PlyData([PlyElement.describe(vertex, "vertex")], text=False).write(str(path))
    return path


def write_las(path: Path, xyz: np.ndarray, scale: float) -> Path:
    las = laspy.LasData(laspy.LasHeader(point_format=3, version="1.2"))
    las.header.scales = [scale] * 3
    las.header.offsets = [0.0] * 3
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.red = np.arange(len(xyz)) % 65536
    las.write(str(path))
    return path


def ingest(out: Path, scan: Path, *extra: str) -> pa.Table:
    assert main(["ingest", str(scan), "--out", str(out), *extra]) == 0
    return pq.read_table(out)


@pytest.mark.parametrize("fmt", ["ply", "las"])
@pytest.mark.parametrize("units", ["cm", "mm"])
def test_cm_and_mm_files_give_the_metre_table(tmp_path, fmt, units):
    mm = plant_mm()
    in_units = mm / (1000 / PER_METRE[units])
    if fmt == "ply":
        metre_scan, scan = write_ply(tmp_path / "m.ply", mm / 1000), write_ply(tmp_path / "u.ply", in_units)
    else:  # one stored integer per millimetre in both files
        metre_scan = write_las(tmp_path / "m.las", mm / 1000, 0.001)
        scan = write_las(tmp_path / "u.las", in_units, PER_METRE[units] / 1000)
    expected = ingest(tmp_path / "m.parquet", metre_scan)
    got = ingest(tmp_path / "u.parquet", scan, "--units", units)
    assert got.schema.names == expected.schema.names
    for name in got.schema.names:
        if name in ("x", "y", "z"):
            np.testing.assert_allclose(got[name].to_numpy(), expected[name].to_numpy(), rtol=0, atol=1e-12)
        else:
            assert got[name].equals(expected[name])
    meta = read_points(tmp_path / "u.parquet").metadata
    assert meta["units"] == "m" and meta["source_units"] == units


def test_metres_by_default_add_no_metadata(tmp_path):
    scan = write_ply(tmp_path / "m.ply", plant_mm() / 1000)
    ingest(tmp_path / "default.parquet", scan)
    ingest(tmp_path / "metres.parquet", scan, "--units", "m")
    assert (tmp_path / "default.parquet").read_bytes() == (tmp_path / "metres.parquet").read_bytes()
    assert "source_units" not in read_points(tmp_path / "default.parquet").metadata


def warnings_of(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if " WARNING " in line]


def test_millimetre_scan_read_as_metres_is_named_in_a_warning(tmp_path, capsys):
    scan = write_ply(tmp_path / "plant.ply", plant_mm())
    ingest(tmp_path / "week3.parquet", scan)
    (warning,) = warnings_of(capsys)
    assert "session week3" in warning and "read as m, the scan spans 595 m with points 5 m apart" in warning
    assert "if its coordinates are in mm, give that unit" in warning
    ingest(tmp_path / "week3.parquet", scan, "--units", "mm")
    assert warnings_of(capsys) == []


def test_a_failing_unit_check_leaves_no_point_table(tmp_path, monkeypatch, capsys):
    import fruitpipe.io.units

    def broken(xyz, units):
        raise FruitpipeError("unit check failed")

    monkeypatch.setattr(fruitpipe.io.units, "unit_mismatch", broken)
    scan, out = write_ply(tmp_path / "plant.ply", plant_mm() / 1000), tmp_path / "week1.parquet"
    assert main(["ingest", str(scan), "--out", str(out)]) != 0
    assert "unit check failed" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [scan]


def test_metre_scan_read_as_metres_gets_no_warning(tmp_path, capsys):
    ingest(tmp_path / "week1.parquet", write_ply(tmp_path / "plant.ply", plant_mm() / 1000))
    assert warnings_of(capsys) == []


def test_e57_takes_only_metres(tmp_path, capsys):
    import pye57

    scan = tmp_path / "scan.e57"
    with pye57.E57(str(scan), mode="w") as e57:
        e57.write_scan_raw({f"cartesian{c}": np.linspace(0, 1, 50) for c in "XYZ"})
    out = tmp_path / "out.parquet"
    assert main(["ingest", str(scan), "--units", "mm", "--out", str(out)]) == 2
    assert f"{scan}: E57 coordinates are metres by the E57 standard" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    "row, expected",
    [
        (
            "w3\t2026-03-16\tc.laz\t\ttest\t\tinch\n",
            "sheet.tsv, line 4 (session 'w3'): units: 'inch' is not one of",
        ),
        (
            "w3\t2026-03-16\td.e57\t\ttest\t\tmm\n",
            "sheet.tsv, line 4 (session 'w3'): units: 'mm' cannot apply to an E57",
        ),
    ],
    ids=["unknown-unit", "e57-not-metres"],
)
def test_bad_units_stop_the_sheet_check(tmp_path, capfd, row, expected):
    rows = ["w1\t2026-03-02\ta.ply\t\ttrain\t\tmm\n", "w2\t2026-03-09\tb.las\t\tval\t\t\n", row]
    workdir = workdir_with_sheet(tmp_path, rows, header=HEADER.replace("\n", "\tunits\n"))
    assert expected in failure(workdir, capfd)


@pytest.mark.parametrize(
    "header, rows, expected",
    [
        ("session\tdate\tscan\n", ["w1\t2026-03-02\ta.ply\n"], "--units m "),
        ("session\tdate\tscan\tunits\n", ["w1\t2026-03-02\ta.ply\t\n"], "--units m "),
        ("session\tdate\tscan\tunits\n", ["w1\t2026-03-02\ta.ply\tcm\n"], "--units cm "),
    ],
    ids=["no-column", "empty", "cm"],
)
def test_the_sheet_unit_reaches_ingest(tmp_path, capfd, header, rows, expected):
    workdir = workdir_with_sheet(tmp_path, rows, header=header)
    args = ("--config", "sessions=sheet.tsv", "--dry-run", "--printshellcmds", "results/ingested/w1.parquet")
    assert snakemake_in_process(workdir, *args)
    captured = capfd.readouterr()
    assert expected in captured.out + captured.err


@pytest.mark.skipif(not TOMATO, reason=f"no real tomato scans under {REAL_SEASONS}")
@pytest.mark.parametrize("scan", TOMATO, ids=lambda path: path.stem)
def test_real_tomato_scans_are_millimetres(tmp_path, capsys, scan):
    ingest(tmp_path / "tomato.parquet", scan, "--units", "mm")
    assert warnings_of(capsys) == []
    xyz = read_points(tmp_path / "tomato.parquet").xyz
    span = xyz.max(axis=0) - xyz.min(axis=0)
    assert 0.01 < span.max() < 0.1, span  # a seedling a few centimetres across
    ingest(tmp_path / "tomato.parquet", scan)
    (warning,) = warnings_of(capsys)
    assert "session tomato" in warning and "if its coordinates are in cm or mm, give that unit" in warning
