"""What the segmentation benchmarks share: the project config and a checkpoint, or a clean exit."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import yaml

from fruitpipe.errors import FruitpipeError
from fruitpipe.segment.infer import RowPrediction, segment_row
from fruitpipe.segment.selftrain import SelfTraining, segment_self_trained, self_train_config
from fruitpipe.segment.settings import SegmentConfig, select_preset, settings_infer
from fruitpipe.segment.train import load_checkpoint
from fruitpipe.settings import resolve

ROOT = Path(__file__).resolve().parents[1]


#: config ``segment``'s rules after clustering, in ``segment_row``'s order of arguments.
SHAPE_KEYS = ("min_thickness", "max_piece_residual", "min_confidence")


def config_shape(config: dict[str, Any]) -> tuple[float, float, float]:
    """The config's rules after clustering, as ``fruitpipe segment infer`` applies them."""
    return tuple(config["segment"][key] for key in SHAPE_KEYS)


def config_self_training(config: dict[str, Any], epochs: int | None = None) -> SelfTraining:
    """The config's self-training on each scan: ``epochs`` when given, else the config's length
    only where ``segment.self_train`` is true; a benchmark's checkpoint is not the workflow's
    model choice, so ``auto`` reads as off and the figures stay the first pass's."""
    section = config["segment"]
    if epochs is None:
        epochs = section["self_train_epochs"] if section["self_train"] is True else 0
    return SelfTraining(epochs, section["self_train_lr"], config["seed"])


def segment_passes(
    net: Any,
    cfg: SegmentConfig,
    xyz: Any,
    rgb: Any,
    bandwidth: float,
    shape: tuple[float, float, float],
    plan: SelfTraining,
) -> tuple[RowPrediction, RowPrediction | None]:
    """``(first, adapted)``: one scan segmented as ``fruitpipe segment infer`` does, with the
    rules ``shape`` after clustering, and (None when ``plan`` has no epochs) segmented again once
    self-trained on those segments by ``plan`` (the checkpoint's train block gives the other knobs)."""
    return segment_self_trained(
        lambda network: segment_row(network, xyz, rgb, cfg.infer, bandwidth, *shape),
        net,
        self_train_config(cfg, cfg.train, plan),
        xyz,
        rgb,
        bandwidth,
    )


def written(passes: tuple[RowPrediction, RowPrediction | None]) -> RowPrediction:
    """The segments ``fruitpipe segment infer`` writes of ``segment_passes``: the self-trained
    pass when there is one."""
    first, adapted = passes
    return first if adapted is None else adapted


def add_shape_arguments(parser: argparse.ArgumentParser) -> None:
    """``--min-thickness``, ``--max-piece-residual``, ``--min-confidence`` and
    ``--self-train-epochs``: the leaf-blade filter, the join of pieces, the unsure-segment filter
    and the self-training of ``fruitpipe segment infer``, to compare with 0."""
    parser.add_argument(
        "--min-thickness",
        type=float,
        help="segments flatter than this are leaf blades (default: the config's)",
    )
    parser.add_argument(
        "--max-piece-residual",
        type=float,
        help="touching segments on one sphere within this share of its radius are joined"
        " (default: the config's)",
    )
    parser.add_argument(
        "--min-confidence",
        type=float,
        help="segments whose mean fruit probability is under this are left out (default: the config's)",
    )
    parser.add_argument(
        "--self-train-epochs",
        type=int,
        help="epochs of self-training on each scan's own segments (default: the config's; 0: none)",
    )


def shape_rules(
    parser: argparse.ArgumentParser, args: argparse.Namespace, config: dict[str, Any]
) -> tuple[float, float, float]:
    """``(min_thickness, max_piece_residual, min_confidence)``: the options, else config
    ``segment``'s; a value outside [0, 1) is the parser's one-line error."""
    given = {key: getattr(args, key) for key in SHAPE_KEYS}
    for key, value in given.items():
        if value is not None and not 0 <= value < 1:
            parser.error(f"--{key.replace('_', '-')} must be in [0, 1), got {value}")
    return tuple(d if v is None else v for d, v in zip(config_shape(config), given.values()))


def scan_rules(
    parser: argparse.ArgumentParser, args: argparse.Namespace, config: dict[str, Any]
) -> tuple[tuple[float, float, float], SelfTraining]:
    """``(shape_rules(...), self-training)``: what ``fruitpipe segment infer`` does after
    clustering, from the options of :func:`add_shape_arguments`, else the config."""
    try:
        plan = config_self_training(config, args.self_train_epochs)
    except ValueError as exc:
        parser.error(f"--self-train-epochs: {exc}")
    return shape_rules(parser, args, config), plan


def config_and_checkpoint(
    parser: argparse.ArgumentParser, model: str
) -> tuple[dict[str, Any], Any, Any, float]:
    """(config, network, settings, bandwidth); a bad checkpoint is the parser's one-line error.

    The settings are the checkpoint's, with what inference takes from the config (tiles, voxel
    grids per view) from the project config's preset, as ``fruitpipe segment infer`` does."""
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    try:
        net, cfg, bandwidth = load_checkpoint(model)
    except FruitpipeError as error:
        parser.error(str(error))
    _, preset = select_preset(resolve({"segment": config["segment"]})["segment"])
    return config, net, dataclasses.replace(cfg, infer=settings_infer(cfg.infer, preset)), bandwidth
