"""``fruitpipe report growth``: radius and ripeness curves of a seeded sample of tracks."""

from __future__ import annotations

import argparse
from pathlib import Path

from fruitpipe.settings import add_settings_argument

NAME = "growth"
HELP = "radius and ripeness curves of a seeded sample of tracks"
KNOBS = {"tracks": ("report", "growth_tracks", int)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fruits", type=Path, required=True, help="results/growth/fruits.csv")
    add_settings_argument(parser, "report.growth_tracks")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")


def run(args: argparse.Namespace) -> int:
    from fruitpipe.log import timed
    from fruitpipe.plots.growth import plot_growth
    from fruitpipe.plots.inputs import GROWTH_COLUMNS, read_table
    from fruitpipe.plots.knobs import read_knobs

    read_knobs(args, NAME, KNOBS)
    with timed(f"report {NAME} -> {args.out}"):
        fruits = read_table(args.fruits, GROWTH_COLUMNS, text=("session", "date"))
        plot_growth(fruits, args.out, args.tracks, args.seed)
    return 0
