"""``fruitpipe synth``: write the synthetic strawberry-row season (the embedded demo).

Parameters come from ``--settings`` (config layout: ``synth.preset`` and ``synth.overrides``;
config/config.yaml itself will do), then ``--preset`` and every ``--set key=value``; the seed
from ``--seed``, else the settings' top-level ``seed``. With ``--family-member`` (a seed or
``demo``) and ``--family-role``, the parameters are that member of the family of seasons
(fruitpipe.synth.family) at the preset's size, the overrides on top, and its seed is its name.
"""

from __future__ import annotations

import argparse

NAME = "synth"
HELP = "write a synthetic strawberry-row season (scans with ground truth) and optionally its sessions sheet"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--settings",
        "--config",
        default="{}",
        metavar="JSON|FILE",
        help="config sections synth and seed (JSON, or a JSON/YAML file such as config/config.yaml); "
        "missing keys take the schema defaults",
    )
    parser.add_argument(
        "--preset", choices=["demo", "tiny"], help="parameter preset (default: the settings' synth.preset)"
    )
    parser.add_argument("--seed", type=int, help="random seed (default: the settings' seed)")
    parser.add_argument(
        "--family-member",
        metavar="SEED|demo",
        help="a member of the family of seasons (its seed, or demo) at the preset's size; its seed is "
        "its name (default: the settings' synth.family_member; none: the preset itself)",
    )
    parser.add_argument(
        "--family-role",
        choices=["train", "tune", "test"],
        help="the role the member is drawn for: a member of another role is refused",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one parameter, e.g. --set row_length=1.0 (repeatable)",
    )
    parser.add_argument("--out-dir", help="folder for the scans (default: the settings' synth.out_dir)")
    parser.add_argument("--sheet", help="also write a sessions sheet (TSV) naming the written scans")


def run(args: argparse.Namespace) -> int:
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.log import log, timed
    from fruitpipe.settings import read_settings
    from fruitpipe.synth import generate_season, make_params, write_season
    from fruitpipe.synth.family import member_params
    from fruitpipe.synth.params import with_overrides

    settings = read_settings(args.settings, "synth")
    section = settings["synth"]
    overrides = dict(section["overrides"])
    for item in args.overrides:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise FruitpipeError(f"--set {item!r}: expected KEY=VALUE")
        overrides[key.strip()] = value
    member = args.family_member if args.family_member is not None else section.get("family_member")
    role = args.family_role or section.get("family_role")
    if member is None:
        if role is not None:
            raise FruitpipeError("--family-role needs --family-member")
        params = make_params(args.preset or section["preset"], overrides)
        seed = args.seed if args.seed is not None else settings["seed"]
    else:
        if role is None:
            raise FruitpipeError("--family-member needs --family-role (train, tune or test)")
        if args.seed is not None:
            raise FruitpipeError("--seed does not apply to a family member: its seed is its name")
        base, seed = member_params(str(member), role, args.preset or section["preset"])
        params = with_overrides(base, overrides)
    out_dir = args.out_dir or section["out_dir"]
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
