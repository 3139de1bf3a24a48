"""A step's settings: the config schema's sections, defaults filled, checked like Snakemake checks them.

Every step that has knobs takes ``--settings``: a mapping laid out like config/config.yaml
(``{"baselines": {"riccardi": {"gate": 0.2}}}``), given as JSON text or as a JSON/YAML file
(config/config.yaml itself will do). The workflow passes the sections a rule's step reads,
already resolved; by hand a partial mapping is enough. Either way the step validates it
against src/fruitpipe/schemas/config.schema.yaml and fills every missing key with the schema's
default, so the schema is the one source of the defaults, for the workflow and by hand.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from fruitpipe.errors import FruitpipeError

# Package data, so an installed fruitpipe (not only a source checkout) fills and checks its settings.
SCHEMA_PATH = Path(__file__).resolve().parent / "schemas" / "config.schema.yaml"


@functools.cache
def config_schema() -> dict[str, Any]:
    """The config schema (read once)."""
    import yaml

    try:
        return yaml.safe_load(SCHEMA_PATH.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FruitpipeError(f"{SCHEMA_PATH}: cannot read the config schema ({exc.strerror})") from exc


def _validator_class():
    """Draft 2020-12 that fills each missing property with (a copy of) its default first."""
    from jsonschema import Draft202012Validator, validators

    check_properties = Draft202012Validator.VALIDATORS["properties"]

    def fill_then_check(validator, properties, instance, schema):
        if isinstance(instance, dict):
            for name, subschema in properties.items():
                if "default" in subschema:
                    instance.setdefault(name, copy.deepcopy(subschema["default"]))
        yield from check_properties(validator, properties, instance, schema)

    return validators.extend(Draft202012Validator, {"properties": fill_then_check})


def _where(path: Any) -> str:
    return ".".join(str(part) for part in path) or "settings"


def resolve(values: Mapping[str, Any], what: str = "settings") -> dict[str, Any]:
    """A deep copy of ``values`` (config layout) with every default filled, checked against the
    schema; the first problem is one line naming the key. ``sessions`` is not required here."""
    schema = {key: value for key, value in config_schema().items() if key != "required"}
    resolved = copy.deepcopy(dict(values))
    error = next(
        iter(
            sorted(_validator_class()(schema).iter_errors(resolved), key=lambda e: [str(p) for p in e.path])
        ),
        None,
    )
    if error is not None:
        raise FruitpipeError(f"{what}: {_where(error.absolute_path)}: {error.message}")
    return resolved


def section_defaults(path: str) -> dict[str, Any]:
    """The defaults of one section, e.g. ``"matcher.support"`` (for the settings dataclasses)."""
    resolved = resolve({})
    for key in path.split("."):
        resolved = resolved[key]
    return resolved


def preset_defaults(block: str) -> dict[str, Any]:
    """The defaults of one block (``model``, ``train``, ``infer``) of a segmentation preset."""
    return resolve({"segment": {"presets": {"p": {}}}})["segment"]["presets"]["p"][block]


def read_settings(text: str, what: str) -> dict[str, Any]:
    """``--settings`` as given: JSON text, or the path of a JSON or YAML file; resolved."""
    import yaml

    path = Path(text)
    if not text.lstrip().startswith("{") and path.suffix in (".json", ".yaml", ".yml"):
        try:
            raw = yaml.safe_load(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise FruitpipeError(f"{path}: cannot read settings ({exc.strerror})") from exc
        except yaml.YAMLError as exc:
            raise FruitpipeError(f"{path}: settings are not valid YAML/JSON ({exc})") from exc
        source = str(path)
    else:
        try:
            raw = json.loads(text) if text.strip() else {}
        except json.JSONDecodeError as exc:
            raise FruitpipeError(
                f"{what}: --settings is neither a JSON object nor a .json/.yaml file ({exc})"
            ) from exc
        source = f"{what} --settings"
    if not isinstance(raw, dict):
        raise FruitpipeError(f"{source}: settings must be a mapping laid out like config/config.yaml")
    return resolve(raw, source)


def add_settings_argument(parser: Any, sections: str) -> None:
    """The ``--settings`` option of a step that reads the given config sections."""
    parser.add_argument(
        "--settings",
        default="{}",
        metavar="JSON|FILE",
        help=f"config sections {sections} (JSON, or a JSON/YAML file such as config/config.yaml); "
        "missing keys take the schema defaults",
    )


def from_schema(path: str | Callable[[], dict[str, Any]]):
    """Class decorator (under ``@dataclass``): the defaults of the fields named in a schema section
    come from the schema, and the class must name every key of that section."""

    def decorate(cls: type) -> type:
        defaults = path() if callable(path) else section_defaults(path)
        annotated = set(cls.__dict__.get("__annotations__", {}))
        missing = sorted(set(defaults) - annotated)
        if missing:
            raise TypeError(f"{cls.__name__} lacks the settings {', '.join(missing)} of its schema section")
        for name, value in defaults.items():
            if isinstance(value, dict):  # a nested section: its own dataclass, a field of this one
                continue
            if name in cls.__dict__:
                raise TypeError(f"{cls.__name__}.{name}: the default belongs to the schema, not the class")
            if isinstance(value, list) and str(cls.__annotations__[name]).startswith("tuple"):
                setattr(cls, name, tuple(value))
            elif isinstance(value, list):
                setattr(cls, name, dataclasses.field(default_factory=functools.partial(copy.deepcopy, value)))
            else:
                setattr(cls, name, value)
        return cls

    return decorate


def build(cls: type, values: Mapping[str, Any], where: str) -> Any:
    """A settings dataclass from a resolved section: numbers cast to the field's type (an integer
    given for a float field stays a float, as the command-line flags made it), nested sections
    built recursively, unknown keys refused."""
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(values) - known)
    if unknown:
        raise FruitpipeError(f"{where}: unknown key(s) {', '.join(unknown)}")
    kwargs = {name: _cast(hints[name], value, f"{where}.{name}") for name, value in values.items()}
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise FruitpipeError(f"{where}: {exc}") from exc


def _cast(hint: Any, value: Any, where: str) -> Any:
    if dataclasses.is_dataclass(hint) and isinstance(value, Mapping):
        return build(hint, value, where)
    options = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    if value is None or isinstance(value, bool):
        return value
    if float in options and isinstance(value, int):
        return float(value)
    if typing.get_origin(hint) is tuple:
        return tuple(value)
    return value
