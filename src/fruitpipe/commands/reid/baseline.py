"""``fruitpipe reid baseline``: link the fruit of a session to the previous session's with a baseline.

``fruitpipe reid baseline --method nn|riccardi --previous PREV --current CUR --out MATCHES``
writes the matches table. ``nn`` takes its threshold from ``--threshold-file`` (written by
``fruitpipe reid tune-nn``) or ``--threshold``; ``riccardi`` its knobs from ``--settings``
(config layout, ``baselines.riccardi``).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from fruitpipe.settings import add_settings_argument

if TYPE_CHECKING:
    from fruitpipe.baselines.riccardi import RiccardiParams

NAME = "baseline"
HELP = "match current fruit to previous fruit with a baseline (nn, riccardi)"
METHODS = ("nn", "riccardi")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--method", choices=METHODS, help="matching baseline")
    parser.add_argument("--previous", help="previous session's fruit table (ground truth)")
    parser.add_argument("--current", help="current session's fruit table (ground truth or predicted)")
    parser.add_argument("--out", help="matches table to write")
    nn = parser.add_argument_group("nearest neighbour (one of)")
    nn.add_argument("--threshold-file", help="JSON written by 'fruitpipe reid tune-nn'")
    nn.add_argument("--threshold", type=float, help="epsilon in metres")
    add_settings_argument(parser.add_argument_group("riccardi"), "baselines.riccardi")


def run(args: argparse.Namespace) -> int:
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

    section = read_settings(args.settings, "reid baseline")["baselines"]["riccardi"]
    return build(RiccardiParams, section, "baselines.riccardi")
