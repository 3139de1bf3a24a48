"""``fruitpipe report matches``: top-down pictures of one session pair's match decisions.

One picture per matcher (``--picture METHOD MATCHES PNG``, repeated): the fruit, the scan and
the tie to ground truth are read once for every matcher of the pair.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from fruitpipe.settings import add_settings_argument

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

NAME = "matches"
HELP = "top-down pictures of one session pair's match decisions, one per matcher"
KNOBS = {
    "iou_mode": ("reid_eval", "iou_mode", str),
    "level": ("report", "match_level", float),
    "section_start": ("report", "section_start", float),
    "section_length": ("report", "section_length", float),
    "max_points": ("report", "max_points", int),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--previous-fruits", type=Path, required=True, help="previous session's ground-truth fruit"
    )
    parser.add_argument(
        "--current-fruits", type=Path, required=True, help="current session's fruit (matched side)"
    )
    parser.add_argument(
        "--picture",
        nargs=3,
        action="append",
        required=True,
        metavar=("METHOD", "MATCHES", "PNG"),
        help="a matcher's name (title), its matches table of the pair and the PNG to write; once per matcher",
    )
    parser.add_argument("--instances", required=True, help="ground_truth or a segmenter's name")
    parser.add_argument("--session", required=True, help="current session id (title)")
    parser.add_argument("--previous-session", required=True, help="previous session id (title)")
    parser.add_argument("--points", type=Path, help="current session's point table (context, and point IoU)")
    parser.add_argument(
        "--gt-fruits", type=Path, help="current session's ground-truth fruit (predicted instances)"
    )
    parser.add_argument("--predicted-instances", type=Path, help="per-point predictions (iou-mode points)")
    add_settings_argument(
        parser,
        "report (match_level, section_start, section_length, max_points) and reid_eval.iou_mode",
    )


def run(args: argparse.Namespace) -> int:
    from fruitpipe.log import timed
    from fruitpipe.plots.knobs import read_knobs

    read_knobs(args, NAME, KNOBS)
    with timed(f"report {NAME} -> {', '.join(png for _, _, png in args.picture)}"):
        _draw(args)
    return 0


def _draw(args: argparse.Namespace) -> None:
    import numpy as np

    from fruitpipe.errors import FruitpipeError, input_error
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.io.matches import read_matches
    from fruitpipe.io.points import read_points
    from fruitpipe.plots.matches import Section, decisions, plot_matches

    previous = read_fruits(args.previous_fruits)
    current = read_fruits(args.current_fruits)
    previous_ids = previous["fruit_id"].to_numpy(np.int64)
    points = read_points(args.points) if args.points else None
    if args.instances == "ground_truth":
        truth = current["fruit_id"].to_numpy(np.int64)
    else:
        if args.gt_fruits is None:
            raise FruitpipeError("predicted instances need --gt-fruits (the session's ground truth)")
        truth = _tie(args, read_fruits(args.gt_fruits), current, points)
    pictures = []  # every matches table checked before the first picture is written
    for method, matches_path, out in args.picture:
        matches = read_matches(matches_path)
        unknown = np.setdiff1d(matches["previous_fruit_id"].dropna().to_numpy(np.int64), previous_ids)
        if len(unknown):
            what = f"matches {len(unknown)} fruit not in {args.previous_fruits} (e.g. {unknown[0]})"
            raise input_error(matches_path, what)
        try:
            pictures.append((method, decisions(previous_ids, current, truth, matches), Path(out)))
        except ValueError as exc:
            raise input_error(matches_path, str(exc)) from exc
    tie = "" if args.instances == "ground_truth" else f" (tied to ground truth at IoU > {args.level:g})"
    for method, decided, out in pictures:
        plot_matches(
            previous,
            current,
            decided,
            out,
            f"{args.session} matched to {args.previous_session}: {method} on {args.instances} fruit{tie}",
            Section(args.section_start, args.section_length),
            None if points is None else points.xyz,
            None if points is None else points.rgb,
            args.max_points,
        )


def _tie(args: argparse.Namespace, gt: pd.DataFrame, predicted: pd.DataFrame, points: object) -> np.ndarray:
    """The ground-truth id each predicted fruit stands for at ``args.level`` (0 = none)."""
    import numpy as np

    from fruitpipe.metrics.association import session_iou_pairs, tie_predictions

    gt_ids, pred_ids = gt["fruit_id"].to_numpy(np.int64), predicted["fruit_id"].to_numpy(np.int64)
    pairs = session_iou_pairs(args.iou_mode, gt, predicted, points, args.predicted_instances)
    return tie_predictions(pairs, len(pred_ids), args.level, gt_ids)
