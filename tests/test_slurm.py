"""The workflow on a real SLURM cluster: a one-node cluster on localhost
(scripts/slurm_localhost.sh: munge, slurmctld, slurmd), driven by
``snakemake --executor slurm --profile workflow/profiles/slurm``.

The tiny season runs to the furthest targets once locally and once through SLURM; every
product must be byte-identical, and every SLURM job must have been granted what its rule
asked for (memory, CPUs, time limit), as SLURM itself reports it (marked slow: SLURM adds
a scheduling round and a Snakemake start per job). Without a cluster, a dry run checks that
the profile and its executor options are accepted.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest
from conftest import REPO, run_snakemake, slurm_commands, workflow_products, write_config

SCRIPT = REPO / "scripts" / "slurm_localhost.sh"
PROFILE = REPO / "workflow" / "profiles" / "slurm"
# The furthest end products that run end to end; the settings keep them test-sized.
TARGETS = ["results/reid_metrics.csv"]
SETTINGS = {
    "reid_eval": {"methods": ["nn", "riccardi", "attention"], "instances": ["ground_truth"]},
    "matcher": {"train": {"steps": 4, "eval_every": 2}},
}
# No slurmdbd on localhost: job states come from squeue (slurm.conf keeps finished jobs an
# hour); a short first status check keeps a test-sized run from idling between waves.
LOCALHOST_OPTIONS = ["--slurm-status-command", "squeue", "--slurm-init-seconds-before-status-checks", "1"]

# A job as Snakemake prints it (rule header, indented fields), and its submission line.
JOB_BLOCK = re.compile(r"^rule (\w+):\n((?:    .*\n)+)", re.MULTILINE)
SUBMITTED = re.compile(r"^Job (\d+) has been submitted with SLURM jobid (\d+)", re.MULTILINE)


@pytest.fixture(scope="module")
def slurm_cluster():
    """The localhost cluster, started for this module (and stopped after, if it was not running)."""
    if os.geteuid() != 0:
        pytest.skip("a localhost SLURM cluster needs root (it installs and starts slurmctld, slurmd, munged)")
    if shutil.which("apt-get") is None and shutil.which("slurmctld") is None:
        pytest.skip("no slurmctld and no apt-get to install Debian's slurm-wlm and munge")
    with slurm_commands():
        was_running = subprocess.run([SCRIPT, "status"], capture_output=True).returncode == 0
        started = subprocess.run([SCRIPT, "start"], capture_output=True, text=True, timeout=900)
        if started.returncode == 3:
            pytest.skip(started.stderr.strip())
        assert started.returncode == 0, started.stderr
        yield
        if not was_running:
            subprocess.run([SCRIPT, "stop"], check=True, timeout=60)


def minutes(limit: str) -> int:
    """A SLURM time limit ([days-][hours:]minutes:seconds) in whole minutes."""
    days, _, clock = limit.rpartition("-")
    parts = [int(p) for p in clock.split(":")]
    while len(parts) < 3:
        parts.insert(0, 0)
    hours, mins, secs = parts
    return (int(days or 0) * 24 + hours) * 60 + mins + (secs > 0)


def submitted_jobs(output: str) -> dict[str, dict[str, object]]:
    """{SLURM job id: rule, threads, mem_mb, runtime} of every submission in Snakemake's output."""
    requests = {}
    for rule, block in JOB_BLOCK.findall(output):
        jobid = re.search(r"^\s+jobid: (\d+)$", block, re.MULTILINE).group(1)
        resources = dict(
            item.split("=", 1)
            for item in re.search(r"^\s+resources: (.*)$", block, re.MULTILINE).group(1).split(", ")
        )
        threads = re.search(r"^\s+threads: (\d+)$", block, re.MULTILINE)
        requests[jobid] = {
            "rule": rule,
            "threads": int(threads.group(1)) if threads else 1,
            "mem_mb": int(resources["mem_mb"]),
            "runtime": int(resources["runtime"]),
        }
    return {slurm_id: requests[jobid] for jobid, slurm_id in SUBMITTED.findall(output)}


def granted(slurm_ids) -> dict[str, dict[str, object]]:
    """What SLURM recorded for each job: state, memory, CPUs, time limit."""
    table = subprocess.run(
        ["squeue", "--states=all", "--noheader", "--jobs", ",".join(slurm_ids), "--format=%i|%T|%m|%C|%l|%k"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    rows = {}
    for line in table.splitlines():
        slurm_id, state, memory, cpus, limit, comment = line.split("|")
        assert memory.endswith("M"), line
        rows[slurm_id] = {
            "state": state,
            "mem_mb": int(memory[:-1]),
            "threads": int(cpus),
            "runtime": minutes(limit),
            "rule": comment.removeprefix("rule_").split("_wildcards_")[0],
        }
    return rows


def test_profile_plans_the_season(tiny_season, tmp_path):
    # Needs no cluster: the profile's options and the executor's settings are checked at start.
    write_config(tmp_path, tiny_season / "sessions.tsv", **SETTINGS)
    proc = run_snakemake(tmp_path, "--profile", PROFILE, *LOCALHOST_OPTIONS, "--dry-run", *TARGETS)
    assert f"Using profile {PROFILE}" in proc.stdout + proc.stderr
    assert re.search(r"^total\s+[1-9]\d*$", proc.stdout, re.MULTILINE)


@pytest.mark.slow
def test_season_on_slurm_matches_a_local_run(slurm_cluster, tiny_season, tmp_path):
    local, cluster = tmp_path / "local", tmp_path / "slurm"
    for workdir in (local, cluster):
        write_config(workdir, tiny_season / "sessions.tsv", **SETTINGS)
    run_snakemake(local, *TARGETS)
    proc = run_snakemake(
        cluster, "--executor", "slurm", "--profile", PROFILE, *LOCALHOST_OPTIONS, *TARGETS, timeout=1800
    )

    expected = workflow_products(local)
    assert any(name.endswith(".csv") for name in expected) and len(expected) > 10
    got = workflow_products(cluster)
    assert sorted(got) == sorted(expected)
    assert [name for name in expected if got[name] != expected[name]] == []

    asked = submitted_jobs(proc.stdout + proc.stderr)
    planned = int(re.search(r"^total\s+(\d+)$", proc.stdout + proc.stderr, re.MULTILINE).group(1))
    local_jobs = len(re.findall(r"^localrule \w+:$", proc.stdout + proc.stderr, re.MULTILINE))
    assert len(asked) + local_jobs == planned and asked, (
        "every job but the declared local rules goes through sbatch"
    )
    recorded = granted(asked)
    for slurm_id, request in asked.items():
        assert recorded[slurm_id] == {"state": "COMPLETED", **request}, slurm_id
