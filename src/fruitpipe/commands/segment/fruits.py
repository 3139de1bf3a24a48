"""``fruitpipe segment fruits POINTS --out FRUITS``: the ground-truth fruit table of a labelled session.

``--min-points N`` leaves out labelled fruit seen by fewer than N points. No annotator labels a
fruit the scanner caught with three points, and no matcher can tell it by its size or colour;
kept, such fruit would be most of the ground truth of a row whose fruit hide under leaves
(config ``reid_eval.min_points``, as ``segment.evaluate.min_points`` leaves them out of PQ).
"""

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
    parser.add_argument(
        "--min-points",
        type=int,
        default=0,
        help="leave out fruit seen by fewer points (default 0: every labelled fruit)",
    )


def run(args: argparse.Namespace) -> int:
    from fruitpipe.errors import FruitpipeError, input_error
    from fruitpipe.io.fruits import fruits_from_points, write_fruits
    from fruitpipe.io.points import read_points
    from fruitpipe.log import log, timed

    if args.min_points < 0:
        raise FruitpipeError(f"--min-points must be >= 0, got {args.min_points}")
    points = read_points(args.points)
    if points.instance is None:
        raise input_error(args.points, "has no instance column (the session has no labels)")
    with timed(f"ground-truth fruit of {args.points}"):
        labelled = fruits_from_points(points.xyz, points.rgb, points.instance)
        fruits = labelled[labelled["n_points"] >= args.min_points].reset_index(drop=True)
        write_fruits(
            args.out,
            fruits,
            {"source": args.points, "instances": "ground_truth", "min_points": str(args.min_points)},
        )
    log.info(
        "%d fruit written to %s (%d labelled, %d seen by fewer than %d points left out)",
        len(fruits),
        args.out,
        len(labelled),
        len(labelled) - len(fruits),
        args.min_points,
    )
    return 0
