"""The re-id steps end to end through the CLI, and their one-line errors on bad input."""

import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from fruitpipe.cli import main
from fruitpipe.io.fruits import read_fruits
from fruitpipe.io.instances import write_instances
from fruitpipe.io.matches import read_matches
from fruitpipe.io.points import PointTable, write_points
from fruitpipe.metrics.reid import ROW_COLUMNS


def ball(rng, centre, n=60, r=0.015):
    d = rng.normal(size=(n, 3))
    return np.asarray(centre) + r * d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.3, 1, (n, 1))


def session(path, fruit):
    """A point table with one ball per (id, centre) and some background points."""
    rng = np.random.default_rng(len(fruit))
    xyz = [rng.uniform(-0.5, 0.5, size=(80, 3)) + [0, 0, -1]]
    inst = [np.zeros(80, np.uint32)]
    for fid, centre in fruit:
        xyz.append(ball(rng, centre))
        inst.append(np.full(60, fid, np.uint32))
    xyz = np.vstack(xyz)
    table = PointTable(xyz, np.full((len(xyz), 3), 200, np.uint8), instance=np.concatenate(inst))
    write_points(path, table)
    return table


@pytest.fixture
def scenes(tmp_path):
    session(tmp_path / "w1.parquet", [(1, [0, 0, 0]), (2, [0.1, 0, 0]), (3, [0.2, 0, 0])])
    w2 = session(tmp_path / "w2.parquet", [(1, [0.005, 0, 0]), (2, [0.104, 0, 0]), (4, [0.125, 0, 0])])
    # predictions for w2: GT1 exactly; GT2 and GT4 merged into one; a false fruit on background points.
    pred = np.zeros(len(w2), np.uint32)
    pred[w2.instance == 1] = 7
    pred[(w2.instance == 2) | (w2.instance == 4)] = 8
    pred[:20] = 9
    pq.write_table(
        pa.table(
            {
                "semantic": (pred > 0).astype(np.uint8),
                "instance": pred,
                "confidence": np.ones(len(pred), np.float32),
            }
        ),
        tmp_path / "w2.inst.parquet",
    )
    from fruitpipe.io.fruits import fruits_from_points, write_fruits

    write_fruits(tmp_path / "w2.pred.parquet", fruits_from_points(w2.xyz, w2.rgb, pred))
    return tmp_path


def run_ok(*argv):
    assert main([str(a) for a in argv]) == 0


