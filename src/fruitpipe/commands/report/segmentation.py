"""``fruitpipe report segmentation``: panoptic quality per session and segmenter."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "segmentation"
HELP = "panoptic quality per session and segmenter"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--metrics", type=Path, required=True, help="results/segmentation_metrics.csv")
    parser.add_argument(
        "--sessions", nargs="*", default=[], help="session order on the x axis (default: file order)"
    )
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")


def run(args: argparse.Namespace) -> int:
    from fruitpipe.log import timed
    from fruitpipe.plots.inputs import SEGMENTATION_COLUMNS, read_table
    from fruitpipe.plots.segmentation import plot_segmentation

    with timed(f"report {NAME} -> {args.out}"):
        rows = read_table(args.metrics, SEGMENTATION_COLUMNS, text=("session", "method", "class"))
        plot_segmentation(rows, args.out, args.sessions)
    return 0
