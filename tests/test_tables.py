"""The shared table modules: point table round trip, fruit table by hand, atomic writes."""

import numpy as np
import pytest

from fruitpipe.errors import FruitpipeError
from fruitpipe.io.atomic import atomic_path
from fruitpipe.io.fruits import fruits_from_points, read_fruits, write_fruits
from fruitpipe.io.points import PointTable, read_points, write_points


def test_point_table_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    table = PointTable(
        xyz=rng.normal(size=(50, 3)),
        rgb=rng.integers(0, 256, size=(50, 3), dtype=np.uint8),
        intensity=rng.random(50, dtype=np.float32),
        instance=rng.integers(0, 4, size=50).astype(np.uint32),
        metadata={"source": "scan.ply", "point_count": "50"},
    )
    write_points(tmp_path / "p.parquet", table)
    back = read_points(tmp_path / "p.parquet")
    np.testing.assert_array_equal(back.xyz, table.xyz)
    np.testing.assert_array_equal(back.rgb, table.rgb)
    np.testing.assert_array_equal(back.intensity, table.intensity)
    np.testing.assert_array_equal(back.instance, table.instance)
    assert back.metadata == table.metadata


def test_point_table_without_optional_columns(tmp_path):
    table = PointTable(np.zeros((3, 3)), np.zeros((3, 3), np.uint8))
    write_points(tmp_path / "p.parquet", table)
    back = read_points(tmp_path / "p.parquet")
    assert back.intensity is None and back.instance is None and len(back) == 3


def test_fruit_table_by_hand():
    xyz = np.array([[0, 0, 0], [2, 0, 0], [0, 0, 0], [10, 10, 10], [10, 10, 12]], float)
    rgb = np.array([[255, 0, 0], [155, 0, 0], [0, 0, 0], [0, 100, 0], [0, 200, 0]], np.uint8)
    instance = np.array([4, 4, 0, 9, 9])
    conf = np.array([0.5, 1.0, 0.0, 0.2, 0.4])
    fruits = fruits_from_points(xyz, rgb, instance, conf)
    assert fruits["fruit_id"].tolist() == [4, 9]
    np.testing.assert_allclose(fruits[["x", "y", "z"]].to_numpy(), [[1, 0, 0], [10, 10, 11]])
    np.testing.assert_allclose(fruits["radius"], [1.0, 1.0])
    assert fruits["n_points"].tolist() == [2, 2]
    np.testing.assert_allclose(fruits["red"], [205, 0])
    np.testing.assert_allclose(fruits["green"], [0, 150])
    np.testing.assert_allclose(fruits["confidence"], [0.75, 0.3], rtol=1e-6)


def test_fruit_table_round_trip_and_empty(tmp_path):
    empty = fruits_from_points(np.zeros((3, 3)), np.zeros((3, 3), np.uint8), np.zeros(3))
    assert len(empty) == 0
    write_fruits(tmp_path / "f.parquet", empty, {"instances": "ground_truth"})
    assert len(read_fruits(tmp_path / "f.parquet")) == 0
    # a segmenter that finds no fruit still gives a (typed) empty table with its confidence
    none_found = fruits_from_points(np.zeros((3, 3)), np.zeros((3, 3), np.uint8), np.zeros(3), np.zeros(3))
    assert len(none_found) == 0 and none_found["confidence"].dtype.kind == "f"


def test_reading_a_foreign_file_is_a_user_error(tmp_path):
    bad = tmp_path / "bad.parquet"
    bad.write_text("not parquet")
    with pytest.raises(FruitpipeError, match="bad.parquet"):
        read_points(bad)
    with pytest.raises(FruitpipeError, match="no such file"):
        read_fruits(tmp_path / "missing.parquet")


def test_atomic_path_leaves_nothing_on_error(tmp_path):
    target = tmp_path / "out.csv"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []
    with atomic_path(target) as tmp:
        tmp.write_text("whole")
    assert target.read_text() == "whole" and len(list(tmp_path.iterdir())) == 1


def test_atomic_outputs_get_the_usual_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        with atomic_path(tmp_path / "out.csv") as tmp:
            tmp.write_text("x")
    finally:
        os.umask(mask)
    assert (tmp_path / "out.csv").stat().st_mode & 0o777 == 0o644
