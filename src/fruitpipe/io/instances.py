"""The per-point prediction table (``results/instances/{segmenter}/{session}.parquet``).

One row per point of the session's point table, in the same order: ``semantic`` uint8
(1 = fruit), ``instance`` uint32 (0 = none) and ``confidence`` float32 (the fruit
probability). ``semantic`` equals ``instance > 0``, the convention the evaluation uses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from fruitpipe.errors import input_error
from fruitpipe.io.parquet import read_table, with_metadata, write_table

SCHEMA = pa.schema(
    [
        pa.field("semantic", pa.uint8()),
        pa.field("instance", pa.uint32()),
        pa.field("confidence", pa.float32()),
    ]
)


def write_instances(
    path: str | Path, instance: np.ndarray, confidence: np.ndarray, metadata: dict[str, str] | None = None
) -> None:
    """Write the table atomically."""
    instance = np.asarray(instance, np.uint32)
    arrays = [
        pa.array((instance > 0).astype(np.uint8)),
        pa.array(instance),
        pa.array(np.asarray(confidence, np.float32)),
    ]
    write_table(path, with_metadata(pa.Table.from_arrays(arrays, schema=SCHEMA), metadata))


def read_instances(path: str | Path, n_points: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(instance uint32, confidence float32)``; ``n_points`` checks the row count."""
    table = read_table(path, [f.name for f in SCHEMA], "instance table")
    if n_points is not None and table.num_rows != n_points:
        raise input_error(
            path,
            f"has {table.num_rows} rows, but the point table has {n_points} points (same row order expected)",
        )
    return (
        table.column("instance").to_numpy().astype(np.uint32),
        table.column("confidence").to_numpy().astype(np.float32),
    )
