"""A family of synthetic seasons: every per-season knob drawn from a documented distribution.

A method tuned on one season learns that season's weather. The family varies what differs from
one site and season to the next (plants, leaves, fruit, their week-to-week dynamics, the light,
the scanner) so that methods can be trained, tuned and tested on seasons that differ.

A member is named by its seed, which fixes both its parameters (drawn from a stream of their
own) and its season (``generate_season(params, seed)``). The seeds are split by role, so that
training, tuning and testing never share a season: ``train`` 100000-199999, ``tune``
200000-299999, ``test`` 300000-399999 (the leading digit names the role); drawing a seed for
another role than its own is refused. The embedded demo is the member ``demo`` of role
``test``: the ``demo`` preset, seed 0. Its values lie inside every distribution's range
except its length (4 sessions, the family's 5-8).

A member's size comes from the preset it is drawn at: its ``row_length``, and its drawn
``angular_step_deg`` and ``scanner_spacing`` scaled by the preset's value over the demo's
(at ``demo`` the drawn values themselves; ``tiny`` members take seconds, for tests). Fields
not in :data:`DRAWS` keep the preset's value. The order of :data:`DRAWS` is part of the
family's definition: a member's parameters are the draws in that order.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from fruitpipe.errors import FruitpipeError
from fruitpipe.synth.params import PRESETS, SynthParams

ROLE_SEEDS: dict[str, range] = {
    "train": range(100_000, 200_000),
    "tune": range(200_000, 300_000),
    "test": range(300_000, 400_000),
}
DEMO_MEMBER, DEMO_ROLE, DEMO_SEED = "demo", "test", 0
SCALED_BY_PRESET = ("angular_step_deg", "scanner_spacing")
_PARAMETER_STREAM = 1 << 21  # spawn key of the parameter draws, apart from the season's own streams

Sampler = Callable[[np.random.Generator, Mapping[str, Any]], Any]


@dataclass(frozen=True)
class Draw:
    """How one :class:`SynthParams` field is drawn for a season."""

    field: str
    bounds: tuple[tuple[float, float], ...]  # (low, high) per element; a single pair bounds every element
    distribution: str
    why: str
    sample: Sampler


def _uniform(field: str, low: float, high: float, why: str) -> Draw:
    return Draw(
        field, ((low, high),), f"uniform {low:g}–{high:g}", why, lambda rng, _: float(rng.uniform(low, high))
    )


def _log_uniform(field: str, low: float, high: float, why: str) -> Draw:
    def sample(rng: np.random.Generator, _: Mapping[str, Any]) -> float:
        return float(np.exp(rng.uniform(np.log(low), np.log(high))))

    return Draw(field, ((low, high),), f"log-uniform {low:g}–{high:g}", why, sample)


def _span(field: str, low: tuple[float, float], extra: tuple[float, float], why: str) -> Draw:
    """A (min, max) pair: min uniform in ``low``, max = min + uniform in ``extra``."""

    def sample(rng: np.random.Generator, _: Mapping[str, Any]) -> tuple[float, float]:
        lo = float(rng.uniform(*low))
        return lo, lo + float(rng.uniform(*extra))

    text = f"min uniform {low[0]:g}–{low[1]:g}, max = min + uniform {extra[0]:g}–{extra[1]:g}"
    return Draw(field, (low, (low[0] + extra[0], low[1] + extra[1])), text, why, sample)


def _colour(field: str, channels: tuple[tuple[float, float], ...], why: str) -> Draw:
    def sample(rng: np.random.Generator, _: Mapping[str, Any]) -> tuple[float, ...]:
        return tuple(float(rng.uniform(lo, hi)) for lo, hi in channels)

    text = "R, G, B each uniform " + ", ".join(f"{lo:g}–{hi:g}" for lo, hi in channels)
    return Draw(field, channels, text, why, sample)


def _neutral(
    field: str, level: tuple[float, float], green: tuple[float, float], blue: tuple[float, float], why: str
) -> Draw:
    """A colour near grey: R = level, G and B = R times their own ratio (no purple gutters)."""

    def sample(rng: np.random.Generator, _: Mapping[str, Any]) -> tuple[float, float, float]:
        red = float(rng.uniform(*level))
        return red, min(1.0, red * float(rng.uniform(*green))), min(1.0, red * float(rng.uniform(*blue)))

    top = level[1]
    bounds = (
        level,
        (level[0] * green[0], min(1.0, top * green[1])),
        (level[0] * blue[0], min(1.0, top * blue[1])),
    )
    ratios = f"G = R × uniform {green[0]:g}–{green[1]:g}, B = R × uniform {blue[0]:g}–{blue[1]:g}"
    text = f"R uniform {level[0]:g}–{top:g}; {ratios}"
    return Draw(field, bounds, text, why, sample)


def _transitions(drawn: Mapping[str, Any]) -> int:
    return int(drawn["n_sessions"]) - 1


def _jitter(rng: np.random.Generator, n: int) -> np.ndarray:
    """Week-to-week wobble of a schedule: a factor uniform in 0.85-1.15 per transition."""
    return rng.uniform(0.85, 1.15, n)


def _growth_speed(rng: np.random.Generator, drawn: Mapping[str, Any]) -> tuple[float, ...]:
    n = _transitions(drawn)
    trend = np.linspace(rng.uniform(0.6, 1.6), rng.uniform(0.3, 1.4), n)
    return tuple(float(v) for v in trend * _jitter(rng, n))


def _ripening_speed(rng: np.random.Generator, drawn: Mapping[str, Any]) -> tuple[float, ...]:
    n = _transitions(drawn)
    onset = rng.integers(0, n)
    slow, fast = rng.uniform(0.1, 0.6), rng.uniform(0.8, 2.2)
    level = np.where(np.arange(n) < onset, slow, fast)
    return tuple(float(v) for v in level * _jitter(rng, n))


def _harvest_rates(rng: np.random.Generator, drawn: Mapping[str, Any]) -> tuple[float, ...]:
    n = _transitions(drawn)
    onset = rng.integers(0, n)
    rates = np.where(np.arange(n) < onset, rng.uniform(0.0, 0.05, n), rng.uniform(0.1, 0.45, n))
    rates[rng.integers(onset, n)] = rng.uniform(0.45, 0.75)
    return tuple(float(v) for v in rates)


def _n_sessions(rng: np.random.Generator, _: Mapping[str, Any]) -> int:
    return int(rng.integers(5, 9))


DRAWS: tuple[Draw, ...] = (
    # --- season
    Draw("n_sessions", ((5, 8),), "integer uniform 5–8", "seasons of 5–8 weekly scans", _n_sessions),
    # --- plants and leaves
    _uniform("plant_spacing", 0.16, 0.26, "planting density differs between growers"),
    _uniform("leaves_per_plant", 4.0, 11.0, "canopy density: how much of the fruit leaves hide"),
    _span("leaflet_length", (0.035, 0.055), (0.015, 0.04), "leaf size differs by cultivar and plant age"),
    _uniform("leaflet_width_ratio", 0.55, 0.85, "leaf shape: narrow to round leaflets"),
    _span("petiole_length", (0.05, 0.10), (0.07, 0.16), "plant size: how far leaves reach over the fruit"),
    _span("leaf_elevation_deg", (20.0, 40.0), (30.0, 50.0), "plant habit: spreading to upright"),
    _span("leaf_droop", (1.0, 3.5), (4.0, 10.0), "leaf shape: flat to drooping leaflets"),
    _colour("leaf_colour", ((0.08, 0.22), (0.28, 0.50), (0.05, 0.16)), "leaf colour: cultivar, nutrition"),
    _uniform("old_leaf_fraction", 0.03, 0.25, "yellow and red-brown leaves: plant age, stress"),
    _uniform("runners_per_plant", 0.0, 1.0, "runners: cultivar and how often they are cut"),
    _uniform("flowers_per_truss", 0.1, 1.0, "flowering: white clutter near the fruit"),
    _uniform("trusses_per_plant", 2.0, 4.5, "how many clusters the fruit share"),
    # --- fruit
    _uniform("fruit_per_metre", 60.0, 130.0, "crop load: how crowded the clusters are"),
    _span("fruit_radius", (0.004, 0.007), (0.013, 0.024), "fruit size differs by cultivar"),
    _span("fruit_elongation", (0.95, 1.15), (0.25, 0.6), "fruit shape: round to conical cultivars"),
    _uniform("fruit_irregularity", 0.5, 1.6, "fruit shape: smooth to lobed cross-sections"),
    _span("pedicel_length", (0.015, 0.03), (0.03, 0.06), "how far fruit hang from the truss"),
    _uniform("cluster_pull", 0.3, 0.7, "how tightly a truss's fruit pack"),
    _colour("ripe_colour", ((0.68, 0.92), (0.08, 0.25), (0.06, 0.18)), "ripe colour: orange-red to red"),
    _colour(
        "overripe_colour", ((0.40, 0.65), (0.02, 0.10), (0.03, 0.10)), "fully ripe colour: red to dark red"
    ),
    # --- week-to-week dynamics
    _uniform("growth_per_week", 0.2, 0.5, "growth rate: temperature, cultivar"),
    Draw(
        "growth_speed",
        ((0.255, 1.84),),
        "per transition: linear from uniform 0.6–1.6 to uniform 0.3–1.4, × uniform 0.85–1.15 each week",
        "growth speeds up or slows over a season and from week to week",
        _growth_speed,
    ),
    _span("ripening_per_week", (0.08, 0.22), (0.1, 0.3), "ripening rate and its spread between fruit"),
    Draw(
        "ripening_speed",
        ((0.085, 2.53),),
        "onset transition uniform 0…T−1 (T = n_sessions − 1); before it uniform 0.1–0.6, from it "
        "uniform 0.8–2.2 (one level each per season), × uniform 0.85–1.15 each week",
        "ripening starts late in some seasons and runs at another speed",
        _ripening_speed,
    ),
    Draw(
        "harvest_rates",
        ((0.0, 0.75),),
        "onset transition uniform 0…T−1; before it uniform 0–0.05, from it uniform 0.1–0.45 per week; "
        "one week from the onset on (uniform) is the peak, uniform 0.45–0.75",
        "picking starts at another week and takes another share",
        _harvest_rates,
    ),
    _uniform("new_fruit_rate", 0.03, 0.2, "fruit set: how many fruit appear each week"),
    _log_uniform("truss_sway", 0.002, 0.012, "how much trusses move between weeks"),
    _uniform("big_move_probability", 0.0, 0.15, "how often a truss is re-arranged (picking, work)"),
    _uniform("big_move", 0.015, 0.05, "how far a re-arranged truss moves"),
    _uniform("fruit_swing_deg", 3.0, 12.0, "how much fruit swing on their pedicels"),
    _uniform("fruit_spin_deg", 10.0, 45.0, "how much fruit turn about their axis"),
    _uniform("leaf_jitter_deg", 3.0, 12.0, "how much leaves move between weeks"),
    _uniform("leaf_turnover", 0.05, 0.25, "how many leaves are replaced (growth, leaf removal)"),
    # --- light (each session draws its own light from these ranges)
    _span("sun_elevation_deg", (15.0, 40.0), (20.0, 50.0), "time of day and of year of the scans"),
    _span("light_gain", (0.6, 1.1), (0.15, 0.7), "overcast to sunny sessions, the camera's exposure"),
    _span("ambient", (0.3, 0.55), (0.1, 0.35), "diffuse light: glasshouse, tunnel, open field"),
    _uniform("light_tint", 0.02, 0.15, "white balance of the scanner's camera"),
    _uniform("colour_noise", 3.0, 10.0, "camera noise"),
    # --- scanner
    _log_uniform("angular_step_deg", 0.09, 0.2, "point density: the scan resolution chosen"),
    _uniform("scanner_offset", 0.6, 1.3, "tripod distance from the row: path width"),
    _uniform("scanner_height", 1.25, 1.9, "tripod height: view angle onto the fruit"),
    _uniform("scanner_spacing", 1.0, 3.0, "positions along the row: 1 or 2 per side over 2 m"),
    _uniform("scanner_jitter", 0.03, 0.15, "how carefully the tripod is placed each week"),
    _log_uniform("range_noise", 0.0002, 0.0008, "scanner model and its range noise"),
    _log_uniform("range_noise_per_m", 0.0001, 0.0004, "scanner model: noise growing with range"),
    _uniform("grazing_cutoff_deg", 78.0, 86.0, "returns lost at grazing incidence"),
    _uniform("mixed_pixel_fraction", 0.1, 0.4, "mixed pixels at depth edges"),
    _log_uniform("position_error_m", 0.0002, 0.0012, "how well the positions of a session are registered"),
    _log_uniform("position_error_deg", 0.002, 0.01, "... in rotation"),
    # --- leaves again (drawn last, so that adding them left every earlier draw as it was)
    _uniform("leaflet_roll_deg", 0.0, 80.0, "leaflets twisted about the midrib, up to edge-on: habit, heat"),
    _uniform("leaflet_cup", 5.0, 30.0, "leaflets flat to folded along the midrib: cultivar, water stress"),
    # --- the growing system (drawn last again)
    _uniform("gutter_width", 0.15, 0.32, "gutter or table-top trough width"),
    _uniform("gutter_depth", 0.08, 0.2, "trough depth: how far the walls hang below the plants"),
    _uniform("gutter_height", 0.75, 1.3, "height of the table top above the path"),
    _neutral("gutter_colour", (0.04, 0.92), (0.88, 1.05), (0.72, 1.1), "black to white, cream, aged"),
    _neutral("bag_colour", (0.08, 0.95), (0.65, 1.02), (0.4, 1.0), "white or black grow bags, bare coir"),
    _neutral("floor_colour", (0.06, 0.8), (0.8, 1.02), (0.55, 1.0), "black mat, white cover, concrete, soil"),
    _neutral("post_colour", (0.25, 0.8), (0.95, 1.05), (0.95, 1.1), "steel, galvanised or painted posts"),
)


def role_of(seed: int) -> str | None:
    """The role whose seed range holds ``seed`` (None: no member of the family)."""
    return next((role for role, seeds in ROLE_SEEDS.items() if seed in seeds), None)


def role_seeds(role: str, count: int) -> list[int]:
    """The first ``count`` seeds of ``role``: the members a benchmark or a training run uses."""
    _check_role_name(role)
    return list(ROLE_SEEDS[role][:count])


def _check_role_name(role: str) -> None:
    if role not in ROLE_SEEDS:
        raise FruitpipeError(f"unknown family role {role!r} (use {', '.join(ROLE_SEEDS)})")


def _ranges() -> str:
    return ", ".join(f"{role} {seeds.start}-{seeds.stop - 1}" for role, seeds in ROLE_SEEDS.items())


def draw_values(seed: int) -> dict[str, Any]:
    """The drawn fields of member ``seed`` (no role check, no size): {field: value}."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_PARAMETER_STREAM,)))
    drawn: dict[str, Any] = {}
    for draw in DRAWS:
        drawn[draw.field] = draw.sample(rng, drawn)
    return drawn


