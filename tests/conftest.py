"""Fixtures shared by the test files: a tiny synthetic season and a way to run the workflow.

- ``tiny_season``: a folder with the ``tiny`` preset's scans, labels and ``sessions.tsv``
  (absolute scan paths), written once per test session by ``fruitpipe synth``.
- ``write_config(workdir, sheet, **sections)``: a working directory's ``config.yaml`` (the
  sheet, the seed, the tiny synth preset, test-sized knobs), which ``run_snakemake`` uses.
- ``run_snakemake(workdir, *args, config={...})``: the Snakemake CLI of this environment
  on the repository's Snakefile, with ``fruitpipe`` on PATH for the jobs.
- ``planned_jobs(workdir, *targets, config={...})``: {rule: count} of a dry run.
- ``workflow_products(workdir)``: what two runs of the workflow must agree on, file by file.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
BIN_DIR = Path(sys.executable).parent  # the environment's bin: snakemake and fruitpipe
TINY_SEED = 0
# Knobs of the later stages sized for tests, in every working directory config the tests write.
# The tiny preset's network is not the shipped one's: every model is trained on the season.
TEST_SIZES = {
    "baselines": {"nn": {"trials": 8}},
    "segment": {"preset": "tiny"},
    "models": {"segmenter": "train", "classical": "train", "matcher": "train", "nn": "train"},
    # The tiny season's fruit are seen by a few points each: every labelled fruit is ground truth
    # (a test's own reid_eval section is merged over this, not instead of it).
    "reid_eval": {"min_points": 0},
}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Run the SLURM tests last.

    They install Debian's SLURM client and stop its controller afterwards. From then on,
    every Snakemake start waits about 9 s: the SLURM executor plugin asks ``scontrol`` for
    the cluster's settings when it is imported, and ``scontrol`` retries the absent controller.
    """
    items.sort(key=lambda item: item.path.name == "test_slurm.py")


# The same wait happens on a machine where an earlier run left SLURM's client installed and
# its controller stopped. Outside the SLURM tests (slurm_commands()), `scontrol` is a stand-in
# on PATH that answers at once that there is no cluster, so the plugin finds no settings.
NO_SLURM_PREFIX = "fruitpipe-tests-no-slurm-"
NO_SLURM_BIN = Path(tempfile.mkdtemp(prefix=NO_SLURM_PREFIX))
(NO_SLURM_BIN / "scontrol").write_text("#!/bin/sh\necho 'scontrol: no cluster in these tests' >&2\nexit 1\n")
(NO_SLURM_BIN / "scontrol").chmod(0o755)
atexit.register(shutil.rmtree, NO_SLURM_BIN, ignore_errors=True)
os.environ["PATH"] = f"{NO_SLURM_BIN}{os.pathsep}{os.environ.get('PATH', '')}"


@contextlib.contextmanager
def slurm_commands():
    """The real SLURM commands on PATH, for the tests that run a cluster.

    Every stand-in goes, not only this process's: under ``pytest -n`` a worker inherits the
    PATH of the controller, which put its own stand-in there first.
    """
    before = os.environ["PATH"]
    os.environ["PATH"] = os.pathsep.join(
        p for p in before.split(os.pathsep) if not Path(p).name.startswith(NO_SLURM_PREFIX)
    )
    try:
        yield
    finally:
        os.environ["PATH"] = before


