"""``fruitpipe reid aggregate``: collect the per-pair scores (a row per level and protocol) into
``results/reid_metrics.csv``.

Adds, per method, instances source, level and protocol, a ``session = all`` row (counts
summed over the pairs, F1 from the pooled counts), and per method, instances source,
session and protocol an ``avg`` level row over the IoU levels (counts and F1 averaged
over levels, as in the paper's table; none for ground-truth instances, which have only
level ``GT``).
"""

from __future__ import annotations

import argparse

NAME = "aggregate"
HELP = "gather per-pair re-identification CSVs into one table with pooled and averaged rows"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", help="per-pair CSVs written by 'fruitpipe reid evaluate'")
    parser.add_argument("--out", required=True, help="table to write (results/reid_metrics.csv)")


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from fruitpipe.errors import input_error
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.csv_tables import read_csv_table
    from fruitpipe.log import log
    from fruitpipe.metrics.reid import ROW_COLUMNS, summary_table

    frames = []
    for path in args.inputs:
        frame = read_csv_table(path, ROW_COLUMNS, "re-id metrics table", text=("level", "session"))
        frames.append(frame[ROW_COLUMNS])
    rows = pd.concat(frames, ignore_index=True)
    key = ["method", "instances", "level", "session", "protocol"]
    duplicated = rows.duplicated(key)
    if duplicated.any():
        first = rows.loc[duplicated, key].iloc[0].to_dict()
        raise input_error(args.inputs[0], f"the inputs hold the same row twice: {first}")
    table = summary_table(rows)
    with atomic_path(args.out) as tmp:
        table.to_csv(tmp, index=False, float_format="%.6g")
    log.info("%d rows (%d per pair, level and protocol) written to %s", len(table), len(rows), args.out)
    return 0
