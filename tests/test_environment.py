"""The environment's own ``snakemake`` runs the workflow without the environment on PATH:
the Snakefile puts the bin folder of its interpreter (where pip installed ``fruitpipe``)
first on PATH for the jobs."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from conftest import read_sheet, snakemake_command, write_config

SYSTEM_PATH = os.pathsep.join(p for p in ("/usr/local/bin", "/usr/bin", "/bin") if Path(p).is_dir())


def snakemake_without_environment(workdir: Path, *args: str) -> subprocess.CompletedProcess:
    """``BIN_DIR/snakemake`` as a user who did not activate the environment runs it."""
    assert not any(Path(p, "fruitpipe").exists() for p in SYSTEM_PATH.split(os.pathsep))
    command = [*snakemake_command(workdir), "--cores", "1", f"--configfile={workdir / 'config.yaml'}"]
    command += ["--show-failed-logs", *args]
    env = {key: value for key, value in os.environ.items() if key != "VIRTUAL_ENV"}
    env["PATH"] = SYSTEM_PATH
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=600, check=False)


def test_the_environments_snakemake_runs_jobs_without_the_environment_on_path(tmp_path, tiny_season):
    write_config(tmp_path, tiny_season / "sessions.tsv")
    session = read_sheet(tiny_season / "sessions.tsv")["session"][0]
    target = f"results/ingested/{session}.parquet"
    dry = snakemake_without_environment(tmp_path, "--dry-run", target)
    assert dry.returncode == 0, dry.stderr[-3000:]
    real = snakemake_without_environment(tmp_path, target)
    assert real.returncode == 0, real.stdout[-2000:] + real.stderr[-3000:]
    assert (tmp_path / target).is_file()
