"""The sessions sheet: bad rows stop the workflow before any job, naming the sheet, the line
and the session; the helpers of rules/common.smk order and pair the sessions as documented."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from conftest import REPO, run_snakemake

HEADER = "session\tdate\tscan\tlabels\trole\ttransform\n"
GOOD_ROWS = [
    "w1\t2026-03-02\ta.ply\tw1.labels.parquet\ttrain\t\n",
    "w2\t2026-03-09\tb.las\tembedded\tval\t\n",
]


def workdir_with_sheet(tmp_path: Path, rows: list[str], header: str = HEADER) -> Path:
    """A working directory holding placeholder scans and the given sheet."""
    for name in ("a.ply", "b.las", "c.laz", "d.e57", "w1.labels.parquet", "m.txt"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "sheet.tsv").write_text(header + "".join(rows))
    return tmp_path


def snakemake_in_process(workdir: Path, *args: str) -> bool:
    """Snakemake's command line run inside the test process (a parse takes ~0.2 s, a fresh
    process ~2 s); its messages go to the test's captured stderr. True on success."""
    from snakemake.cli import args_to_api, parse_args

    cwd = os.getcwd()
    try:
        parser, parsed = parse_args(
            ["--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir), "--cores", "1", *args]
        )
        return bool(args_to_api(parsed, parser))
    finally:
        os.chdir(cwd)  # --directory changes the working directory of the whole process


def failure(workdir: Path, capfd: pytest.CaptureFixture, *config: str) -> str:
    """Run the workflow for real on the sheet; it must stop at parse time and start no job."""
    assert not snakemake_in_process(workdir, "--config", "sessions=sheet.tsv", *config)
    assert not (workdir / "results").exists(), "a job ran although the sheet is bad"
    captured = capfd.readouterr()
    return captured.err + captured.out


@pytest.mark.parametrize(
    "rows, expected",
    [
        (
            GOOD_ROWS + ["w1\t2026-03-16\tc.laz\t\ttest\t\n"],
            "sheet.tsv, line 4 (session 'w1'): duplicate session id, already used on line 2",
        ),
        (
            GOOD_ROWS + ["w3\t2026-03-16\tc.laz\t\ttset\t\n"],
            "sheet.tsv, line 4 (session 'w3'): role: 'tset' is not one of",
        ),
        (
            GOOD_ROWS + ["w3\t2026-03-16\tmissing.laz\t\ttest\t\n"],
            "sheet.tsv, line 4 (session 'w3'): scan: scan file missing.laz not found",
        ),
        (
            GOOD_ROWS + ["w3\t2026-02-30\tc.laz\t\ttest\t\n"],
            "sheet.tsv, line 4 (session 'w3'): date: '2026-02-30' is not a calendar date",
        ),
        (
            GOOD_ROWS + ["w3\t16/03/2026\tc.laz\t\ttest\t\n"],
            "sheet.tsv, line 4 (session 'w3'): date: '16/03/2026' does not match",
        ),
        (
            GOOD_ROWS + ["week 3\t2026-03-16\tc.laz\t\ttest\t\n"],
            "sheet.tsv, line 4 (session 'week 3'): session: 'week 3' does not match",
        ),
        (
            GOOD_ROWS + ["w3\t2026-03-16\tm.txt\t\ttest\t\n"],
            "sheet.tsv, line 4 (session 'w3'): scan: 'm.txt' does not match",
        ),
        (
            GOOD_ROWS + ["w3\t2026-03-16\tc.laz\tnone.parquet\ttest\t\n"],
            "sheet.tsv, line 4 (session 'w3'): labels: labels file none.parquet not found",
        ),
        (
            GOOD_ROWS + ["w3\t2026-03-16\tc.laz\t\ttest\tmissing.txt\n"],
            "sheet.tsv, line 4 (session 'w3'): transform: transform file missing.txt not found",
        ),
        (
            GOOD_ROWS + ["w3\t2026-03-16\tc.laz\n"],
            "sheet.tsv, line 4: 3 tab-separated fields, the header has 6",
        ),
        (
            GOOD_ROWS + ["w3\t2026-03-09\tc.laz\t\ttest\t\n"],
            "sheet.tsv: sessions w2, w3 share the date 2026-03-09",
        ),
        ([], "sheet.tsv: no sessions"),
    ],
    ids=[
        "duplicate-id",
        "unknown-role",
        "missing-scan",
        "bad-calendar-date",
        "not-iso-date",
        "bad-id",
        "unknown-format",
        "missing-labels",
        "missing-transform",
        "short-row",
        "same-date",
        "no-rows",
    ],
)
def test_bad_sheet_stops_before_any_job(tmp_path, capfd, rows, expected):
    assert expected in failure(workdir_with_sheet(tmp_path, rows), capfd)


def test_missing_sheet_is_named(tmp_path, capfd):
    assert "sheet.tsv: sessions sheet not found" in failure(tmp_path, capfd)


def test_bad_config_is_rejected(tmp_path, capfd):
    message = failure(workdir_with_sheet(tmp_path, GOOD_ROWS), capfd, "seed=-1")
    assert "Error validating config file" in message and "seed" in message


def test_optional_columns_may_be_left_out(tmp_path):
    workdir = workdir_with_sheet(tmp_path, ["w1\t2026-03-02\ta.ply\n"], header="session\tdate\tscan\n")
    out = run_snakemake(workdir, "--dry-run", config={"sessions": "sheet.tsv"}).stdout
    assert "results/points/w1.parquet" in out


HELPERS = """
include: {snakefile!r}
import json
print("HELPERS=" + json.dumps(dict(
    order=list(SESSIONS.index),
    train=sessions_with_role("train"), test=sessions_with_role("test"), none=sessions_with_role(""),
    previous={{s: previous_session(s) for s in SESSIONS.index}},
    evaluated=evaluated_sessions(),
    pairs=training_pairs(), train_pairs=training_pairs("train"),
    labels={{s: labels_args(type("W", (), {{"session": s}})) for s in SESSIONS.index}},
    label_inputs={{
        s: [str(p) for p in labels_inputs(type("W", (), {{"session": s}}))] for s in SESSIONS.index
    }},
    code=code_of("commands/segment/fruits.py"),
)))
"""


def test_helpers_order_and_pair_sessions(tmp_path):
    rows = [  # out of date order on purpose; t2 has no labels, so t3 cannot be scored
        "t3\t2026-04-06\tc.laz\tembedded\ttest\t\n",
        "v1\t2026-03-16\tb.las\tembedded\tval\t\n",
        "a1\t2026-03-02\ta.ply\tw1.labels.parquet\ttrain\t\n",
        "a2\t2026-03-09\tb.las\tembedded\ttrain\t\n",
        "t1\t2026-03-23\tc.laz\tembedded\ttest\t\n",
        "t2\t2026-03-30\td.e57\t\ttest\t\n",
        "x1\t2026-04-13\tc.laz\t\t\t\n",
    ]
    workdir = workdir_with_sheet(tmp_path, rows)
    (workdir / "Snakefile").write_text(HELPERS.format(snakefile=str(REPO / "Snakefile")))
    proc = run_snakemake(
        workdir, "--snakefile", workdir / "Snakefile", "--list-rules", config={"sessions": "sheet.tsv"}
    )
    line = next(text for text in proc.stdout.splitlines() if text.startswith("HELPERS="))
    got = json.loads(line.removeprefix("HELPERS="))
    assert got["order"] == ["a1", "a2", "v1", "t1", "t2", "t3", "x1"]
    assert got["train"] == ["a1", "a2"] and got["test"] == ["t1", "t2", "t3"] and got["none"] == ["x1"]
    assert got["previous"]["a1"] is None and got["previous"]["t1"] == "v1" and got["previous"]["x1"] == "t3"
    assert got["evaluated"] == ["t1"]
    assert got["pairs"] == [["a1", "a2"], ["a2", "v1"]]
    assert got["train_pairs"] == [["a1", "a2"]]
    assert got["labels"] == {
        "a1": "--labels w1.labels.parquet",
        "a2": "--labels embedded",
        "v1": "--labels embedded",
        "t1": "--labels embedded",
        "t2": "",
        "t3": "--labels embedded",
        "x1": "",
    }
    assert got["label_inputs"]["a1"] == ["w1.labels.parquet"] and got["label_inputs"]["a2"] == []
    # the entry point, the step and what they import (packages' __init__ included), sorted
    code = [str(Path(p).relative_to(REPO / "src/fruitpipe")) for p in got["code"]]
    assert code == sorted(code) and "commands/report/matches.py" not in code
    expected = ["__init__.py", "cli.py", "commands/__init__.py", "commands/segment/__init__.py"]
    expected += ["commands/segment/fruits.py", "errors.py", "log.py"]
    assert set(expected + ["io/__init__.py", "io/fruits.py", "io/points.py", "io/atomic.py"]) <= set(code)
