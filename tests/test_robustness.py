"""The workflow under failure, interruption and odd data, on the tiny season.

- A scan that cannot be read stops only its own chain (``--keep-going``): its log names the
  file and the reason; the other sessions' products are built, and are not rebuilt once the
  scan is fixed.
- A run killed with SIGKILL in the middle of a job (ingest, tuning, training, inference),
  then re-run (``--rerun-incomplete``), ends with exactly the products of an uninterrupted
  run: nothing half-written survives.
- The same config and seed give byte-identical tables in two independent runs.
- A session whose scan holds no fruit at all gives empty but valid tables and metric rows.
(Bad sessions sheets are rejected before any job: tests/test_workflow_sheet.py.)
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import BIN_DIR, read_sheet, run_snakemake, snakemake_command, workflow_products, write_config
from plyfile import PlyData, PlyElement

from fruitpipe.io.fruits import read_fruits
from fruitpipe.io.read import read_scan

# The furthest end products that run end to end; the settings keep them test-sized (enough
# Optuna trials that a kill lands inside the tuning).
TARGETS = ["results/reid_metrics.csv"]
SETTINGS = {
    "reid_eval": {"methods": ["nn", "riccardi", "attention"], "instances": ["ground_truth", "minkpanoptic"]},
    "matcher": {"train": {"steps": 4, "eval_every": 2}},
    "baselines": {"nn": {"trials": 30}},
}
# Jobs to kill mid-way: (rule, text of a log line that shows the job at work, before its
# last step). A job's log is results/logs/RULE/....log; each run goes ``--until`` the rule.
KILL_DURING = [
    ("ingest", " INFO fruitpipe: read "),
    ("tune_nn", " more"),
    ("train_matcher", " step 2 loss"),
    ("segment_infer", " INFO fruitpipe: segmenting "),
]
METRIC_COUNTS = ["CM", "MM", "FM", "TN", "FN"]


def season_sheet(tiny_season: Path, workdir: Path, **scans: Path) -> Path:
    """The tiny season copied into workdir/scans, named by relative paths (so the products of
    two working directories can be compared byte for byte), some sessions' scans replaced."""
    sheet = read_sheet(tiny_season / "sessions.tsv")
    (workdir / "scans").mkdir(parents=True, exist_ok=True)
    for column in ("scan", "labels"):
        for index, value in sheet[column].items():
            source = scans.get(sheet.session[index]) if column == "scan" else None
            if value in ("", "embedded"):
                continue
            source = Path(source or value)
            shutil.copyfile(source, workdir / "scans" / source.name)
            sheet.loc[index, column] = f"scans/{source.name}"
    path = workdir / "sessions.tsv"
    sheet.to_csv(path, sep="\t", index=False)
    write_config(workdir, path, **SETTINGS)
    return path


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory, tiny_season: Path) -> dict[str, bytes]:
    """The products of one uninterrupted run of the whole tiny season."""
    workdir = tmp_path_factory.mktemp("reference")
    season_sheet(tiny_season, workdir)
    run_snakemake(workdir, *TARGETS)
    return workflow_products(workdir)


@pytest.fixture(scope="module")
def broken_scan_run(tmp_path_factory: pytest.TempPathFactory, tiny_season: Path):
    """The last week's scan unreadable: a --keep-going run, then the scan fixed and the run completed."""
    workdir = tmp_path_factory.mktemp("broken_scan")
    season_sheet(tiny_season, workdir)
    sheet = read_sheet(workdir / "sessions.tsv")
    broken_session, broken = sheet.session.iloc[-1], workdir / sheet.scan.iloc[-1]
    good_scan = tiny_season / broken.name
    broken.write_bytes(b"these bytes are no LAZ file\n")
    failed = run_snakemake(workdir, "--keep-going", *TARGETS, check=False)
    after_failure = workflow_products(workdir)
    stamps = {name: (workdir / name).stat().st_mtime_ns for name in after_failure}
    log = (workdir / f"results/logs/ingest/{broken_session}.log").read_text()

    shutil.copyfile(good_scan, broken)  # the scan re-exported, at the same path
    fix_plan = run_snakemake(workdir, "--dry-run", *TARGETS).stdout
    run_snakemake(workdir, *TARGETS)
    return {
        "workdir": workdir,
        "session": broken_session,
        "scan": broken.relative_to(workdir),
        "failed": failed,
        "log": log,
        "after_failure": after_failure,
        "stamps": stamps,
        "fix_plan": fix_plan,
        "final": workflow_products(workdir),
    }


