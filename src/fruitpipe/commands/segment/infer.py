"""``fruitpipe segment infer``: segment a whole row with the trained network.

Tiles, stitching and the voxel grids per view come from the selected preset's ``infer`` block in
``--settings`` (they may change without retraining); the mean-shift bandwidth and the turns are
the checkpoint's. ``--min-thickness`` makes segments flatter than that share of their length
background: they are leaf blades (config ``segment.min_thickness``, :mod:`fruitpipe.segment.shape`).
``--max-piece-residual`` then joins touching segments that lie on one sphere: pieces of one fruit
(config ``segment.max_piece_residual``, :mod:`fruitpipe.segment.pieces`). ``--min-confidence``
last makes segments whose mean fruit probability is under it background: the network is unsure
of them (config ``segment.min_confidence``, :mod:`fruitpipe.segment.unsure`). With
``--self-train-epochs`` above 0 the network is then fine-tuned on this scan, labelled by those
segments, and the scan segmented again by the fine-tuned copy and the network together (config
``segment.self_train``, :mod:`fruitpipe.segment.selftrain`); the preset's ``train`` block gives
the other knobs.
"""

from __future__ import annotations

import argparse

from fruitpipe.segment.predictions import add_prediction_outputs
from fruitpipe.settings import add_settings_argument

NAME = "infer"
HELP = "segment a whole row with the trained network"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True)
    parser.add_argument("--points", required=True)
    add_settings_argument(parser, "segment.preset, segment.presets (the preset's model and infer blocks)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--min-thickness",
        type=float,
        help="segments thinner than this share of their length are leaf blades, not fruit "
        "(default: a 30° sphere cap's, segment.shape.DEFAULT_MIN_THICKNESS; 0 keeps every segment)",
    )
    parser.add_argument(
        "--max-piece-residual",
        type=float,
        help="touching segments whose points lie on their union's sphere within this share of its "
        "radius are joined (default: segment.pieces.DEFAULT_MAX_RESIDUAL; 0 joins none)",
    )
    parser.add_argument(
        "--min-confidence",
        type=float,
        help="segments whose points' mean fruit probability is under this are not fruit "
        "(default: segment.unsure.DEFAULT_MIN_CONFIDENCE; 0 keeps every segment)",
    )
    parser.add_argument(
        "--self-train-epochs",
        type=int,
        help="epochs of fine-tuning on the scan's own segments before segmenting it again "
        "(default: segment.selftrain.DEFAULT_EPOCHS; 0 segments once)",
    )
    parser.add_argument(
        "--self-train-lr",
        type=float,
        help="lr0 of that fine-tuning (default: segment.selftrain.DEFAULT_LR)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the self-training (default 0)")
    add_prediction_outputs(parser)


def run(args: argparse.Namespace) -> int:
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.points import read_points
    from fruitpipe.log import log, timed
    from fruitpipe.segment.infer import RowPrediction, segment_row
    from fruitpipe.segment.model import PanopticNet
    from fruitpipe.segment.pieces import DEFAULT_MAX_RESIDUAL
    from fruitpipe.segment.predictions import write_predictions
    from fruitpipe.segment.selftrain import (
        DEFAULT_EPOCHS,
        DEFAULT_LR,
        SelfTraining,
        segment_self_trained,
        self_train_config,
    )
    from fruitpipe.segment.settings import segment_config, select_preset, settings_infer
    from fruitpipe.segment.shape import DEFAULT_MIN_THICKNESS
    from fruitpipe.segment.train import check_fits, load_checkpoint
    from fruitpipe.segment.unsure import DEFAULT_MIN_CONFIDENCE
    from fruitpipe.settings import read_settings
    from fruitpipe.torch_setup import configure_torch

    thickness = DEFAULT_MIN_THICKNESS if args.min_thickness is None else args.min_thickness
    residual = DEFAULT_MAX_RESIDUAL if args.max_piece_residual is None else args.max_piece_residual
    unsure = DEFAULT_MIN_CONFIDENCE if args.min_confidence is None else args.min_confidence
    options = (
        ("--min-thickness", thickness),
        ("--max-piece-residual", residual),
        ("--min-confidence", unsure),
    )
    for option, value in options:
        if not 0 <= value < 1:
            raise FruitpipeError(f"{option} must be in [0, 1), got {value}")
    epochs = DEFAULT_EPOCHS if args.self_train_epochs is None else args.self_train_epochs
    lr = DEFAULT_LR if args.self_train_lr is None else args.self_train_lr
    try:
        plan = SelfTraining(epochs, lr, args.seed)
    except ValueError as exc:
        raise FruitpipeError(f"--self-train-epochs / --self-train-lr: {exc}") from exc
    configure_torch(args.threads)
    net, cfg, bandwidth = load_checkpoint(args.model)
    name, preset = select_preset(read_settings(args.settings, "segment infer")["segment"])
    check_fits(args.model, cfg, preset["model"], f"segment.presets.{name}.model")
    infer = settings_infer(cfg.infer, preset)
    train_cfg = self_train_config(cfg, segment_config(preset, f"segment.presets.{name}").train, plan)
    points = read_points(args.points)

    def segment(network: PanopticNet) -> RowPrediction:
        return segment_row(network, points.xyz, points.rgb, infer, bandwidth, thickness, residual, unsure)

    with timed(f"segmenting {len(points)} points"):
        first, adapted = segment_self_trained(segment, net, train_cfg, points.xyz, points.rgb, bandwidth)
    pred = first if adapted is None else adapted
    log.info(
        "network %.2f s, clustering %.2f s, bandwidth %.4g m; %d segments thinner than %g left out"
        " as leaf blades, %d joins of pieces on one sphere (residual %g), %d segments of mean fruit"
        " probability under %g left out", pred.network_seconds, pred.clustering_seconds,
        pred.bandwidth_m, pred.sheets_dropped, thickness, pred.pieces_joined, residual,
        pred.unsure_dropped, unsure,
    )  # fmt: skip
    write_predictions(
        args,
        points,
        pred.instance,
        pred.confidence,
        {
            "bandwidth": f"{pred.bandwidth_m:.6g}",
            "min_thickness": str(thickness),
            "max_piece_residual": str(residual),
            "min_confidence": str(unsure),
            "self_train_epochs": str(epochs if adapted is not None else 0),
            "self_train_lr": f"{lr:g}",
        },
    )
    return 0
