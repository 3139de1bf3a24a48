"""The point table (``results/points/{session}.parquet``): schema, validation, Parquet i/o.

Columns: ``x, y, z`` float64 metres; ``red, green, blue`` uint8; ``intensity`` float32 in
[0, 1] when the scan has it; ``instance`` uint32 when labels are given (0 = background).
Key-value metadata (``fruitpipe.*``): source path, source sha256, format, point count,
number of dropped invalid points, units, and anything later steps add (e.g. a transform).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from fruitpipe.io.parquet import metadata_of, read_table, with_metadata, write_table

SCHEMA_FIELDS = [
    pa.field("x", pa.float64()),
    pa.field("y", pa.float64()),
    pa.field("z", pa.float64()),
    pa.field("red", pa.uint8()),
    pa.field("green", pa.uint8()),
    pa.field("blue", pa.uint8()),
]
INTENSITY_FIELD = pa.field("intensity", pa.float32())
INSTANCE_FIELD = pa.field("instance", pa.uint32())


@dataclass
class PointTable:
    """One session's points in memory; arrays share the row order of the scan."""

    xyz: np.ndarray  # (N, 3) float64, metres
    rgb: np.ndarray  # (N, 3) uint8
    intensity: np.ndarray | None = None  # (N,) float32 in [0, 1]
    instance: np.ndarray | None = None  # (N,) uint32, 0 = background
    metadata: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    def subset(self, mask_or_index: np.ndarray) -> PointTable:
        """Rows selected by a boolean mask or an index array; metadata is kept."""
        pick = lambda a: None if a is None else a[mask_or_index]  # noqa: E731
        return PointTable(
            self.xyz[mask_or_index],
            self.rgb[mask_or_index],
            pick(self.intensity),
            pick(self.instance),
            dict(self.metadata),
        )

    def validate(self) -> None:
        """Raise ValueError when arrays do not follow the schema (a programming error)."""
        n = len(self)
        if self.xyz.shape != (n, 3) or self.xyz.dtype != np.float64:
            raise ValueError(f"xyz must be (N, 3) float64, got {self.xyz.shape} {self.xyz.dtype}")
        if self.rgb.shape != (n, 3) or self.rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be (N, 3) uint8, got {self.rgb.shape} {self.rgb.dtype}")
        if self.intensity is not None and (
            self.intensity.shape != (n,) or self.intensity.dtype != np.float32
        ):
            raise ValueError("intensity must be (N,) float32")
        if self.instance is not None and (self.instance.shape != (n,) or self.instance.dtype != np.uint32):
            raise ValueError("instance must be (N,) uint32")


def to_arrow(table: PointTable) -> pa.Table:
    """Build the Arrow table with the exact schema and ``fruitpipe.*`` metadata."""
    table.validate()
    fields = list(SCHEMA_FIELDS)
    arrays = [pa.array(table.xyz[:, i]) for i in range(3)] + [pa.array(table.rgb[:, i]) for i in range(3)]
    if table.intensity is not None:
        fields.append(INTENSITY_FIELD)
        arrays.append(pa.array(table.intensity))
    if table.instance is not None:
        fields.append(INSTANCE_FIELD)
        arrays.append(pa.array(table.instance))
    return with_metadata(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), table.metadata)


def write_points(path: str | Path, table: PointTable) -> None:
    """Write a point table atomically (temporary file, then rename)."""
    write_table(path, to_arrow(table))


def read_points(path: str | Path) -> PointTable:
    """Read a point table written by :func:`write_points`."""
    arrow = read_table(path, [f.name for f in SCHEMA_FIELDS], "point table")
    names = set(arrow.column_names)
    col = lambda name: arrow.column(name).to_numpy()  # noqa: E731
    xyz = np.stack([col("x"), col("y"), col("z")], axis=1).astype(np.float64, copy=False)
    rgb = np.stack([col("red"), col("green"), col("blue")], axis=1).astype(np.uint8, copy=False)
    metadata = metadata_of(arrow)
    return PointTable(
        xyz=np.ascontiguousarray(xyz),
        rgb=np.ascontiguousarray(rgb),
        intensity=col("intensity").astype(np.float32, copy=False) if "intensity" in names else None,
        instance=col("instance").astype(np.uint32, copy=False) if "instance" in names else None,
        metadata=metadata,
    )


def metadata_json(value: object) -> str:
    """Encode structured metadata (e.g. a 4x4 matrix) as a compact JSON string."""
    return json.dumps(value, separators=(",", ":"))
