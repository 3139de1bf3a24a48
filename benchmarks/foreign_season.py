"""Seasons of the independent generator of ``foreign_row.py``, run through the workflow.

usage: python benchmarks/foreign_season.py [--seasons 4] [--weeks 5] [--row-length 1.0]
                                           [--first-season 0] [--modes pretrained finetune train]
                                           [--workdir results/foreign_season] [--cores 2]
                                           [--self-train-epochs N]

``reid_family.py`` scores held-out members of the family the shipped models learned on; a
user's row comes from no such family. This script grows the rows of ``foreign_row.py`` over
weeks, with none of ``fruitpipe.synth``'s code. Season k is site k of ``foreign_site.py`` (the
same ``row_draws`` and scanner) with its plants, leaves and fruit drawn once, and its fruit keep
their identity from week to week while they

- grow: each fruit's size fraction rises by the week's growth step (the season's rate times a
  factor drawn per week, so growth speeds up and slows down) until full size;
- ripen: slowly until the season's onset week, then by the week's ripening step (again the
  season's rate times a weekly factor, times the fruit's own pace);
- appear: a share of the fruit is set only after week 1, small and green;
- are picked: from the season's first picking week, ripe fruit go with the season's picking share;
- move: fruit hang in trusses of 3–7 (a peduncle from the gutter's rim, as ``foreign_row.py``
  hangs a fruit, and each fruit a few centimetres below its top); each week every truss sways a
  little (random walk), some are re-arranged (a jump of centimetres), each fruit shifts by
  millimetres on its truss, and each plant's leaves turn about its crown.

Every week is scanned by the site's scanner from new tripod places and in a new light, written as
a binary PLY with an embedded ``instance`` property (the fruit's identity, 0 elsewhere), and the
workflow runs on the sheet as ``reid_family.py`` runs it, once per mode of config ``models``
(``pretrained``: no label used for training; ``finetune`` and ``train``: labels on week1/week2).
Every mode is scored on the sessions after the first pair. Prints ``reid_family.py``'s tables;
``WORKDIR/summary.csv`` and ``levels.csv`` hold them. Every draw comes from the season's seed.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
from foreign_row import (
    SITE_SCANNER,
    Surface,
    fruit,
    gutter,
    hanging,
    leaves,
    row_draws,
    scan,
    scanner_draws,
    stem,
)
from plyfile import PlyData, PlyElement
from reid_family import ROOT, add_self_training, score_seasons

PEDICEL = np.array([0.35, 0.5, 0.2])


def dynamics_draws(rng: np.random.Generator, weeks: int) -> dict:
    """What one season draws for its weeks (documented ranges, none chosen on a score)."""
    return {
        "growth_rate": rng.uniform(0.04, 0.15),  # size fraction gained per week, before the factor
        "growth_factor": rng.uniform(0.3, 1.7, weeks),  # per week: the rate changes over the season
        "ripen_onset": int(rng.integers(1, max(weeks - 1, 2))),  # first week (0-based) of fast ripening
        "ripen_rate": rng.uniform(0.12, 0.35),  # ripeness gained per week after the onset
        "ripen_factor": rng.uniform(0.5, 1.5, weeks),
        "late_share": rng.uniform(0.1, 0.35),  # fruit set after week 1
        "pick_start": int(rng.integers(max(weeks - 3, 1), weeks)),  # first week fruit are picked
        "pick_ripeness": rng.uniform(0.75, 0.95),
        "pick_share": rng.uniform(0.4, 0.95),
        "sway": rng.uniform(0.002, 0.01),  # (m) per-axis weekly random-walk step of a truss top
        "rearrange": rng.uniform(0.0, 0.15),  # per truss and week: chance of a jump of centimetres
        "leaf_turn_deg": rng.uniform(1.0, 6.0),  # weekly turn of a plant's leaves about its crown
    }


@dataclasses.dataclass
class Truss:
    """A truss: its peduncle from the gutter's rim (``edge``) to ``top``, where its fruit hang."""

    edge: np.ndarray
    top: np.ndarray


@dataclasses.dataclass
class Fruit:
    """One fruit's course: its truss and place on it, when it is set, its state this week."""

    truss: Truss
    offset: np.ndarray  # its top, from the truss's top
    radius: float  # at full size
    axis: np.ndarray
    length_ratio: float
    shape_seed: list[int]
    born: int
    size: float
    ripeness: float
    pace: float
    picked: bool = False


