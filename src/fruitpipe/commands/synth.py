"""``fruitpipe synth``: write the synthetic strawberry-row season (the embedded demo).

Parameters come from the preset (``demo`` or ``tiny``), then the config's ``synth.overrides``,
then every ``--set key=value``; the seed from ``--seed``, else the config's top-level ``seed``.
"""

from __future__ import annotations

import argparse

NAME = "synth"
HELP = "write a synthetic strawberry-row season (scans with ground truth) and optionally its sessions sheet"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="config.yaml: reads the 'synth' section and the top-level 'seed'")
    parser.add_argument(
        "--preset", choices=["demo", "tiny"], help="parameter preset (default: config's, else demo)"
    )
    parser.add_argument("--seed", type=int, help="random seed (default: config's 'seed', else 0)")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one parameter, e.g. --set row_length=1.0 (repeatable)",
    )
    parser.add_argument("--out-dir", help="folder for the scans (default: config's synth.out_dir)")
    parser.add_argument("--sheet", help="also write a sessions sheet (TSV) naming the written scans")


def _load_config(path: str) -> dict:
    import yaml

    from fruitpipe.errors import input_error

    try:
        with open(path, encoding="utf-8") as handle:
            config = yaml.safe_load(handle) or {}
    except OSError as exc:
        raise input_error(path, f"cannot read config ({exc.strerror})") from exc
    except yaml.YAMLError as exc:
        raise input_error(path, f"not valid YAML ({exc})") from exc
    if not isinstance(config, dict):
        raise input_error(path, "config must be a mapping")
    section = config.get("synth") or {}
    if not isinstance(section, dict) or not isinstance(section.get("overrides") or {}, dict):
        raise input_error(path, "'synth' must be a mapping with an 'overrides' mapping")
    return config


def run(args: argparse.Namespace) -> int:
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.log import log, timed
    from fruitpipe.synth import generate_season, make_params, write_season

    config = _load_config(args.config) if args.config else {}
    section = config.get("synth") or {}
    overrides = dict(section.get("overrides") or {})
    for item in args.overrides:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise FruitpipeError(f"--set {item!r}: expected KEY=VALUE")
        overrides[key.strip()] = value
    params = make_params(args.preset or section.get("preset", "demo"), overrides)
    seed = args.seed if args.seed is not None else int(config.get("seed", 0))
    out_dir = args.out_dir or section.get("out_dir")
    if not out_dir:
        raise FruitpipeError("no output folder: give --out-dir or a config with synth.out_dir")
    with timed(f"synthetic season (seed {seed}, {params.n_sessions} sessions)"):
        season = generate_season(params, seed)
        try:
            written = write_season(season, out_dir, sheet=args.sheet)
        except OSError as exc:
            raise FruitpipeError(f"{exc.filename or out_dir}: cannot write ({exc.strerror or exc})") from exc
    for session, path in zip(season.sessions, written):
        points = sum(len(s.local) for s in session.scans)
        log.info(
            "%s: %s, %d points, %d fruit (%d new, %d harvested)",
            session.name,
            path,
            points,
            len(session.fruits),
            len(session.new_ids),
            len(session.harvested_ids),
        )
    if args.sheet:
        log.info("sessions sheet written to %s", args.sheet)
    return 0
