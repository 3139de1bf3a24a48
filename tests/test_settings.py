"""One source of every default: the config schema. config/config.yaml spells the schema's
defaults out, the settings dataclasses take theirs from it, a step run by hand fills what
its ``--settings`` leaves out from it, and a mistyped key stops the workflow at parse time."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import yaml
from conftest import run_snakemake, write_config

from fruitpipe.baselines.riccardi import RiccardiParams
from fruitpipe.cli import main
from fruitpipe.errors import FruitpipeError
from fruitpipe.growth.tracks import GapRule
from fruitpipe.matcher import settings as matcher_settings
from fruitpipe.overrides import typed_overrides
from fruitpipe.segment.settings import ClassicalConfig, SegmentConfig
from fruitpipe.settings import build, read_settings, resolve, section_defaults

CONFIG = Path(__file__).parents[1] / "config" / "config.yaml"


def config_yaml() -> dict:
    return yaml.safe_load(CONFIG.read_text())


def test_config_yaml_is_valid_and_complete():
    config = config_yaml()
    resolved = resolve(config)
    for mapping in (config, resolved):  # the tiny preset gives only what differs from the defaults
        mapping["segment"]["presets"].pop("tiny")
    assert resolved == config  # every key is known and given: nothing is filled in


def test_config_yaml_values_are_the_schema_defaults():
    config, defaults = config_yaml(), resolve({})
    for section in defaults:
        if section != "segment":
            assert config[section] == defaults[section], section
    segment = dict(config["segment"])
    presets = segment.pop("presets")
    assert presets["cpu"] == resolve({"segment": {"presets": {"cpu": {}}}})["segment"]["presets"]["cpu"]
    assert segment == {key: value for key, value in defaults["segment"].items() if key != "presets"}


@pytest.mark.parametrize(
    ("cls", "section"),
    [
        (matcher_settings.SupportConfig, "matcher.support"),
        (matcher_settings.NetworkConfig, "matcher.network"),
        (matcher_settings.MatcherAugmentation, "matcher.augment"),
        (RiccardiParams, "baselines.riccardi"),
        (ClassicalConfig, "segment.classical"),
    ],
)
def test_dataclass_defaults_are_the_schema_defaults(cls, section):
    assert dataclasses.asdict(cls()) == section_defaults(section)


def test_nested_and_partial_dataclass_defaults_are_the_schema_defaults():
    train = dataclasses.asdict(matcher_settings.MatcherTraining())
    assert {k: train[k] for k in section_defaults("matcher.train")} == section_defaults("matcher.train")
    assert dataclasses.asdict(GapRule()) == {
        k: section_defaults("growth")[k] for k in ("max_gap", "gap_distance")
    }
    preset = resolve({"segment": {"presets": {"p": {}}}})["segment"]["presets"]["p"]
    built = dataclasses.asdict(SegmentConfig())
    built["train"].pop("seed")  # set by --seed, not a config key
    for pair in ("scale", "keep"):
        built["train"]["augment"][pair] = list(built["train"]["augment"][pair])
    assert built == preset == config_yaml()["segment"]["presets"]["cpu"]


def test_partial_settings_get_the_defaults_and_a_file_works_too(tmp_path):
    given = read_settings('{"baselines": {"riccardi": {"gate": 0.2}}}', "match")
    assert given["baselines"]["riccardi"] == {**section_defaults("baselines.riccardi"), "gate": 0.2}
    assert given["matcher"] == section_defaults("matcher")
    path = tmp_path / "mine.yaml"
    path.write_text("growth: {max_gap: 3}\n")
    assert read_settings(str(path), "growth")["growth"]["max_gap"] == 3
    assert read_settings(str(CONFIG), "any step") == resolve(config_yaml())


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            '{"matcher": {"support": {"radius_m": 1}}}',
            "matcher.support: Additional properties are not allowed",
        ),
        ('{"baselines": {"riccardi": {"n_shells": 0}}}', "baselines.riccardi.n_shells: 0 is less than"),
        ('{"growth": {"method": "best"}}', "growth.method: 'best' is not one of"),
        ('{"segment": {"presets": {"x": {"train": {"epoch": 1}}}}}', "segment.presets.x.train"),
        ("[1]", "settings must be a mapping"),
        ("{oops", "--settings is neither a JSON object"),
    ],
)
def test_bad_settings_name_the_key(text, message):
    with pytest.raises(FruitpipeError) as caught:
        read_settings(text, "step")
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_build_casts_integers_of_float_fields():
    params = build(
        RiccardiParams, {**section_defaults("baselines.riccardi"), "gate": 1}, "baselines.riccardi"
    )
    assert isinstance(params.gate, float) and params.as_dict()["gate"] == 1.0
    with pytest.raises(FruitpipeError, match="unknown key"):
        build(RiccardiParams, {"gates": 1}, "baselines.riccardi")


def test_a_step_by_hand_refuses_a_mistyped_key(tmp_path, capsys):
    argv = ["growth", "tables", "--session", "a", "--date", "2024-01-01", "--fruits", "f", "--points", "p"]
    argv += ["--method", "nn", "--instances-name", "ground_truth", "--out-dir", str(tmp_path / "out")]
    assert main([*argv, "--settings", json.dumps({"growth": {"max_gaps": 2}})]) == 2
    err = capsys.readouterr().err
    assert "growth: Additional properties are not allowed ('max_gaps' was unexpected)" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "section",
    [
        {"segment": {"presets": {"cpu": {"infer": {"tile_widht": 0.2}}}}},
        {"reports": {}},
    ],
)
def test_a_config_typo_stops_the_workflow_at_parse_time(tmp_path, tiny_season, section):
    write_config(tmp_path, tiny_season / "sessions.tsv", **section)
    proc = run_snakemake(tmp_path, "--dry-run", check=False)
    assert proc.returncode != 0
    (typo,) = {key for value in _leaves(section) for key in [value]}
    assert f"'{typo}' was unexpected" in proc.stdout + proc.stderr
    assert not (tmp_path / "results").exists()


def _leaves(mapping: dict) -> list[str]:
    """The innermost key of a one-path mapping (the mistyped one)."""
    key, value = next(iter(mapping.items()))
    return _leaves(value) if isinstance(value, dict) and value else [key]


def test_an_installed_package_carries_the_schema(tmp_path):
    # Steps fill their defaults from the schema, so a wheel (not only a checkout) must ship it.
    import shutil
    import subprocess
    import sys
    import zipfile

    repo, project = CONFIG.parents[1], tmp_path / "project"  # built in a copy: the checkout stays clean
    shutil.copytree(repo / "src", project / "src", ignore=shutil.ignore_patterns("*.egg-info", "__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(repo / name, project / name)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
        + ["--wheel-dir", tmp_path, project],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("fruitpipe-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {"fruitpipe/schemas/config.schema.yaml", "fruitpipe/schemas/sessions.schema.yaml"} <= set(names)


def test_nested_config_overrides_take_the_types_the_schema_allows() -> None:
    """Snakemake hands nested ``--config`` values over as strings; where the config schema wants
    a number or a boolean they are read as one, everything else is left for the schema to judge."""
    config = {
        "seed": 1,
        "sessions": "row7/sessions.tsv",
        "segment": {
            "self_train": "false",
            "self_train_epochs": "4",
            "self_train_lr": "1e-3",
            "presets": {"cpu": {}},
        },
        "registration": {"voxel_size": "auto", "coarse_voxel_size": "0.02"},
        "report": {"section_start": "0.5"},  # number or null, null by default
        "synth": {"family_member": "300001"},  # a string is allowed: stays one
        "reid_eval": {"levels": ["0.2", "0.3"]},
        "pretrain": {"tied_pairs": "false"},
        "unknown": {"depth": "3"},
    }
    typed_overrides(config)
    assert config == {
        "seed": 1,
        "sessions": "row7/sessions.tsv",
        "segment": {
            "self_train": False,
            "self_train_epochs": 4,
            "self_train_lr": 0.001,
            "presets": {"cpu": {}},
        },
        "registration": {"voxel_size": "auto", "coarse_voxel_size": 0.02},
        "report": {"section_start": 0.5},
        "synth": {"family_member": "300001"},
        "reid_eval": {"levels": [0.2, 0.3]},
        "pretrain": {"tied_pairs": False},
        "unknown": {"depth": "3"},
    }
    wrong = {
        "segment": {"self_train": "auto", "self_train_epochs": "four", "self_train_lr": "fast"},
        "pretrain": {"tied_pairs": "maybe"},
    }
    typed_overrides(wrong)
    assert wrong == {  # auto is one of self_train's values, the rest the schema refuses
        "segment": {"self_train": "auto", "self_train_epochs": "four", "self_train_lr": "fast"},
        "pretrain": {"tied_pairs": "maybe"},
    }
    preset = {"segment": {"presets": {"fast": {"train": {"epochs": "2"}}}}}  # through $ref
    typed_overrides(preset)
    assert preset["segment"]["presets"]["fast"]["train"]["epochs"] == 2