def plants(season: int, length: float, draws: dict, rng: np.random.Generator) -> tuple[list, list[Fruit]]:
    """The season's plants (crown, leaves) and fruit on their trusses, drawn once."""
    crowns, fruits = [], []
    for p, x in enumerate(np.arange(draws["plant_spacing"] / 2, length, draws["plant_spacing"])):
        plant_rng = np.random.default_rng([season, 1, p])
        height = draws["gutter_height"] + 0.03
        crown = np.array([x + plant_rng.normal(0, 0.01), plant_rng.normal(0, 0.02), height])
        crowns.append((crown, leaves(crown, draws, plant_rng)))
        trusses: list[Truss] = []
        count = max(1, round(draws["fruit_per_plant"] / plant_rng.uniform(3, 7)))
        for j in range(draws["fruit_per_plant"]):
            fruit_rng = np.random.default_rng([season, 2, p, j])
            if j < count:  # a new truss, its peduncle hung as foreign_row.py hangs a fruit
                anchor = hanging(x, draws, fruit_rng)
                trusses.append(Truss(anchor.edge, anchor.top))
            truss = trusses[j % count]
            offset = fruit_rng.normal(0, [0.02, 0.012, 0.0]) - [0.0, 0.0, fruit_rng.uniform(0.005, 0.05)]
            axis = np.array([fruit_rng.normal(0, 0.3), fruit_rng.normal(0, 0.3), -1.0])
            late = fruit_rng.random() < draws["late_share"]
            fruits.append(Fruit(
                truss, offset, draws["fruit_radius"] * fruit_rng.uniform(0.5, 1.3), axis,
                fruit_rng.uniform(1.1, 1.8), [season, 3, p, j],
                born=int(rng.integers(1, draws["weeks"])) if late else 0,
                size=fruit_rng.uniform(0.4, 0.6) if late else fruit_rng.uniform(0.7, 1.0),
                ripeness=0.0 if late else 0.3 * fruit_rng.beta(0.8, 0.8), pace=fruit_rng.uniform(0.6, 1.4),
            ))  # fmt: skip
    return crowns, fruits


def advance(fruits: list[Fruit], week: int, draws: dict, rng: np.random.Generator) -> None:
    """One week passes: growth, ripening, picking of every fruit set so far; trusses move."""
    grow = draws["growth_rate"] * draws["growth_factor"][week]
    late = week >= draws["ripen_onset"]
    ripen = draws["ripen_rate"] * draws["ripen_factor"][week] if late else 0.02
    if week > 0:
        for truss in {id(f.truss): f.truss for f in fruits}.values():
            step = rng.normal(0, draws["sway"], 3) * np.array([1.0, 1.0, 0.5])
            if rng.random() < draws["rearrange"]:
                step[:2] += rng.normal(0, 0.025, 2)
            truss.top = truss.top + step
    for f in fruits:
        if f.picked or f.born > week:
            continue
        if f.born < week:
            f.size = min(1.0, f.size + grow)
            f.ripeness = min(1.0, f.ripeness + ripen * f.pace)
            f.offset = f.offset + rng.normal(0, 0.002, 3)
        ripe = f.ripeness >= draws["pick_ripeness"]
        f.picked = week >= draws["pick_start"] and ripe and rng.random() < draws["pick_share"]


def week_surfaces(season: int, crowns: list, fruits: list[Fruit], draws: dict, length: float,
                  week: int, rng: np.random.Generator) -> list[Surface]:  # fmt: skip
    """What stands in the row in ``week``: the gutter, the turned leaves, trusses and fruit."""
    surfaces = [gutter(length, draws["gutter_height"], draws["gutter_width"], draws["gutter_depth"],
                       np.random.default_rng([season, 4]))]  # fmt: skip
    turn_sd = np.radians(draws["leaf_turn_deg"])
    for crown, plant_leaves in crowns:
        angle = rng.normal(0, turn_sd) * (week > 0)
        c, s = np.cos(angle), np.sin(angle)
        yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        for leaf in plant_leaves:
            surfaces.append(dataclasses.replace(leaf, xyz=(leaf.xyz - crown) @ yaw.T + crown))
    for truss in {id(f.truss): f.truss for f in fruits}.values():
        surfaces.append(
            stem(truss.edge, truss.top, 0.01, 0.0012, PEDICEL, np.random.default_rng([season, 6]))
        )
    for instance, f in enumerate(fruits, start=1):
        if f.picked or f.born > week:
            continue
        radius = f.radius * f.size
        top = f.truss.top + f.offset
        shape_rng = np.random.default_rng(f.shape_seed)
        surfaces.append(stem(f.truss.top, top, 0.005, 0.0008, PEDICEL, shape_rng))
        surfaces += fruit(top, f.axis, radius, radius * f.length_ratio, f.ripeness, draws["red"],
                          instance, shape_rng)  # fmt: skip
    return surfaces