def fruitpipe_cli(*args: str | os.PathLike, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``fruitpipe ARGS`` as a user would, capturing its output."""
    return subprocess.run(
        [sys.executable, "-m", "fruitpipe.cli", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )


def snakemake_command(workdir: Path) -> list[str]:
    """This environment's Snakemake on the repository's Snakefile, run in ``workdir``."""
    return [str(BIN_DIR / "snakemake"), "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir)]


def run_snakemake(
    workdir: Path,
    *args: str | os.PathLike,
    config: dict[str, object] | None = None,
    check: bool = True,
    timeout: float = 600,
) -> subprocess.CompletedProcess:
    """Snakemake on the repository's Snakefile in ``workdir`` (its config.yaml, if any, on top).

    ``config`` becomes ``--config key=value ...``, placed last because the option takes
    every word after it.
    """
    command = [*snakemake_command(workdir), "--cores", "2", "--show-failed-logs"]
    if (workdir / "config.yaml").exists():
        command.append(f"--configfile={workdir / 'config.yaml'}")
    command += [str(a) for a in args]
    if config:
        command += ["--config", *(f"{key}={value}" for key, value in config.items())]
    env = dict(os.environ, PATH=f"{BIN_DIR}{os.pathsep}{os.environ.get('PATH', '')}")
    # Its own process group, so a timeout stops the jobs too, not only Snakemake.
    with subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True
    ) as running:
        try:
            stdout, stderr = running.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(running.pid, signal.SIGTERM)
            running.communicate()
            raise
    proc = subprocess.CompletedProcess(command, running.returncode, stdout, stderr)
    if check and proc.returncode != 0:
        raise AssertionError(
            f"{' '.join(command)} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
        )
    return proc


def planned_jobs(
    workdir: Path, *args: str | os.PathLike, config: dict[str, object] | None = None
) -> dict[str, int]:
    """The jobs a dry run would start, as {rule: count} ({} when everything is up to date)."""
    output = run_snakemake(workdir, "--dry-run", *args, config=config).stdout
    if "Job stats:" not in output:
        assert "Nothing to be done" in output, output
        return {}
    table = output.split("Job stats:", 1)[1].splitlines()
    jobs = {}
    for line in table[3:]:  # header, rule line, separator
        match = re.fullmatch(r"(\S+)\s+(\d+)", line.strip())
        if not match or match.group(1) == "total":
            break
        jobs[match.group(1)] = int(match.group(2))
    return jobs


def write_config(workdir: Path, sheet: Path, **sections: object) -> Path:
    """A working directory's config.yaml: the sheet, the seed and the tiny synth preset."""
    config = {
        "sessions": str(sheet),
        "seed": TINY_SEED,
        "synth": {"preset": "tiny", "out_dir": "results/tiny", "overrides": {}},
        **TEST_SIZES,
        **sections,
        "reid_eval": {**TEST_SIZES["reid_eval"], **sections.get("reid_eval", {})},
    }
    workdir.mkdir(parents=True, exist_ok=True)
    path = workdir / "config.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def read_sheet(path: Path) -> pd.DataFrame:
    """A sessions sheet as text columns (empty cells stay empty strings)."""
    return pd.read_csv(path, sep="\t", dtype=str, keep_default_na=False)


@pytest.fixture(scope="session")
def tiny_season(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny preset's season: scans, labels and ``sessions.tsv``, made once."""
    out = tmp_path_factory.mktemp("tiny_season")
    proc = fruitpipe_cli(
        "synth",
        "--preset",
        "tiny",
        "--seed",
        str(TINY_SEED),
        "--out-dir",
        out,
        "--sheet",
        out / "sessions.tsv",
    )
    assert proc.returncode == 0, proc.stderr  # the sheet names out_dir/FILE: absolute paths
    return out


# Snakemake's and the steps' own records (timings, dates, the Optuna study's trial times):
# they differ between any two runs, so comparisons of two runs leave them out.
RECORDS = ("results/logs/", "results/benchmarks/", "results/optuna/")
# The folder's guide, tracked in git: in the checkout, not written by any run.
RESULTS_GUIDE = Path("results", "README.md")


def workflow_products(workdir: Path) -> dict[str, object]:
    """Every file the workflow wrote under results/ but the run records (stray temporary files
    included), as bytes; a model as its weights and settings, without its training wall time."""
    files = sorted(p for p in (workdir / "results").rglob("*") if p.is_file())
    return {
        str(p.relative_to(workdir)): comparable(p)
        for p in files
        if not str(p.relative_to(workdir)).startswith(RECORDS) and p.relative_to(workdir) != RESULTS_GUIDE
    }


def comparable(path: Path) -> object:
    """What must be equal between two runs of a file: its bytes, but for a model (a torch
    checkpoint, or its JSON summary), whose recorded training time is a record of the run, and
    an E57 scan, whose file carries a fresh GUID each time it is written."""
    if path.suffix == ".e57":
        return e57_content(path)
    if path.parent.name != "models" or path.suffix not in (".pt", ".json"):
        return path.read_bytes()
    if path.suffix == ".json":
        return plain(json.loads(path.read_text()))
    import torch

    return plain(torch.load(path, map_location="cpu", weights_only=False))


def e57_content(path: Path) -> list[object]:
    """Every scan's fields and pose, as plain values."""
    import pye57

    scans = pye57.E57(str(path))
    content = []
    for index in range(scans.scan_count):
        header = scans.get_header(index)
        raw = scans.read_scan_raw(index)
        content.append(
            (
                {key: raw[key].tobytes() for key in sorted(raw)},
                header.rotation.tobytes(),
                header.translation.tobytes(),
            )
        )
    return content


def plain(value: object) -> object:
    """Nested dicts/lists/tensors as comparable values, every "...seconds" entry (a wall time) left out."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items() if not k.endswith("seconds")}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, "numpy"):  # a tensor
        return str(value.dtype), tuple(value.shape), value.detach().numpy().tobytes()
    return value
