"""Every knob of the learned matcher, as plain dataclasses (config section ``reid``); their
defaults are the config schema's (fruitpipe.settings.from_schema).

Kept free of torch so the command line can build them without loading the model code.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from fruitpipe.settings import from_schema


@dataclass
@from_schema("matcher.support")
class SupportConfig:
    """How support clouds are cut and voxelized (``matcher.support``)."""

    radius: float
    voxel_size: float
    max_points: int

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
@from_schema("matcher.network")
class NetworkConfig:
    """Matcher architecture and the distance mask (``matcher.network``)."""

    descriptor_dim: int
    model_dim: int
    ff_dim: int
    heads: int
    dropout: float
    pe_frequencies: int
    pe_scale: float
    match_radius: float
    spatial_prior: bool
    fruit_summary: bool
    summary_prior: bool  # needs fruit_summary
    summary_centre: str  # "pair" | "training" (matcher.pair_prior)
    summary_centre_min_pairs: int
    assignment: str  # "optimal" | "greedy" (fruitpipe.assign.ASSIGNMENTS); a match-time choice

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
@from_schema("matcher.augment")
class MatcherAugmentation:
    """Per-support perturbations and fruit dropout (``matcher.augment``)."""

    rotation_deg: float
    xyz_jitter: float
    colour_jitter: float
    light_gain: float  # per session: brightness x U(1 - this, 1 + this) ...
    light_tint: float  # ... times (1 + N(0, this)) per channel
    centre_noise: float
    dropout_previous: float  # per step a rate in U(0, this)
    dropout_current: float


@dataclass
@from_schema("matcher.train")
class MatcherTraining:
    """Optimisation settings (``matcher.train``)."""

    steps: int
    lr: float
    cosine_decay: bool  # lr follows a cosine from lr to 0 over the steps
    weight_decay: float
    injective_weight: float
    no_match_weight: float | None
    val_fraction: float
    window_fruit: int
    eval_every: int
    self_pairs: float  # share of steps drawn from a self-pair (data.self_pair) instead of a true pair
    seed: int = 0
    augment: MatcherAugmentation = field(default_factory=MatcherAugmentation)
