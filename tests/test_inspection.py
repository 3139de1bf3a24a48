"""The inspection LAZ carries the scan and its labels, readable by laspy."""

import laspy
import numpy as np
import pandas as pd

from fruitpipe.cli import main
from fruitpipe.io.points import PointTable, write_points


def test_inspection_laz_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    xyz = rng.uniform(-1, 1, size=(100, 3)) + [1000.0, 2000.0, 5.0]
    instance = np.repeat([0, 3, 5, 0], 25).astype(np.uint32)
    points = tmp_path / "w1.parquet"
    write_points(points, PointTable(xyz, rng.integers(0, 256, (100, 3), dtype=np.uint8), instance=instance))
    tracks = tmp_path / "fruits.csv"
    pd.DataFrame({"track_id": [7, 9, 1], "session": ["w1", "w1", "w0"], "fruit_id": [3, 5, 3]}).to_csv(
        tracks, index=False
    )
    out = tmp_path / "inspect" / "w1.laz"
    assert (
        main(
            [
                "growth",
                "inspect",
                "--points",
                str(points),
                "--tracks",
                str(tracks),
                "--session",
                "w1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    las = laspy.read(out)
    np.testing.assert_allclose(np.stack([las.x, las.y, las.z], axis=1), xyz, atol=1e-4)
    assert np.array_equal(las["instance"], instance)
    assert np.array_equal(las["semantic"], (instance > 0).astype(np.uint8))
    assert np.array_equal(las["track_id"], np.repeat([0, 7, 9, 0], 25))


def test_a_missing_tracks_table_is_a_one_line_error(tmp_path, capsys):
    points = tmp_path / "w1.parquet"
    write_points(
        points, PointTable(np.zeros((3, 3)), np.zeros((3, 3), np.uint8), instance=np.ones(3, np.uint32))
    )
    out = tmp_path / "w1.laz"
    code = main(
        [
            "growth",
            "inspect",
            "--points",
            str(points),
            "--tracks",
            str(tmp_path / "none.csv"),
            "--session",
            "w1",
            "--out",
            str(out),
        ]
    )
    assert code == 2 and "none.csv: no such file" in capsys.readouterr().err and not out.exists()
