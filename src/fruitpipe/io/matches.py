"""The matches table (``results/matches/{method}/{instances}/{session}.parquet``).

One row per fruit of the current session: ``fruit_id`` (uint32, the current fruit),
``previous_fruit_id`` (uint32, null = no match: a new fruit) and ``probability``
(float32: the matcher's confidence in its decision; null where a method has none).
Every matcher writes this table, so the evaluation and the growth tables read one format.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from fruitpipe.errors import input_error
from fruitpipe.io.parquet import read_table, with_metadata, write_table

MATCH_COLUMNS = ["fruit_id", "previous_fruit_id", "probability"]
MATCH_SCHEMA = pa.schema(
    [
        pa.field("fruit_id", pa.uint32(), nullable=False),
        pa.field("previous_fruit_id", pa.uint32()),
        pa.field("probability", pa.float32()),
    ]
)


def matches_frame(
    fruit_id: np.ndarray, previous_fruit_id: np.ndarray, probability: np.ndarray | None = None
) -> pd.DataFrame:
    """Build a matches table; ``previous_fruit_id`` < 0 (or NaN) means no match."""
    fruit_id = np.asarray(fruit_id, dtype=np.int64)
    prev = np.asarray(previous_fruit_id, dtype=np.float64)
    missing = ~np.isfinite(prev) | (prev < 0)
    prev_col = pd.array(np.where(missing, 0, prev).astype(np.uint32), dtype="UInt32")
    prev_col[missing] = pd.NA
    if probability is None:
        probability = np.full(len(fruit_id), np.nan)
    prob = np.asarray(probability, dtype=np.float64)
    prob_col = pd.array(prob.astype(np.float32), dtype="Float32")
    prob_col[~np.isfinite(prob)] = pd.NA
    return pd.DataFrame(
        {"fruit_id": fruit_id.astype(np.uint32), "previous_fruit_id": prev_col, "probability": prob_col},
        columns=MATCH_COLUMNS,
    )


def matches_from_choice(
    previous_ids: np.ndarray, current_ids: np.ndarray, choice: np.ndarray, probability: np.ndarray
) -> pd.DataFrame:
    """Matches table from an assignment: ``choice`` indexes ``previous_ids`` per current fruit
    (negative = no match); ``probability`` is kept only for matched fruit."""
    previous_ids = np.asarray(previous_ids, dtype=np.int64)
    choice = np.asarray(choice, dtype=np.int64)
    matched = choice >= 0
    previous_id = np.where(matched, previous_ids[np.maximum(choice, 0)] if len(previous_ids) else -1, -1)
    return matches_frame(current_ids, previous_id, np.where(matched, probability, np.nan))


def write_matches(path: str | Path, matches: pd.DataFrame, metadata: dict[str, str] | None = None) -> None:
    """Write a matches table atomically with the fixed schema."""
    table = pa.Table.from_pandas(matches[MATCH_COLUMNS], schema=MATCH_SCHEMA, preserve_index=False)
    write_table(path, with_metadata(table, metadata))


def read_matches(path: str | Path) -> pd.DataFrame:
    """Read a matches table; ``previous_fruit_id`` comes back as nullable ``UInt32``."""
    frame = read_table(path, MATCH_COLUMNS, "matches table").to_pandas()
    if frame["fruit_id"].duplicated().any():
        raise input_error(path, "fruit_id is not unique")
    frame["previous_fruit_id"] = frame["previous_fruit_id"].astype("UInt32")
    frame["probability"] = frame["probability"].astype("Float32")
    return frame[MATCH_COLUMNS]


def previous_ids(matches: pd.DataFrame) -> np.ndarray:
    """The matched previous id per row as int64, with 0 for no match (ids are > 0)."""
    return matches["previous_fruit_id"].fillna(0).to_numpy(dtype=np.int64)
