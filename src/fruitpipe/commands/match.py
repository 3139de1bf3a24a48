"""``fruitpipe match``: link the fruit of a session to the previous session's with a baseline.

``fruitpipe match --method nn|riccardi --previous PREV --current CUR --out MATCHES``
writes the matches table; ``fruitpipe match tune-nn`` tunes the nearest-neighbour
threshold with Optuna on the training pair(s) and writes it as JSON for ``--threshold-file``.
Knobs come as ``--settings`` (config layout: ``baselines.riccardi``, ``baselines.nn``).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from fruitpipe.settings import add_settings_argument

if TYPE_CHECKING:
    from fruitpipe.baselines.riccardi import RiccardiParams

NAME = "match"
HELP = "match current fruit to previous fruit (baselines nn, riccardi); 'match tune-nn' tunes nn"
METHODS = ("nn", "riccardi")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--method", choices=METHODS, help="matching baseline")
    parser.add_argument("--previous", help="previous session's fruit table (ground truth)")
    parser.add_argument("--current", help="current session's fruit table (ground truth or predicted)")
    parser.add_argument("--out", help="matches table to write")
    nn = parser.add_argument_group("nearest neighbour (one of)")
    nn.add_argument("--threshold-file", help="JSON written by 'fruitpipe match tune-nn'")
    nn.add_argument("--threshold", type=float, help="epsilon in metres")
    add_settings_argument(parser.add_argument_group("riccardi"), "baselines.riccardi")
    sub = parser.add_subparsers(dest="action", metavar="ACTION")
    tune = sub.add_parser(
        "tune-nn", help="tune the nearest-neighbour threshold with Optuna on training pairs"
    )
    tune.add_argument(
        "--previous", nargs="+", required=True, help="previous fruit table of each training pair"
    )
    tune.add_argument("--current", nargs="+", required=True, help="current fruit table of each training pair")
    tune.add_argument(
        "--storage", required=True, help="SQLite file holding the Optuna study (reused by re-runs)"
    )
    add_settings_argument(tune, "baselines.nn")
    tune.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    tune.add_argument("--out", required=True, help="JSON file with the chosen threshold")


def run(args: argparse.Namespace) -> int:
    if args.action == "tune-nn":
        return _tune(args)
    return _match(args)


def _match(args: argparse.Namespace) -> int:
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.io.matches import write_matches
    from fruitpipe.log import log, timed

    missing = [
        flag
        for flag, value in (
            ("--method", args.method),
            ("--previous", args.previous),
            ("--current", args.current),
            ("--out", args.out),
        )
        if value is None
    ]
    if missing:
        raise FruitpipeError(f"missing {', '.join(missing)}")
    previous = read_fruits(args.previous)
    current = read_fruits(args.current)
    with timed(f"{args.method} matching of {len(current)} to {len(previous)} fruit"):
        if args.method == "nn":
            from fruitpipe.baselines.nearest import match_nearest

            threshold = _threshold(args)
            log.info("nearest-neighbour threshold %.4f m", threshold)
            matches = match_nearest(previous, current, threshold)
            meta = {"method": "nn", "threshold": threshold}
        else:
            from fruitpipe.baselines.riccardi import match_riccardi

            params = _riccardi_params(args)
            log.info("riccardi parameters %s", params.as_dict())
            matches = match_riccardi(previous, current, params)
            meta = {"method": "riccardi", **params.as_dict()}
    write_matches(args.out, matches, {**meta, "previous": args.previous, "current": args.current})
    log.info(
        "%d of %d fruit matched, written to %s",
        int(matches["previous_fruit_id"].notna().sum()),
        len(matches),
        args.out,
    )
    return 0


def _threshold(args: argparse.Namespace) -> float:
    from pathlib import Path

    from fruitpipe.baselines.tune import read_threshold
    from fruitpipe.errors import FruitpipeError

    if (args.threshold is None) == (args.threshold_file is None):
        raise FruitpipeError("method nn needs exactly one of --threshold-file and --threshold")
    if args.threshold is not None:
        value = args.threshold
        if not value > 0:
            raise FruitpipeError(f"--threshold must be > 0, got {value}")
        return float(value)
    return read_threshold(Path(args.threshold_file))


def _riccardi_params(args: argparse.Namespace) -> RiccardiParams:
    from fruitpipe.baselines.riccardi import RiccardiParams
    from fruitpipe.settings import build, read_settings

    section = read_settings(args.settings, "match riccardi")["baselines"]["riccardi"]
    return build(RiccardiParams, section, "baselines.riccardi")


def _tune(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from fruitpipe.baselines.tune import tune_threshold
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.log import timed
    from fruitpipe.settings import read_settings

    nn = read_settings(args.settings, "match tune-nn")["baselines"]["nn"]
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
