"""The synthetic strawberry-row generator: the embedded demo season.

``generate_season(make_params("tiny"), seed)`` simulates and scans a season in memory;
``write_season(season, out_dir, sheet)`` writes it as the scanner files the sessions sheet
names. ``member_params("300001", "test")`` gives a member of the family of seasons (its
parameters drawn from documented distributions, and its seed). See docs/synth.md for the model.
"""

from fruitpipe.synth.family import draw_params, member_params, role_seeds
from fruitpipe.synth.params import PRESETS, SynthParams, make_params
from fruitpipe.synth.season import Season, Session, generate_season
from fruitpipe.synth.writers import write_season

__all__ = [
    "PRESETS",
    "Season",
    "Session",
    "SynthParams",
    "draw_params",
    "generate_season",
    "make_params",
    "member_params",
    "role_seeds",
    "write_season",
]
