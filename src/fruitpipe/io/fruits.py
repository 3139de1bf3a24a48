"""The fruit table (``results/fruits/{instances}/{session}.parquet``): one row per fruit.

Columns: ``fruit_id`` (uint32), ``x, y, z`` (centre = mean of its points, metres),
``radius`` (smallest sphere about the centre holding all its points), ``n_points``,
``red, green, blue`` (mean colour, 0-255 float) and ``confidence`` (segmentation
confidence in [0, 1]; 1.0 for ground truth). Built the same way for ground truth and
for predictions, so metrics compare like with like.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from fruitpipe.io.parquet import read_table, with_metadata, write_table

FRUIT_COLUMNS = ["fruit_id", "x", "y", "z", "radius", "n_points", "red", "green", "blue", "confidence"]
FRUIT_SCHEMA = pa.schema(
    [
        pa.field("fruit_id", pa.uint32()),
        pa.field("x", pa.float64()),
        pa.field("y", pa.float64()),
        pa.field("z", pa.float64()),
        pa.field("radius", pa.float64()),
        pa.field("n_points", pa.int64()),
        pa.field("red", pa.float32()),
        pa.field("green", pa.float32()),
        pa.field("blue", pa.float32()),
        pa.field("confidence", pa.float32()),
    ]
)


def fruits_from_points(
    xyz: np.ndarray, rgb: np.ndarray, instance: np.ndarray, confidence: np.ndarray | None = None
) -> pd.DataFrame:
    """One row per non-zero instance id, sorted by id.

    ``confidence`` is per point (e.g. the fruit probability); a fruit's confidence is its
    points' mean. Without it every fruit gets 1.0 (ground truth).
    """
    instance = np.asarray(instance).astype(np.int64, copy=False)
    fruit = instance > 0
    ids, inverse, counts = np.unique(instance[fruit], return_inverse=True, return_counts=True)
    k = len(ids)
    pts = xyz[fruit]
    centre = np.zeros((k, 3))
    np.add.at(centre, inverse, pts)
    centre /= np.maximum(counts, 1)[:, None]
    dist = np.linalg.norm(pts - centre[inverse], axis=1)
    radius = np.zeros(k)
    np.maximum.at(radius, inverse, dist)
    colour = np.zeros((k, 3))
    np.add.at(colour, inverse, rgb[fruit].astype(np.float64))
    colour /= np.maximum(counts, 1)[:, None]
    if confidence is None:
        conf = np.ones(k)
    else:
        # float64 even when no point is fruit (bincount of nothing is an integer array)
        weights = np.asarray(confidence, np.float64)[fruit]
        conf = np.bincount(inverse, weights=weights, minlength=k).astype(np.float64)
        conf /= np.maximum(counts, 1)
    return pd.DataFrame(
        {
            "fruit_id": ids.astype(np.uint32),
            "x": centre[:, 0],
            "y": centre[:, 1],
            "z": centre[:, 2],
            "radius": radius,
            "n_points": counts.astype(np.int64),
            "red": colour[:, 0].astype(np.float32),
            "green": colour[:, 1].astype(np.float32),
            "blue": colour[:, 2].astype(np.float32),
            "confidence": conf.astype(np.float32),
        },
        columns=FRUIT_COLUMNS,
    )


def write_fruits(path: str | Path, fruits: pd.DataFrame, metadata: dict[str, str] | None = None) -> None:
    """Write a fruit table atomically with the fixed schema."""
    table = pa.Table.from_pandas(fruits[FRUIT_COLUMNS], schema=FRUIT_SCHEMA, preserve_index=False)
    write_table(path, with_metadata(table, metadata))


def read_fruits(path: str | Path) -> pd.DataFrame:
    """Read a fruit table; a missing or foreign file is a one-line user error."""
    return read_table(path, FRUIT_COLUMNS, "fruit table").to_pandas()[FRUIT_COLUMNS]
