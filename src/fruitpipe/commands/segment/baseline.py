"""``fruitpipe segment baseline``: segment a row with the tuned classical segmenter."""

from __future__ import annotations

import argparse

from fruitpipe.segment.predictions import add_prediction_outputs

NAME = "baseline"
HELP = "segment a row with the tuned classical segmenter"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", required=True, help="JSON written by baseline-tune")
    parser.add_argument("--points", required=True)
    add_prediction_outputs(parser)


def run(args: argparse.Namespace) -> int:
    from fruitpipe.io.points import read_points
    from fruitpipe.log import timed
    from fruitpipe.segment.classical import read_params, segment_classical
    from fruitpipe.segment.predictions import write_predictions

    params, voxel_size, neighbours = read_params(args.params)
    points = read_points(args.points)
    with timed(f"classical segmentation of {len(points)} points"):
        instance, confidence = segment_classical(points.xyz, points.rgb, params, voxel_size, neighbours)
    write_predictions(args, points, instance, confidence, {})
    return 0
