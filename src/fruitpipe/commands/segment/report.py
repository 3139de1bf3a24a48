"""``fruitpipe segment report``: gather the per-session panoptic scores into one table."""

from __future__ import annotations

import argparse

NAME = "report"
HELP = "gather per-session scores into one table"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+")
    parser.add_argument("--out", required=True, help="results/segmentation_metrics.csv")


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.csv_tables import read_csv_table
    from fruitpipe.segment.predictions import METRIC_COLUMNS

    frames = []
    for path in args.inputs:
        frame = read_csv_table(path, METRIC_COLUMNS, "segmentation metrics table", text=("session",))
        frames.append(frame[METRIC_COLUMNS])
    with atomic_path(args.out) as tmp:
        pd.concat(frames, ignore_index=True).to_csv(tmp, index=False, float_format="%.4f")
    return 0
