"""``fruitpipe plot FIGURE``: the report's pictures (PNG) and tables (HTML) from the pipeline's outputs.

Figures: ``reid-radar``, ``reid-levels`` (from results/reid_metrics.csv), ``segmentation``
(results/segmentation_metrics.csv), ``growth`` and ``weekly`` (results/growth/*.csv),
``matches`` (a top-down picture of one session pair's decisions) and ``table`` (any
metrics CSV as an HTML page). Each writes one file atomically; an empty input gives a
figure saying so. A figure's knobs come as ``--settings`` (config layout, see FIGURE_SETTINGS).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd
from pathlib import Path

from fruitpipe.settings import add_settings_argument

NAME = "plot"
HELP = "draw the report's figures (PNG) and metrics tables (HTML)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    figures = parser.add_subparsers(dest="figure", metavar="FIGURE", required=True)

    radar = figures.add_parser("reid-radar", help="radar of F1p / F1n / mF1 per level and method")
    radar.add_argument("--metrics", type=Path, required=True, help="results/reid_metrics.csv")
    add_settings_argument(radar, "report.protocol")
    radar.add_argument("--out", type=Path, required=True, help="PNG to write")
    radar.set_defaults(draw=_reid_radar)

    levels = figures.add_parser("reid-levels", help="mF1 against the IoU level per method and instances")
    levels.add_argument("--metrics", type=Path, required=True, help="results/reid_metrics.csv")
    add_settings_argument(levels, "report.protocols")
    levels.add_argument("--score", choices=("F1p", "F1n", "mF1"), default="mF1")
    levels.add_argument("--out", type=Path, required=True, help="PNG to write")
    levels.set_defaults(draw=_reid_levels)

    seg = figures.add_parser("segmentation", help="panoptic quality per session and segmenter")
    seg.add_argument("--metrics", type=Path, required=True, help="results/segmentation_metrics.csv")
    seg.add_argument(
        "--sessions", nargs="*", default=[], help="session order on the x axis (default: file order)"
    )
    seg.add_argument("--out", type=Path, required=True, help="PNG to write")
    seg.set_defaults(draw=_segmentation)

    growth = figures.add_parser("growth", help="radius and ripeness curves of a seeded sample of tracks")
    growth.add_argument("--fruits", type=Path, required=True, help="results/growth/fruits.csv")
    add_settings_argument(growth, "report.growth_tracks")
    growth.add_argument("--seed", type=int, default=0, help="seed of the sample")
    growth.add_argument("--out", type=Path, required=True, help="PNG to write")
    growth.set_defaults(draw=_growth)

    weekly = figures.add_parser("weekly", help="fruit counts per session")
    weekly.add_argument("--weekly", type=Path, required=True, help="results/growth/weekly.csv")
    weekly.add_argument("--out", type=Path, required=True, help="PNG to write")
    weekly.set_defaults(draw=_weekly)

    matches = figures.add_parser("matches", help="top-down picture of one session pair's match decisions")
    matches.add_argument(
        "--previous-fruits", type=Path, required=True, help="previous session's ground-truth fruit"
    )
    matches.add_argument(
        "--current-fruits", type=Path, required=True, help="current session's fruit (matched side)"
    )
    matches.add_argument("--matches", type=Path, required=True, help="the matches table of the pair")
    matches.add_argument("--method", required=True, help="matcher name (title)")
    matches.add_argument("--instances", required=True, help="ground_truth or a segmenter's name")
    matches.add_argument("--session", required=True, help="current session id (title)")
    matches.add_argument("--previous-session", required=True, help="previous session id (title)")
    matches.add_argument("--points", type=Path, help="current session's point table (context, and point IoU)")
    matches.add_argument(
        "--gt-fruits", type=Path, help="current session's ground-truth fruit (predicted instances)"
    )
    matches.add_argument("--predicted-instances", type=Path, help="per-point predictions (iou-mode points)")
    add_settings_argument(
        matches,
        "report (match_level, section_start, section_length, max_points) and reid_eval.iou_mode",
    )
    matches.add_argument("--out", type=Path, required=True, help="PNG to write")
    matches.set_defaults(draw=_matches)

    table = figures.add_parser("table", help="a metrics CSV as an HTML table")
    table.add_argument("--table", type=Path, required=True, help="CSV to show")
    table.add_argument("--title", required=True)
    table.add_argument("--note", default="", help="a sentence shown above the table")
    table.add_argument("--decimals", type=int, default=2)
    table.add_argument("--out", type=Path, required=True, help="HTML to write")
    table.set_defaults(draw=_table)


# The figures' knobs: the attribute a draw function reads <- (config section, key, type).
FIGURE_SETTINGS = {
    "reid-radar": {"protocol": ("report", "protocol", str)},
    "reid-levels": {"protocols": ("report", "protocols", list)},
    "growth": {"tracks": ("report", "growth_tracks", int)},
    "matches": {
        "iou_mode": ("reid_eval", "iou_mode", str),
        "level": ("report", "match_level", float),
        "section_start": ("report", "section_start", float),
        "section_length": ("report", "section_length", float),
        "max_points": ("report", "max_points", int),
    },
}


def run(args: argparse.Namespace) -> int:
    from fruitpipe.log import timed
    from fruitpipe.settings import read_settings

    if args.figure in FIGURE_SETTINGS:
        settings = read_settings(args.settings, f"plot {args.figure}")
        for name, (section, key, kind) in FIGURE_SETTINGS[args.figure].items():
            value = settings[section][key]
            setattr(args, name, None if value is None else kind(value))
    with timed(f"plot {args.figure} -> {args.out}"):
        args.draw(args)
    return 0


def _reid_radar(args: argparse.Namespace) -> None:
    from fruitpipe.plots.inputs import read_reid
    from fruitpipe.plots.radar import plot_radar

    rows = read_reid(args.metrics, args.protocol)
    plot_radar(rows, args.out, f"Re-identification scores per level ({args.protocol} protocol, pairs pooled)")


def _reid_levels(args: argparse.Namespace) -> None:
    import pandas as pd

    from fruitpipe.plots.inputs import read_reid
    from fruitpipe.plots.levels import plot_levels

    rows = pd.concat([read_reid(args.metrics, p) for p in args.protocols], ignore_index=True)
    plot_levels(rows, args.out, args.protocols, args.score)


def _segmentation(args: argparse.Namespace) -> None:
    from fruitpipe.plots.inputs import SEGMENTATION_COLUMNS, read_table
    from fruitpipe.plots.segmentation import plot_segmentation

    rows = read_table(args.metrics, SEGMENTATION_COLUMNS, text=("session", "method", "class"))
    plot_segmentation(rows, args.out, args.sessions)


def _growth(args: argparse.Namespace) -> None:
    from fruitpipe.plots.growth import plot_growth
    from fruitpipe.plots.inputs import GROWTH_COLUMNS, read_table

    fruits = read_table(args.fruits, GROWTH_COLUMNS, text=("session", "date"))
    plot_growth(fruits, args.out, args.tracks, args.seed)


def _weekly(args: argparse.Namespace) -> None:
    from fruitpipe.plots.inputs import WEEKLY_COLUMNS, read_table
    from fruitpipe.plots.weekly import plot_weekly

    plot_weekly(read_table(args.weekly, WEEKLY_COLUMNS, text=("session", "date")), args.out)


def _table(args: argparse.Namespace) -> None:
    from fruitpipe.plots.inputs import read_table
    from fruitpipe.plots.tables import write_table_html

    frame = read_table(args.table, [], text=("session", "level", "method", "instances", "protocol"))
    write_table_html(frame, args.out, args.title, args.note, args.decimals)


def _matches(args: argparse.Namespace) -> None:
    import numpy as np

    from fruitpipe.errors import FruitpipeError, input_error
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.io.matches import read_matches
    from fruitpipe.io.points import read_points
    from fruitpipe.plots.matches import Section, decisions, plot_matches

    previous = read_fruits(args.previous_fruits)
    current = read_fruits(args.current_fruits)
    matches = read_matches(args.matches)
    previous_ids = previous["fruit_id"].to_numpy(np.int64)
    unknown = np.setdiff1d(matches["previous_fruit_id"].dropna().to_numpy(np.int64), previous_ids)
    if len(unknown):
        raise input_error(
            args.matches, f"matches {len(unknown)} fruit not in {args.previous_fruits} (e.g. {unknown[0]})"
        )
    points = read_points(args.points) if args.points else None
    if args.instances == "ground_truth":
        truth = current["fruit_id"].to_numpy(np.int64)
    else:
        if args.gt_fruits is None:
            raise FruitpipeError("predicted instances need --gt-fruits (the session's ground truth)")
        truth = _tie(args, read_fruits(args.gt_fruits), current, points)
    try:
        decided = decisions(previous_ids, current, truth, matches)
    except ValueError as exc:
        raise input_error(args.matches, str(exc)) from exc
    title = f"{args.session} matched to {args.previous_session}: {args.method} on {args.instances} fruit" + (
        "" if args.instances == "ground_truth" else f" (tied to ground truth at IoU > {args.level:g})"
    )
    plot_matches(
        previous,
        current,
        decided,
        args.out,
        title,
        Section(args.section_start, args.section_length),
        None if points is None else points.xyz,
        None if points is None else points.rgb,
        args.max_points,
    )


def _tie(args: argparse.Namespace, gt: pd.DataFrame, predicted: pd.DataFrame, points: object) -> np.ndarray:
    """The ground-truth id each predicted fruit stands for at ``args.level`` (0 = none)."""
    import numpy as np

    from fruitpipe.metrics.association import session_iou_pairs, tie_predictions

    gt_ids, pred_ids = gt["fruit_id"].to_numpy(np.int64), predicted["fruit_id"].to_numpy(np.int64)
    pairs = session_iou_pairs(args.iou_mode, gt, predicted, points, args.predicted_instances)
    return tie_predictions(pairs, len(pred_ids), args.level, gt_ids)
