"""The growth tables agronomists open in a spreadsheet, and their data dictionary.

Column definitions live here once: the CSV column order and ``results/growth/README.md``
are both generated from them, so the documentation cannot drift from the files.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from fruitpipe.growth.traits import RIPE_THRESHOLD, ripeness_index, sphere_volume_cm3


@dataclass(frozen=True)
class Column:
    name: str
    unit: str
    meaning: str


FRUIT_COLUMNS = [
    Column("track_id", "", "one id per physical fruit over the season (1, 2, ... by first appearance)"),
    Column("session", "", "scan session id (sessions sheet)"),
    Column("date", "ISO 8601", "scan date"),
    Column("fruit_id", "", "the fruit's id in this session's fruit table"),
    Column(
        "status", "", "`new` (first seen), else `last_seen` (not seen in any later session), else `tracked`"
    ),
    Column("x_mm", "mm", "centre (mean of the fruit's points), row frame"),
    Column("y_mm", "mm", "centre, row frame"),
    Column("z_mm", "mm", "centre, row frame"),
    Column(
        "radius_mm",
        "mm",
        "radius of the least-squares sphere fitted to the fruit's points (empty below 4 points)",
    ),
    Column("volume_cm3", "cm³", "volume of that sphere (a sphere-equivalent size index)"),
    Column("red", "0-255", "mean red of the fruit's points"),
    Column("green", "0-255", "mean green"),
    Column("blue", "0-255", "mean blue"),
    Column(
        "ripeness_index",
        "0-1",
        "(1 + (R - G) / (R + G)) / 2: green ~0, white ~0.5, red ~1; invariant to the session's brightness",
    ),
    Column(
        "match_probability",
        "0-1",
        "probability of the link to the previous observation (empty when new or re-found after a gap)",
    ),
    Column("days_since_previous", "days", "days since this track's previous observation"),
    Column("radius_growth_mm_per_day", "mm/day", "radius change since the previous observation per day"),
    Column("volume_growth_cm3_per_day", "cm³/day", "volume change since the previous observation per day"),
]

WEEKLY_COLUMNS = [
    Column("session", "", "scan session id"),
    Column("date", "ISO 8601", "scan date"),
    Column("fruit_count", "fruit", "fruit observed in this session"),
    Column("new", "fruit", "tracks first seen in this session"),
    Column("disappeared", "fruit", "tracks seen in the previous session but not in this one"),
    Column("mean_radius_mm", "mm", "mean fitted radius of this session's fruit"),
    Column("mean_volume_cm3", "cm³", "mean fitted volume"),
    Column("ripe_count", "fruit", f"fruit with ripeness_index >= {RIPE_THRESHOLD}"),
]

OBSERVATION_COLUMNS = [
    Column("session", "", "scan session id"),
    Column("date", "ISO 8601", "scan date"),
    Column("track_id", "", "the observed fruit (observation unit)"),
    Column(
        "trait",
        "",
        "observed variable: fruit_radius, fruit_volume, ripeness_index, fruit_red, fruit_green, fruit_blue",
    ),
    Column("method", "", "how the trait was measured (e.g. least_squares_sphere_fit)"),
    Column("unit", "", "unit of value"),
    Column("value", "", "the measurement"),
]

TRAITS = [  # trait, method, unit, column of the fruits table
    ("fruit_radius", "least_squares_sphere_fit", "mm", "radius_mm"),
    ("fruit_volume", "least_squares_sphere_fit", "cm3", "volume_cm3"),
    ("ripeness_index", "red_green_ratio", "1", "ripeness_index"),
    ("fruit_red", "mean_point_colour", "0-255", "red"),
    ("fruit_green", "mean_point_colour", "0-255", "green"),
    ("fruit_blue", "mean_point_colour", "0-255", "blue"),
]


def fruit_rows(
    tracks: pd.DataFrame,
    fruits: dict[str, pd.DataFrame],
    radii: dict[str, pd.Series],
    dates: dict[str, str],
    sessions: list[str],
) -> pd.DataFrame:
    """One row per (track, session), with per-day growth since the track's previous row."""
    parts = []
    for session in sessions:
        table = fruits[session].set_index("fruit_id")
        mine = tracks[tracks["session"] == session]
        fruit = table.loc[mine["fruit_id"].to_numpy()]
        radius_m = radii[session].reindex(mine["fruit_id"].to_numpy()).to_numpy(float)
        parts.append(
            pd.DataFrame(
                {
                    "track_id": mine["track_id"].to_numpy(),
                    "session": session,
                    "date": dates[session],
                    "fruit_id": mine["fruit_id"].to_numpy(),
                    "x_mm": fruit["x"].to_numpy() * 1000,
                    "y_mm": fruit["y"].to_numpy() * 1000,
                    "z_mm": fruit["z"].to_numpy() * 1000,
                    "radius_mm": radius_m * 1000,
                    "volume_cm3": sphere_volume_cm3(radius_m),
                    "red": fruit["red"].to_numpy(float),
                    "green": fruit["green"].to_numpy(float),
                    "blue": fruit["blue"].to_numpy(float),
                    "ripeness_index": ripeness_index(fruit["red"].to_numpy(), fruit["green"].to_numpy()),
                    "match_probability": mine["probability"].to_numpy(float),
                }
            )
        )
    rows = (
        pd.concat(parts, ignore_index=True)
        if parts
        else pd.DataFrame(columns=[c.name for c in FRUIT_COLUMNS])
    )
    order = {s: i for i, s in enumerate(sessions)}
    rows = rows.assign(_order=rows["session"].map(order)).sort_values(["track_id", "_order"], kind="stable")
    previous = rows.groupby("track_id", sort=False)
    days = (pd.to_datetime(rows["date"]) - pd.to_datetime(previous["date"].shift())).dt.days
    rows["days_since_previous"] = days.astype(float)
    rows["radius_growth_mm_per_day"] = (rows["radius_mm"] - previous["radius_mm"].shift()) / days
    rows["volume_growth_cm3_per_day"] = (rows["volume_cm3"] - previous["volume_cm3"].shift()) / days
    first = previous.cumcount() == 0
    last_index = rows.groupby("track_id")["_order"].transform("max")
    last = (rows["_order"] == last_index) & (rows["_order"] < len(sessions) - 1)
    rows["status"] = np.where(first, "new", np.where(last, "last_seen", "tracked"))
    rows = rows.sort_values(["_order", "track_id"], kind="stable").drop(columns="_order")
    return rows[[c.name for c in FRUIT_COLUMNS]].reset_index(drop=True)


