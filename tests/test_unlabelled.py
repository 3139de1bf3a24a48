"""Rows without labels run on the shipped models (models/): an unlabelled sheet plans no training
job and writes fruit, tracks, growth tables and the report; targets that need ground truth
stop before any job; a partly labelled sheet fine-tunes on its labelled pair and scores its
labelled weeks; a real, unlabelled tomato season in millimetres goes through (skipped when
the folder is absent: its files are never copied here)."""

from __future__ import annotations

import json
import os
import shlex
from pathlib import Path

import pandas as pd
import pytest
from conftest import REPO, planned_jobs, read_sheet, run_snakemake, write_config

SHIPPED = REPO / "models"
# The shipped models' network is the cpu preset's; `auto` picks them for an unlabelled sheet.
# Each scan's self-training (on by default for such a sheet) is left out where a test runs the
# workflow, to keep it short: test_a_scan_self_trains_... plans it, the shape-rule test runs it.
AUTO = {
    "segment": {"preset": "cpu", "self_train": False},
    "models": {"segmenter": "auto", "classical": "auto", "matcher": "auto", "nn": "auto"},
}
TRAINING_RULES = {"segment_train", "segment_baseline_tune", "train_matcher", "tune_nn"}
REAL_SEASONS = Path(
    os.environ.get("FRUITPIPE_REAL_SEASONS", REPO / ".." / "shared" / "data" / "real_seasons")
)
TOMATO = REAL_SEASONS / "tomato_pheno4d"
pytestmark = pytest.mark.skipif(
    not (SHIPPED / "segmenter.pt").is_file(), reason="no shipped models (snakemake pretrain writes them)"
)


def write_sheet(path: Path, tiny_season: Path, labelled: tuple[str, ...] = ()) -> Path:
    """The tiny season as a user's sheet: session, date, scan; labels and role only for ``labelled``."""
    full = read_sheet(tiny_season / "sessions.tsv")
    if not labelled:
        full[["session", "date", "scan"]].to_csv(path, sep="\t", index=False)
        return path
    keep = full.session.isin(labelled)
    full.loc[~keep, ["labels", "role"]] = ""
    full[["session", "date", "scan", "labels", "role"]].to_csv(path, sep="\t", index=False)
    return path


