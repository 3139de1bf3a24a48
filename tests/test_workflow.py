"""The whole workflow on the tiny synthetic season, in a temporary working directory.

The season's first sessions are written by the ``synth`` rule (the sheet names scans under
the synth out_dir) and run to the targets of ``season_targets``; then the properties that
make "add a week, re-run" cheap and correct are checked: a re-run does nothing, a re-copied
scan re-runs nothing, and a new row adds only its own per-session and pair jobs plus the
tables over all sessions, never a model. ``season_targets`` grows with the stages; the
default target (``all``) also trains the models, which the stages' own tests size.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import REPO, planned_jobs, read_sheet, run_snakemake, write_config

from fruitpipe.io.points import read_points
from fruitpipe.io.read import read_scan

JOB = re.compile(r"^(?:local)?rule (\w+):$")


def season_targets(sessions) -> list[str]:
    """The furthest per-session products of the workflow tested here."""
    return [f"results/points/{s}.parquet" for s in sessions]


def planned(workdir: Path, *targets: str, **config) -> list[dict[str, str]]:
    """Every job of a dry run: rule, output and wildcards."""
    jobs = []
    for line in run_snakemake(workdir, "--dry-run", *targets, config=config or None).stdout.splitlines():
        match = JOB.match(line)
        if match:
            jobs.append({"rule": match.group(1)})
        elif jobs and line.startswith("    ") and ": " in line:
            key, value = line.strip().split(": ", 1)
            jobs[-1].setdefault(key, value)
    return jobs


@pytest.fixture(scope="module")
def season_run(tmp_path_factory: pytest.TempPathFactory, tiny_season: Path):
    """synth + the workflow on all but the last tiny session (the last is 'added' later)."""
    workdir = tmp_path_factory.mktemp("workflow")
    full = read_sheet(tiny_season / "sessions.tsv")
    first = full.iloc[:-1].copy()
    for column in ("scan", "labels"):
        first[column] = [
            v if v in ("", "embedded") else f"results/tiny/{Path(v).name}" for v in first[column]
        ]
    first.to_csv(workdir / "sessions.tsv", sep="\t", index=False)
    # An override equal to the preset's value: passed through, and the season is unchanged.
    write_config(
        workdir,
        workdir / "sessions.tsv",
        synth={"preset": "tiny", "out_dir": "results/tiny", "overrides": {"row_length": 0.4}},
    )
    proc = run_snakemake(workdir, "--printshellcmds", *season_targets(first.session))
    return {"workdir": workdir, "first": first, "full": full, "output": proc.stdout + proc.stderr}


def test_synth_rule_writes_exactly_the_sheets_files(season_run):
    workdir, first = season_run["workdir"], season_run["first"]
    named = [v for column in ("scan", "labels") for v in first[column] if v not in ("", "embedded")]
    assert named and all((workdir / p).is_file() for p in named)
    line = next(text for text in season_run["output"].splitlines() if "fruitpipe synth --settings" in text)
    words = shlex.split(line.split(" 2> ")[0])
    settings = json.loads(words[words.index("--settings") + 1])
    assert settings["seed"] == 0 and settings["synth"]["preset"] == "tiny"
    assert settings["synth"]["overrides"] == {"row_length": 0.4}
    assert words[words.index("--out-dir") + 1] == "results/tiny"
    assert (workdir / "results/logs/synth/season.log").is_file()
    assert (workdir / "results/benchmarks/synth/season.tsv").is_file()


def test_points_match_the_scans_the_sheet_names(season_run):
    workdir, first = season_run["workdir"], season_run["first"]
    originals = season_run["full"].set_index("session")
    for row in first.itertuples():
        table = read_points(workdir / f"results/points/{row.session}.parquet")
        assert len(table) > 1000
        assert (table.instance is not None) == (row.labels != "")
        assert table.metadata["source"].endswith(Path(row.scan).name)
        assert (workdir / f"results/logs/ingest/{row.session}.log").stat().st_size > 0
        assert (workdir / f"results/benchmarks/ingest/{row.session}.tsv").is_file()
        # The workflow's synth got the configured preset and seed: its scan holds the same
        # points as the fixture's, written by `fruitpipe synth --preset tiny --seed 0`.
        original = originals.loc[row.session]
        expected = read_scan(original.scan, original.labels or None)
        np.testing.assert_allclose(table.xyz, expected.xyz)
        np.testing.assert_array_equal(table.rgb, expected.rgb)
        if expected.instance is not None:
            np.testing.assert_array_equal(table.instance, expected.instance)
            assert (table.instance > 0).any() and (table.instance == 0).any()


def test_rerun_and_recopied_scans_do_nothing(season_run):
    workdir, first = season_run["workdir"], season_run["first"]
    targets = season_targets(first.session)
    assert planned_jobs(workdir, *targets) == {}
    later = time.time() + 60  # a re-copy of the raw data: newer files, same content
    for path in [*first["scan"], *(v for v in first["labels"] if v not in ("", "embedded"))]:
        os.utime(workdir / path, (later, later))
    assert planned_jobs(workdir, *targets) == {}


def test_a_new_week_adds_only_its_own_jobs(season_run):
    workdir, first, full = season_run["workdir"], season_run["first"], season_run["full"]
    added = full.iloc[-1]  # the fixture's copy of the last week, outside the synth folder
    sheet = workdir / "sessions_plus_one.tsv"
    pd.concat([first, full.iloc[[-1]]]).to_csv(sheet, sep="\t", index=False)
    targets = season_targets(full.session)
    jobs = planned(workdir, *targets, sessions=sheet)
    assert {"rule": "ingest", "session": added.session} in [
        {"rule": j["rule"], "session": j.get("wildcards", "").removeprefix("session=")} for j in jobs
    ]
    for job in jobs:
        wildcards = dict(w.split("=", 1) for w in job.get("wildcards", "").split(", ") if w)
        if "session" in wildcards:  # a per-session or pair job: only the new week's
            assert wildcards["session"] == added.session, job
        else:  # a table over all sessions, never a model or a synthetic scan
            assert not job["output"].startswith(("results/models/", "results/tiny/")), job
    run_snakemake(workdir, *targets, config={"sessions": sheet})
    assert all((workdir / p).stat().st_size > 0 for p in targets)
    assert planned_jobs(workdir, *targets, config={"sessions": sheet}) == {}


def test_default_profile_is_valid(season_run):
    proc = run_snakemake(
        season_run["workdir"],
        "--workflow-profile",
        REPO / "workflow/profiles/default",
        "--dry-run",
        *season_targets(season_run["first"].session),
    )
    assert "workflow specific profile" in proc.stderr + proc.stdout
