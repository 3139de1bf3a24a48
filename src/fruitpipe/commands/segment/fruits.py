"""``fruitpipe segment fruits POINTS --out FRUITS``: the ground-truth fruit table of a labelled session."""

from __future__ import annotations

import argparse

NAME = "fruits"
HELP = "ground-truth fruit table (centre, radius, colour per fruit) from a labelled point table"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "points", help="point table (results/points/{session}.parquet) with an instance column"
    )
    parser.add_argument(
        "--out", required=True, help="fruit table to write (results/fruits/ground_truth/{session}.parquet)"
    )


def run(args: argparse.Namespace) -> int:
    from fruitpipe.errors import input_error
    from fruitpipe.io.fruits import fruits_from_points, write_fruits
    from fruitpipe.io.points import read_points
    from fruitpipe.log import log, timed

    points = read_points(args.points)
    if points.instance is None:
        raise input_error(args.points, "has no instance column (the session has no labels)")
    with timed(f"ground-truth fruit of {args.points}"):
        fruits = fruits_from_points(points.xyz, points.rgb, points.instance)
        write_fruits(args.out, fruits, {"source": args.points, "instances": "ground_truth"})
    log.info("%d fruit written to %s", len(fruits), args.out)
    return 0
