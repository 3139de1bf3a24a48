"""``fruitpipe reid tune-nn``: tune the nearest-neighbour threshold with Optuna on training pairs.

Writes the chosen threshold as JSON for ``fruitpipe reid baseline --method nn
--threshold-file``; the search range and trial count come as ``--settings`` (``baselines.nn``).
"""

from __future__ import annotations

import argparse

from fruitpipe.settings import add_settings_argument

NAME = "tune-nn"
HELP = "tune the nearest-neighbour threshold with Optuna on training pairs"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--previous", nargs="+", required=True, help="previous fruit table of each training pair"
    )
    parser.add_argument(
        "--current", nargs="+", required=True, help="current fruit table of each training pair"
    )
    parser.add_argument(
        "--storage", required=True, help="SQLite file holding the Optuna study (reused by re-runs)"
    )
    add_settings_argument(parser, "baselines.nn")
    parser.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    parser.add_argument("--out", required=True, help="JSON file with the chosen threshold")
    parser.add_argument("--init", help="threshold file to try first (fine-tuning a shipped threshold)")


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from fruitpipe.baselines.tune import read_threshold, tune_threshold
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.log import timed
    from fruitpipe.settings import read_settings

    nn = read_settings(args.settings, "reid tune-nn")["baselines"]["nn"]
    if len(args.previous) != len(args.current):
        raise FruitpipeError(
            f"--previous lists {len(args.previous)} tables but --current lists "
            f"{len(args.current)}; give one of each per training pair"
        )
    pairs = [(read_fruits(p), read_fruits(c)) for p, c in zip(args.previous, args.current)]
    with timed(f"tuning the nearest-neighbour threshold on {len(pairs)} training pair(s)"):
        try:
            result = tune_threshold(
                pairs,
                Path(args.storage),
                low=nn["low"],
                high=nn["high"],
                n_trials=nn["trials"],
                seed=args.seed,
                start=read_threshold(Path(args.init)) if args.init else None,
            )
        except ValueError as exc:
            raise FruitpipeError(str(exc)) from exc
    record = {
        "threshold": result.threshold,
        "mF1": result.mF1,
        "trials": result.n_trials,
        "study": result.study_name,
        "storage": str(args.storage),
        "pairs": [{"previous": p, "current": c} for p, c in zip(args.previous, args.current)],
    }
    with atomic_path(args.out) as tmp:
        tmp.write_text(json.dumps(record, indent=2) + "\n")
    return 0
