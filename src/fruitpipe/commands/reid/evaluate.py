"""``fruitpipe reid evaluate``: re-identification scores of one session pair at each of its levels.

Level ``GT``: the current side is the ground-truth fruit (matches were computed on them).
Levels tau (e.g. ``0.05 0.10``): the current side is a segmenter's predicted fruit, tied to
the ground truth of the same session by IoU > tau (``--iou-mode points`` from the per-point
labels, or ``sphere`` from centres and radii). The IoU does not depend on tau, so it is
computed once and every level is scored in the same process: one job per pair, not per
level. Writes one row per level and protocol (``reference``, ``strict``), levels in the
order given, with the columns of ``results/reid_metrics.csv``.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd

    from fruitpipe.metrics.association import IouPairs

from fruitpipe.settings import add_settings_argument

NAME = "evaluate"
HELP = "score one session pair's matches at every level (GT, or IoU thresholds)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--method", required=True, help="matcher name, written to the table (nn, riccardi, ...)"
    )
    parser.add_argument(
        "--instances", required=True, help="instances source: ground_truth or a segmenter's name"
    )
    parser.add_argument("--session", required=True, help="current session id")
    parser.add_argument(
        "--levels",
        required=True,
        nargs="+",
        metavar="LEVEL",
        help="GT (ground-truth instances), or IoU thresholds in (0, 1) such as 0.05 0.10",
    )
    parser.add_argument(
        "--previous-fruits", required=True, help="previous session's ground-truth fruit table"
    )
    parser.add_argument("--current-fruits", required=True, help="current session's ground-truth fruit table")
    parser.add_argument("--matches", required=True, help="matches table of the current session")
    parser.add_argument(
        "--predicted-fruits", help="current session's predicted fruit table (levels other than GT)"
    )
    parser.add_argument("--points", help="current session's labelled point table (iou-mode points)")
    parser.add_argument(
        "--predicted-instances", help="current session's per-point predictions (iou-mode points)"
    )
    add_settings_argument(parser, "reid_eval.iou_mode (IoU of a predicted and a ground-truth fruit)")
    parser.add_argument("--out", required=True, help="CSV to write")


def parse_levels(texts: list[str]) -> list[float] | None:
    """``[GT]`` -> None; otherwise the IoU thresholds in (0, 1), in the order given.

    GT scores matches computed on ground-truth fruit, a threshold matches computed on
    predicted fruit: one matches table cannot be both, so the two do not mix.
    """
    from fruitpipe.errors import FruitpipeError

    if texts == ["GT"]:
        return None
    if "GT" in texts:
        raise FruitpipeError("--levels: GT scores ground-truth instances alone, not with IoU thresholds")
    repeated = [text for index, text in enumerate(texts) if text in texts[:index]]
    if repeated:
        raise FruitpipeError(f"--levels: {repeated[0]!r} is given twice")
    thresholds = []
    for text in texts:
        try:
            tau = float(text)
        except ValueError:
            tau = None
        if tau is None or not 0 < tau < 1:
            raise FruitpipeError(f"--levels must be GT or numbers in (0, 1), got {text!r}")
        thresholds.append(tau)
    return thresholds


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import pandas as pd

    from fruitpipe.errors import FruitpipeError, input_error
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.io.matches import read_matches
    from fruitpipe.log import log
    from fruitpipe.metrics.reid import evaluate_ground_truth, evaluate_predicted
    from fruitpipe.settings import read_settings

    args.iou_mode = read_settings(args.settings, "reid evaluate")["reid_eval"]["iou_mode"]
    thresholds = parse_levels(args.levels)
    previous = read_fruits(args.previous_fruits)
    current_gt = read_fruits(args.current_fruits)
    matches = read_matches(args.matches)
    previous_ids = previous["fruit_id"].to_numpy(np.int64)
    gt_ids = current_gt["fruit_id"].to_numpy(np.int64)
    chosen = matches["previous_fruit_id"].dropna().to_numpy(np.int64)
    unknown = np.setdiff1d(chosen, previous_ids)
    if len(unknown):
        raise input_error(
            args.matches,
            f"matches {len(unknown)} previous fruit not in {args.previous_fruits} (e.g. {unknown[0]})",
        )
    keys = {"method": args.method, "instances": args.instances, "session": args.session}
    try:
        if thresholds is None:
            levels = [
                evaluate_ground_truth(
                    {**keys, "level": "GT", "iou_mode": "none"}, previous_ids, gt_ids, matches
                )
            ]
        else:
            if args.predicted_fruits is None:
                raise FruitpipeError(f"levels {' '.join(args.levels)} need --predicted-fruits")
            predicted = read_fruits(args.predicted_fruits)
            iou = _iou(args, current_gt, predicted)
            pred_ids = predicted["fruit_id"].to_numpy(np.int64)
            levels = [
                evaluate_predicted(
                    {**keys, "level": text, "iou_mode": args.iou_mode},
                    previous_ids,
                    gt_ids,
                    pred_ids,
                    iou,
                    tau,
                    matches,
                )
                for text, tau in zip(args.levels, thresholds)
            ]
    except ValueError as exc:
        raise input_error(args.matches, str(exc)) from exc
    rows = pd.concat(levels, ignore_index=True)
    with atomic_path(args.out) as tmp:
        rows.to_csv(tmp, index=False, float_format="%.6g")
    for level, row in zip(args.levels, levels):
        ref = row.iloc[0]
        log.info(
            "%s %s %s level %s: mF1 %.2f (F1p %.2f, F1n %.2f)",
            args.method,
            args.instances,
            args.session,
            level,
            ref["mF1"],
            ref["F1p"],
            ref["F1n"],
        )
    return 0


def _iou(args: argparse.Namespace, current_gt: pd.DataFrame, predicted: pd.DataFrame) -> IouPairs:
    """(gt index, prediction index, IoU) of the overlapping pairs, by the chosen mode."""
    from fruitpipe.io.points import read_points
    from fruitpipe.metrics.association import session_iou_pairs

    points = read_points(args.points) if args.iou_mode == "points" and args.points is not None else None
    return session_iou_pairs(args.iou_mode, current_gt, predicted, points, args.predicted_instances)
