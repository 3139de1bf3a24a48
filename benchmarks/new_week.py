"""Adding a week: wall time of the run that follows one more row in the sheet, against the
run of the season before it.

    python benchmarks/new_week.py [--workdir /tmp/fruitpipe-new-week] [--weeks 5] [--target all]

The demo preset is written with one more week than the season holds (``fruitpipe synth
--set n_sessions=WEEKS``, seed 0) into ``WORKDIR/scans``, outside the workflow's outputs, as a
user's scans would be. The workflow runs on the sheet of the first ``WEEKS - 1`` weeks
(labels on the first two, fine-tuning the shipped models), then on the sheet with the last
week added. Prints the wall time and the jobs of both runs, by rule, and the time of a third
run with nothing left to do (Snakemake's own start: on a machine with SLURM's client but no
reachable controller, the SLURM executor plugin's ``scontrol`` call adds about 9 s to every
start); the peer is the first run (the whole season). ``--target`` is ``all`` (rule all:
tables, clouds, report figures) or any workflow target, e.g. ``results/reid_metrics.csv``.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
from seasons import synth_sheet

ROOT = Path(__file__).resolve().parents[1]
BIN_DIR = Path(sys.executable).parent


def write_scans(folder: Path, weeks: int) -> pd.DataFrame:
    """The demo preset's season of ``weeks`` weeks, and its sheet with roles train, val, test..."""
    sheet = synth_sheet(folder, "--preset", "demo", "--seed", "0", f"--set=n_sessions={weeks}")
    return sheet.assign(role=["train", "val"] + ["test"] * (len(sheet) - 2))


def run_workflow(workdir: Path, sheet: Path, target: str) -> tuple[float, collections.Counter]:
    """Wall seconds of one Snakemake run and the jobs it ran, by rule."""
    env = dict(os.environ, PATH=f"{BIN_DIR}{os.pathsep}{os.environ.get('PATH', '')}")
    command = [
        str(BIN_DIR / "snakemake"), "--snakefile", str(ROOT / "Snakefile"), "--directory", str(workdir),
        "--cores", "2", *([] if target == "all" else [target]), "--config", f"sessions={sheet}",
    ]  # fmt: skip
    start = time.perf_counter()
    proc = subprocess.run(command, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if proc.returncode:
        sys.exit(f"snakemake failed on {sheet}:\n{proc.stderr[-3000:]}")
    rules = re.findall(r"^(?:local)?rule (\w+):$", proc.stderr, flags=re.MULTILINE)
    return seconds, collections.Counter(rules)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/fruitpipe-new-week"))
    parser.add_argument("--weeks", type=int, default=5, help="weeks after the new one is added")
    parser.add_argument("--target", default="all")
    args = parser.parse_args()
    if args.weeks < 4:
        sys.exit("--weeks must be at least 4: two labelled weeks, a scored pair, and the new week")
    workdir = args.workdir.resolve()
    if workdir.exists() and any(workdir.iterdir()):
        sys.exit(f"{workdir}: not empty; pass an empty or new --workdir")
    sheet = write_scans(workdir / "scans", args.weeks)
    before, after = workdir / "season.tsv", workdir / "season_plus_one.tsv"
    sheet.iloc[:-1].to_csv(before, sep="\t", index=False)
    sheet.to_csv(after, sep="\t", index=False)

    rows = []
    for label, path in ((f"season of {args.weeks - 1} weeks", before), ("the added week", after)):
        seconds, jobs = run_workflow(workdir, path, args.target)
        rows.append((label, seconds, jobs))
        print(f"{label}: {seconds:.1f} s wall, {sum(jobs.values())} jobs", flush=True)
        print("  " + ", ".join(f"{rule} {n}" for rule, n in sorted(jobs.items())))
    start_s, _ = run_workflow(workdir, after, args.target)
    print(f"Snakemake's start and up-to-date check alone (nothing to run): {start_s:.1f} s")
    (_, season_s, _), (_, week_s, _) = rows
    print(
        f"target {args.target}, 2 cores, load average {os.getloadavg()[0]:.1f}: the added week took "
        f"{week_s:.1f} s, {week_s / season_s:.2f}x the season's {season_s:.1f} s"
    )


if __name__ == "__main__":
    main()
