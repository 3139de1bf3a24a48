"""Long rows: time and peak memory of segmentation, descriptors and matching as the row grows.

    python benchmarks/long_row.py [--lengths 3 6 12] [--workdir /tmp/fruitpipe-long-row] [--threads 2]

For each length the demo preset is written with that ``row_length`` and two weeks (seed 0),
ingested, and its ground-truth fruit tabled. Then, each step as its own ``fruitpipe`` process
the way the workflow starts it (shipped models of ``models/``, the rules' thread counts):
``segment infer`` on week2 (``--threads``), ``reid describe`` of week2's fruit (1 thread) and
``reid match`` of week2 against week1 (1 thread). Prints wall seconds and the peak resident
memory of each process; the peer is the shortest row: time per point (or per fruit) should stay
flat if the steps are linear.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
from seasons import synth_sheet

ROOT = Path(__file__).resolve().parents[1]
FRUITPIPE = str(Path(sys.executable).parent / "fruitpipe")


def timed(*argv: str | Path) -> tuple[float, float]:
    """Wall seconds and peak resident MiB of one ``fruitpipe`` process."""
    start = time.perf_counter()
    proc = subprocess.Popen([FRUITPIPE, *map(str, argv)], stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - start
    error = proc.stderr.read()
    proc.stderr.close()
    if status:
        sys.exit(f"fruitpipe {' '.join(map(str, argv[:2]))} failed:\n{error[-2000:]}")
    return seconds, usage.ru_maxrss / 1024


def prepare(folder: Path, length: float) -> dict[str, Path]:
    """Two weeks of a ``length`` m demo row: points and ground-truth fruit of each."""
    sheet = synth_sheet(
        folder, "--preset", "demo", "--seed", "0", f"--set=row_length={length}", "--set=n_sessions=2"
    )
    paths = {}
    for row in sheet.itertuples():
        points, fruits = folder / f"{row.session}.points.parquet", folder / f"{row.session}.fruits.parquet"
        timed("ingest", row.scan, *(["--labels", row.labels] if row.labels else []), "--out", points)
        timed("segment", "fruits", points, "--out", fruits)
        paths[f"{row.session}.points"], paths[f"{row.session}.fruits"] = points, fruits
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lengths", type=float, nargs="+", default=[3.0, 6.0, 12.0])
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/fruitpipe-long-row"))
    parser.add_argument("--threads", type=int, default=2, help="threads of segment infer (the rule's)")
    args = parser.parse_args()
    models = ROOT / "models"
    print(f"{'row m':>6} {'points':>9} {'fruit':>6}  {'infer s':>8} {'s/100k':>7} {'MiB':>6}  "
          f"{'describe s':>10} {'ms/fruit':>8} {'MiB':>6}  {'match s':>7} {'MiB':>6}")  # fmt: skip
    for length in args.lengths:
        folder = args.workdir / f"{length:g}m"
        paths = prepare(folder, length)
        weeks = sorted({key.split(".")[0] for key in paths})
        previous, current = weeks[0], weeks[-1]
        n_points = pq.read_metadata(paths[f"{current}.points"]).num_rows
        n_fruit = pq.read_metadata(paths[f"{current}.fruits"]).num_rows
        infer = timed(
            "segment", "infer", "--model", models / "segmenter.pt", "--points", paths[f"{current}.points"],
            "--threads", args.threads, "--name", "minkpanoptic",
            "--out-instances", folder / "instances.parquet", "--out-fruits", folder / "predicted.parquet",
        )  # fmt: skip
        descriptors = {}
        for week in (previous, current):
            descriptors[week] = folder / f"{week}.descriptors.parquet"
            describe = timed(
                "reid", "describe", "--points", paths[f"{week}.points"], "--fruits", paths[f"{week}.fruits"],
                "--model", models / "matcher.pt", "--threads", "1", "--out", descriptors[week],
            )  # fmt: skip
        match = timed(
            "reid", "match", "--model", models / "matcher.pt", "--previous", descriptors[previous],
            "--current", descriptors[current], "--threads", "1", "--out", folder / "matches.parquet",
        )  # fmt: skip
        print(
            f"{length:>6g} {n_points:>9,} {n_fruit:>6}  {infer[0]:>8.1f} {infer[0] / n_points * 1e5:>7.2f} "
            f"{infer[1]:>6.0f}  {describe[0]:>10.1f} {describe[0] / max(n_fruit, 1) * 1e3:>8.1f} "
            f"{describe[1]:>6.0f}  {match[0]:>7.1f} {match[1]:>6.0f}",
            flush=True,
        )
    print(f"2 cores, load average {os.getloadavg()[0]:.1f}; each time includes the process start")


if __name__ == "__main__":
    main()
