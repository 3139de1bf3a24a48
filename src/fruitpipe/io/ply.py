"""PLY reader on plyfile: ascii and binary (either byte order), classic and sized type names.

Only the ``vertex`` element is used (faces and other elements are ignored). Colour comes
from ``red/green/blue`` (or ``r/g/b``, ``diffuse_red/...``) and is scaled to uint8 by its
type: integers by the type's maximum (uchar 255, ushort 65535, ...), floats as [0, 1]
unless some value exceeds 1, in which case they are taken as 0..255. ``intensity`` (or
``scalar_intensity``) is scaled to [0, 1] the same way: integers by the type's maximum,
floats kept when already inside [0, 1], else by the file's own min..max. An ``instance``
property is read as labels with ``--labels embedded``.

A header whose lines end in stray spaces (seen in the wild, rejected by plyfile) is read
after stripping that trailing whitespace from the header lines only.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from fruitpipe.errors import input_error
from fruitpipe.io.raw_scan import RawScan, columns, grey, scale_to_uint8, scale_to_unit

COLOUR_NAMES = (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue"))
INTENSITY_NAMES = ("intensity", "scalar_intensity")


def read_ply(path: Path, embedded_labels: bool = False) -> RawScan:
    """Read the vertices of a PLY file as a raw scan."""
    from plyfile import PlyData, PlyHeaderParseError

    with path.open("rb") as handle:
        if handle.read(3) != b"ply":
            raise input_error(path, "not a PLY file (it does not start with 'ply')")
    try:
        try:
            ply = PlyData.read(str(path))
        except PlyHeaderParseError:
            ply = PlyData.read(_with_clean_header(path))
    except Exception as exc:  # plyfile raises several types (PlyParseError, ValueError, ...)
        raise input_error(path, f"corrupt or truncated PLY file ({type(exc).__name__}: {exc})") from exc

    names = [element.name for element in ply.elements]
    if "vertex" not in names:
        raise input_error(path, "the file holds no points (no 'vertex' element)")
    vertex = ply["vertex"].data
    props = set(vertex.dtype.names or ())
    missing = [c for c in "xyz" if c not in props]
    if missing:
        raise input_error(path, f"vertex element lacks coordinate properties {', '.join(missing)}")
    n = len(vertex)
    xyz = columns(n, np.float64)
    for i, c in enumerate("xyz"):
        xyz[:, i] = vertex[c]

    encoding = (
        "ascii"
        if ply.text
        else {"<": "binary_little_endian", ">": "binary_big_endian"}.get(
            ply.byte_order, "binary_little_endian" if np.little_endian else "binary_big_endian"
        )
    )
    notes = {"ply_format": encoding}
    colour = next((trio for trio in COLOUR_NAMES if all(c in props for c in trio)), None)
    if colour is None:
        rgb = grey(n)
        notes["colour"] = "none (grey)"
    else:
        rgb = columns(n, np.uint8)
        dtype = vertex.dtype[colour[0]]
        low, high = _colour_range(vertex, colour, dtype)
        for i, c in enumerate(colour):
            rgb[:, i] = scale_to_uint8(_native(vertex[c]), low, high)
        notes["colour"] = f"{dtype.name} 0..{high:g}"

    intensity_name = next((name for name in INTENSITY_NAMES if name in props), None)
    intensity = None if intensity_name is None else _unit_intensity(_native(vertex[intensity_name]))
    instance = _native(vertex["instance"]) if embedded_labels and "instance" in props else None
    return RawScan(
        xyz=xyz, rgb=rgb, intensity=intensity, instance=instance, valid=None, format="ply", notes=notes
    )


def _native(values: np.ndarray) -> np.ndarray:
    """Big-endian fields arrive as non-native dtypes; arithmetic wants native ones."""
    return values.astype(values.dtype.newbyteorder("="), copy=False)


def _colour_range(vertex: np.ndarray, names: tuple[str, str, str], dtype: np.dtype) -> tuple[float, float]:
    if dtype.kind in "ui":
        return 0.0, float(np.iinfo(dtype).max)
    peak = max(float(np.nanmax(vertex[c])) if len(vertex) else 0.0 for c in names)
    return 0.0, 1.0 if peak <= 1.0 else 255.0


def _unit_intensity(values: np.ndarray) -> np.ndarray:
    if values.dtype.kind in "ui":
        return scale_to_unit(values, 0.0, float(np.iinfo(values.dtype).max))
    low, high = float(values.min()), float(values.max())
    if not (np.isfinite(low) and np.isfinite(high)):
        finite = values[np.isfinite(values)]
        if finite.size == 0:
            return np.zeros(values.shape, np.float32)
        low, high = float(finite.min()), float(finite.max())
    if low >= 0.0 and high <= 1.0:
        return values.astype(np.float32)
    return scale_to_unit(values, low, high)


def _with_clean_header(path: Path) -> io.BytesIO:
    """The file with trailing whitespace stripped from each header line (data untouched)."""
    data = path.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise ValueError("not a PLY file (no 'ply' magic or no 'end_header')")
    stop = data.index(b"\n", end) + 1 if b"\n" in data[end:] else len(data)
    header = b"\n".join(line.rstrip() for line in data[:stop].replace(b"\r\n", b"\n").split(b"\n"))
    return io.BytesIO(header.rstrip(b"\n") + b"\n" + data[stop:])