def write_ply(path: Path, row: Surface) -> None:
    """A binary PLY: float32 xyz, uchar colour, uint32 ``instance`` (written, then renamed)."""
    vertex = np.empty(len(row.xyz), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u1"),
                                           ("green", "u1"), ("blue", "u1"), ("instance", "u4")])  # fmt: skip
    for k, axis in enumerate("xyz"):
        vertex[axis] = row.xyz[:, k]
    for k, channel in enumerate(("red", "green", "blue")):
        vertex[channel] = row.rgb[:, k]
    vertex["instance"] = row.instance
    partial = path.with_suffix(".ply.partial")
    PlyData([PlyElement.describe(vertex, "vertex")]).write(str(partial))
    partial.replace(path)


def season_weeks(season: int, weeks: int, length: float) -> Iterator[Surface]:
    """The scans of ``weeks`` weeks of ``season``, in order (labels in ``instance``)."""
    rng = np.random.default_rng([season, 0])
    draws = {**row_draws(rng), "weeks": weeks}  # the plants and scanner of foreign_site.py's site
    scanner = {k: v for k, v in scanner_draws(rng, length).items() if k in SITE_SCANNER}
    draws["gutter_depth"] = rng.uniform(0.12, 0.2)
    draws |= dynamics_draws(rng, weeks)
    crowns, fruits = plants(season, length, draws, rng)
    for week in range(weeks):
        week_rng = np.random.default_rng([season, 5, week])
        advance(fruits, week, draws, week_rng)
        surfaces = week_surfaces(season, crowns, fruits, draws, length, week, week_rng)
        yield scan(surfaces, length, week_rng, **scanner)


def write_season(season: int, weeks: int, length: float, folder: Path) -> pd.DataFrame:
    """Scan ``weeks`` weeks of ``season`` into ``folder``; its sheet (labels embedded)."""
    folder.mkdir(parents=True, exist_ok=True)
    rows, start = [], datetime.date(2026, 3, 2)
    for week, row in enumerate(season_weeks(season, weeks, length)):
        path = folder / f"week{week + 1}.ply"
        write_ply(path, row)
        present = len(np.unique(row.instance[row.instance > 0]))
        print(f"season {season} week{week + 1}: {len(row.xyz)} points, {present} fruit seen", flush=True)
        rows.append({"session": f"week{week + 1}", "date": str(start + datetime.timedelta(weeks=week)),
                     "scan": str(path.resolve()), "labels": "embedded"})  # fmt: skip
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seasons", type=int, default=4)
    parser.add_argument("--weeks", type=int, default=5, help="weeks per season (at least 3)")
    parser.add_argument("--row-length", type=float, default=1.0)
    parser.add_argument("--first-season", type=int, default=0)
    parser.add_argument("--modes", nargs="+", choices=("pretrained", "finetune", "train"),
                        default=["pretrained", "finetune"])  # fmt: skip
    parser.add_argument("--workdir", type=Path, default=ROOT / "results" / "foreign_season")
    parser.add_argument("--cores", type=int, default=2)
    add_self_training(parser)
    args = parser.parse_args()
    if args.seasons < 1 or args.first_season < 0 or args.weeks < 3 or args.row_length <= 0:
        parser.error(
            "--seasons must be at least 1, --first-season 0 or more, --weeks at least 3 and"
            " --row-length positive"
        )

    def seasons() -> Iterator[tuple[str, Path, pd.DataFrame]]:
        for season in range(args.first_season, args.first_season + args.seasons):
            folder = args.workdir / f"season-{season}"
            yield str(season), folder, write_season(season, args.weeks, args.row_length, folder / "scans")

    score_seasons(seasons(), args.modes, args.cores, args.workdir, args.self_train_epochs)


if __name__ == "__main__":
    main()
