"""Parquet i/o shared by every table of the project: checked reads, atomic writes.

Every table carries its key-value metadata under the ``fruitpipe.`` prefix, and every
reader turns a missing, unreadable or foreign file into one ``PATH: problem`` error.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from fruitpipe.errors import input_error
from fruitpipe.io.atomic import atomic_path

META_PREFIX = "fruitpipe."


def with_metadata(table: pa.Table, metadata: dict[str, str] | None) -> pa.Table:
    """The table with ``metadata`` stored under the ``fruitpipe.`` prefix."""
    if not metadata:
        return table
    return table.replace_schema_metadata({f"{META_PREFIX}{k}": str(v) for k, v in metadata.items()})


def metadata_of(table: pa.Table) -> dict[str, str]:
    """The ``fruitpipe.`` metadata of a table, prefix removed."""
    raw = table.schema.metadata or {}
    return {
        k.decode()[len(META_PREFIX) :]: v.decode()
        for k, v in raw.items()
        if k.decode().startswith(META_PREFIX)
    }


def write_table(path: str | Path, table: pa.Table) -> None:
    """Write atomically: a reader or a killed job never sees half a file."""
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def _article(noun: str) -> str:
    return "an" if noun[:1] in "aeiou" else "a"


def read_table(
    path: str | Path, required: list[str], what: str, columns: list[str] | None = None
) -> pa.Table:
    """Read a table that must hold the ``required`` columns; ``what`` names it in errors."""
    path = Path(path)
    if not path.exists():
        raise input_error(path, "no such file")
    try:
        table = pq.read_table(path, columns=columns)
    except (pa.ArrowException, OSError) as exc:
        raise input_error(path, f"not a readable {what} ({exc})") from exc
    missing = [c for c in required if c not in table.column_names]
    if missing:
        raise input_error(path, f"not {_article(what)} {what}: missing columns {', '.join(missing)}")
    return table