def weekly_rows(fruit_table: pd.DataFrame, dates: dict[str, str], sessions: list[str]) -> pd.DataFrame:
    """One row per session: counts, new and disappeared tracks, mean size, ripe fruit."""
    rows = []
    previous: set[int] = set()
    for session in sessions:
        mine = fruit_table[fruit_table["session"] == session]
        current = set(mine["track_id"].astype(int))
        rows.append(
            {
                "session": session,
                "date": dates[session],
                "fruit_count": len(mine),
                "new": int((mine["status"] == "new").sum()),
                "disappeared": len(previous - current),
                "mean_radius_mm": float(mine["radius_mm"].mean()) if len(mine) else float("nan"),
                "mean_volume_cm3": float(mine["volume_cm3"].mean()) if len(mine) else float("nan"),
                "ripe_count": int((mine["ripeness_index"] >= RIPE_THRESHOLD).sum()),
            }
        )
        previous = current
    return pd.DataFrame(rows, columns=[c.name for c in WEEKLY_COLUMNS])


def observation_rows(fruit_table: pd.DataFrame) -> pd.DataFrame:
    """The fruits table in long form (one row per session, fruit and trait), MIAPPE-style."""
    parts = [
        pd.DataFrame(
            {
                "session": fruit_table["session"],
                "date": fruit_table["date"],
                "track_id": fruit_table["track_id"],
                "trait": trait,
                "method": method,
                "unit": unit,
                "value": fruit_table[column].astype(float),
            }
        )
        for trait, method, unit, column in TRAITS
    ]
    if not parts or fruit_table.empty:
        return pd.DataFrame(columns=[c.name for c in OBSERVATION_COLUMNS])
    long = pd.concat(parts, ignore_index=True)
    trait_order = {t[0]: i for i, t in enumerate(TRAITS)}
    long["_t"] = long["trait"].map(trait_order)
    long = long.sort_values(["date", "session", "track_id", "_t"], kind="stable").drop(columns="_t")
    return long[[c.name for c in OBSERVATION_COLUMNS]].reset_index(drop=True)


def data_dictionary(method: str, instances: str) -> str:
    """Markdown describing every column of every growth table."""

    def table(columns: list[Column]) -> str:
        lines = ["| column | unit | meaning |", "|---|---|---|"]
        lines += [f"| `{c.name}` | {c.unit} | {c.meaning} |" for c in columns]
        return "\n".join(lines)

    return (
        "\n\n".join(
            [
                "# Growth tables: data dictionary",
                f"Tracks from the `{method}` matcher on `{instances}` fruit. CSV files: comma-separated, "
                "one header row, no index column, ISO dates, empty cell = not applicable.",
                "## fruits.csv (one row per track and session)",
                table(FRUIT_COLUMNS),
                "## weekly.csv (one row per session)",
                table(WEEKLY_COLUMNS),
                "## observations.csv (long form: one row per session, track and trait)",
                table(OBSERVATION_COLUMNS),
                "Traits: " + ", ".join(f"`{t}` ({m}, {u})" for t, m, u, _ in TRAITS) + ".",
            ]
        )
        + "\n"
    )
