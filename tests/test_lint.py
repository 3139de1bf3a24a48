"""``ruff`` (lint and format, pyproject.toml) is clean on the whole tree, and ``snakemake --lint``
is clean on the demo workflow but for one lint.

That lint asks every rule for a conda environment or a container. fruitpipe is installed
with pip from environment.lock into one virtual environment that every rule shares, so
there is no per-rule environment to name: the lint cannot be satisfied and is filtered,
exactly that one title and nothing else.
"""

from __future__ import annotations

import re
import subprocess
import sys

from conftest import REPO, run_snakemake

UNSATISFIABLE = "Specify a conda environment or container for each rule."


def lints(output: str) -> list[tuple[str, str]]:
    """(what, title) for every lint in Snakemake's text report."""
    found, subject = [], None
    for line in output.splitlines():
        header = re.match(r"Lints for (.+):$", line)
        if header:
            subject = header.group(1)
        item = re.match(r"    \* (.+?):?$", line)
        if item and subject:
            found.append((subject, item.group(1)))
    return found


def test_lint_is_clean_but_for_the_software_environment_lint(tmp_path):
    # The demo sheet names scans under the synth out_dir, so the synth rule is linted too.
    proc = run_snakemake(tmp_path, "--lint", config={"sessions": REPO / "config/sessions.tsv"}, check=False)
    found = lints(proc.stdout + proc.stderr)
    linted_rules = {
        re.match(r"rule (\S+)", what).group(1)
        for what, title in found
        if title == UNSATISFIABLE and what.startswith("rule ")
    }
    assert {"synth", "ingest"} <= linted_rules, proc.stderr[-3000:]
    assert [(what, title) for what, title in found if title != UNSATISFIABLE] == []


def _ruff(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ruff", *args], cwd=REPO, capture_output=True, text=True, check=False
    )


def test_ruff_lint_is_clean():
    proc = _ruff("check", "--no-cache", ".")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-1000:]


def test_ruff_format_is_clean():
    proc = _ruff("format", "--check", "--no-cache", ".")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-1000:]
