"""Every rule tracks exactly the source files its action runs: the ``code`` inputs that
``code_of()`` (rules/common.smk) derives by walking the imports equal the import closure
of the entry point, of the action's command module and of its stage package as the
standard library's ``modulefinder`` finds it (function bodies included), and cover every
fruitpipe module that importing the action loads."""

from __future__ import annotations

import importlib
import json
import modulefinder
import pkgutil
import re
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest
from conftest import REPO

PACKAGE = REPO / "src" / "fruitpipe"
STEP = re.compile(r"\bfruitpipe ([a-z][\w-]*)(?: ([a-z][\w-]*))?")


@cache
def step_modules() -> dict[str, Path]:
    """{stage, or "stage action", as the CLI spells it: command module file}."""
    from fruitpipe import commands

    modules = {}
    for info in pkgutil.iter_modules(commands.__path__):
        stage = importlib.import_module(f"fruitpipe.commands.{info.name}")
        if not info.ispkg:
            modules[stage.NAME] = Path(stage.__file__).resolve()
            continue
        for action_info in pkgutil.iter_modules(stage.__path__):
            if not action_info.name.startswith("_"):
                action = importlib.import_module(f"{stage.__name__}.{action_info.name}")
                modules[f"{stage.NAME} {action.NAME}"] = Path(action.__file__).resolve()
    return modules


def step_closure(module: Path) -> set[Path]:
    """What a job of the step runs: the entry point, the module and the packages it sits in."""
    packages = [folder / "__init__.py" for folder in module.parents if folder.is_relative_to(PACKAGE)]
    return import_closure(PACKAGE / "cli.py", module, *packages)


def rules_code(workdir: Path) -> dict[str, tuple[str, set[Path]]]:
    """{rule: (step its shell runs, its code inputs)} of the demo workflow, parsed in process."""
    from snakemake.api import SnakemakeApi
    from snakemake.settings.enums import Quietness
    from snakemake.settings.types import ConfigSettings, OutputSettings, ResourceSettings

    found = {}
    with SnakemakeApi(OutputSettings(quiet={Quietness.ALL})) as api:
        workflow = api.workflow(
            ResourceSettings(cores=1),
            ConfigSettings(config={"sessions": str(REPO / "config" / "sessions.tsv")}),
            snakefile=REPO / "Snakefile",
            workdir=workdir,
        )._workflow
        for rule in workflow.rules:
            step = STEP.search(rule.shellcmd or "")
            if step:
                code = getattr(rule.input, "code", [])
                name = step.group(1) if step.group(1) in step_modules() else " ".join(step.groups())
                found[rule.name] = (name, {Path(p) for p in code})
    return found


@cache
def import_closure(*files: Path) -> set[Path]:
    """These files and the fruitpipe files that running them imports, by ``modulefinder``."""
    finder = modulefinder.ModuleFinder(path=[str(PACKAGE.parent)])
    for file in files:
        finder.run_script(str(file))
    found = {Path(m.__file__).resolve() for m in finder.modules.values() if m.__file__} | set(files)
    return {path for path in found if path.is_relative_to(PACKAGE)}


def test_every_rule_tracks_the_import_closure_of_its_step(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the API changes the working directory
    rules = rules_code(tmp_path)
    assert {"synth", "ingest", "describe", "report_matches", "link_attention"} <= set(rules)
    for rule, (step, code) in rules.items():
        module = step_modules()[step]
        assert code == step_closure(module), rule


@pytest.mark.parametrize("step", sorted(step_modules()))
def test_what_importing_a_step_loads_is_tracked(step):
    """Python's own import system: the fruitpipe modules loaded by importing the entry point
    and the step's module are among the files its rules track."""
    module = step_modules()[step]
    name = ".".join(module.relative_to(PACKAGE.parent).with_suffix("").parts)
    probe = (
        f"import json, sys, fruitpipe.cli, {name}\n"
        "print(json.dumps([m.__file__ for m in list(sys.modules.values())"
        " if m.__name__.startswith('fruitpipe') and getattr(m, '__file__', None)]))"
    )
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    loaded = {Path(p).resolve() for p in json.loads(proc.stdout)}
    assert loaded <= step_closure(module)


def test_describe_tracks_the_matcher_code_it_imports_through_inference():
    closure = step_closure(step_modules()["reid describe"])
    assert {
        PACKAGE / "assign.py",
        PACKAGE / "matcher" / "infer.py",
        PACKAGE / "sparse" / "__init__.py",
    } <= closure
    assert PACKAGE / "commands" / "report" / "matches.py" not in closure  # other actions are not a job's code
    assert PACKAGE / "commands" / "reid" / "match.py" not in closure