def test_an_unreadable_scan_stops_only_its_own_chain(broken_scan_run, reference):
    run, session = broken_scan_run, broken_scan_run["session"]
    assert run["failed"].returncode != 0
    errors = [line for line in run["log"].splitlines() if line.startswith("fruitpipe ingest: error: ")]
    assert len(errors) == 1 and f"error: {run['scan']}: " in errors[0], run["log"]
    assert len(errors[0]) > len(f"fruitpipe ingest: error: {run['scan']}: ") + 5  # and a reason
    built = run["after_failure"]
    assert not any(session in name for name in built), "nothing of the broken session is kept"
    # Everything that does not need the broken session was built, and is what a clean run builds.
    independent = {name for name in reference if session not in name and name not in TARGETS}
    assert independent and set(built) == independent
    assert all(built[name] == reference[name] for name in independent)


def test_fixing_the_scan_builds_only_its_chain(broken_scan_run, reference):
    run, workdir = broken_scan_run, broken_scan_run["workdir"]
    planned = [
        line.strip().removeprefix("wildcards: ")
        for line in run["fix_plan"].splitlines()
        if line.strip().startswith("wildcards: ")
    ]
    assert planned and all(f"session={run['session']}" in wildcards for wildcards in planned)
    outputs = [
        line.strip().removeprefix("output: ")
        for line in run["fix_plan"].splitlines()
        if line.strip().startswith("output: ")
    ]
    assert outputs and not any(out.startswith("results/models/") for out in outputs), "nothing retrains"
    untouched = {name: (workdir / name).stat().st_mtime_ns for name in run["after_failure"]}
    assert untouched == run["stamps"], "the other sessions' products were rebuilt"
    assert run["final"] == reference


def test_same_config_and_seed_give_identical_tables(broken_scan_run, reference):
    # Two independent runs in separate working directories (one of them interrupted by a failure).
    tables = [name for name in reference if name.endswith((".csv", ".parquet", ".json"))]
    assert any(name.endswith(".csv") for name in tables) and "results/reid_metrics.csv" in tables
    assert {name: broken_scan_run["final"][name] for name in tables} == {
        name: reference[name] for name in tables
    }


def snakemake_until(workdir: Path, rule: str, marker: str, timeout: float = 600) -> Path:
    """Start the workflow up to ``rule``; SIGKILL it (and its jobs) while a job of ``rule`` is at work.

    Returns the log of the killed job. The run is a user's: ``--rerun-incomplete`` after
    ``--unlock``, since a killed Snakemake leaves its lock behind.
    """
    run_snakemake(workdir, "--unlock")
    command = [
        *snakemake_command(workdir),
        "--cores",
        "2",
        f"--configfile={workdir / 'config.yaml'}",
        *TARGETS,
        "--rerun-incomplete",
        "--until",
        rule,
    ]  # --until takes every word after it
    env = dict(os.environ, PATH=f"{BIN_DIR}{os.pathsep}{os.environ.get('PATH', '')}")
    running = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True
    )
    logs, deadline = workdir / "results" / "logs" / rule, time.monotonic() + timeout
    started = time.time() - 1  # logs of earlier runs do not count
    try:
        while time.monotonic() < deadline and running.poll() is None:
            at_work = [
                p for p in logs.rglob("*.log") if p.stat().st_mtime >= started and marker in p.read_text()
            ]
            if at_work:
                os.killpg(running.pid, signal.SIGKILL)
                running.wait()
                return at_work[0]
            time.sleep(0.01)
    finally:
        if running.poll() is None:
            os.killpg(running.pid, signal.SIGKILL)
            running.wait()
    raise AssertionError(f"no {rule} job reached {marker!r} (exit status {running.returncode})")


