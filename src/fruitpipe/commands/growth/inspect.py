"""``fruitpipe growth inspect``: a LAZ of one session coloured-by-able by semantic, instance, track."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "inspect"
HELP = "write results/inspect/{session}.laz with extra dimensions semantic, instance, track_id"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--points", type=Path, required=True, help="the session's point table")
    parser.add_argument(
        "--instances", type=Path, help="per-point predictions (omit to use the points' ground-truth labels)"
    )
    parser.add_argument("--tracks", type=Path, required=True, help="results/growth/fruits.csv")
    parser.add_argument("--session", required=True, help="session id (rows of --tracks to use)")
    parser.add_argument("--out", type=Path, required=True, help="output .laz")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from fruitpipe.errors import input_error
    from fruitpipe.io.csv_tables import read_csv_table
    from fruitpipe.io.inspection import write_inspection_laz
    from fruitpipe.io.instances import read_instances
    from fruitpipe.io.points import read_points
    from fruitpipe.log import timed

    with timed(f"inspection cloud of {args.session}"):
        points = read_points(args.points)
        if args.instances is None:
            if points.instance is None:
                raise input_error(args.points, "has no `instance` column; pass --instances")
            instance = points.instance.astype(np.int64)
            semantic = (instance > 0).astype(np.uint8)
        else:
            predicted, _ = read_instances(args.instances, len(points))
            instance = predicted.astype(np.int64)
            semantic = (instance > 0).astype(np.uint8)
        tracks = read_csv_table(
            args.tracks, ["session", "fruit_id", "track_id"], "growth fruits table", text=("session",)
        )
        mine = tracks[tracks["session"].astype(str) == args.session]
        lookup = dict(zip(mine["fruit_id"].astype(np.int64), mine["track_id"].astype(np.int64)))
        ids, inverse = np.unique(instance, return_inverse=True)
        track_of_id = np.array([lookup.get(int(i), 0) for i in ids], dtype=np.int64)
        track_id = track_of_id[inverse]
        write_inspection_laz(args.out, points, semantic, instance, track_id)
    return 0
