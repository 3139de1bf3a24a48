"""The descriptor table (``results/descriptors/{instances}/{session}.parquet``).

One row per fruit: ``fruit_id`` (uint32), its centre ``x, y, z`` (float64 metres) and
summary ``radius, n_points, red, green, blue`` (float32), copied from the fruit table so
matching needs only the two descriptor files, and ``descriptor`` (fixed-size list of
float32, the encoder output).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from fruitpipe.errors import input_error
from fruitpipe.io.atomic import atomic_path
from fruitpipe.matcher.summary import SUMMARY_COLUMNS

COLUMNS = ["fruit_id", "x", "y", "z", *SUMMARY_COLUMNS, "descriptor"]


@dataclass
class DescriptorTable:
    """Descriptors of one session's fruit."""

    fruit_id: np.ndarray  # (K,) uint32
    centres: np.ndarray  # (K, 3) float64
    summary: np.ndarray  # (K, 5) float32, SUMMARY_COLUMNS
    descriptors: np.ndarray  # (K, z) float32

    def __len__(self) -> int:
        return len(self.fruit_id)


def write_descriptors(
    path: str | Path, table: DescriptorTable, metadata: dict[str, str] | None = None
) -> None:
    """Write atomically; the descriptor width is stored in the list type."""
    k, width = table.descriptors.shape
    flat = pa.array(np.ascontiguousarray(table.descriptors, dtype=np.float32).ravel())
    arrow = pa.table(
        {
            "fruit_id": pa.array(table.fruit_id.astype(np.uint32)),
            "x": pa.array(table.centres[:, 0].astype(np.float64)),
            "y": pa.array(table.centres[:, 1].astype(np.float64)),
            "z": pa.array(table.centres[:, 2].astype(np.float64)),
            **{
                name: pa.array(table.summary[:, i].astype(np.float32))
                for i, name in enumerate(SUMMARY_COLUMNS)
            },
            "descriptor": pa.FixedSizeListArray.from_arrays(flat, width),
        }
    )
    meta = {f"fruitpipe.{key}": str(value) for key, value in (metadata or {}).items()}
    meta["fruitpipe.descriptor_dim"] = str(width)
    arrow = arrow.replace_schema_metadata(meta)
    with atomic_path(path) as tmp:
        pq.write_table(arrow, tmp)


def read_descriptors(path: str | Path) -> DescriptorTable:
    """Read a table written by :func:`write_descriptors`; anything else is a one-line error."""
    path = Path(path)
    if not path.exists():
        raise input_error(path, "no such file")
    try:
        arrow = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise input_error(path, f"not a readable descriptor table ({exc})") from exc
    missing = [c for c in COLUMNS if c not in arrow.column_names]
    if missing:
        raise input_error(path, f"not a descriptor table: missing columns {', '.join(missing)}")
    meta = arrow.schema.metadata or {}
    width = int(meta.get(b"fruitpipe.descriptor_dim", b"0"))
    column = arrow.column("descriptor").combine_chunks()
    values = column.flatten().to_numpy(zero_copy_only=False).astype(np.float32)
    if width <= 0 or values.size != width * arrow.num_rows:
        raise input_error(path, "descriptor column does not hold one fixed-width vector per fruit")
    col = lambda name: arrow.column(name).to_numpy()  # noqa: E731
    return DescriptorTable(
        fruit_id=col("fruit_id").astype(np.uint32),
        centres=np.stack([col("x"), col("y"), col("z")], axis=1).astype(np.float64),
        summary=np.stack([col(name) for name in SUMMARY_COLUMNS], axis=1).astype(np.float32).reshape(-1, 5),
        descriptors=values.reshape(arrow.num_rows, width),
    )
