"""Every knob of the synthetic row, with the two presets (``demo`` and ``tiny``).

Lengths are metres, angles degrees, rates per week. A preset is a frozen dataclass so a
season is fully described by (preset, overrides, seed); ``--set key=value`` and the config's
``synth.overrides`` replace single fields, checked against the field's type.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import yaml

from fruitpipe.errors import FruitpipeError


@dataclass(frozen=True)
class SynthParams:
    """Parameters of the row, its week-to-week evolution and the scanner (see docs/synth.md)."""

    # --- season -----------------------------------------------------------------------
    n_sessions: int = 4
    start_date: str = "2026-03-02"
    days_between_sessions: int = 7
    roles: tuple[str, ...] = ("train", "val", "test", "test")
    formats: tuple[str, ...] = ("e57", "ply", "las", "laz")
    # --- row --------------------------------------------------------------------------
    row_length: float = 2.0
    plant_spacing: float = 0.20
    gutter_width: float = 0.20
    gutter_depth: float = 0.12
    gutter_height: float = 1.0  # top lip of the gutter above the floor
    floor_half_width: float = 0.15  # floor band either side of the row that gets scanned
    gutter_colour: tuple[float, float, float] = (0.60, 0.61, 0.60)  # albedo of the gutter walls
    bag_colour: tuple[float, float, float] = (0.86, 0.86, 0.83)  # ... of the substrate bag on top
    floor_colour: tuple[float, float, float] = (0.74, 0.74, 0.70)  # ... of the ground cover
    post_colour: tuple[float, float, float] = (0.55, 0.56, 0.58)  # ... of the gutter's support posts
    leaves_per_plant: float = 7.0
    leaflet_length: tuple[float, float] = (0.045, 0.075)
    leaflet_width_ratio: float = 0.7  # leaflet width / length
    petiole_length: tuple[float, float] = (0.08, 0.20)
    leaf_elevation_deg: tuple[float, float] = (30.0, 75.0)  # petiole angle above the horizontal
    leaf_droop: tuple[float, float] = (2.0, 9.0)  # curvature of a leaflet along its midrib (1/m)
    leaflet_cup: float = 10.0  # largest curvature across a leaflet (1/m, per leaf uniform ±)
    leaflet_roll_deg: float = 0.0  # largest twist of a leaflet about its midrib (per leaflet uniform ±)
    leaf_colour: tuple[float, float, float] = (0.14, 0.40, 0.10)  # albedo of a young leaf's upper side
    old_leaf_fraction: float = 0.1  # share of leaves that are old (yellow or red-brown)
    runners_per_plant: float = 0.4
    flowers_per_truss: float = 0.5
    # --- fruit ------------------------------------------------------------------------
    fruit_per_metre: float = 100.0
    trusses_per_plant: float = 3.0
    fruit_radius: tuple[float, float] = (0.005, 0.025)  # half the tip-to-calyx length
    fruit_elongation: tuple[float, float] = (1.05, 1.5)  # length / equatorial diameter
    fruit_irregularity: float = 1.0  # scale of the cross-section's 2nd and 3rd harmonics
    ripe_colour: tuple[float, float, float] = (0.80, 0.15, 0.12)  # skin albedo of a ripe fruit
    overripe_colour: tuple[float, float, float] = (0.55, 0.05, 0.06)  # ... and of a fully ripe one
    pedicel_length: tuple[float, float] = (0.02, 0.07)
    cluster_pull: float = 0.5  # how far gravity draws a truss's fruit together (0-1) before contacts
    # --- week-to-week dynamics ---------------------------------------------------------
    growth_per_week: float = 0.35  # fraction of the remaining growth gained per week
    growth_speed: tuple[float, ...] = (1.0,)  # weeks of growth per transition (the last repeats)
    ripening_per_week: tuple[float, float] = (0.15, 0.35)
    ripening_speed: tuple[float, ...] = (1.0,)  # weeks of ripening per transition (the last repeats)
    harvest_rates: tuple[float, ...] = (0.19, 0.72, 0.25)  # fraction removed per transition
    new_fruit_rate: float = 0.10  # new fruit per week, as a fraction of the current count
    truss_sway: float = 0.005  # per-axis std of a truss's weekly displacement
    big_move_probability: float = 0.06  # chance a truss is re-arranged (moved much more)
    big_move: float = 0.03  # per-axis std of a re-arrangement
    fruit_swing_deg: float = 6.0  # std of the weekly tilt change of a fruit
    fruit_spin_deg: float = 25.0  # std of the weekly spin of a fruit about its axis
    leaf_jitter_deg: float = 6.0
    leaf_turnover: float = 0.12  # fraction of leaves replaced per week
    # --- illumination -----------------------------------------------------------------
    sun_elevation_deg: tuple[float, float] = (25.0, 75.0)
    light_gain: tuple[float, float] = (0.75, 1.15)
    light_tint: float = 0.08  # per-channel multiplicative white-balance change
    ambient: tuple[float, float] = (0.45, 0.7)
    colour_noise: float = 6.0  # std of per-point colour noise, in 0-255 units
    shadows: bool = True
    # --- scanner ----------------------------------------------------------------------
    angular_step_deg: float = 0.13  # the density knob: one point per step at best
    scanner_offset: float = 0.9  # distance of each scanner position from the row axis
    scanner_height: float = 1.55
    scanner_spacing: float = 2.5  # along the row, per side
    scanner_jitter: float = 0.08
    oversampling: float = 3.0  # surface samples per angular bin before visibility
    range_noise: float = 0.0004  # std of the range error at 0 m ...
    range_noise_per_m: float = 0.0002  # ... plus this per metre of range
    grazing_cutoff_deg: float = 82.0  # incidence beyond which returns are lost
    mixed_pixel_fraction: float = 0.25  # share of depth-edge bins returning a range in between
    position_error_m: float = 0.0005  # per-axis std of the error in registering one position to the others
    position_error_deg: float = 0.005
    e57_local_frames: bool = True  # E57: each scan in its own frame with its pose
    # --- misalignment (registration tests) --------------------------------------------
    misalign_translation_m: float = 0.0
    misalign_rotation_deg: float = 0.0

    def validate(self) -> None:
        """Reject values that would make no sense (a one-line user error)."""
        problems = []
        if self.n_sessions < 1:
            problems.append("n_sessions must be >= 1")
        if self.row_length <= 0 or self.plant_spacing <= 0:
            problems.append("row_length and plant_spacing must be > 0")
        if not self.roles or not self.formats:
            problems.append("roles and formats must not be empty")
        try:
            dt.date.fromisoformat(self.start_date)
        except ValueError:
            problems.append(f"start_date {self.start_date!r} is not an ISO date (YYYY-MM-DD)")
        odd_roles = [r for r in self.roles if r not in ("train", "val", "test", "")]
        if odd_roles:
            problems.append(f"unknown roles {odd_roles} (use train, val, test or an empty role)")
        bad = [f for f in self.formats if f not in ("e57", "ply", "las", "laz")]
        if bad:
            problems.append(f"unknown formats {bad} (use e57, ply, las, laz)")
        lo, hi = self.fruit_radius
        if not 0 < lo <= hi:
            problems.append("fruit_radius must be (min, max) with 0 < min <= max")
        if self.angular_step_deg <= 0 or self.oversampling < 1:
            problems.append("angular_step_deg must be > 0 and oversampling >= 1")
        if not 0 <= self.mixed_pixel_fraction <= 1 or not 0 <= self.cluster_pull <= 1:
            problems.append("mixed_pixel_fraction and cluster_pull must be in [0, 1]")
        if min(self.range_noise, self.range_noise_per_m, self.position_error_m, self.position_error_deg) < 0:
            problems.append("noise and position errors must be >= 0")
        if any(not 0 <= r <= 1 for r in self.harvest_rates) or not self.harvest_rates:
            problems.append("harvest_rates must be fractions in [0, 1]")
        speeds = self.growth_speed + self.ripening_speed
        if not self.growth_speed or not self.ripening_speed or min(speeds) < 0:
            problems.append("growth_speed and ripening_speed must be non-empty and >= 0")
        ranges = ("leaflet_length", "petiole_length", "leaf_elevation_deg", "leaf_droop", "sun_elevation_deg")
        odd_ranges = [n for n in ranges if not getattr(self, n)[0] <= getattr(self, n)[1]]
        if odd_ranges:
            problems.append(f"{', '.join(odd_ranges)} must be (min, max) with min <= max")
        colours = {
            name: getattr(self, name) for name in self.__dataclass_fields__ if name.endswith("_colour")
        }
        odd_colours = [n for n, c in colours.items() if len(c) != 3 or not all(0 <= v <= 1 for v in c)]
        if odd_colours:
            problems.append(f"{', '.join(odd_colours)} must be three values in [0, 1]")
        if not 0 <= self.old_leaf_fraction <= 1:
            problems.append("old_leaf_fraction must be in [0, 1]")
        if self.leaflet_cup < 0 or not 0 <= self.leaflet_roll_deg <= 90:
            problems.append("leaflet_cup must be >= 0 and leaflet_roll_deg in [0, 90]")
        if self.leaflet_width_ratio <= 0 or self.fruit_irregularity < 0:
            problems.append("leaflet_width_ratio must be > 0 and fruit_irregularity >= 0")
        if self.misalign_translation_m < 0 or not 0 <= self.misalign_rotation_deg <= 180:
            problems.append("misalignment must be >= 0 (rotation at most 180 degrees)")
        if problems:
            raise FruitpipeError("synth parameters: " + "; ".join(problems))


PRESETS: dict[str, SynthParams] = {
    "demo": SynthParams(),
    # A 0.4 m row with two plants: ~10-20 k points a session, generated in well under 2 s.
    "tiny": SynthParams(row_length=0.4, angular_step_deg=0.3, scanner_spacing=1.0),
}


def _coerce(name: str, current: Any, value: Any) -> Any:
    """Turn a config/CLI value into the type of the field it replaces."""
    if isinstance(value, str):
        try:
            parsed = yaml.safe_load(value) if value.strip() else value
        except (yaml.YAMLError, ValueError):
            parsed = value
        # a text field keeps its text unless it was quoted (YAML would turn a date into a date)
        value = parsed if not isinstance(current, str) or isinstance(parsed, str) else value
    try:
        if isinstance(current, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(current, tuple):
            items = list(value) if isinstance(value, (list, tuple)) else [value]
            kind = type(current[0]) if current else str
            return tuple(kind(v) for v in items)
        if isinstance(current, (int, float)):
            if isinstance(value, bool):
                raise TypeError
            return type(current)(value)
        return str(value)
    except (TypeError, ValueError):
        raise FruitpipeError(
            f"synth parameter {name}: cannot use {value!r} (expected {type(current).__name__})"
        ) from None


def make_params(preset: str = "demo", overrides: Mapping[str, Any] | None = None) -> SynthParams:
    """The preset with ``overrides`` applied and validated."""
    if preset not in PRESETS:
        raise FruitpipeError(f"unknown synth preset {preset!r} (use {', '.join(PRESETS)})")
    return with_overrides(PRESETS[preset], overrides)


def with_overrides(base: SynthParams, overrides: Mapping[str, Any] | None) -> SynthParams:
    """``base`` with single fields replaced (each checked against the field's type) and validated."""
    known = {f.name for f in fields(SynthParams)}
    changes = {}
    for name, value in (overrides or {}).items():
        if name not in known:
            raise FruitpipeError(f"unknown synth parameter {name!r}")
        changes[name] = _coerce(name, getattr(base, name), value)
    params = replace(base, **changes)
    params.validate()
    return params


def scheduled(values: tuple[float, ...], transition: int) -> float:
    """A per-transition schedule's value (transition 0: first to second session; the last repeats)."""
    return values[min(transition, len(values) - 1)]


@dataclass(frozen=True)
class PlannedSession:
    """Name, date, role and file format of one session, known before the season is generated."""

    name: str
    date: str
    role: str
    format: str


def planned_sessions(params: SynthParams) -> list[PlannedSession]:
    """Every session a season of these parameters has, without simulating it (the workflow plans
    its jobs from it; the generator names its sessions from it)."""
    start = dt.date.fromisoformat(params.start_date)
    return [
        PlannedSession(
            name=f"week{i + 1}",
            date=(start + dt.timedelta(days=i * params.days_between_sessions)).isoformat(),
            role=params.roles[min(i, len(params.roles) - 1)],
            format=params.formats[i % len(params.formats)],
        )
        for i in range(params.n_sessions)
    ]