def test_a_run_killed_mid_job_completes_on_rerun(tmp_path, tiny_season, reference):
    workdir = tmp_path / "killed"
    season_sheet(tiny_season, workdir)
    for rule, marker in KILL_DURING:
        log = snakemake_until(workdir, rule, marker)
        assert " done in " not in log.read_text().splitlines()[-1], f"{rule} had finished before the kill"
    run_snakemake(workdir, "--unlock")
    run_snakemake(workdir, "--rerun-incomplete", *TARGETS)
    assert workflow_products(workdir) == reference


def write_fruitless_scan(template: Path, path: Path) -> int:
    """The template scan without its fruit points, as a PLY with an ``instance`` property (all 0)."""
    scan = read_scan(template, "embedded")
    keep = scan.instance == 0
    vertex = np.empty(
        int(keep.sum()),
        dtype=[
            ("x", "f8"),
            ("y", "f8"),
            ("z", "f8"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
            ("instance", "u4"),
        ],
    )
    for axis, name in enumerate("xyz"):
        vertex[name] = scan.xyz[keep, axis]
    for channel, name in enumerate(("red", "green", "blue")):
        vertex[name] = scan.rgb[keep, channel]
    vertex["instance"] = 0
    PlyData([PlyElement.describe(vertex, "vertex")], text=False).write(str(path))
    return len(vertex)


@pytest.fixture(scope="module")
def fruitless_run(tmp_path_factory: pytest.TempPathFactory, tiny_season: Path) -> dict:
    """A test week whose scan has no fruit, run to every method's scores of the two pairs it is in
    (``--keep-going``: each method's chain stands on its own)."""
    sheet = read_sheet(tiny_season / "sessions.tsv")
    empty, after = sheet.session.iloc[-2], sheet.session.iloc[-1]  # a test week and its successor
    workdir = tmp_path_factory.mktemp("fruitless")
    fruitless = workdir / f"{empty}_no_fruit.ply"
    assert write_fruitless_scan(Path(sheet.scan.iloc[-2]), fruitless) > 1000
    season_sheet(tiny_season, workdir, **{empty: fruitless})
    scores = [
        f"results/metrics/reid/{method}/ground_truth/{session}.csv"
        for method in SETTINGS["reid_eval"]["methods"]
        for session in (empty, after)
    ]
    run_snakemake(workdir, "--keep-going", *scores, check=False)
    return {"workdir": workdir, "empty": empty, "after": after}


def test_a_session_without_fruit_gives_an_empty_fruit_table(fruitless_run):
    workdir = fruitless_run["workdir"]
    fruits = read_fruits(workdir / f"results/fruits/ground_truth/{fruitless_run['empty']}.parquet")
    assert len(fruits) == 0 and {"fruit_id", "x", "y", "z", "radius", "n_points"} <= set(fruits.columns)
    assert len(read_fruits(workdir / f"results/fruits/ground_truth/{fruitless_run['after']}.parquet")) > 0


@pytest.mark.parametrize("method", ["nn", "riccardi", "attention"])
def test_a_session_without_fruit_gives_empty_valid_metric_rows(fruitless_run, method):
    workdir, empty, after = fruitless_run["workdir"], fruitless_run["empty"], fruitless_run["after"]
    successor = len(read_fruits(workdir / f"results/fruits/ground_truth/{after}.parquet"))
    matches = pd.read_parquet(workdir / f"results/matches/{method}/ground_truth/{empty}.parquet")
    assert len(matches) == 0 and {"fruit_id", "previous_fruit_id", "probability"} <= set(matches.columns)
    into, out_of = (
        pd.read_csv(workdir / f"results/metrics/reid/{method}/ground_truth/{session}.csv")
        for session in (empty, after)
    )
    # Into the empty week: nothing to score. Out of it: every fruit is new, and a matcher with
    # no previous fruit can only say so -- all true negatives.
    assert len(into) > 0 and (into[METRIC_COUNTS] == 0).all().all()
    assert len(out_of) > 0 and (out_of["TN"] == successor).all()
    assert (out_of[["CM", "MM", "FM", "FN"]] == 0).all().all()
