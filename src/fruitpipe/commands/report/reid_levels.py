"""``fruitpipe report reid-levels``: mF1 (or F1p, F1n) against the IoU level per method and instances."""

from __future__ import annotations

import argparse
from pathlib import Path

from fruitpipe.settings import add_settings_argument

NAME = "reid-levels"
HELP = "mF1 against the IoU level per method and instances"
KNOBS = {"protocols": ("report", "protocols", list)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--metrics", type=Path, required=True, help="results/reid_metrics.csv")
    add_settings_argument(parser, "report.protocols")
    parser.add_argument("--score", choices=("F1p", "F1n", "mF1"), default="mF1")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from fruitpipe.log import timed
    from fruitpipe.plots.inputs import read_reid
    from fruitpipe.plots.knobs import read_knobs
    from fruitpipe.plots.levels import plot_levels

    read_knobs(args, NAME, KNOBS)
    with timed(f"report {NAME} -> {args.out}"):
        rows = pd.concat([read_reid(args.metrics, p) for p in args.protocols], ignore_index=True)
        plot_levels(rows, args.out, args.protocols, args.score)
    return 0
