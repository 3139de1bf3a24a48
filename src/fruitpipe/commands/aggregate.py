"""``fruitpipe aggregate-reid``: collect per-pair, per-level scores into ``results/reid_metrics.csv``.

Adds, per method, instances source, level and protocol, a ``session = all`` row (counts
summed over the pairs, F1 from the pooled counts), and per method, instances source,
session and protocol an ``avg`` level row over the IoU levels (counts and F1 averaged
over levels, as in the paper's table; none for ground-truth instances, which have only
level ``GT``).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd

NAME = "aggregate-reid"
HELP = "gather per-level re-identification CSVs into one table with pooled and averaged rows"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", help="per-level CSVs written by 'fruitpipe evaluate-reid'")
    parser.add_argument("--out", required=True, help="table to write (results/reid_metrics.csv)")


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from fruitpipe.errors import input_error
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.csv_tables import read_csv_table
    from fruitpipe.log import log
    from fruitpipe.metrics.reid import ROW_COLUMNS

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
    table = summarise(rows)
    with atomic_path(args.out) as tmp:
        table.to_csv(tmp, index=False, float_format="%.6g")
    log.info("%d rows (%d per pair and level) written to %s", len(table), len(rows), args.out)
    return 0


def summarise(rows: pd.DataFrame) -> pd.DataFrame:
    """Per-pair rows + pooled ``all``-session rows + ``avg``-level rows, in a stable order."""
    import pandas as pd

    from fruitpipe.metrics.reid import COUNT_COLUMNS, ROW_COLUMNS, SCORE_COLUMNS, reid_scores

    pooled = []
    for keys, group in rows.groupby(["method", "instances", "level", "protocol"], sort=False):
        counts = {c: int(group[c].sum()) for c in COUNT_COLUMNS}
        scores = {k: 100.0 * v for k, v in reid_scores(counts).items()}
        pooled.append(
            {
                **dict(zip(["method", "instances", "level", "protocol"], keys)),
                "session": "all",
                "iou_mode": _one(group["iou_mode"]),
                **counts,
                **scores,
            }
        )
    with_pooled = pd.concat([rows, pd.DataFrame(pooled, columns=ROW_COLUMNS)], ignore_index=True)
    levels = with_pooled[with_pooled["level"] != "GT"]
    averaged = []
    for keys, group in levels.groupby(["method", "instances", "session", "protocol"], sort=False):
        values = {c: float(group[c].mean()) for c in COUNT_COLUMNS + SCORE_COLUMNS}
        averaged.append(
            {
                **dict(zip(["method", "instances", "session", "protocol"], keys)),
                "level": "avg",
                "iou_mode": _one(group["iou_mode"]),
                **values,
            }
        )
    parts = [with_pooled] + ([pd.DataFrame(averaged, columns=ROW_COLUMNS)] if averaged else [])
    table = pd.concat(parts, ignore_index=True)
    numeric = COUNT_COLUMNS + SCORE_COLUMNS
    table[numeric] = table[numeric].astype(float)  # written with %.6g: whole counts print without decimals
    sessions = list(dict.fromkeys(rows["session"])) + ["all"]
    table["_level"] = table["level"].map(_level_rank)
    table["_session"] = table["session"].map(sessions.index)
    table = table.sort_values(["method", "instances", "protocol", "_level", "_session"], kind="stable")
    return table[ROW_COLUMNS].reset_index(drop=True)


def _one(values: pd.Series) -> str:
    unique = list(dict.fromkeys(values))
    return unique[0] if len(unique) == 1 else "mixed"


def _level_rank(level: str) -> float:
    """GT first, IoU levels ascending, avg last."""
    if level == "GT":
        return -1.0
    if level == "avg":
        return 2.0
    return float(level)
