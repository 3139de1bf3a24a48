"""The register rule: what each session's job reads and runs, and which sessions it needs.

Dry runs only (placeholder scans): the reference choice decides the DAG, so "first" must
leave every session depending on the first one alone, and "previous" must chain only
through sessions that are themselves estimated.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

from conftest import run_snakemake, write_config

JOB = re.compile(r"^(?:local)?rule (\w+):$")
SHEET = (
    "session\tdate\tscan\tlabels\trole\ttransform\n"
    "w1\t2026-03-02\ta.e57\ta.labels.parquet\ttrain\t\n"
    "w2\t2026-03-09\tb.ply\tembedded\tval\tm.txt\n"
    "w3\t2026-03-16\tc.las\tembedded\ttest\ticp\n"
    "w4\t2026-03-23\td.laz\tembedded\ttest\t\n"
)


def workdir(tmp_path: Path, **registration: object) -> Path:
    for name in ("a.e57", "a.labels.parquet", "b.ply", "c.las", "d.laz", "m.txt"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "sheet.tsv").write_text(SHEET)
    write_config(tmp_path, tmp_path / "sheet.tsv", registration=registration)
    return tmp_path


def register_jobs(workdir: Path, *targets: str) -> dict[str, dict[str, str]]:
    """{session: {"input": ..., "shell": ...}} for the register jobs of a dry run."""
    output = run_snakemake(workdir, "--dry-run", "--printshellcmds", *targets).stdout
    jobs, current = {}, None
    for line in output.splitlines():
        match = JOB.match(line)
        if match:
            current = {"rule": match.group(1)}
        elif current is not None and line.startswith("    input: "):
            current["input"] = line.split(": ", 1)[1]
        elif current is not None and line.startswith("    wildcards: session="):
            current["session"] = line.split("=", 1)[1]
        elif current is not None and line.startswith("Shell command: "):
            current["shell"] = line.split(": ", 1)[1]
            if current["rule"] == "register":
                jobs[current["session"]] = current
            current = None
    return jobs


def test_first_session_reference_needs_only_the_first_session(tmp_path):
    jobs = register_jobs(
        workdir(tmp_path, reference="first", transform="icp", voxel_size=0.01), "results/points/w4.parquet"
    )
    assert sorted(jobs) == ["w1", "w4"]  # w2 and w3 are not needed to register w4
    assert (
        "--transform icp --reference results/points/w1.parquet --reference-session w1" in jobs["w4"]["shell"]
    )
    assert "results/points/w1.parquet" in jobs["w4"]["input"].split(", ")
    assert "results/ingested/w4.parquet" in jobs["w4"]["input"].split(", ")
    assert "--transform icp" in jobs["w1"]["shell"] and "--reference" not in jobs["w1"]["shell"]
    assert "--seed 0" in jobs["w4"]["shell"]
    for session in ("w1", "w4"):  # every session's job gets the whole resolved section
        settings = settings_of(jobs[session]["shell"])["registration"]
        assert settings["voxel_size"] == 0.01 and settings["reference"] == "first"
        assert settings["coarse_voxel_size"] == "auto" and settings["min_fitness"] == 0.8


def settings_of(shell: str) -> dict:
    """The --settings mapping of a register job's shell command."""
    words = shlex.split(shell)
    return json.loads(words[words.index("--settings") + 1])


def test_matrix_file_and_default_none(tmp_path):
    jobs = register_jobs(
        workdir(tmp_path, transform="none"), "results/points/w2.parquet", "results/registration/w4.json"
    )
    assert sorted(jobs) == ["w2", "w4"]
    assert "--transform m.txt" in jobs["w2"]["shell"] and "m.txt" in jobs["w2"]["input"].split(", ")
    assert "--transform none" in jobs["w4"]["shell"] and "--reference" not in jobs["w4"]["shell"]


def test_previous_session_reference_chains_through_estimated_sessions_only(tmp_path):
    jobs = register_jobs(
        workdir(tmp_path, reference="previous", transform="icp"), "results/points/w4.parquet"
    )
    # w4 onto w3, w3 onto w2; w2 has a fixed matrix, so w1 is not needed.
    assert sorted(jobs) == ["w2", "w3", "w4"]
    assert "--reference results/points/w3.parquet --reference-session w3" in jobs["w4"]["shell"]
    assert "--reference results/points/w2.parquet --reference-session w2" in jobs["w3"]["shell"]


def test_unknown_reference_mode_stops_the_workflow(tmp_path):
    directory = workdir(tmp_path, reference="best")
    proc = run_snakemake(directory, "--dry-run", "results/points/w1.parquet", check=False)
    assert proc.returncode != 0
    output = proc.stdout + proc.stderr
    assert (
        "'best' is not one of ['first', 'previous']" in output and "['registration']['reference']" in output
    )