def test_end_to_end(scenes):
    d = scenes
    run_ok("segment", "fruits", d / "w1.parquet", "--out", d / "f1.parquet")
    run_ok("segment", "fruits", d / "w2.parquet", "--out", d / "f2.parquet")
    assert read_fruits(d / "f1.parquet")["fruit_id"].tolist() == [1, 2, 3]
    run_ok(
        "reid",
        "tune-nn",
        "--previous",
        d / "f1.parquet",
        "--current",
        d / "f2.parquet",
        "--storage",
        d / "optuna.sqlite",
        "--settings",
        '{"baselines": {"nn": {"trials": 12}}}',
        "--out",
        d / "nn.json",
    )
    assert json.loads((d / "nn.json").read_text())["threshold"] > 0
    run_ok(
        "reid",
        "baseline",
        "--method",
        "nn",
        "--previous",
        d / "f1.parquet",
        "--current",
        d / "f2.parquet",
        "--threshold",
        "0.012",
        "--out",
        d / "m_nn.parquet",
    )
    m = read_matches(d / "m_nn.parquet")
    assert m["fruit_id"].tolist() == [1, 2, 4] and m["previous_fruit_id"].tolist()[:2] == [1, 2]
    assert pd.isna(m["previous_fruit_id"].iloc[2])
    run_ok(
        "reid",
        "evaluate",
        "--instances",
        "ground_truth",
        "--session",
        "w2",
        "--levels",
        "GT",
        "--previous-fruits",
        d / "f1.parquet",
        "--current-fruits",
        d / "f2.parquet",
        "--score",
        "nn",
        d / "m_nn.parquet",
        d / "gt.csv",
    )
    gt = pd.read_csv(d / "gt.csv")
    assert list(gt.columns) == ROW_COLUMNS
    assert gt.loc[0, ["CM", "MM", "FM", "TN", "FN"]].tolist() == [2, 0, 0, 1, 0]
    assert gt.loc[0, "mF1"] == pytest.approx(100.0)

    run_ok(
        "reid",
        "baseline",
        "--method",
        "riccardi",
        "--previous",
        d / "f1.parquet",
        "--current",
        d / "w2.pred.parquet",
        "--out",
        d / "m_ric.parquet",
    )
    outputs = []
    for mode in ("points", "sphere"):
        out = d / f"p_{mode}.csv"
        run_ok(
            "reid",
            "evaluate",
            "--instances",
            "seg",
            "--session",
            "w2",
            "--levels",
            "0.10",
            "--previous-fruits",
            d / "f1.parquet",
            "--current-fruits",
            d / "f2.parquet",
            "--predicted-fruits",
            d / "w2.pred.parquet",
            "--points",
            d / "w2.parquet",
            "--predicted-instances",
            d / "w2.inst.parquet",
            "--settings",
            f'{{"reid_eval": {{"iou_mode": "{mode}"}}}}',
            "--score",
            "riccardi",
            d / "m_ric.parquet",
            out,
        )
        outputs.append(out)
    rows = pd.read_csv(outputs[0])
    # the merged prediction stands for GT2, GT4 is missed (no predecessor) and the false fruit is a negative.
    assert rows["iou_mode"].tolist() == ["points", "points"]
    ref, strict = rows.iloc[0], rows.iloc[1]
    assert (
        ref[["CM", "MM", "FM", "TN", "FN"]].sum() == 3 and strict[["CM", "MM", "FM", "TN", "FN"]].sum() == 3
    )

    # nearest neighbour on the predictions: p7 -> 1 (CM), p8 -> 2 (CM, it stands for GT2), p9 unmatched (TN).
    run_ok(
        "reid",
        "baseline",
        "--method",
        "nn",
        "--previous",
        d / "f1.parquet",
        "--current",
        d / "w2.pred.parquet",
        "--threshold",
        "0.02",
        "--out",
        d / "m_nn_pred.parquet",
    )
    run_ok(
        "reid",
        "evaluate",
        "--instances",
        "seg",
        "--session",
        "w2",
        "--levels",
        "0.30",
        "--previous-fruits",
        d / "f1.parquet",
        "--current-fruits",
        d / "f2.parquet",
        "--predicted-fruits",
        d / "w2.pred.parquet",
        "--points",
        d / "w2.parquet",
        "--predicted-instances",
        d / "w2.inst.parquet",
        "--score",
        "nn",
        d / "m_nn_pred.parquet",
        d / "nn_pred.csv",
    )
    nn_rows = pd.read_csv(d / "nn_pred.csv")
    assert nn_rows.loc[0, ["CM", "MM", "FM", "TN", "FN"]].tolist() == [2, 0, 0, 1, 0]
    assert nn_rows.loc[1, ["CM", "MM", "FM", "TN", "FN"]].tolist() == [
        2,
        0,
        0,
        1,
        0,
    ]  # GT4 had no predecessor

    run_ok("reid", "aggregate", d / "gt.csv", outputs[0], "--out", d / "all.csv")
    table = pd.read_csv(d / "all.csv", dtype={"level": str})
    assert list(table.columns) == ROW_COLUMNS
    assert set(table["level"]) == {"GT", "0.10", "avg"}
    assert set(table["session"]) == {"w2", "all"}
    assert (table["level"] == "avg").sum() == 4  # seg x {w2, all} x 2 protocols; none for ground_truth


