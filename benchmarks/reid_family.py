"""Re-identification on held-out seasons: does a matcher trained on one pair generalise?

    python benchmarks/reid_family.py [--seasons 6] [--preset demo] [--workdir results/reid_family]
    python benchmarks/reid_family.py --preset tiny --seasons 2          # a quick run

For each of the first K ``test`` members of the family of seasons (docs/synth.md) the season
is generated and the whole workflow runs in a folder of its own, with labels used only on
the first pair (its train/val sessions: nearest-neighbour threshold, matcher training)
and every later pair scored on ground-truth fruit. Prints per season and pooled over the
seasons the mF1 (reference protocol) of nn, riccardi, priors and attention, and the HOTA and
IDF1 of each matcher's tracks (results/metrics/tracking.csv). Pooled mF1 scores the summed
counts of all seasons; an undefined score (no new fruit, say) prints as ``-``.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import yaml

from fruitpipe.metrics.reid import COUNT_COLUMNS, reported_scores
from fruitpipe.synth import role_seeds

ROOT = Path(__file__).resolve().parents[1]
METHODS = ["nn", "riccardi", "priors", "attention"]
TARGETS = ["results/reid_metrics.csv", "results/metrics/tracking.csv"]


def season_config(seed: int, preset: str, run_seed: int, centre: str) -> dict:
    """The workflow config of one held-out member: ground-truth fruit, every model trained here."""
    return {
        "matcher": {"network": {"summary_centre": centre}},
        "sessions": "sessions.tsv",
        "seed": run_seed,
        "synth": {"preset": preset, "out_dir": "season", "family_member": seed, "family_role": "test"},
        "reid_eval": {"methods": METHODS, "instances": ["ground_truth"]},
        "growth": {"instances": "ground_truth"},
        "models": {"segmenter": "train", "classical": "train", "matcher": "train", "nn": "train"},
    }


def run_season(seed: int, preset: str, workdir: Path, cores: int, run_seed: int, centre: str) -> Path:
    """Generate member ``seed`` and run the workflow's re-id and tracking targets in ``workdir``."""
    workdir.mkdir(parents=True, exist_ok=True)
    bin_dir = Path(sys.executable).parent
    subprocess.run(
        [
            str(bin_dir / "fruitpipe"),
            "synth",
            "--family-member",
            str(seed),
            "--family-role",
            "test",
            "--preset",
            preset,
            "--out-dir",
            "season",
            "--sheet",
            "sessions.tsv",
        ],
        cwd=workdir,
        check=True,
    )
    (workdir / "config.yaml").write_text(
        yaml.safe_dump(season_config(seed, preset, run_seed, centre), sort_keys=False)
    )
    snakemake = [
        str(bin_dir / "snakemake"),
        "--snakefile",
        str(ROOT / "Snakefile"),
        "--directory",
        str(workdir),
    ]
    config = f"--configfile={workdir / 'config.yaml'}"
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}")
    subprocess.run([*snakemake, "--cores", str(cores), config, *TARGETS], check=True, env=env)
    return workdir


def reid_rows(workdir: Path, season: str) -> pd.DataFrame:
    """Per-pair reference-protocol rows on ground-truth fruit, tagged with the season."""
    table = pd.read_csv(workdir / TARGETS[0], dtype={"level": str, "session": str})
    keep = (table["level"] == "GT") & (table["protocol"] == "reference") & (table["session"] != "all")
    return table[keep].assign(season=season)


def tracking_rows(workdir: Path, season: str) -> pd.DataFrame:
    """HOTA and IDF1 per matcher."""
    table = pd.read_csv(workdir / TARGETS[1])
    table.columns = [c.lower() for c in table.columns]
    return table[["method", "hota", "idf1"]].assign(season=season)


def pooled_mf1(rows: pd.DataFrame) -> float:
    """mF1 (%) of the summed counts, NaN when undefined."""
    return reported_scores({c: float(rows[c].sum()) for c in COUNT_COLUMNS})["mF1"]


def _cell(value: float) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:6.1f}"


def print_tables(reid: pd.DataFrame, tracks: pd.DataFrame) -> None:
    seasons = list(dict.fromkeys(reid["season"]))
    print("mF1 (%), ground-truth fruit, reference protocol, pairs after the labelled one pooled per season")
    print(f"{'season':>10} " + " ".join(f"{m:>10}" for m in METHODS))
    for season in [*seasons, "pooled"]:
        part = reid if season == "pooled" else reid[reid["season"] == season]
        values = [pooled_mf1(part[part["method"] == m]) for m in METHODS]
        print(f"{season:>10} " + " ".join(f"{_cell(v):>10}" for v in values))
    print("\nHOTA / IDF1 (%) of each matcher's tracks (ground-truth fruit)")
    print(f"{'season':>10} " + " ".join(f"{m:>14}" for m in METHODS))
    for season in [*seasons, "mean"]:
        part = tracks if season == "mean" else tracks[tracks["season"] == season]
        cells = []
        for m in METHODS:
            one = part[part["method"] == m]
            hota, idf1 = (float(one[c].mean()) if len(one) else math.nan for c in ("hota", "idf1"))
            cells.append(f"{_cell(hota).strip()}/{_cell(idf1).strip()}")
        print(f"{season:>10} " + " ".join(f"{c:>14}" for c in cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seasons", type=int, default=6, help="held-out test members (default 6)")
    parser.add_argument("--preset", choices=("demo", "tiny"), default="demo")
    parser.add_argument("--workdir", type=Path, default=Path("results/reid_family"))
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="the workflow's top-level seed (training)")
    parser.add_argument(
        "--summary-centre",
        choices=("pair", "training"),
        default="pair",
        help="config matcher.network.summary_centre (training: the labelled pair's mu, to compare)",
    )
    args = parser.parse_args()
    reid, tracks = [], []
    for seed in role_seeds("test", args.seasons):
        folder = args.workdir / f"{args.preset}-{seed}-{args.summary_centre}"
        workdir = run_season(seed, args.preset, folder, args.cores, args.seed, args.summary_centre)
        reid.append(reid_rows(workdir, str(seed)))
        tracks.append(tracking_rows(workdir, str(seed)))
    print_tables(pd.concat(reid, ignore_index=True), pd.concat(tracks, ignore_index=True))


if __name__ == "__main__":
    main()
