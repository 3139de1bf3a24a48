"""Held-out seasons: the shipped models zero-shot, fine-tuned on the first pair, or trained on it.

    python benchmarks/reid_family.py [--seasons 6] [--sessions 5] [--modes pretrained finetune train]
                                     [--preset demo] [--row-length M] [--workdir results/reid_family]
                                     [--cores 2] [--role test|tune] [--self-train-epochs N]
                                     [--first-season N]
    python benchmarks/reid_family.py --preset tiny --seasons 2 --modes train   # a quick run

Each of the first K ``test`` members of the family of seasons (seeds that pre-training and
tuning never saw; docs/synth.md) is generated at the pretraining's size (config ``pretrain``:
its preset, here with ``--sessions`` weeks; ``--preset tiny``: a 0.4 m row; ``--row-length``: a
longer row, so that more new fruit decide each season's F1n; ``--role tune``: the first K
``tune`` members instead, to look into a change without the held-out seasons; ``--first-season
N``: members N to N + K − 1 of the role instead of the first K;
``--self-train-epochs``: every scan self-trained, config ``segment.self_train``; off by default in
every mode) and the workflow runs on it once per mode of config ``models`` (every stage alike):

- ``pretrained``: no label used for training (the sheet has no train/val role);
- ``finetune``: labels on the first pair only (its train/val sessions), from the shipped models;
- ``train``: the same labels, every model trained from scratch on them.

Every mode is scored on the pairs after the first (the ones no mode learnt from), reference
protocol. Prints per season and pooled: fruit PQ of both segmenters; mF1 of nn, riccardi,
priors, network (the learned logit without its priors, an ablation) and attention on
ground-truth fruit and on each segmenter's fruit (mean over the IoU levels, and pooled per
level); HOTA and IDF1 of each matcher's tracks (tracking.csv, tracks
on ``growth.instances``). Pooled mF1 scores the summed counts; undefined prints as ``-``.
Everything printed is also written to ``WORKDIR/summary.csv``.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

import pandas as pd
import yaml
from seasons import synth_sheet

from fruitpipe.metrics.reid import COUNT_COLUMNS, reported_scores
from fruitpipe.synth import role_seeds

ROOT = Path(__file__).resolve().parents[1]
BIN_DIR = Path(sys.executable).parent
METHODS = ["nn", "riccardi", "priors", "network", "attention"]
INSTANCES = ["ground_truth", "minkpanoptic", "classical"]
SEGMENTERS = ["minkpanoptic", "classical"]
TARGETS = ["results/segmentation_metrics.csv", "results/reid_metrics.csv", "results/metrics/tracking.csv"]


def write_season(
    seed: int, preset: str, sessions: int, folder: Path, row_length: float | None = None, role: str = "test"
) -> pd.DataFrame:
    """Generate member ``seed`` of ``role`` at the pretraining's size (or tiny, or ``row_length``
    metres long) and return its sheet."""
    pretrain = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())["pretrain"]
    overrides = {"n_sessions": sessions}
    if preset == "demo":
        preset, overrides = pretrain["preset"], {**pretrain["overrides"], **overrides}
    if row_length is not None:
        overrides["row_length"] = row_length
    return synth_sheet(
        folder, "--family-member", str(seed), "--family-role", role, "--preset", preset,
        *(f"--set={k}={v}" for k, v in overrides.items()),
    )  # fmt: skip


def run_mode(sheet: pd.DataFrame, mode: str, workdir: Path, cores: int, self_train_epochs: int = 0) -> None:
    """The workflow on the season with config ``models`` = ``mode`` for every stage (the default
    segment preset, the shipped network's), each scan self-trained for ``self_train_epochs``
    epochs (config ``segment.self_train``; 0: off in every mode, as the tables were measured)."""
    workdir.mkdir(parents=True, exist_ok=True)
    roles = ["test"] * len(sheet) if mode == "pretrained" else ["train", "val"] + ["test"] * (len(sheet) - 2)
    sheet.assign(role=roles).to_csv(workdir / "sessions.tsv", sep="\t", index=False)
    config = {
        "sessions": "sessions.tsv",
        "models": dict.fromkeys(["segmenter", "classical", "matcher", "nn"], mode),
        "reid_eval": {"methods": METHODS, "instances": INSTANCES},
    }
    on = {"self_train": True, "self_train_epochs": self_train_epochs}
    config["segment"] = on if self_train_epochs else {"self_train": False}
    (workdir / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    env = dict(os.environ, PATH=f"{BIN_DIR}{os.pathsep}{os.environ.get('PATH', '')}")
    subprocess.run(
        [str(BIN_DIR / "snakemake"), "--snakefile", str(ROOT / "Snakefile"), "--directory", str(workdir),
         "--configfile", str(workdir / "config.yaml"), "--cores", str(cores), *TARGETS, "--quiet", "rules"],
        check=True,
        env=env,
    )  # fmt: skip


def season_rows(workdir: Path, scored: list[str], **tags: object) -> dict[str, pd.DataFrame]:
    """The scored sessions' segmentation, re-identification and track rows, tagged."""
    seg = pd.read_csv(workdir / TARGETS[0], dtype={"session": str})
    seg = seg[(seg["class"] == "fruit") & seg.session.isin(scored)]
    reid = pd.read_csv(workdir / TARGETS[1], dtype={"level": str, "session": str})
    reid = reid[(reid.protocol == "reference") & reid.session.isin(scored)]
    tracks = pd.read_csv(workdir / TARGETS[2])
    tracks.columns = [c.lower() for c in tracks.columns]
    return {
        "seg": seg.assign(**tags),
        "reid": reid.assign(**tags),
        "tracks": tracks[["method", "hota", "idf1"]].assign(**tags),
    }


def pooled_mf1(rows: pd.DataFrame) -> float:
    """mF1 (%) of the summed counts, NaN when undefined (no pair, or no new fruit)."""
    if rows.empty:
        return math.nan
    return reported_scores({c: float(rows[c].sum()) for c in COUNT_COLUMNS})["mF1"]


def level_mean_mf1(rows: pd.DataFrame) -> float:
    """Ground truth: the pooled mF1; a segmenter: the mean over its IoU levels of the pooled mF1."""
    values = [pooled_mf1(part) for level, part in rows.groupby("level") if level != "avg"]
    return math.fsum(values) / len(values) if values and not any(map(math.isnan, values)) else math.nan


def summary(seg: pd.DataFrame, reid: pd.DataFrame, tracks: pd.DataFrame) -> pd.DataFrame:
    """One row per (mode, season or pooled): PQ per segmenter, mF1 per (instances, method), tracks."""
    rows = []
    for (mode, season), part in [
        *reid.groupby(["mode", "season"], sort=False),
        *(((mode, "pooled"), group) for mode, group in reid.groupby("mode", sort=False)),
    ]:
        pick = (seg["mode"] == mode) & ((seg["season"] == season) | (season == "pooled"))
        row = {"mode": mode, "season": season}
        for name in SEGMENTERS:
            fruit = seg[pick & (seg.method == name)]
            row[f"PQ {name}"] = float(fruit.PQ.mean()) if len(fruit) else math.nan
        for instances in INSTANCES:
            for method in METHODS:
                one = part[(part.instances == instances) & (part.method == method)]
                row[f"{instances} {method}"] = level_mean_mf1(one)
        # The truly new fruit of the scored pairs decide F1n: with a handful, one call moves it far.
        truth = part[(part.instances == "ground_truth") & (part.method == METHODS[0])]
        row["new fruit"] = int((truth.TN + truth.FM).sum())
        row["fruit"] = int(truth[COUNT_COLUMNS].sum(axis=1).sum())
        pick = (tracks["mode"] == mode) & ((tracks["season"] == season) | (season == "pooled"))
        for method in METHODS:
            one = tracks[pick & (tracks.method == method)]
            row[f"HOTA {method}"] = float(one.hota.mean()) if len(one) else math.nan
            row[f"IDF1 {method}"] = float(one.idf1.mean()) if len(one) else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def per_level(reid: pd.DataFrame) -> pd.DataFrame:
    """Pooled mF1 per (mode, instances, level) and method."""
    rows = []
    for (mode, instances, level), part in reid.groupby(["mode", "instances", "level"], sort=False):
        rows.append({"mode": mode, "instances": instances, "level": level,
                     **{m: pooled_mf1(part[part.method == m]) for m in METHODS}})  # fmt: skip
    return pd.DataFrame(rows)


def print_table(title: str, table: pd.DataFrame) -> None:
    print(f"\n{title}")
    print(table.to_string(index=False, na_rep="-", float_format=lambda v: f"{v:.1f}"))


def score_seasons(seasons: Iterable[tuple[str, Path, pd.DataFrame]], modes: list[str], cores: int,
                  workdir: Path, self_train_epochs: int = 0) -> None:  # fmt: skip
    """Run every mode on each (name, folder, sheet) of ``seasons``, score the sessions after the
    first pair (the ones no mode learnt from) and report them all."""
    parts: dict[str, list[pd.DataFrame]] = {"seg": [], "reid": [], "tracks": []}
    for name, folder, sheet in seasons:
        scored = list(sheet.session[2:])
        for mode in modes:
            run_mode(sheet, mode, folder / mode, cores, self_train_epochs)
            for key, rows in season_rows(folder / mode, scored, mode=mode, season=name).items():
                parts[key].append(rows)
    report(parts, workdir)


def report(parts: dict[str, list[pd.DataFrame]], workdir: Path) -> None:
    """Write ``summary.csv`` and ``levels.csv`` into ``workdir`` and print their tables."""
    seg, reid, tracks = (pd.concat(parts[k], ignore_index=True) for k in ("seg", "reid", "tracks"))
    table = summary(seg, reid, tracks)
    table.to_csv(workdir / "summary.csv", index=False)
    per_level(reid).to_csv(workdir / "levels.csv", index=False)
    print_table(
        "fruit PQ (%), scored sessions; ground-truth fruit and new fruit of the scored pairs",
        table[["mode", "season", *(f"PQ {s}" for s in SEGMENTERS), "fruit", "new fruit"]],
    )
    for instances in INSTANCES:
        what = "ground-truth fruit" if instances == "ground_truth" else f"{instances} fruit, mean over levels"
        columns = [f"{instances} {m}" for m in METHODS]
        print_table(f"mF1 (%), {what}", table[["mode", "season", *columns]].rename(
            columns=dict(zip(columns, METHODS))))  # fmt: skip
    print_table("mF1 (%) pooled over the seasons, per IoU level", per_level(reid))
    columns = [f"{score} {m}" for m in METHODS for score in ("HOTA", "IDF1")]
    print_table("HOTA / IDF1 (%) of each matcher's tracks", table[["mode", "season", *columns]])


def self_train_epochs(text: str) -> int:
    """``--self-train-epochs``' value: refused here, not by the first workflow run, when negative."""
    epochs = int(text)
    if epochs < 0:
        raise argparse.ArgumentTypeError(f"must be 0 (off) or more, got {epochs}")
    return epochs


def add_self_training(parser: argparse.ArgumentParser) -> None:
    """``--self-train-epochs``: each scan self-trained in the workflow (docs/segmentation.md)."""
    parser.add_argument("--self-train-epochs", type=self_train_epochs, default=0,
                        help="each scan self-trained for N epochs in every run (default 0: off;"
                             " config segment.self_train)")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seasons", type=int, default=6, help="held-out test members (default 6)")
    parser.add_argument("--first-season", type=int, default=0,
                        help="skip the first N members of the role (default 0)")  # fmt: skip
    parser.add_argument("--sessions", type=int, default=5, help="weeks per season (at least 3)")
    parser.add_argument("--modes", nargs="+", choices=("pretrained", "finetune", "train"),
                        default=["pretrained", "finetune", "train"])  # fmt: skip
    parser.add_argument("--preset", choices=("demo", "tiny"), default="demo")
    parser.add_argument("--row-length", type=float, help="row length in metres (default: the "
                        "pretraining's row; tiny's with --preset tiny)")  # fmt: skip
    parser.add_argument("--workdir", type=Path, default=ROOT / "results" / "reid_family")
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--role", choices=("test", "tune"), default="test",
                        help="held-out test members, or tune members to look into a change")  # fmt: skip
    add_self_training(parser)
    args = parser.parse_args()
    if args.sessions < 3:
        parser.error("--sessions: at least 3 (a labelled pair and one scored pair)")
    if args.first_season < 0 or args.seasons < 1:
        parser.error("--first-season must be 0 or more and --seasons at least 1")

    def seasons() -> Iterator[tuple[str, Path, pd.DataFrame]]:
        for seed in role_seeds(args.role, args.first_season + args.seasons)[args.first_season :]:
            folder = args.workdir / f"{args.preset}-{seed}"
            season = folder / "season"
            yield (
                str(seed),
                folder,
                write_season(seed, args.preset, args.sessions, season, args.row_length, args.role),
            )

    score_seasons(seasons(), args.modes, args.cores, args.workdir, args.self_train_epochs)


if __name__ == "__main__":
    main()
