"""``fruitpipe match``: link the fruit of a session to the previous session's with a baseline.

``fruitpipe match --method nn|riccardi --previous PREV --current CUR --out MATCHES``
writes the matches table; ``fruitpipe match tune-nn`` tunes the nearest-neighbour
threshold with Optuna on the training pair(s) and writes it as JSON for ``--threshold-file``.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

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
    ric = parser.add_argument_group("riccardi (defaults: see README, section reid)")
    ric.add_argument("--radius", type=float, help="descriptor neighbourhood radius, m (0.25)")
    ric.add_argument("--n-azimuth", type=int, help="azimuth slices (8)")
    ric.add_argument("--n-elevation", type=int, help="elevation bands of equal solid angle (4)")
    ric.add_argument("--n-shells", type=int, help="radial shells (2)")
    ric.add_argument("--gate", type=float, help="largest centre distance of a match, m (0.10)")
    ric.add_argument("--tie-weight", type=float, help="cost per gate of centre distance (0.001)")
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
    tune.add_argument("--trials", type=int, default=60, help="trials in the study (default 60)")
    tune.add_argument("--low", type=float, default=0.002, help="smallest epsilon searched, m (default 0.002)")
    tune.add_argument("--high", type=float, default=0.2, help="largest epsilon searched, m (default 0.2)")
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
    import json
    from pathlib import Path

    from fruitpipe.errors import FruitpipeError, input_error

    if (args.threshold is None) == (args.threshold_file is None):
        raise FruitpipeError("method nn needs exactly one of --threshold-file and --threshold")
    if args.threshold is not None:
        value = args.threshold
        if not value > 0:
            raise FruitpipeError(f"--threshold must be > 0, got {value}")
        return float(value)
    path = Path(args.threshold_file)
    if not path.exists():
        raise input_error(path, "no such file")
    try:
        value = float(json.loads(path.read_text())["threshold"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise input_error(
            path, f"not a threshold file (expected JSON with a numeric 'threshold': {exc})"
        ) from exc
    if not value > 0:
        raise input_error(path, f"threshold must be > 0, got {value}")
    return value


def _riccardi_params(args: argparse.Namespace) -> RiccardiParams:
    from fruitpipe.baselines.riccardi import RiccardiParams
    from fruitpipe.errors import FruitpipeError

    given = {
        name: getattr(args, name)
        for name in ("radius", "n_azimuth", "n_elevation", "n_shells", "gate", "tie_weight")
        if getattr(args, name) is not None
    }
    try:
        return RiccardiParams(**given)
    except ValueError as exc:
        raise FruitpipeError(str(exc)) from exc


def _tune(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from fruitpipe.baselines.tune import tune_threshold
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.log import timed

    if len(args.previous) != len(args.current):
        raise FruitpipeError(
            f"--previous lists {len(args.previous)} tables but --current lists "
            f"{len(args.current)}; give one of each per training pair"
        )
    if args.trials < 1:
        raise FruitpipeError(f"--trials must be >= 1, got {args.trials}")
    pairs = [(read_fruits(p), read_fruits(c)) for p, c in zip(args.previous, args.current)]
    with timed(f"tuning the nearest-neighbour threshold on {len(pairs)} training pair(s)"):
        try:
            result = tune_threshold(
                pairs, Path(args.storage), low=args.low, high=args.high, n_trials=args.trials, seed=args.seed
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
