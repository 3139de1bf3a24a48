"""``fruitpipe report weekly``: fruit counts per session."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "weekly"
HELP = "fruit counts per session"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--weekly", type=Path, required=True, help="results/growth/weekly.csv")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")


def run(args: argparse.Namespace) -> int:
    from fruitpipe.log import timed
    from fruitpipe.plots.inputs import WEEKLY_COLUMNS, read_table
    from fruitpipe.plots.weekly import plot_weekly

    with timed(f"report {NAME} -> {args.out}"):
        plot_weekly(read_table(args.weekly, WEEKLY_COLUMNS, text=("session", "date")), args.out)
    return 0
