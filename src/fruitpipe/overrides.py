"""Typed values for nested ``--config`` overrides.

Snakemake reads a top-level ``--config seed=1`` as a number, but a nested mapping
(``--config segment='{self_train_epochs: 4}'``) with YAML's base loader, which keeps every leaf
a string, so the schema would refuse ``'4'`` as an integer. Where the base configuration holds
a number or a boolean, a string override is read as one; strings, paths, keys the base does not
have and text that is no such value stay as given, for the schema to judge.
"""

from __future__ import annotations

from collections.abc import Mapping, MutableMapping
from typing import Any


def _typed(value: str, default: bool | int | float) -> Any:
    """``value`` as a boolean when the default is one, else as a number; as given when it is
    neither (YAML alone would keep ``1e-3`` a string)."""
    if isinstance(default, bool):
        import yaml

        parsed = yaml.safe_load(value) if value.strip() else value
        return parsed if isinstance(parsed, bool) else value
    for number in (int, float):
        try:
            return number(value)
        except ValueError:
            pass
    return value


def _typed_like(value: Any, default: Any) -> Any:
    if isinstance(value, MutableMapping) and isinstance(default, Mapping):
        typed_overrides(value, default)
        return value
    if isinstance(value, list) and isinstance(default, list) and default:
        return [_typed_like(item, default[0]) for item in value]
    if isinstance(value, str) and isinstance(default, bool | int | float):
        return _typed(value, default)
    return value


def typed_overrides(config: MutableMapping[str, Any], base: Mapping[str, Any]) -> None:
    """Turn, in place, each string leaf of ``config`` whose key holds a number or a boolean in
    ``base`` into the value its YAML text means."""
    for key, value in config.items():
        if key in base:
            config[key] = _typed_like(value, base[key])
