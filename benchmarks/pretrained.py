"""The shipped models on held-out generated seasons: zero-shot, fine-tuned, trained from scratch.

    python benchmarks/pretrained.py [--seasons 4] [--sessions 4] [--modes pretrained finetune train]
                                    [--workdir results/bench_pretrained] [--cores 2]

Each of the first K ``test`` members of the family of seasons (seeds the shipped models never
saw; docs/synth.md) is generated at the pretraining's size (config ``pretrain``: preset and
overrides, here with ``--sessions`` weeks) and the workflow runs on it once per mode of config
``models``: ``pretrained`` (no label used for training: the first pair is scored as well),
``finetune`` and ``train`` (labels on the first pair, its train/val sessions; the later pairs are
scored). Prints, per season and pooled over the seasons, the learned segmenter's fruit PQ (mean
over the scored sessions) and the re-identification mF1 (reference protocol, ground-truth fruit,
session ``all``) of nn and attention, over the pairs every mode scores (after the first).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pandas as pd
import yaml

from fruitpipe.synth import role_seeds

ROOT = Path(__file__).resolve().parents[1]
METHODS = ["nn", "attention"]
TARGETS = ["results/segmentation_metrics.csv", "results/reid_metrics.csv"]


def write_season(seed: int, sessions: int, pretrain: dict, folder: Path) -> pd.DataFrame:
    """Generate member ``seed`` as the pretraining does and return its sheet."""
    folder.mkdir(parents=True, exist_ok=True)
    overrides = [
        f"--set={key}={value}" for key, value in {**pretrain["overrides"], "n_sessions": sessions}.items()
    ]
    subprocess.run(
        [str(Path(sys.executable).parent / "fruitpipe"), "synth", "--family-member", str(seed),
         "--family-role", "test", "--preset", pretrain["preset"], *overrides,
         "--out-dir", str(folder), "--sheet", str(folder / "sessions.tsv")],
        check=True,
    )  # fmt: skip
    return pd.read_csv(folder / "sessions.tsv", sep="\t", dtype=str, keep_default_na=False)


def run_mode(sheet: pd.DataFrame, mode: str, workdir: Path, cores: int) -> None:
    """The workflow on the season with config ``models`` = ``mode`` for every stage."""
    workdir.mkdir(parents=True, exist_ok=True)
    roles = ["test"] * len(sheet) if mode == "pretrained" else ["train", "val"] + ["test"] * (len(sheet) - 2)
    sheet.assign(role=roles).to_csv(workdir / "sessions.tsv", sep="\t", index=False)
    config = {
        "sessions": "sessions.tsv",
        "models": dict.fromkeys(["segmenter", "classical", "matcher", "nn"], mode),
        "reid_eval": {"methods": METHODS, "instances": ["ground_truth"]},
    }
    (workdir / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    subprocess.run(
        [str(Path(sys.executable).parent / "snakemake"), "--snakefile", str(ROOT / "Snakefile"),
         "--directory", str(workdir), "--configfile", str(workdir / "config.yaml"),
         "--cores", str(cores), "--quiet", "rules", *TARGETS],
        check=True,
    )  # fmt: skip


def scores(workdir: Path, scored: list[str]) -> dict[str, float]:
    """Fruit PQ (mean over ``scored``) and mF1 per method from the counts pooled over the pairs
    ending in ``scored``."""
    seg = pd.read_csv(workdir / "results" / "segmentation_metrics.csv")
    fruit = seg[(seg.method == "minkpanoptic") & (seg["class"] == "fruit") & seg.session.isin(scored)]
    reid = pd.read_csv(workdir / "results" / "reid_metrics.csv")
    reid = reid[(reid.protocol == "reference") & (reid.level == "GT") & reid.session.isin(scored)]
    counts = reid.groupby("method")[["CM", "MM", "FM", "TN", "FN"]].sum()
    out = {"PQ": float(fruit.PQ.mean())}
    for method, row in counts.iterrows():
        f1p = 2 * row.CM / max(2 * row.CM + row.MM + row.FM + row.FN, 1)
        f1n = 2 * row.TN / max(2 * row.TN + row.FM + row.FN, 1)
        out[method] = 50 * (f1p + f1n)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seasons", type=int, default=4)
    ap.add_argument("--sessions", type=int, default=4, help="weeks per season (at least 4)")
    ap.add_argument("--modes", nargs="+", default=["pretrained", "finetune", "train"])
    ap.add_argument("--workdir", type=Path, default=ROOT / "results" / "bench_pretrained")
    ap.add_argument("--cores", type=int, default=2)
    args = ap.parse_args()
    pretrain = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())["pretrain"]
    rows = []
    for seed in role_seeds("test", args.seasons):
        sheet = write_season(seed, args.sessions, pretrain, args.workdir / str(seed) / "season")
        sheet["scan"] = [str(Path(p).resolve()) for p in sheet.scan]
        sheet["labels"] = [p if p in ("", "embedded") else str(Path(p).resolve()) for p in sheet.labels]
        scored = list(sheet.session[2:])  # what every mode scores: the sessions after the first pair
        for mode in args.modes:
            workdir = args.workdir / str(seed) / mode
            run_mode(sheet, mode, workdir, args.cores)
            rows.append({"season": seed, "mode": mode, **scores(workdir, scored)})
    table = pd.DataFrame(rows)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.1f}"))
    print("\nmean over seasons:")
    print(
        table.groupby("mode", sort=False).mean(numeric_only=True).drop(columns="season").round(1).to_string()
    )


if __name__ == "__main__":
    main()
