"""Typed values for nested ``--config`` overrides.

Snakemake reads a top-level ``--config seed=1`` as a number, but a nested mapping
(``--config segment='{self_train_epochs: 4}'``) with YAML's base loader, which keeps every leaf
a string, so the schema would refuse ``'4'`` as an integer. Where the config schema allows a
number or a boolean and no string, a string override is read as one; strings, keys the schema
does not know and text that is no such value stay as given, for the schema to judge.
"""

from __future__ import annotations

from collections.abc import Mapping, MutableMapping
from typing import Any

from fruitpipe.settings import config_schema

SCALARS = {"boolean", "integer", "number"}


def _resolved(schema: Mapping[str, Any]) -> Mapping[str, Any]:
    ref = schema.get("$ref", "")
    return config_schema()["$defs"][ref.rsplit("/", 1)[1]] if ref.startswith("#/$defs/") else schema


def _types(schema: Mapping[str, Any]) -> set[str]:
    """Every JSON type ``schema`` allows, over its ``oneOf`` alternatives too."""
    schema = _resolved(schema)
    declared = schema.get("type", [])
    types = {declared} if isinstance(declared, str) else set(declared)
    for alternative in schema.get("oneOf", []):
        types |= _types(alternative)
    return types


def _field(schema: Mapping[str, Any], key: str) -> Mapping[str, Any] | None:
    schema = _resolved(schema)
    if key in schema.get("properties", {}):
        return schema["properties"][key]
    extra = schema.get("additionalProperties")
    return extra if isinstance(extra, Mapping) else None


def _scalar(value: str, types: set[str]) -> Any:
    """``value`` as the boolean or number it spells, when ``types`` allow that; else as given
    (YAML alone would keep ``1e-3`` a string)."""
    if "boolean" in types and value.strip().lower() in ("true", "false"):
        return value.strip().lower() == "true"
    parsers = (int, float) if "number" in types else (int,) if "integer" in types else ()
    for parse in parsers:
        try:
            return parse(value)
        except ValueError:
            pass
    return value


def _typed_like(value: Any, schema: Mapping[str, Any]) -> Any:
    if isinstance(value, MutableMapping):
        typed_overrides(value, schema)
        return value
    if isinstance(value, list) and "items" in _resolved(schema):
        return [_typed_like(item, _resolved(schema)["items"]) for item in value]
    types = _types(schema)
    if isinstance(value, str) and types & SCALARS and "string" not in types:
        return _scalar(value, types)
    return value


def typed_overrides(config: MutableMapping[str, Any], schema: Mapping[str, Any] | None = None) -> None:
    """Turn, in place, each string leaf of ``config`` where ``schema`` (default: the config
    schema) allows a number or a boolean but no string into the value it spells."""
    schema = config_schema() if schema is None else schema
    for key, value in config.items():
        field = _field(schema, key)
        if field is not None:
            config[key] = _typed_like(value, field)
