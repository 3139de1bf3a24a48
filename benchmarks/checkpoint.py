"""What the segmentation benchmarks share: the project config and a checkpoint, or a clean exit."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import yaml

from fruitpipe.errors import FruitpipeError
from fruitpipe.segment.train import load_checkpoint

ROOT = Path(__file__).resolve().parents[1]


def config_and_checkpoint(
    parser: argparse.ArgumentParser, model: str
) -> tuple[dict[str, Any], Any, Any, float]:
    """(config, network, settings, bandwidth); a bad checkpoint is the parser's one-line error."""
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    try:
        net, cfg, bandwidth = load_checkpoint(model)
    except FruitpipeError as error:
        parser.error(str(error))
    return config, net, cfg, bandwidth
