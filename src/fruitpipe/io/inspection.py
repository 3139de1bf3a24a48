"""Inspection clouds (``results/inspect/{session}.laz``): the scan with its predictions.

Users colour by the extra dimensions ``semantic``, ``instance`` and ``track_id`` in
CloudCompare or any LAS viewer, to see at a glance where segmentation or tracking went wrong.
"""

from __future__ import annotations

from pathlib import Path

import laspy
import numpy as np

from fruitpipe.io.atomic import atomic_path
from fruitpipe.io.points import PointTable

SCALE = 1e-4  # 0.1 mm: finer than scanner noise, and 32-bit integers span +-200 km
EXTRA_DIMS = {"semantic": np.uint8, "instance": np.uint32, "track_id": np.uint32}


def write_inspection_laz(
    path: str | Path, points: PointTable, semantic: np.ndarray, instance: np.ndarray, track_id: np.ndarray
) -> None:
    """Write a LAZ 1.4 (point format 7: RGB) with the three label dimensions, atomically."""
    header = laspy.LasHeader(point_format=7, version="1.4")
    header.add_extra_dims([laspy.ExtraBytesParams(name=n, type=t) for n, t in EXTRA_DIMS.items()])
    header.scales = np.full(3, SCALE)
    header.offsets = np.floor(points.xyz.min(axis=0)) if len(points) else np.zeros(3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = points.xyz[:, 0], points.xyz[:, 1], points.xyz[:, 2]
    rgb16 = points.rgb.astype(np.uint16) * 257
    las.red, las.green, las.blue = rgb16[:, 0], rgb16[:, 1], rgb16[:, 2]
    if points.intensity is not None:
        las.intensity = np.round(points.intensity * 65535).astype(np.uint16)
    for name, values in (("semantic", semantic), ("instance", instance), ("track_id", track_id)):
        las[name] = np.asarray(values).astype(EXTRA_DIMS[name])
    with atomic_path(path) as tmp:
        las.write(str(tmp), do_compress=True)
