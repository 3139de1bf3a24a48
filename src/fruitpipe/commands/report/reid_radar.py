"""``fruitpipe report reid-radar``: radar of F1p / F1n / mF1 per level and method."""

from __future__ import annotations

import argparse
from pathlib import Path

from fruitpipe.settings import add_settings_argument

NAME = "reid-radar"
HELP = "radar of F1p / F1n / mF1 per level and method"
KNOBS = {"protocol": ("report", "protocol", str)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--metrics", type=Path, required=True, help="results/reid_metrics.csv")
    add_settings_argument(parser, "report.protocol")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")


def run(args: argparse.Namespace) -> int:
    from fruitpipe.log import timed
    from fruitpipe.plots.inputs import read_reid
    from fruitpipe.plots.knobs import read_knobs
    from fruitpipe.plots.radar import plot_radar

    read_knobs(args, NAME, KNOBS)
    with timed(f"report {NAME} -> {args.out}"):
        rows = read_reid(args.metrics, args.protocol)
        plot_radar(
            rows, args.out, f"Re-identification scores per level ({args.protocol} protocol, pairs pooled)"
        )
    return 0