@pytest.fixture(scope="module")
def unlabelled(tiny_season: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A working directory whose sheet has no labels and no roles."""
    workdir = tmp_path_factory.mktemp("unlabelled")
    write_config(workdir, write_sheet(workdir / "sheet.tsv", tiny_season), **AUTO)
    return workdir


def test_an_unlabelled_sheet_plans_no_training_job(unlabelled):
    jobs = planned_jobs(unlabelled)
    assert not TRAINING_RULES & set(jobs), jobs
    assert {"segment_infer", "segment_baseline", "describe", "link_attention", "growth", "inspect"} <= set(
        jobs
    )
    assert "segment_evaluate" not in jobs and "aggregate_reid" not in jobs and "tracking" not in jobs


@pytest.mark.parametrize("target", ["results/reid_metrics.csv", "results/segmentation_metrics.csv"])
def test_targets_that_need_ground_truth_stop_before_any_job(unlabelled, target):
    proc = run_snakemake(unlabelled, "--dry-run", target, check=False)
    assert proc.returncode != 0
    output = proc.stdout + proc.stderr
    assert f"{target}: the sessions sheet" in output and "has no labelled sessions" in output


def test_an_unlabelled_sheet_runs_end_to_end_on_the_shipped_models(unlabelled):
    run_snakemake(unlabelled, timeout=900)
    results = unlabelled / "results"
    sessions = read_sheet(unlabelled / "sheet.tsv").session.tolist()
    weekly = pd.read_csv(results / "growth" / "weekly.csv")
    assert weekly.session.tolist() == sessions
    assert (weekly.fruit_count > 0).all(), weekly
    fruits = pd.read_csv(results / "growth" / "fruits.csv")
    assert len(fruits) and fruits.track_id.notna().all()
    assert all((results / "inspect" / f"{s}.laz").is_file() for s in sessions)
    assert (results / "report" / "growth_tracks.png").is_file()
    assert not (results / "models").exists(), "nothing is trained on an unlabelled sheet"
    assert not (results / "reid_metrics.csv").exists() and not (results / "segmentation_metrics.csv").exists()


def self_train_epochs(dry_run: str) -> set[str]:
    """The ``--self-train-epochs`` of every ``fruitpipe segment infer`` command a dry run printed."""
    commands = [shlex.split(line) for line in dry_run.splitlines() if "fruitpipe segment infer " in line]
    return {words[words.index("--self-train-epochs") + 1] for words in commands}


@pytest.mark.parametrize(("labelled", "self_train", "epochs"), [
    (0, "auto", "4"), (0, False, "0"), (3, "auto", "0"),
])  # fmt: skip
def test_a_scan_self_trains_by_default_only_when_the_segmenter_is_the_shipped_one_as_it_is(
    tiny_season, tmp_path, labelled, self_train, epochs
):
    """segment.self_train auto: the shipped segmenter (no labelled week) adapts to each scan; a
    segmenter fine-tuned on the row's labelled pair segments once; false (or true) overrides auto."""
    sessions = tuple(read_sheet(tiny_season / "sessions.tsv").session[:labelled])
    segment = {"preset": "cpu", "self_train": self_train}
    sheet = write_sheet(tmp_path / "sheet.tsv", tiny_season, sessions)
    write_config(tmp_path, sheet, **{**AUTO, "segment": segment})
    assert self_train_epochs(run_snakemake(tmp_path, "--dry-run", "--printshellcmds").stdout) == {epochs}


def planned_settings(dry_run: str, step: str) -> dict:
    """The ``--settings`` of the first ``fruitpipe STEP`` command a dry run printed."""
    command = next(line for line in dry_run.splitlines() if f"fruitpipe {step} " in line)
    words = shlex.split(command)
    return json.loads(words[words.index("--settings") + 1])


def test_a_partly_labelled_sheet_fine_tunes_on_its_pair_and_scores_its_labelled_weeks(tiny_season, tmp_path):
    full = read_sheet(tiny_season / "sessions.tsv")
    labelled = tuple(full.session[:3])  # train, val and the first test week
    write_config(tmp_path, write_sheet(tmp_path / "sheet.tsv", tiny_season, labelled), **AUTO)
    proc = run_snakemake(tmp_path, "--dry-run", "--printshellcmds")
    jobs = planned_jobs(tmp_path)
    assert set(jobs) >= TRAINING_RULES, jobs
    assert jobs["segment_evaluate"] == 3 and jobs["aggregate_reid"] == 1
    fine_tuned = {
        "segment train": "segmenter.pt",
        "segment baseline-tune": "classical.json",
        "reid train": "matcher.pt",
        "reid tune-nn": "nn_threshold.json",
    }
    commands = {}
    for rule, shipped in fine_tuned.items():
        commands[rule] = next(line for line in proc.stdout.splitlines() if f"fruitpipe {rule} " in line)
        assert f"--init {SHIPPED / shipped}" in commands[rule], commands[rule]
    # By default the segmenter only fine-tunes: nothing is trained from scratch beside it.
    assert "--scratch-epochs" not in commands["segment train"], commands["segment train"]
    # Fine-tuning trains for models.finetune's length and lr, not the from-scratch ones; with
    # segment_scratch the preset also trains from nothing at its own length (cpu: 16, 0.005).
    budget = {"segment_epochs": 3, "matcher_steps": 7, "segment_lr": 0.0002, "segment_scratch": True}
    write_config(
        tmp_path, tmp_path / "sheet.tsv", **{**AUTO, "models": {**AUTO["models"], "finetune": budget}}
    )
    proc = run_snakemake(tmp_path, "--dry-run", "--printshellcmds")
    command = next(line for line in proc.stdout.splitlines() if "fruitpipe segment train " in line)
    assert "--scratch-epochs 16 --scratch-lr 0.005 " in command, command
    for rule in ("segment train", "reid train"):
        settings = planned_settings(proc.stdout, rule)
        if rule == "segment train":
            assert {p["train"]["epochs"] for p in settings["segment"]["presets"].values()} == {3}
            assert {p["train"]["lr"] for p in settings["segment"]["presets"].values()} == {0.0002}
        else:
            assert settings["matcher"]["train"]["steps"] == 7


def test_a_model_that_does_not_fit_the_config_is_refused_naming_both(tiny_season, tmp_path):
    from conftest import fruitpipe_cli

    points = tmp_path / "week1.parquet"
    scan = read_sheet(tiny_season / "sessions.tsv").scan[1]
    assert fruitpipe_cli("ingest", scan, "--out", points).returncode == 0
    proc = fruitpipe_cli(
        "segment", "infer", "--model", SHIPPED / "segmenter.pt", "--points", points,
        "--settings", '{"segment": {"preset": "tiny", "presets": {"tiny": {"model": {"voxel_size": 0.01}}}}}',
        "--name", "minkpanoptic",
        "--out-instances", tmp_path / "i.parquet", "--out-fruits", tmp_path / "f.parquet",
    )  # fmt: skip
    assert proc.returncode != 0
    message = proc.stderr.strip().splitlines()[-1]
    assert "segmenter.pt" in message and "voxel_size 0.005" in message
    assert "segment.presets.tiny.model.voxel_size is 0.01" in message
    assert not (tmp_path / "i.parquet").exists()
    proc = fruitpipe_cli(
        "reid", "describe", "--model", SHIPPED / "matcher.pt", "--points", points, "--fruits", points,
        "--settings", '{"matcher": {"support": {"voxel_size": 0.003}}}', "--out", tmp_path / "d.parquet",
    )  # fmt: skip
    message = proc.stderr.strip().splitlines()[-1]
    assert proc.returncode != 0 and "matcher.pt" in message
    assert "voxel_size 0.002, but config matcher.support.voxel_size is 0.003" in message


@pytest.mark.skipif(not TOMATO.is_dir(), reason=f"no real seasons folder at {TOMATO}")
def test_the_real_unlabelled_tomato_season_in_millimetres_goes_through(tmp_path):
    sheet = tmp_path / "sheet.tsv"
    rows = [
        "session\tdate\tscan\ttransform\tunits",
        f"d0308\t2020-03-08\t{TOMATO / 'tomato_2020-03-08.ply'}\t\tmm",
        f"d0310\t2020-03-10\t{TOMATO / 'tomato_2020-03-10.ply'}\ticp\tmm",
    ]
    sheet.write_text("\n".join(rows) + "\n")
    # The plant grows between the days, so no rigid motion fits all of it: fitness is judged at
    # 4 mm (47 % of the second day lies that close to the first as published).
    registration = {"max_correspondence": 0.004, "min_fitness": 0.4, "max_rmse": 0.004}
    write_config(tmp_path, sheet, registration=registration, **AUTO)
    run_snakemake(tmp_path, timeout=900)
    results = tmp_path / "results"
    report = json.loads((results / "registration" / "d0310.json").read_text())
    assert report["fitness"] >= report["identity_fitness"] >= 0.4
    for session in ("d0308", "d0310"):
        for source in ("minkpanoptic", "classical"):
            assert (results / "fruits" / source / f"{session}.parquet").is_file()
    weekly = pd.read_csv(results / "growth" / "weekly.csv")
    assert weekly.session.tolist() == ["d0308", "d0310"]
    assert (results / "growth" / "fruits.csv").is_file()


def test_segment_shape_rules_reach_inference_and_a_change_reruns_only_it(tiny_season, tmp_path):
    """config segment.min_thickness (leaf blades out), segment.max_piece_residual (pieces of one
    fruit joined), segment.min_confidence (unsure segments out) and segment.self_train /
    self_train_epochs / self_train_lr (the scan's self-training; auto: on for this unlabelled
    sheet) are segment_infer's (docs/segmentation.md)."""
    sheet = write_sheet(tmp_path / "sheet.tsv", tiny_season)
    session = read_sheet(sheet).session.iloc[0]
    target = f"results/instances/minkpanoptic/{session}.parquet"
    shape = {"preset": "cpu", "min_thickness": 0.2, "max_piece_residual": 0.1, "min_confidence": 0.6}
    shape |= {"self_train_epochs": 1, "self_train_lr": 0.001}
    write_config(tmp_path, sheet, **{**AUTO, "segment": shape})
    command = run_snakemake(tmp_path, "--dry-run", "--printshellcmds", target).stdout
    assert "--min-thickness 0.2 --max-piece-residual 0.1 --min-confidence 0.6 " in command
    assert "--self-train-epochs 1 --self-train-lr 0.001 --seed 0 " in command
    run_snakemake(tmp_path, target)
    log = (tmp_path / "results" / "logs" / "segment_infer" / f"{session}.log").read_text()
    assert "segments thinner than 0.2 left out as leaf blades" in log
    assert "joins of pieces on one sphere (residual 0.1)" in log
    assert "segments of mean fruit probability under 0.6 left out" in log
    assert "self-training for 1 epochs on the scan's own segments done" in log
    changes = [{"min_thickness": 0.0}, {"max_piece_residual": 0.0}, {"min_confidence": 0.0}]
    for change in changes + [{"self_train": False}, {"self_train_epochs": 2}, {"self_train_lr": 0.002}]:
        write_config(tmp_path, sheet, **{**AUTO, "segment": {**shape, **change}})
        assert planned_jobs(tmp_path, target) == {"segment_infer": 1}
