"""The growth step as a function from files to files: tracks + three CSV tables + dictionary."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from fruitpipe.errors import FruitpipeError, input_error
from fruitpipe.growth.tables import data_dictionary, fruit_rows, observation_rows, weekly_rows
from fruitpipe.growth.tracks import GapRule, chain_tracks
from fruitpipe.growth.traits import fit_sphere
from fruitpipe.io.atomic import atomic_path
from fruitpipe.io.fruits import read_fruits
from fruitpipe.io.instances import read_instances
from fruitpipe.io.matches import read_matches
from fruitpipe.io.points import read_points


@dataclass(frozen=True)
class SessionFiles:
    """What the growth step reads for one session."""

    session: str
    date: str
    fruits: Path  # fruit table
    points: Path  # point table (coordinates for the sphere fits)
    instances: Path | None  # per-point predictions; None = the points' own `instance` labels
    links: Path | None  # matches to the previous session; None for the first session


def fitted_radii(points: Path, instances: Path | None) -> pd.Series:
    """Least-squares sphere radius (m) per fruit id of one session."""
    table = read_points(points)
    if instances is None:
        if table.instance is None:
            raise input_error(points, "has no `instance` column to measure ground-truth fruit")
        labels = table.instance
    else:
        labels, _ = read_instances(instances, len(table))
    labels = labels.astype(np.int64)
    order = np.argsort(labels, kind="stable")
    ids, starts = np.unique(labels[order], return_index=True)
    groups = np.split(order, starts[1:])
    radii = {int(i): fit_sphere(table.xyz[g])[1] for i, g in zip(ids, groups) if i > 0}
    return pd.Series(radii, dtype=float)


def write_growth(
    files: list[SessionFiles], out_dir: Path, method: str, instances: str, rule: GapRule = GapRule()
) -> None:
    """Chain tracks over ``files`` (any order; sorted by date) and write the growth tables."""
    files = sorted(files, key=lambda f: f.date)
    if not files:
        raise FruitpipeError("growth needs at least one session")
    sessions = [f.session for f in files]
    dates = {f.session: f.date for f in files}
    fruits = {f.session: read_fruits(f.fruits) for f in files}
    links = {f.session: read_matches(f.links) for f in files[1:] if f.links is not None}
    radii = {f.session: fitted_radii(f.points, f.instances) for f in files}
    tracks = chain_tracks(sessions, fruits, links, rule)
    fruit_table = fruit_rows(tracks, fruits, radii, dates, sessions)
    outputs = {
        "fruits.csv": fruit_table,
        "weekly.csv": weekly_rows(fruit_table, dates, sessions),
        "observations.csv": observation_rows(fruit_table),
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, frame in outputs.items():
        with atomic_path(out_dir / name) as tmp:
            frame.to_csv(tmp, index=False, float_format="%.4f", lineterminator="\n")
    with atomic_path(out_dir / "README.md") as tmp:
        tmp.write_text(data_dictionary(method, instances))
