"""Ground-truth labels: the sidecar ``.parquet`` file and embedded ``instance`` fields.

A label is an unsigned integer per point (0 = background, >0 = a fruit). The sidecar file
has one column ``instance`` with one row per point of the scan, in file order (all E57
scans concatenated), counted before invalid points are dropped, so the same mask that drops
the points drops their labels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fruitpipe.errors import input_error

COLUMN = "instance"
MAX_LABEL = np.iinfo(np.uint32).max


def read_labels(path: str | Path) -> np.ndarray:
    """Read a sidecar label file as a uint32 array (one label per scan point)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise input_error(path, "no such labels file")
    try:
        schema = pq.read_schema(path)
        if COLUMN not in schema.names:
            found = ", ".join(schema.names) or "none"
            raise input_error(path, f"labels file has no '{COLUMN}' column (columns: {found})")
        column = pq.read_table(path, columns=[COLUMN]).column(COLUMN)
    except (pa.ArrowException, OSError) as exc:
        raise input_error(path, f"not a readable Parquet labels file ({exc})") from exc
    if column.null_count:
        raise input_error(path, f"'{COLUMN}' has {column.null_count} missing values")
    return to_instance(column.to_numpy(), path)


def to_instance(values: np.ndarray, path: str | Path) -> np.ndarray:
    """Check labels are non-negative integers that fit uint32, and return them as uint32."""
    values = np.asarray(values)
    if values.dtype.kind not in "uif":
        raise input_error(path, f"'{COLUMN}' must be integers, got {values.dtype}")
    if values.size and values.dtype not in (np.uint8, np.uint16, np.uint32):
        if values.dtype.kind == "f" and not (
            np.isfinite(values).all() and (values == np.round(values)).all()
        ):
            raise input_error(path, f"'{COLUMN}' must hold whole numbers")
        low, high = values.min(), values.max()
        if low < 0 or high > MAX_LABEL:
            raise input_error(path, f"'{COLUMN}' values must lie in 0..{MAX_LABEL}, found {low}..{high}")
    return values.astype(np.uint32, copy=False)
