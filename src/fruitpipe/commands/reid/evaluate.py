"""``fruitpipe reid evaluate``: re-identification scores of one session pair at each of its levels,
for every matcher given.

Level ``GT``: the current side is the ground-truth fruit (matches were computed on them).
Levels tau (e.g. ``0.05 0.10``): the current side is a segmenter's predicted fruit, tied to
the ground truth of the same session by IoU > tau (``--iou-mode points`` from the per-point
labels, or ``sphere`` from centres and radii). The IoU depends neither on tau nor on the
matcher, so it is computed once and every level of every ``--score METHOD MATCHES OUT`` is
scored in the same process: one job per pair, not per level or matcher. Each CSV holds one
row per level and protocol (``reference``, ``strict``), levels in the order given, with the
columns of ``results/reid_metrics.csv``; every matches table is checked before any is written."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Callable

    import numpy as np
    import pandas as pd

    from fruitpipe.metrics.association import IouPairs

from fruitpipe.settings import add_settings_argument

NAME = "evaluate"
HELP = "score one session pair's matches at every level (GT, or IoU thresholds)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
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
    parser.add_argument(
        "--score",
        required=True,
        nargs=3,
        action="append",
        metavar=("METHOD", "MATCHES", "OUT"),
        help="a matcher's name (written to the table), its matches table of the current session and "
        "the CSV to write (repeatable)",
    )
    parser.add_argument(
        "--predicted-fruits", help="current session's predicted fruit table (levels other than GT)"
    )
    parser.add_argument("--points", help="current session's labelled point table (iou-mode points)")
    parser.add_argument(
        "--predicted-instances", help="current session's per-point predictions (iou-mode points)"
    )
    add_settings_argument(parser, "reid_eval.iou_mode (IoU of a predicted and a ground-truth fruit)")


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
    from fruitpipe.log import log
    from fruitpipe.settings import read_settings

    args.iou_mode = read_settings(args.settings, "reid evaluate")["reid_eval"]["iou_mode"]
    thresholds = parse_levels(args.levels)
    for what, column in (("method", 0), ("output", 2)):
        names = [score[column] for score in args.score]
        repeated = [name for index, name in enumerate(names) if name in names[:index]]
        if repeated:
            raise FruitpipeError(f"--score: {what} {repeated[0]!r} is given twice")
    previous = read_fruits(args.previous_fruits)
    current_gt = read_fruits(args.current_fruits)
    previous_ids = previous["fruit_id"].to_numpy(np.int64)
    matches = {
        method: _checked_matches(path, previous_ids, args.previous_fruits) for method, path, _ in args.score
    }
    scorer = _level_scorer(args, thresholds, previous_ids, current_gt)
    tables = {}
    for method, path, _ in args.score:
        keys = {"method": method, "instances": args.instances, "session": args.session}
        try:
            tables[method] = scorer(keys, matches[method])
        except ValueError as exc:
            raise input_error(path, str(exc)) from exc
    for method, _, out in args.score:
        with atomic_path(out) as tmp:
            pd.concat(tables[method], ignore_index=True).to_csv(tmp, index=False, float_format="%.6g")
        for level, row in zip(args.levels, tables[method]):
            ref = row.iloc[0]
            log.info(
                "%s %s %s level %s: mF1 %.2f (F1p %.2f, F1n %.2f)",
                method,
                args.instances,
                args.session,
                level,
                ref["mF1"],
                ref["F1p"],
                ref["F1n"],
            )
    return 0


def _checked_matches(path: str, previous_ids: np.ndarray, previous_path: str) -> pd.DataFrame:
    """A matches table whose chosen previous fruit all exist."""
    import numpy as np

    from fruitpipe.errors import input_error
    from fruitpipe.io.matches import read_matches

    matches = read_matches(path)
    chosen = matches["previous_fruit_id"].dropna().to_numpy(np.int64)
    unknown = np.setdiff1d(chosen, previous_ids)
    if len(unknown):
        raise input_error(
            path, f"matches {len(unknown)} previous fruit not in {previous_path} (e.g. {unknown[0]})"
        )
    return matches


def _level_scorer(
    args: argparse.Namespace,
    thresholds: list[float] | None,
    previous_ids: np.ndarray,
    current_gt: pd.DataFrame,
) -> Callable[[dict, pd.DataFrame], list[pd.DataFrame]]:
    """``score(keys, matches)`` -> one table per level; the predicted fruit and their IoU with the
    ground truth are read and computed here, once for every matcher."""
    import numpy as np

    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.metrics.reid import evaluate_ground_truth, evaluate_predicted

    gt_ids = current_gt["fruit_id"].to_numpy(np.int64)
    if thresholds is None:
        return lambda keys, matches: [
            evaluate_ground_truth({**keys, "level": "GT", "iou_mode": "none"}, previous_ids, gt_ids, matches)
        ]
    if args.predicted_fruits is None:
        raise FruitpipeError(f"levels {' '.join(args.levels)} need --predicted-fruits")
    predicted = read_fruits(args.predicted_fruits)
    iou = _iou(args, current_gt, predicted)
    pred_ids = predicted["fruit_id"].to_numpy(np.int64)
    return lambda keys, matches: [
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


def _iou(args: argparse.Namespace, current_gt: pd.DataFrame, predicted: pd.DataFrame) -> IouPairs:
    """(gt index, prediction index, IoU) of the overlapping pairs, by the chosen mode."""
    from fruitpipe.io.points import read_points
    from fruitpipe.metrics.association import session_iou_pairs

    points = read_points(args.points) if args.iou_mode == "points" and args.points is not None else None
    return session_iou_pairs(args.iou_mode, current_gt, predicted, points, args.predicted_instances)
