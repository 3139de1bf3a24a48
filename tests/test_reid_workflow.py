"""The re-id rules in the workflow: a predicted instance source plugs in by name, one job
scores a pair at every level (the per-pair CSV holds each level's rows), and a new IoU level
or IoU mode re-runs only the predicted sources' scoring, never level GT's.

The point tables are hand-made (fruit balls that drift a little each week) and put in
place of ingest's outputs, so the run is only the re-id chain.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import planned_jobs, run_snakemake, write_config

from fruitpipe.io.fruits import fruits_from_points, write_fruits
from fruitpipe.io.points import PointTable, write_points

SESSIONS = [("week1", "2026-03-02", "train"), ("week2", "2026-03-09", "val"), ("week3", "2026-03-16", "test")]


def make_season(workdir):
    rng = np.random.default_rng(0)
    centres = np.array([[0.1 * i, 0.0, 0.0] for i in range(1, 9)])
    ids = np.arange(1, 9)
    rows = []
    for week, (session, date, role) in enumerate(SESSIONS):
        (workdir / "scans").mkdir(exist_ok=True)
        (workdir / "scans" / f"{session}.ply").write_bytes(b"")
        rows.append(
            {
                "session": session,
                "date": date,
                "scan": f"scans/{session}.ply",
                "labels": "embedded",
                "role": role,
                "transform": "",
            }
        )
        keep = ids != 8 - week  # one fruit picked each week
        centres, ids = centres[keep] + rng.normal(scale=0.003, size=(keep.sum(), 3)), ids[keep]
        xyz = [rng.uniform(-0.1, 1.0, size=(200, 3)) + [0, 0.3, 0]]
        inst = [np.zeros(200, np.uint32)]
        for fid, c in zip(ids, centres):
            d = rng.normal(size=(40, 3))
            xyz.append(c + 0.012 * d / np.linalg.norm(d, axis=1, keepdims=True))
            inst.append(np.full(40, fid, np.uint32))
        xyz, inst = np.vstack(xyz), np.concatenate(inst)
        table = PointTable(xyz, np.full((len(xyz), 3), 150, np.uint8), instance=inst)
        write_points(workdir / f"results/points/{session}.parquet", table)
        if session == "week3":  # a 'segmenter' that misses fruit 2 and renumbers the rest
            pred = np.where(inst == 2, 0, inst).astype(np.uint32) * 10
            (workdir / "results/instances/fake").mkdir(parents=True)
            pq.write_table(
                pa.table(
                    {
                        "semantic": (pred > 0).astype(np.uint8),
                        "instance": pred,
                        "confidence": np.ones(len(pred), np.float32),
                    }
                ),
                workdir / "results/instances/fake/week3.parquet",
            )
            write_fruits(
                workdir / "results/fruits/fake/week3.parquet", fruits_from_points(xyz, table.rgb, pred)
            )
    pd.DataFrame(rows).to_csv(workdir / "sessions.tsv", sep="\t", index=False)


def test_predicted_instances_plug_in_and_levels_are_cached(tmp_path):
    make_season(tmp_path)
    reid_eval = {
        "methods": ["nn"],
        "instances": ["ground_truth", "fake"],
        "levels": [0.1],
        "iou_mode": "points",
    }
    write_config(tmp_path, tmp_path / "sessions.tsv", reid_eval=reid_eval)
    run_snakemake(tmp_path, "results/reid_metrics.csv")
    table = pd.read_csv(tmp_path / "results/reid_metrics.csv", dtype={"level": str})
    pair = table[(table["session"] == "week3") & (table["protocol"] == "reference")].set_index(
        ["instances", "level"]
    )
    assert sorted(pair.index) == [("fake", "0.10"), ("fake", "avg"), ("ground_truth", "GT")]
    # week3 keeps 5 of week2's 6 fruit: on ground truth all are found, nothing new appears.
    assert pair.loc[("ground_truth", "GT"), ["CM", "MM", "FM", "TN", "FN"]].tolist() == [5, 0, 0, 0, 0]
    # the segmenter missed fruit 2: the reference protocol ignores it, the strict one counts it lost.
    fake = table[(table["session"] == "week3") & (table["level"] == "0.10")].set_index("protocol")
    assert fake.loc["reference", ["CM", "MM", "FM", "TN", "FN"]].tolist() == [4, 0, 0, 0, 0]
    assert fake.loc["strict", ["CM", "MM", "FM", "TN", "FN"]].tolist() == [4, 0, 0, 0, 1]
    assert (tmp_path / "results/optuna/nn_threshold.sqlite").is_file()

    more = {**reid_eval, "levels": [0.1, 0.2]}
    write_config(tmp_path, tmp_path / "sessions.tsv", reid_eval=more)
    assert planned_jobs(tmp_path, "results/reid_metrics.csv") == {"evaluate_reid": 1, "aggregate_reid": 1}
    run_snakemake(tmp_path, "results/reid_metrics.csv")
    scores = pd.read_csv(tmp_path / "results/metrics/reid/nn/fake/week3.csv", dtype={"level": str})
    assert scores["level"].tolist() == ["0.10", "0.10", "0.20", "0.20"]
    other_mode = {**more, "iou_mode": "sphere"}
    write_config(tmp_path, tmp_path / "sessions.tsv", reid_eval=other_mode)
    assert planned_jobs(tmp_path, "results/reid_metrics.csv") == {"evaluate_reid": 1, "aggregate_reid": 1}


@pytest.mark.parametrize("read_out", ["priors", "network"])
def test_read_out_methods_are_planned_from_the_trained_matcher(tmp_path, read_out):
    make_season(tmp_path)
    reid_eval = {"methods": [read_out], "instances": ["ground_truth"], "levels": [0.1], "iou_mode": "points"}
    growth = {"method": read_out, "instances": "ground_truth"}
    write_config(tmp_path, tmp_path / "sessions.tsv", reid_eval=reid_eval, growth=growth)
    jobs = planned_jobs(tmp_path, "results/reid_metrics.csv")
    others = {"match_attention", "match_priors", "match_network"} - {f"match_{read_out}"}
    assert jobs["train_matcher"] == 1 and jobs[f"match_{read_out}"] == 1 and not others & set(jobs)
    assert planned_jobs(tmp_path, "results/growth/fruits.csv")[f"match_{read_out}"] == 2


def test_ground_truth_fruit_seen_by_fewer_points_are_left_out(tmp_path):
    """reid_eval.min_points reaches gt_fruits, and a change of it re-runs that job (each fruit
    here has 40 points)."""
    make_season(tmp_path)
    target = "results/fruits/ground_truth/week1.parquet"
    write_config(tmp_path, tmp_path / "sessions.tsv", reid_eval={"min_points": 40})
    run_snakemake(tmp_path, target)
    assert len(pd.read_parquet(tmp_path / target)) == 7
    write_config(tmp_path, tmp_path / "sessions.tsv", reid_eval={"min_points": 41})
    assert planned_jobs(tmp_path, target) == {"gt_fruits": 1}
    run_snakemake(tmp_path, target)
    assert len(pd.read_parquet(tmp_path / target)) == 0
