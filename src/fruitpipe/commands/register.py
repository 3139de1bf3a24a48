"""``fruitpipe register``: put one session's points into the row's reference frame.

``--transform`` says how: ``none`` (identity), a 4x4 matrix file (see
:mod:`fruitpipe.geometry.register` for the formats), or ``icp`` (estimate it onto
``--reference``; without a reference the session *is* the reference and gets the identity).
Writes the moved point table (its metadata records the matrix) and a JSON report with the
matrix, the fitness and inlier RMSE of the result and of the identity, and the scales used
(``auto`` ones as derived from the scene). A poor estimate fails naming the session and the figures.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fruitpipe.settings import add_settings_argument

NAME = "register"
HELP = "align a session's points onto the reference session (ICP, a matrix file, or none)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("points", type=Path, help="the session's point table (scanner frame)")
    parser.add_argument(
        "--transform",
        default="icp",
        help="'icp', 'none', or a 4x4 matrix file (.txt, .npy, .json) (default: icp)",
    )
    parser.add_argument(
        "--reference",
        type=Path,
        help="the reference session's point table (row frame); needed by icp except "
        "for the reference session itself",
    )
    parser.add_argument("--out-points", type=Path, required=True, help="aligned point table to write")
    parser.add_argument("--out-json", type=Path, required=True, help="registration report to write")
    parser.add_argument("--session", help="session name for messages and the report (default: file stem)")
    parser.add_argument("--reference-session", help="reference session name (default: its file stem)")
    parser.add_argument(
        "--fruits",
        type=Path,
        action="append",
        default=[],
        help="fruit table of this session whose spheres are not static (repeatable)",
    )
    parser.add_argument(
        "--reference-fruits",
        type=Path,
        action="append",
        default=[],
        help="fruit table of the reference session (repeatable)",
    )
    add_settings_argument(parser, "registration")
    parser.add_argument("--seed", type=int, default=0, help="RANSAC seed")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from fruitpipe.geometry.register import (
        RegistrationSettings,
        apply_transform,
        check_quality,
        estimate_transform,
        read_transform,
    )
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.io.points import read_points, write_points
    from fruitpipe.log import log, timed
    from fruitpipe.settings import build, read_settings

    session = args.session or args.points.stem
    table = read_points(args.points)
    report: dict = {"session": session, "transform": str(args.transform), "reference": None}
    section = read_settings(args.settings, "register")["registration"]
    # reference and transform are the workflow's (it passes them per session as flags)
    knobs = {k: v for k, v in section.items() if k not in ("reference", "transform")}
    settings = build(RegistrationSettings, knobs | {"seed": args.seed}, "registration")
    if args.transform == "icp" and args.reference is not None:
        reference_name = args.reference_session or args.reference.stem
        reference = read_points(args.reference)
        with timed(
            f"registering {session} ({len(table)} points) onto {reference_name} ({len(reference)} points)"
        ):
            result = estimate_transform(
                table,
                reference,
                settings,
                [read_fruits(p) for p in args.fruits],
                [read_fruits(p) for p in args.reference_fruits],
            )
        check_quality(result, settings, session, reference_name)
        matrix = result.matrix
        report.update(method="icp", reference=reference_name, **result.to_dict())
        log.info(
            "%s: fitness %.3f, inlier RMSE %.2f mm (as given: %.3f, %.2f mm), rotation %.3f deg, "
            "translation %.4f m",
            session,
            result.fitness,
            result.inlier_rmse * 1000,
            result.identity_fitness,
            result.identity_inlier_rmse * 1000,
            report["rotation_deg"],
            report["translation_m"],
        )
    elif args.transform in ("icp", "none", ""):
        matrix = np.eye(4)
        report.update(method="reference" if args.transform == "icp" else "identity", matrix=matrix.tolist())
    else:
        matrix = read_transform(args.transform)
        report.update(method="file", matrix=matrix.tolist())

    moved = apply_transform(table, matrix)
    moved.metadata["registration_method"] = report["method"]
    if report["reference"]:
        moved.metadata["registration_reference"] = report["reference"]
    write_points(args.out_points, moved)
    with atomic_path(args.out_json) as tmp:
        tmp.write_text(report_text(report))
    return 0


def report_text(report: dict) -> str:
    """JSON with one key per line, so the matrix reads as one line of four rows."""
    return (
        "{\n"
        + ",\n".join(f"  {json.dumps(key)}: {json.dumps(value)}" for key, value in report.items())
        + "\n}\n"
    )
