"""Operating the workflow week by week: which jobs a change of the sheet or the config plans.

A tiny season is run for real to the furthest targets on its first weeks; then dry runs
(``snakemake -n``, default ``--rerun-triggers``) must plan exactly:
- a new row: that session's own chain, the pair it closes, and the tables over all
  sessions — never a model;
- a test session's scan replaced by another file: that session's chain, the pair jobs that
  read its products, and the tables — never a model;
- a changed training parameter: that model, the jobs that use it, and the tables.

The expected jobs come from a dry run of the whole season in an empty working directory
(every job the season has, with its wildcards and inputs), so the checks follow the targets
as the workflow grows. (A raw scan rewritten in place is judged by existence only, by
design — tests/test_workflow.py checks that a re-copy re-runs nothing.)
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
import yaml
from conftest import read_sheet, run_snakemake, write_config

# The furthest end products that run end to end; the settings keep them test-sized.
TARGETS = ["results/reid_metrics.csv"]
SETTINGS = {
    "reid_eval": {"methods": ["nn", "riccardi", "attention"], "instances": ["ground_truth"]},
    "matcher": {"train": {"steps": 4, "eval_every": 2}},
}
# A knob of each training step in TARGETS' graph, the rule that trains with it, and the
# number of jobs a retraining must re-run, per rule (n = the scored test sessions).
TRAINING_CHANGES = [
    (
        {"baselines": {"nn": {"trials": 9}}},
        "tune_nn",
        lambda n: {"tune_nn": 1, "match_nn": n, "evaluate_reid": n, "aggregate_reid": 1},
    ),
    # Descriptors of the n test weeks and of the weeks before them (n + 1 in a row of weeks).
    (
        {"matcher": {"train": {"steps": 5}}},
        "train_matcher",
        lambda n: {
            "train_matcher": 1,
            "describe": n + 1,
            "match_attention": n,
            "evaluate_reid": n,
            "aggregate_reid": 1,
        },
    ),
]
MODELS = "results/models/"
JOB = re.compile(r"^(?:local)?rule (\w+):$")


def plan(workdir: Path, *args: str | Path, config: dict[str, object] | None = None) -> list[dict]:
    """Every job of a dry run: rule, wildcards (a dict), input and output (lists of paths)."""
    out = run_snakemake(workdir, "--dry-run", *args, config=config).stdout
    jobs = []
    for line in out.splitlines():
        match = JOB.match(line)
        if match:
            jobs.append({"rule": match.group(1), "wildcards": {}, "input": [], "output": []})
        elif jobs and line.startswith("    ") and ": " in line:
            field, value = line.strip().split(": ", 1)
            if field == "wildcards":
                jobs[-1]["wildcards"] = dict(item.split("=", 1) for item in value.split(", "))
            elif field in ("input", "output"):
                jobs[-1][field] = value.split(", ")
    return jobs


def key(job: dict) -> tuple:
    """What identifies a job across plans."""
    return job["rule"], tuple(sorted(job["wildcards"].items()))


def merged(base: dict, change: dict) -> dict:
    """base with the keys of change replaced, nested sections merged."""
    out = dict(base)
    for name, value in change.items():
        out[name] = merged(base.get(name, {}), value) if isinstance(value, dict) else value
    return out


def trains(job: dict) -> bool:
    return any(path.startswith(MODELS) for path in job["output"])


@pytest.fixture(scope="module")
def season(tmp_path_factory: pytest.TempPathFactory, tiny_season: Path):
    """The first weeks run for real, the plan of adding the last week, then the whole season run."""
    full = read_sheet(tiny_season / "sessions.tsv")
    assert list(full.role[-2:]) == ["test", "test"], "the last two weeks are scored test weeks"
    workdir = tmp_path_factory.mktemp("operations")
    write_config(workdir, workdir / "sessions.tsv", **SETTINGS)
    full.iloc[:-1].to_csv(workdir / "sessions.tsv", sep="\t", index=False)
    run_snakemake(workdir, *TARGETS)

    whole = workdir / "whole.tsv"
    full.to_csv(whole, sep="\t", index=False)
    scratch = tmp_path_factory.mktemp("scratch")  # empty: every job of the whole season
    write_config(scratch, whole, **SETTINGS)
    every_job = plan(scratch, *TARGETS)
    new_week = plan(workdir, *TARGETS, config={"sessions": whole})
    run_snakemake(workdir, *TARGETS, config={"sessions": whole})
    assert plan(workdir, *TARGETS, config={"sessions": whole}) == []
    return {"workdir": workdir, "full": full, "whole": whole, "every_job": every_job, "new_week": new_week}


def test_a_new_row_plans_its_chain_its_pair_and_the_tables(season):
    added = season["full"].session.iloc[-1]
    expected = {
        key(j)
        for j in season["every_job"]
        if j["wildcards"].get("session") == added or ("session" not in j["wildcards"] and not trains(j))
    }
    got = [key(j) for j in season["new_week"]]
    assert sorted(got) == sorted(expected)
    assert ("ingest", (("session", added),)) in got
    assert not any(trains(j) for j in season["new_week"]), "a new week never retrains"


def test_a_replaced_test_scan_plans_only_that_session(season, tmp_path):
    workdir, full = season["workdir"], season["full"]
    changed, after = full.session.iloc[-2], full.session.iloc[-1]  # a test week and its successor
    assert full.role.iloc[-2] == "test"
    rescan = tmp_path / f"{changed}_rescan{Path(full.scan.iloc[-2]).suffix}"
    shutil.copyfile(full.scan.iloc[-2], rescan)
    sheet = full.copy()
    sheet.loc[sheet.session == changed, "scan"] = str(rescan)
    sheet.to_csv(tmp_path / "sessions.tsv", sep="\t", index=False)

    products = re.compile(rf"/{re.escape(changed)}(\.parquet|/)")  # the changed session's files
    expected = {
        key(j)
        for j in season["every_job"]
        if j["wildcards"].get("session") == changed
        or (j["wildcards"].get("session") == after and any(products.search(f"/{p}") for p in j["input"]))
        or ("session" not in j["wildcards"] and not trains(j))
    }
    jobs = plan(workdir, *TARGETS, config={"sessions": tmp_path / "sessions.tsv"})
    assert sorted(key(j) for j in jobs) == sorted(expected)
    assert ("ingest", (("session", changed),)) in {key(j) for j in jobs}
    assert not any(trains(j) for j in jobs), "a test week never retrains"


@pytest.mark.parametrize("change, rule, reruns", TRAINING_CHANGES, ids=[c[1] for c in TRAINING_CHANGES])
def test_a_changed_training_parameter_retrains(season, tmp_path, change, rule, reruns):
    # One file with the whole changed config: a second --configfile would replace the first.
    override = tmp_path / "config.yaml"
    override.write_text(
        yaml.safe_dump(merged(yaml.safe_load((season["workdir"] / "config.yaml").read_text()), change))
    )
    jobs = plan(season["workdir"], f"--configfile={override}", *TARGETS, config={"sessions": season["whole"]})
    counts = {}
    for job in jobs:
        counts[job["rule"]] = counts.get(job["rule"], 0) + 1
    assert counts == reruns(int((season["full"].role == "test").sum()))
    assert [j for j in jobs if trains(j)] and {j["rule"] for j in jobs if trains(j)} == {rule}
