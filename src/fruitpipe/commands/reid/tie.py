"""``fruitpipe reid tie``: a segmenter's fruit of a labelled session, named by the ground truth
they stand for, so that the matcher can also learn from the fruit it will really be given.

``fruitpipe reid tie --points P --fruits GT --predicted-instances I --predicted-fruits F --iou
TAU --out OUT`` ties each predicted fruit to the ground-truth fruit of the session by point IoU
> TAU, one to one, as the evaluation does (``metrics.association``). A tied fruit takes its
ground-truth id; the others (a fragment, a merge's loser, a leaf taken for fruit) take ids from
:data:`fruitpipe.matcher.data.UNTIED_IDS` up, which stand for no fruit of any other session.
The centre, size and colour stay the prediction's: that is what differs from ground truth.
"""

from __future__ import annotations

import argparse

NAME = "tie"
HELP = "name a segmenter's fruit by the ground-truth fruit they stand for (matcher training)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--points", required=True, help="the session's labelled point table")
    parser.add_argument("--fruits", required=True, help="the session's ground-truth fruit table")
    parser.add_argument("--predicted-instances", required=True, help="a segmenter's per-point predictions")
    parser.add_argument("--predicted-fruits", required=True, help="the same segmenter's fruit table")
    parser.add_argument("--iou", type=float, default=0.25, help="IoU a tie must exceed (default 0.25)")
    parser.add_argument("--out", required=True, help="fruit table to write, ids from the ground truth")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.fruits import read_fruits, write_fruits
    from fruitpipe.io.points import read_points
    from fruitpipe.log import log
    from fruitpipe.matcher.data import UNTIED_IDS
    from fruitpipe.metrics.association import session_iou_pairs, tie_predictions

    if not 0 < args.iou < 1:
        raise FruitpipeError(f"--iou must be in (0, 1), got {args.iou}")
    points = read_points(args.points)
    gt = read_fruits(args.fruits)
    predicted = read_fruits(args.predicted_fruits)
    pairs = session_iou_pairs("points", gt, predicted, points, args.predicted_instances)
    truth = tie_predictions(pairs, len(predicted), args.iou, gt["fruit_id"].to_numpy(np.int64))
    untied = truth == 0
    truth[untied] = UNTIED_IDS + np.arange(int(untied.sum()))
    tied = predicted.assign(fruit_id=truth)
    write_fruits(args.out, tied, {"source": args.predicted_fruits, "instances": "tied", "iou": str(args.iou)})
    log.info(
        "%s: %d of %d predicted fruit tied to the %d ground-truth fruit (IoU > %g); written to %s",
        args.predicted_fruits,
        int((~untied).sum()),
        len(predicted),
        len(gt),
        args.iou,
        args.out,
    )
    return 0
