"""What the ``fruitpipe segment`` actions share: labelled point tables, the prediction
outputs of ``infer`` and ``baseline``, and the columns of the panoptic metrics tables."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from fruitpipe.io.points import PointTable

METRIC_COLUMNS = ["session", "method", "class", "IoU", "RQ", "SQ", "PQ"]


def add_prediction_outputs(parser: argparse.ArgumentParser) -> None:
    """The options naming a segmenter's outputs (per-point instances and the fruit table)."""
    parser.add_argument("--name", required=True, help="segmenter name (minkpanoptic, classical)")
    parser.add_argument("--out-instances", required=True)
    parser.add_argument("--out-fruits", required=True)


def labelled_points(path: str) -> PointTable:
    """The point table at ``path``, which must carry ground-truth instances."""
    from fruitpipe.errors import input_error
    from fruitpipe.io.points import read_points

    table = read_points(path)
    if table.instance is None:
        raise input_error(path, "no ground-truth 'instance' column (needed for training or evaluation)")
    return table


def write_predictions(
    args: argparse.Namespace, points: PointTable, instance: np.ndarray, confidence: np.ndarray, extra: dict
) -> None:
    """Write the per-point instances and the fruit table of a segmented row."""
    from fruitpipe.io.fruits import fruits_from_points, write_fruits
    from fruitpipe.io.instances import write_instances
    from fruitpipe.log import log

    meta = {"segmenter": args.name, "points": args.points, **extra}
    write_instances(args.out_instances, instance, confidence, meta)
    fruits = fruits_from_points(points.xyz, points.rgb, instance, confidence)
    write_fruits(args.out_fruits, fruits, meta)
    log.info("%s: %d fruit in %d points", args.points, len(fruits), len(points))
