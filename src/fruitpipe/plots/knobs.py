"""A figure's knobs from ``--settings``: each ``fruitpipe report`` action names the config
keys it reads, and gets them as attributes of its arguments, typed, before drawing."""

from __future__ import annotations

import argparse

# attribute the draw function reads -> (config section, key, type)
Knobs = dict[str, tuple[str, str, type]]


def read_knobs(args: argparse.Namespace, figure: str, knobs: Knobs) -> None:
    """Set each knob on ``args`` from its ``--settings`` (None stays None)."""
    from fruitpipe.settings import read_settings

    settings = read_settings(args.settings, f"report {figure}")
    for name, (section, key, kind) in knobs.items():
        value = settings[section][key]
        setattr(args, name, None if value is None else kind(value))
