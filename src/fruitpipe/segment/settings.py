"""The ``segment`` section of the config as typed settings, with presets and a one-line error
for any unknown or mistyped key; the defaults are the config schema's (a preset's are the
``cpu`` preset's values).

Layout: ``segment.preset`` names one of ``segment.presets`` (``cpu``, the default, ``paper``
and ``tiny``); a preset has ``model``, ``train`` and ``infer`` blocks. ``segment.classical``
configures the baseline and ``segment.evaluate`` the metric.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from fruitpipe.errors import FruitpipeError
from fruitpipe.segment.data import SegmenterAugmentation
from fruitpipe.segment.loss import LossWeights
from fruitpipe.segment.model import ModelConfig
from fruitpipe.settings import from_schema, preset_defaults


@dataclass
@from_schema(lambda: preset_defaults("train"))
class SegmenterTraining:
    """Optimisation: AdamW, lr0 · decay^epoch, clipping, weight average, checkpoint by val fruit PQ."""

    epochs: int
    steps_per_epoch: int
    batch_size: int
    lr: float
    lr_decay: float
    weight_decay: float
    grad_clip: float
    crop_width: float
    val_every: int  # epochs between validations (the last epoch is always validated)
    ema_decay: float  # 0: score the raw weights; else their exponential moving average per step
    seed: int = 0
    loss: LossWeights = field(default_factory=LossWeights)
    augment: SegmenterAugmentation = field(default_factory=SegmenterAugmentation)


# Plausible mean-shift bandwidths per unit: a fruit's size in metres, a few centre spreads or
# extents.
BANDWIDTH_RANGE = {"m": (0.0005, 0.2), "centre_spread": (0.2, 50.0), "centre_extent": (0.2, 20.0)}


@dataclass
@from_schema(lambda: preset_defaults("infer"))
class InferConfig:
    """Full-row inference: tiles, stitching and mean shift."""

    tile_width: float
    tile_overlap: float
    seam_margin: float  # an instance this close to a tile's cut edge is left to the neighbour
    bandwidth: float  # mean-shift bandwidth before tuning (training replaces it)
    bandwidth_grid: list[float]
    bandwidth_unit: str  # "m", "centre_spread" or "centre_extent" (multiples of the row's; segment/infer.py)
    min_cluster_points: int
    turns: int  # views per tile, turned about the vertical axis, whose outputs are averaged
    shifts: int  # voxel grids per view, offset by 1/shifts of a voxel along each axis, averaged too

    def __post_init__(self) -> None:
        if not 0 <= self.tile_overlap < self.tile_width:
            raise FruitpipeError(
                f"segment infer: tile_overlap {self.tile_overlap} must be in "
                f"[0, tile_width={self.tile_width})"
            )
        if self.seam_margin * 2 >= self.tile_overlap and self.tile_overlap > 0:
            raise FruitpipeError("segment infer: seam_margin must be under half the tile_overlap")
        # The cpu preset's values are centre extents (about 1-2.5), the paper's metres (about
        # 0.01): switching the unit without the values would cluster whole rows or single points.
        low, high = BANDWIDTH_RANGE[self.bandwidth_unit]
        for value in (self.bandwidth, *self.bandwidth_grid):
            if not low <= value <= high:
                raise FruitpipeError(
                    f"segment infer: bandwidth {value:g} is not in {bandwidth_text(low, self.bandwidth_unit)}"
                    f" … {bandwidth_text(high, self.bandwidth_unit)} (bandwidth_unit {self.bandwidth_unit}):"
                    " set bandwidth and bandwidth_grid in that unit"
                )


@dataclass
class SegmentConfig:
    """One preset: everything training and inference need (stored in the checkpoint)."""

    model: ModelConfig = field(default_factory=ModelConfig)
    train: SegmenterTraining = field(default_factory=SegmenterTraining)
    infer: InferConfig = field(default_factory=InferConfig)


@dataclass
@from_schema("segment.classical")
class ClassicalConfig:
    """The baseline's fixed knobs (its thresholds are tuned by Optuna)."""

    voxel_size: float
    neighbours: int
    n_trials: int


def build_settings(cls: type, values: Mapping[str, Any] | None, where: str) -> Any:
    """Instantiate a (nested) dataclass from a mapping, naming any unknown or bad key."""
    values = dict(values or {})
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise FruitpipeError(f"{where}: unknown key(s) {', '.join(unknown)} (known: {', '.join(known)})")
    kwargs = {}
    for name, value in values.items():
        default = getattr(cls(), name)
        if hasattr(default, "__dataclass_fields__"):
            kwargs[name] = build_settings(type(default), value, f"{where}.{name}")
        elif isinstance(default, tuple):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise FruitpipeError(f"{where}: {exc}") from exc


def segment_config(values: Mapping[str, Any] | None, where: str = "segment") -> SegmentConfig:
    """A preset's mapping (``model``/``train``/``infer``) as :class:`SegmentConfig`."""
    return build_settings(SegmentConfig, values, where)


def select_preset(section: Mapping[str, Any]) -> tuple[str, Mapping[str, Any]]:
    """``(name, mapping)`` of the preset a resolved ``segment`` section selects."""
    name, presets = section["preset"], section["presets"]
    if name not in presets:
        raise FruitpipeError(f"segment.preset: unknown preset {name!r} (have: {', '.join(presets)})")
    return name, presets[name]


# What inference takes from the settings rather than the checkpoint: none of it is what the network
# learned or what its bandwidth was chosen with (the unit, the bandwidth and the turns).
SETTINGS_INFER = ("tile_width", "tile_overlap", "seam_margin", "min_cluster_points", "shifts")


def settings_infer(trained: InferConfig, preset: Mapping[str, Any]) -> InferConfig:
    """A checkpoint's inference config with :data:`SETTINGS_INFER` from ``preset``'s ``infer`` block.

    Grid shifts leave a fruit's predicted centres where they were on average, and the bandwidth is
    a multiple of the row's centre extent measured under the same views, so it carries over."""
    return replace(trained, **{key: preset["infer"][key] for key in SETTINGS_INFER})


def classical_config(values: Mapping[str, Any] | None) -> ClassicalConfig:
    """The ``segment.classical`` mapping as :class:`ClassicalConfig`."""
    return build_settings(ClassicalConfig, values, "segment.classical")


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain-data form of a settings dataclass (for the checkpoint)."""
    return asdict(cfg)


def bandwidth_text(bandwidth: float, unit: str) -> str:
    """A bandwidth as logs and model cards print it, with its unit."""
    return f"{bandwidth:.4g} m" if unit == "m" else f"{bandwidth:.4g} × {unit.replace('_', ' ')}"
