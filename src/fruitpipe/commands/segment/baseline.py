"""``fruitpipe segment baseline``: segment a row with the tuned classical segmenter."""

from __future__ import annotations

import argparse
from pathlib import Path

from fruitpipe.segment.predictions import add_prediction_outputs

NAME = "baseline"
HELP = "segment a row with the tuned classical segmenter"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", required=True, help="JSON written by baseline-tune")
    parser.add_argument("--points", required=True)
    add_prediction_outputs(parser)


def run(args: argparse.Namespace) -> int:
    import json

    from fruitpipe.errors import input_error
    from fruitpipe.io.points import read_points
    from fruitpipe.log import timed
    from fruitpipe.segment.classical import ClassicalParams, segment_classical
    from fruitpipe.segment.predictions import write_predictions

    try:
        saved = json.loads(Path(args.params).read_text())
        params = ClassicalParams(**saved["params"])
        voxel_size, neighbours = float(saved["voxel_size"]), int(saved["neighbours"])
    except FileNotFoundError as exc:
        raise input_error(args.params, "no such file") from exc
    except (ValueError, KeyError, TypeError) as exc:
        raise input_error(args.params, f"not a classical-baseline parameter file ({exc})") from exc
    points = read_points(args.points)
    with timed(f"classical segmentation of {len(points)} points"):
        instance, confidence = segment_classical(points.xyz, points.rgb, params, voxel_size, neighbours)
    write_predictions(args, points, instance, confidence, {})
    return 0
