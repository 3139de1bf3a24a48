"""``fruitpipe growth tables``: season-long fruit tracks and the CSV growth tables."""

from __future__ import annotations

import argparse
from pathlib import Path

from fruitpipe.settings import add_settings_argument

NAME = "tables"
HELP = "chain per-pair matches into tracks and write fruits.csv, weekly.csv, observations.csv"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--session", nargs="+", required=True, help="session ids")
    parser.add_argument("--date", nargs="+", required=True, help="ISO date per session")
    parser.add_argument("--fruits", nargs="+", type=Path, required=True, help="fruit table per session")
    parser.add_argument("--points", nargs="+", type=Path, required=True, help="point table per session")
    parser.add_argument(
        "--instances", nargs="+", type=Path, help="per-point predictions per session (omit for ground truth)"
    )
    parser.add_argument(
        "--links",
        nargs="*",
        type=Path,
        default=[],
        help="matches table per session after the first (in date order)",
    )
    parser.add_argument("--method", required=True, help="matcher that made the links")
    parser.add_argument(
        "--instances-name", required=True, help="instances source (ground_truth or a segmenter)"
    )
    add_settings_argument(parser, "growth (max_gap, gap_distance)")
    parser.add_argument("--out-dir", type=Path, required=True)


def run(args: argparse.Namespace) -> int:
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.growth.tracks import GapRule
    from fruitpipe.growth.write import SessionFiles, write_growth
    from fruitpipe.log import timed
    from fruitpipe.settings import build, read_settings

    growth = read_settings(args.settings, "growth tables")["growth"]
    rule = build(GapRule, {key: growth[key] for key in ("max_gap", "gap_distance")}, "growth")
    n = len(args.session)
    instances = args.instances or [None] * n
    for name, values in (
        ("--date", args.date),
        ("--fruits", args.fruits),
        ("--points", args.points),
        ("--instances", instances),
    ):
        if len(values) != n:
            raise FruitpipeError(f"{name} needs one value per session ({n}), got {len(values)}")
    if len(args.links) != n - 1:
        raise FruitpipeError(
            f"--links needs one matches table per session after the first ({n - 1}), got {len(args.links)}"
        )
    order = sorted(range(n), key=lambda i: args.date[i])
    links = {args.session[i]: path for i, path in zip(order[1:], args.links)}
    files = [
        SessionFiles(
            args.session[i],
            args.date[i],
            args.fruits[i],
            args.points[i],
            instances[i],
            links.get(args.session[i]),
        )
        for i in range(n)
    ]
    with timed(f"growth tables for {n} sessions"):
        write_growth(files, args.out_dir, args.method, args.instances_name, rule)
    return 0
