"""The one entry point: ``fruitpipe STAGE [ACTION] ...``.

A stage of the pipeline is either a module ``fruitpipe.commands.<stage>`` (a single-action
stage: ``fruitpipe synth ...``) or a package whose modules are its actions
(``fruitpipe.commands.reid.tune_nn`` is ``fruitpipe reid tune-nn``); modules whose name
starts with ``_`` are not actions. Every stage package exposes ``NAME`` and ``HELP``, every
action (or single-action stage) also ``add_arguments(parser)`` and ``run(args) -> int``.
Stages and actions are discovered, so adding one is adding a module. A
:class:`FruitpipeError` becomes one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from types import ModuleType

from fruitpipe import __version__, commands
from fruitpipe.errors import FruitpipeError
from fruitpipe.log import setup_logging


def _command_modules(package: ModuleType) -> list[tuple[ModuleType, bool]]:
    """(module, is a package) of each command under ``package``, by name."""
    found = []
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            found.append((importlib.import_module(f"{package.__name__}.{info.name}"), info.ispkg))
    return found


def _add_command(sub: argparse._SubParsersAction, module: ModuleType) -> None:
    parser = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
    module.add_arguments(parser)
    parser.set_defaults(run=module.run)


def build_parser() -> argparse.ArgumentParser:
    """Collect every stage and action under ``fruitpipe.commands`` into one parser."""
    parser = argparse.ArgumentParser(prog="fruitpipe", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"fruitpipe {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    stages = parser.add_subparsers(dest="stage", metavar="STAGE", required=True)
    for module, is_package in _command_modules(commands):
        if not is_package:
            _add_command(stages, module)
            continue
        stage = stages.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        actions = stage.add_subparsers(dest="action", metavar="ACTION", required=True)
        for action, _ in _command_modules(module):
            _add_command(actions, action)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse, run the action, and turn user-facing errors into a one-line message."""
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    try:
        return int(args.run(args) or 0)
    except FruitpipeError as exc:
        command = " ".join(filter(None, [args.stage, getattr(args, "action", None)]))
        print(f"fruitpipe {command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
