"""Read any supported scan file into a :class:`~fruitpipe.io.points.PointTable`.

Dispatch is by file extension. Every reader returns a :class:`RawScan` holding all points
of the file in file order plus the format's own validity flags; this module attaches the
labels (checked against that full point count), drops invalid and non-finite points with
one mask, and fills in the point table's metadata.
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from fruitpipe.errors import input_error
from fruitpipe.io.e57 import read_e57
from fruitpipe.io.labels import read_labels, to_instance
from fruitpipe.io.las import read_las
from fruitpipe.io.ply import read_ply
from fruitpipe.io.points import PointTable
from fruitpipe.io.raw_scan import RawScan
from fruitpipe.io.units import METRES, PER_METRE, to_metres
from fruitpipe.log import log

EMBEDDED = "embedded"
READERS: dict[str, Callable[[Path, bool], RawScan]] = {
    ".e57": read_e57,
    ".ply": read_ply,
    ".las": read_las,
    ".laz": read_las,
}
SUFFIXES = tuple(READERS)


def finite_rows(xyz: np.ndarray) -> np.ndarray | None:
    """Rows whose three coordinates are finite; None when all are (the common case).

    A single sum is finite only if every value is, which makes the check one fast pass;
    the per-row mask is built only when some value is NaN or infinite.
    """
    if np.isfinite(xyz.sum()):
        return None
    ok = np.isfinite(xyz[:, 0])
    for axis in (1, 2):
        ok &= np.isfinite(xyz[:, axis])
    return ok


def sha256_of(path: Path, stop: threading.Event | None = None) -> str:
    """Hex SHA-256 of a file, read in 4 MiB blocks (hashlib releases the GIL on them).

    Returns "" early once ``stop`` is set, so a failed read does not wait for the hash.
    """
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        while block := handle.read(4 << 20):
            if stop is not None and stop.is_set():
                return ""
            digest.update(block)
    return digest.hexdigest()


def read_scan(path: str | Path, labels: str | Path | None = None, units: str = METRES) -> PointTable:
    """Read a scan (E57, PLY, LAS, LAZ) and its labels into a validated point table in metres.

    ``labels`` is None (no ground truth), ``"embedded"`` (the file's per-point ``instance``
    field) or the path of a sidecar Parquet file with one ``instance`` column holding one
    row per point of the file, in file order, before any invalid point is dropped.
    ``units`` is the unit of the file's coordinates (m, cm or mm; E57 is always metres).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise input_error(
            path, f"unknown scan file extension {path.suffix!r} (expected one of {', '.join(SUFFIXES)})"
        )
    if not path.is_file():
        raise input_error(path, "no such file")
    if units not in PER_METRE:
        raise input_error(path, f"unknown units {units!r} (expected one of {', '.join(PER_METRE)})")
    if suffix == ".e57" and units != METRES:
        raise input_error(
            path, f"E57 coordinates are metres by the E57 standard, so units {units!r} cannot apply"
        )
    embedded = labels is not None and str(labels) == EMBEDDED
    sidecar = read_labels(labels) if labels is not None and not embedded else None  # fail fast
    stop = threading.Event()
    with ThreadPoolExecutor(max_workers=1) as pool:
        digest = pool.submit(sha256_of, path, stop)  # overlaps the read; both mostly release the GIL
        try:
            raw = READERS[suffix](path, embedded)
        except BaseException:
            stop.set()
            raise
        source_sha256 = digest.result()
    n_raw = len(raw)
    if n_raw == 0:
        raise input_error(path, "the file holds no points")

    if embedded:
        if raw.instance is None:
            raise input_error(path, "no per-point 'instance' field in the file (--labels embedded)")
        instance = to_instance(raw.instance, path)
    elif sidecar is not None:
        instance = sidecar
        if len(instance) != n_raw:
            raise input_error(
                labels,
                f"{len(instance)} labels, but {path} holds {n_raw} points "
                "(one label per point in file order, before invalid points are dropped)",
            )
    else:
        instance = None

    keep = finite_rows(raw.xyz)
    n_nonfinite = 0 if keep is None else n_raw - int(np.count_nonzero(keep))
    n_flagged = 0
    if raw.valid is not None:
        n_flagged = n_raw - int(np.count_nonzero(raw.valid))
        keep = raw.valid if keep is None else keep & raw.valid
    n_keep = n_raw if keep is None else int(np.count_nonzero(keep))
    if n_keep == 0:
        raise input_error(
            path,
            f"all {n_raw} points are invalid ({n_flagged} flagged invalid by the file, "
            f"{n_nonfinite} with NaN/inf coordinates)",
        )
    dropped = n_raw - n_keep
    if dropped:
        log.info(
            "%s: dropped %d of %d points (%d flagged invalid by the file, %d with NaN/inf coordinates)",
            path,
            dropped,
            n_raw,
            n_flagged,
            n_nonfinite,
        )
    to_metres(raw.xyz, units)
    pick = (lambda a: a) if dropped == 0 else (lambda a: a[keep])  # noqa: E731
    metadata = {
        "source": str(path),
        "source_sha256": source_sha256,
        "format": raw.format,
        "point_count": str(n_keep),
        "source_point_count": str(n_raw),
        "dropped_invalid": str(dropped),
        "dropped_nonfinite": str(n_nonfinite),
        "units": "m",
        "labels": "none" if labels is None else (EMBEDDED if embedded else str(labels)),
        **raw.notes,
    }
    if units != METRES:
        metadata["source_units"] = units
    table = PointTable(
        xyz=pick(raw.xyz),
        rgb=pick(raw.rgb),
        intensity=None if raw.intensity is None else pick(raw.intensity),
        instance=None if instance is None else pick(instance),
        metadata=metadata,
    )
    table.validate()
    return table