def test_one_call_scores_every_level_as_one_call_per_level_does(scenes, capsys):
    d = scenes
    run_ok("segment", "fruits", d / "w1.parquet", "--out", d / "f1.parquet")
    run_ok("segment", "fruits", d / "w2.parquet", "--out", d / "f2.parquet")
    run_ok(
        "reid",
        "baseline",
        "--method",
        "riccardi",
        "--previous",
        d / "f1.parquet",
        "--current",
        d / "w2.pred.parquet",
        "--out",
        d / "m.parquet",
    )
    common = ["reid", "evaluate", "--instances", "seg", "--session", "w2"]
    common += ["--previous-fruits", d / "f1.parquet", "--current-fruits", d / "f2.parquet"]
    common += ["--predicted-fruits", d / "w2.pred.parquet"]
    common += ["--points", d / "w2.parquet", "--predicted-instances", d / "w2.inst.parquet"]
    levels = ["0.05", "0.30", "0.95"]
    run_ok(*common, "--levels", *levels, "--score", "riccardi", d / "m.parquet", d / "all.csv")
    single = []
    for level in levels:
        run_ok(*common, "--levels", level, "--score", "riccardi", d / "m.parquet", d / f"{level}.csv")
        single.append((d / f"{level}.csv").read_text().splitlines())
    together = (d / "all.csv").read_text().splitlines()
    assert together == single[0][:1] + [row for lines in single for row in lines[1:]]
    assert pd.read_csv(d / "all.csv", dtype={"level": str})["level"].tolist() == [
        level for level in levels for _ in range(2)
    ]
    assert len(set(together[1:])) > 2  # the levels score differently
    # Two matchers in one call: each CSV as its own call writes it.
    run_ok(*common, "--levels", *levels, "--score", "riccardi", d / "m.parquet", d / "r.csv",
           "--score", "again", d / "m.parquet", d / "again.csv")  # fmt: skip
    assert (d / "r.csv").read_text() == (d / "all.csv").read_text()
    assert (d / "again.csv").read_text() == (d / "all.csv").read_text().replace("riccardi,", "again,")
    score = ["--score", "riccardi", d / "m.parquet", d / "e.csv"]
    one_error_line(capsys, [*common, "--levels", "GT", "0.10", *score], "--levels", "GT")
    one_error_line(capsys, [*common, "--levels", "0.10", "0.10", *score], "'0.10'", "twice")
    one_error_line(capsys, [*common, "--levels", "0.10", *score, *score], "'riccardi'", "twice")
    other = ["--score", "nn", d / "m.parquet", d / "e.csv"]
    one_error_line(capsys, [*common, "--levels", "0.10", *score, *other], "output", "e.csv", "twice")
    assert not (d / "e.csv").exists()
    # A bad second matches table: nothing written, not even the first method's scores.
    bad = d / "bad_matches.parquet"
    bad.write_bytes(b"not parquet")
    one_error_line(
        capsys,
        [
            *common,
            "--levels",
            "0.10",
            "--score",
            "riccardi",
            d / "m.parquet",
            d / "first.csv",
            "--score",
            "nn",
            bad,
            d / "second.csv",
        ],
        bad,
    )
    assert not (d / "first.csv").exists() and not (d / "second.csv").exists()


def one_error_line(capsys, argv, *expected):
    assert main([str(a) for a in argv]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in lines if ": error: " in line]
    command = " ".join(map(str, argv[:2]))  # every stage here has actions
    assert (
        len(errors) == 1 and errors[0] == lines[-1] and errors[0].startswith(f"fruitpipe {command}: error: ")
    )
    err = errors[0]
    for text in expected:
        assert str(text) in err
    return err


def test_ground_truth_leaves_out_fruit_seen_by_few_points(tmp_path):
    """--min-points drops the labelled fruit seen by fewer points (60, 19 and 20 here), no other."""
    rng = np.random.default_rng(0)
    sizes = {1: 60, 2: 19, 3: 20}
    balls = [ball(rng, [0.1 * f, 0, 0], n) for f, n in sizes.items()]
    xyz = np.vstack([rng.uniform(-0.5, 0.5, (30, 3)), *balls])
    inst = np.concatenate([np.zeros(30, np.uint32)] + [np.full(n, f, np.uint32) for f, n in sizes.items()])
    points = tmp_path / "w.parquet"
    write_points(points, PointTable(xyz, np.full((len(xyz), 3), 200, np.uint8), instance=inst))
    run_ok("segment", "fruits", points, "--out", tmp_path / "all.parquet")
    run_ok("segment", "fruits", points, "--min-points", "20", "--out", tmp_path / "seen.parquet")
    assert read_fruits(tmp_path / "all.parquet")["n_points"].tolist() == [60, 19, 20]
    seen = read_fruits(tmp_path / "seen.parquet")
    assert seen["fruit_id"].tolist() == [1, 3] and seen["n_points"].tolist() == [60, 20]


