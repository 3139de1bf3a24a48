"""Every knob of the learned matcher, as plain dataclasses (config section ``reid``).

Kept free of torch so the command line can list the flags without loading the model code.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field


@dataclass
class SupportConfig:
    """How support clouds are cut and voxelized (``reid.support``)."""

    radius: float = 0.05
    voxel_size: float = 0.002
    max_points: int = 2048

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class MatcherConfig:
    """Matcher architecture and the distance mask (``reid.matcher``)."""

    descriptor_dim: int = 64
    model_dim: int = 512
    ff_dim: int = 512
    heads: int = 8
    dropout: float = 0.1
    pe_frequencies: int = 6
    pe_scale: float = 0.05
    match_radius: float = 0.05
    spatial_prior: bool = True
    fruit_summary: bool = True
    summary_prior: bool = True  # needs fruit_summary

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Augmentation:
    """Per-support perturbations and fruit dropout (``reid.augment``)."""

    rotation_deg: float = 30.0
    xyz_jitter: float = 0.001
    colour_jitter: float = 0.05
    light_gain: float = 0.25  # per session: brightness x U(1 - this, 1 + this) ...
    light_tint: float = 0.08  # ... times (1 + N(0, this)) per channel
    centre_noise: float = 0.002
    dropout_previous: float = 0.15  # per step a rate in U(0, this)
    dropout_current: float = 0.75


@dataclass
class TrainConfig:
    """Optimisation settings (``reid.train``)."""

    steps: int = 200
    lr: float = 3e-4
    cosine_decay: bool = True  # lr follows a cosine from lr to 0 over the steps
    weight_decay: float = 0.01
    injective_weight: float = 0.08
    no_match_weight: float | None = None
    val_fraction: float = 0.2
    window_fruit: int = 64
    eval_every: int = 10
    self_pairs: float = 0.5  # share of steps drawn from a self-pair (data.self_pair) instead of a true pair
    seed: int = 0
    augment: Augmentation = field(default_factory=Augmentation)
