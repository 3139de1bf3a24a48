"""``fruitpipe segment evaluate``: panoptic scores of a session's predictions.

Each ``--predictions METHOD=PATH`` is scored against the session's ground-truth instances
on the stitched row (``segment.evaluate`` from ``--settings``); one row per method and class.
"""

from __future__ import annotations

import argparse

from fruitpipe.settings import add_settings_argument

NAME = "evaluate"
HELP = "panoptic scores of a session's predictions"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--points", required=True, help="point table with ground-truth instance")
    parser.add_argument("--predictions", nargs="+", required=True, metavar="METHOD=PATH")
    parser.add_argument("--session", required=True)
    add_settings_argument(parser, "segment.evaluate")
    parser.add_argument("--out", required=True)


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.instances import read_instances
    from fruitpipe.log import log
    from fruitpipe.metrics.panoptic import panoptic_scores, scores_rows
    from fruitpipe.segment.predictions import METRIC_COLUMNS, labelled_points
    from fruitpipe.settings import read_settings

    min_points = read_settings(args.settings, "segment evaluate")["segment"]["evaluate"]["min_points"]
    points = labelled_points(args.points)
    rows = []
    for spec in args.predictions:
        method, sep, path = spec.partition("=")
        if not sep or not method or not path:
            raise FruitpipeError(f"--predictions: expected METHOD=PATH, got {spec!r}")
        instance, _ = read_instances(path, len(points))
        scores = panoptic_scores(points.instance, instance, min_points)
        rows += scores_rows(scores, session=args.session, method=method)
        log.info(
            "%s %s: fruit PQ %.2f, background IoU %.2f",
            args.session,
            method,
            100 * scores["fruit"].pq,
            100 * scores["background"].iou,
        )
    with atomic_path(args.out) as tmp:
        pd.DataFrame(rows, columns=METRIC_COLUMNS).to_csv(tmp, index=False, float_format="%.4f")
    return 0