def test_bad_inputs(scenes, capsys, tmp_path):
    d = scenes
    unlabelled = tmp_path / "u.parquet"
    write_points(unlabelled, PointTable(np.zeros((3, 3)), np.zeros((3, 3), np.uint8)))
    one_error_line(
        capsys, ["segment", "fruits", unlabelled, "--out", d / "x.parquet"], unlabelled, "no instance column"
    )
    assert not (d / "x.parquet").exists()
    one_error_line(
        capsys, ["segment", "fruits", d / "w1.parquet", "--min-points", "-1", "--out", d / "x.parquet"], "-1"
    )
    assert not (d / "x.parquet").exists()
    run_ok("segment", "fruits", d / "w1.parquet", "--out", d / "f1.parquet")
    run_ok("segment", "fruits", d / "w2.parquet", "--out", d / "f2.parquet")
    one_error_line(
        capsys,
        [
            "reid",
            "baseline",
            "--method",
            "nn",
            "--previous",
            d / "f1.parquet",
            "--current",
            d / "f2.parquet",
            "--out",
            d / "m.parquet",
        ],
        "--threshold-file",
    )
    bad_json = tmp_path / "t.json"
    bad_json.write_text("{}")
    one_error_line(
        capsys,
        [
            "reid",
            "baseline",
            "--method",
            "nn",
            "--previous",
            d / "f1.parquet",
            "--current",
            d / "f2.parquet",
            "--threshold-file",
            bad_json,
            "--out",
            d / "m.parquet",
        ],
        bad_json,
    )
    one_error_line(
        capsys,
        [
            "reid",
            "baseline",
            "--method",
            "riccardi",
            "--previous",
            d / "nope.parquet",
            "--current",
            d / "f2.parquet",
            "--out",
            d / "m.parquet",
        ],
        "nope.parquet",
        "no such file",
    )
    one_error_line(
        capsys,
        [
            "reid",
            "baseline",
            "--method",
            "riccardi",
            "--settings",
            '{"baselines": {"riccardi": {"gate": 0}}}',
            "--previous",
            d / "f1.parquet",
            "--current",
            d / "f2.parquet",
            "--out",
            d / "m.parquet",
        ],
        "gate",
    )
    assert not (d / "m.parquet").exists()
    run_ok(
        "reid",
        "baseline",
        "--method",
        "nn",
        "--threshold",
        "0.02",
        "--previous",
        d / "f1.parquet",
        "--current",
        d / "f2.parquet",
        "--out",
        d / "m.parquet",
    )
    common = [
        "reid",
        "evaluate",
        "--instances",
        "seg",
        "--session",
        "w2",
        "--previous-fruits",
        d / "f1.parquet",
        "--current-fruits",
        d / "f2.parquet",
    ]
    one_error_line(
        capsys, common + ["--levels", "0.5x", "--score", "nn", d / "m.parquet", d / "e.csv"], "--levels"
    )
    # matches computed on GT fruit do not cover the predicted fruit
    one_error_line(
        capsys,
        common
        + [
            "--levels",
            "0.1",
            "--score",
            "nn",
            d / "m.parquet",
            d / "e.csv",
            "--predicted-fruits",
            d / "w2.pred.parquet",
            "--settings",
            '{"reid_eval": {"iou_mode": "sphere"}}',
        ],
        d / "m.parquet",
        "do not cover",
    )
    short = tmp_path / "short.parquet"
    write_instances(short, np.zeros(5, np.uint32), np.zeros(5, np.float32))
    run_ok(
        "reid",
        "baseline",
        "--method",
        "nn",
        "--threshold",
        "0.02",
        "--previous",
        d / "f1.parquet",
        "--current",
        d / "w2.pred.parquet",
        "--out",
        d / "mp.parquet",
    )
    one_error_line(
        capsys,
        common
        + [
            "--levels",
            "0.1",
            "--score",
            "nn",
            d / "mp.parquet",
            d / "e.csv",
            "--predicted-fruits",
            d / "w2.pred.parquet",
            "--points",
            d / "w2.parquet",
            "--predicted-instances",
            short,
        ],
        short,
        "rows",
    )
    assert not (d / "e.csv").exists()
    junk = tmp_path / "junk.csv"
    junk.write_text("a,b\n1,2\n")
    one_error_line(capsys, ["reid", "aggregate", junk, "--out", d / "agg.csv"], junk, "missing columns")
    assert not (d / "agg.csv").exists()


