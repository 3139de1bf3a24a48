"""``fruitpipe growth tracking``: score season-long tracks of each matcher against ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from fruitpipe.settings import add_settings_argument

NAME = "tracking"
HELP = "score the tracks each matcher's links make (whole tracks, ID switches, HOTA, IDF1)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--session", nargs="+", required=True, help="labelled session ids in date order")
    parser.add_argument(
        "--points",
        nargs="+",
        type=Path,
        required=True,
        help="labelled point table per session (ground truth)",
    )
    parser.add_argument("--fruits", nargs="+", type=Path, required=True, help="fruit table per session")
    parser.add_argument(
        "--instances",
        nargs="+",
        type=Path,
        help="per-point predictions per session (omit when the fruit are ground truth)",
    )
    parser.add_argument("--instances-name", required=True, help="instances source of --fruits")
    parser.add_argument(
        "--method",
        action="append",
        nargs="+",
        required=True,
        metavar=("NAME", "LINKS"),
        help="a matcher name followed by its links per session after the first; repeatable",
    )
    add_settings_argument(parser, "growth (max_gap, gap_distance, tracking_tau)")
    parser.add_argument("--out", type=Path, required=True, help="results/metrics/tracking.csv")


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import pandas as pd

    from fruitpipe.errors import FruitpipeError, input_error
    from fruitpipe.growth.tracks import GapRule, chain_tracks
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.io.instances import read_instances
    from fruitpipe.io.matches import read_matches
    from fruitpipe.io.points import read_points
    from fruitpipe.log import timed
    from fruitpipe.metrics.association import dense, point_iou_pairs, tie_predictions
    from fruitpipe.metrics.tracking import Frame, score_tracks, trackeval_scores
    from fruitpipe.settings import build, read_settings

    growth = read_settings(args.settings, "growth tracking")["growth"]
    tau = float(growth["tracking_tau"])
    rule = build(GapRule, {key: growth[key] for key in ("max_gap", "gap_distance")}, "growth")
    sessions = args.session
    n = len(sessions)
    if len(args.points) != n or len(args.fruits) != n or (args.instances and len(args.instances) != n):
        raise FruitpipeError("--points, --fruits and --instances need one file per session")
    fruits = {s: read_fruits(f) for s, f in zip(sessions, args.fruits)}
    presence, gt_of, weeks = [], {}, {}
    for i, session in enumerate(sessions):
        points = read_points(args.points[i])
        if points.instance is None:
            raise input_error(args.points[i], "has no ground-truth `instance` column")
        gt = points.instance.astype(np.int64)
        gt_ids = np.unique(gt[gt > 0])
        presence += [(session, int(g)) for g in gt_ids]
        pred_ids = fruits[session]["fruit_id"].to_numpy(np.int64)
        if args.instances:
            pred, _ = read_instances(args.instances[i], len(gt))
            pairs = point_iou_pairs(gt, pred.astype(np.int64), gt_ids, pred_ids)
            gt_of[session] = dict(zip(pred_ids, tie_predictions(pairs, len(pred_ids), tau, gt_ids)))
            iou = dense(pairs, len(gt_ids), len(pred_ids))
        else:
            gt_of[session] = dict(zip(pred_ids, pred_ids))
            iou = (gt_ids[:, None] == pred_ids[None, :]).astype(np.float64)
        weeks[session] = (gt_ids, pred_ids, iou)
    presence = pd.DataFrame(presence, columns=["session", "gt_id"])
    rows = []
    for method, *links in args.method:
        if len(links) != n - 1:
            raise FruitpipeError(f"--method {method}: needs {n - 1} links files, got {len(links)}")
        with timed(f"tracks of {method} on {args.instances_name}"):
            link_tables = {s: read_matches(p) for s, p in zip(sessions[1:], links)}
            tracks = chain_tracks(sessions, fruits, link_tables, rule)
            tracks["gt_id"] = [gt_of[s].get(f, 0) for s, f in zip(tracks["session"], tracks["fruit_id"])]
            observed = tracks[tracks["gt_id"] > 0].drop_duplicates(["session", "gt_id"])
            track_of = dict(zip(zip(tracks["session"], tracks["fruit_id"]), tracks["track_id"]))
            frames = []
            for session, (gt_ids, pred_ids, iou) in weeks.items():
                track_ids = np.array([track_of[(session, int(f))] for f in pred_ids], np.int64)
                if len(np.unique(track_ids)) < len(track_ids):
                    raise FruitpipeError(f"--method {method}: links give two fruit of {session} one track")
                frames.append(Frame(gt_ids, track_ids, iou))
            rows.append(
                {
                    "method": method,
                    "instances": args.instances_name,
                    "sessions": n,
                    **score_tracks(presence, observed, sessions),
                    **trackeval_scores(frames, tau),
                }
            )
    table = pd.DataFrame(rows)
    with atomic_path(args.out) as tmp:
        table.to_csv(tmp, index=False, float_format="%.4f", lineterminator="\n")
    return 0