def draw_params(seed: int, role: str, preset: str = "demo") -> SynthParams:
    """The parameters of member ``seed`` at the preset's size; a seed of another role is refused."""
    _check_role_name(role)
    own = role_of(seed)
    if own is None:
        raise FruitpipeError(f"family seed {seed} is no member (seeds: {_ranges()})")
    if own != role:
        raise FruitpipeError(f"family seed {seed} is a {own} seed, not a {role} one (seeds: {_ranges()})")
    if preset not in PRESETS:
        raise FruitpipeError(f"unknown synth preset {preset!r} (use {', '.join(PRESETS)})")
    base, demo = PRESETS[preset], PRESETS["demo"]
    drawn = draw_values(seed)
    for name in SCALED_BY_PRESET:
        drawn[name] *= getattr(base, name) / getattr(demo, name)
    params = replace(base, **drawn)
    params.validate()
    return params


def member_params(member: str, role: str, preset: str = "demo") -> tuple[SynthParams, int]:
    """(parameters, season seed) of a member named ``demo`` or by its seed, at the preset's size."""
    _check_role_name(role)
    if member == DEMO_MEMBER:
        if role != DEMO_ROLE:
            raise FruitpipeError(f"family member {DEMO_MEMBER!r} is a {DEMO_ROLE} member, not a {role} one")
        if preset not in PRESETS:
            raise FruitpipeError(f"unknown synth preset {preset!r} (use {', '.join(PRESETS)})")
        return PRESETS[preset], DEMO_SEED
    try:
        seed = int(member)
    except ValueError:
        raise FruitpipeError(
            f"family member {member!r}: use {DEMO_MEMBER!r} or a seed ({_ranges()})"
        ) from None
    return draw_params(seed, role, preset), seed
