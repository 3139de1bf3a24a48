"""What the segmentation benchmarks share: the project config and a checkpoint, or a clean exit."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import yaml

from fruitpipe.errors import FruitpipeError
from fruitpipe.segment.settings import select_preset, settings_infer
from fruitpipe.segment.train import load_checkpoint
from fruitpipe.settings import resolve

ROOT = Path(__file__).resolve().parents[1]


#: config ``segment``'s rules after clustering, in ``segment_row``'s order of arguments.
SHAPE_KEYS = ("min_thickness", "max_piece_residual", "min_confidence")


def config_shape(config: dict[str, Any]) -> tuple[float, float, float]:
    """The config's rules after clustering, as ``fruitpipe segment infer`` applies them."""
    return tuple(config["segment"][key] for key in SHAPE_KEYS)


def add_shape_arguments(parser: argparse.ArgumentParser) -> None:
    """``--min-thickness``, ``--max-piece-residual`` and ``--min-confidence``: the leaf-blade
    filter, the join of pieces and the unsure-segment filter of ``fruitpipe segment infer``, to
    compare with 0."""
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