def test_empty_sessions_through_the_cli(tmp_path):
    d = tmp_path
    session(d / "w1.parquet", [(1, [0, 0, 0])])
    session(d / "w2.parquet", [])  # labelled, but no fruit left
    run_ok("segment", "fruits", d / "w1.parquet", "--out", d / "f1.parquet")
    run_ok("segment", "fruits", d / "w2.parquet", "--out", d / "f2.parquet")
    assert len(read_fruits(d / "f2.parquet")) == 0
    run_ok(
        "reid",
        "tune-nn",
        "--previous",
        d / "f2.parquet",
        "--current",
        d / "f1.parquet",
        "--storage",
        d / "s.sqlite",
        "--settings",
        '{"baselines": {"nn": {"trials": 3}}}',
        "--out",
        d / "nn.json",
    )
    for method, extra in (("nn", ["--threshold-file", d / "nn.json"]), ("riccardi", [])):
        run_ok(
            "reid",
            "baseline",
            "--method",
            method,
            "--previous",
            d / "f1.parquet",
            "--current",
            d / "f2.parquet",
            *extra,
            "--out",
            d / f"{method}.parquet",
        )
        assert len(read_matches(d / f"{method}.parquet")) == 0
        run_ok(
            "reid",
            "evaluate",
            "--instances",
            "ground_truth",
            "--session",
            "w2",
            "--levels",
            "GT",
            "--previous-fruits",
            d / "f1.parquet",
            "--current-fruits",
            d / "f2.parquet",
            "--score",
            method,
            d / f"{method}.parquet",
            d / f"{method}.csv",
        )
        rows = pd.read_csv(d / f"{method}.csv")
        assert len(rows) == 2 and (rows[["CM", "MM", "FM", "TN", "FN"]].to_numpy() == 0).all()
        assert rows["mF1"].isna().all()  # nothing to score: undefined, an empty cell


def test_tie_names_predicted_fruit_by_their_ground_truth(scenes):
    from fruitpipe.matcher.data import UNTIED_IDS

    gt, pred = scenes / "w2.gt.parquet", read_fruits(scenes / "w2.pred.parquet")
    run_ok("segment", "fruits", scenes / "w2.parquet", "--out", gt)
    common = ["reid", "tie", "--points", scenes / "w2.parquet", "--fruits", gt]
    common += [
        "--predicted-instances",
        scenes / "w2.inst.parquet",
        "--predicted-fruits",
        scenes / "w2.pred.parquet",
    ]
    # Predictions 7, 8, 9: GT1 exactly (IoU 1); GT2 and GT4 merged (IoU 0.5 with each, the tie
    # goes to the first); background points (no fruit).
    run_ok(*common, "--iou", "0.25", "--out", scenes / "tied.parquet")
    tied = read_fruits(scenes / "tied.parquet")
    assert tied["fruit_id"].tolist() == [1, 2, UNTIED_IDS]
    columns = ["x", "y", "z", "radius", "n_points", "red"]
    assert tied[columns].equals(pred[columns])  # the prediction's own centre, size and colour
    run_ok(*common, "--iou", "0.6", "--out", scenes / "strict.parquet")
    assert read_fruits(scenes / "strict.parquet")["fruit_id"].tolist() == [1, UNTIED_IDS, UNTIED_IDS + 1]


def test_untied_fruit_of_two_sessions_are_no_match():
    from fruitpipe.matcher.data import UNTIED_IDS, Pair, SessionFruits

    def fruits(ids):
        return SessionFruits(np.array(ids, np.int64), np.zeros((len(ids), 3)), [None] * len(ids))

    pair = Pair.of_sessions(fruits([1, UNTIED_IDS, 5]), fruits([UNTIED_IDS, 5, UNTIED_IDS + 1, 9]))
    assert pair.target.tolist() == [0, 3, 0, 0]
    assert Pair(fruits([1, UNTIED_IDS]), fruits([UNTIED_IDS])).target.tolist() == [2]  # one session, itself
