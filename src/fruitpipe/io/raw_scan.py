"""What every format reader returns, and the conversions they share.

The readers (``io/e57.py``, ``io/ply.py``, ``io/las.py``) build a :class:`RawScan` with
these helpers; ``io/read.py`` turns it into the point table. Keeping them here lets
imports go one way: read -> readers -> raw_scan.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GREY = 128  # colour of points whose file (or scan) stores none


@dataclass
class RawScan:
    """All points of one file in file order; ``valid`` is the format's own validity flag."""

    xyz: np.ndarray  # (N, 3) float64
    rgb: np.ndarray  # (N, 3) uint8
    intensity: np.ndarray | None  # (N,) float32 in [0, 1]
    instance: np.ndarray | None  # (N,) embedded labels as stored (any numeric dtype)
    valid: np.ndarray | None  # (N,) bool; None = the format flags nothing invalid
    format: str
    notes: dict[str, str] = field(default_factory=dict)  # extra metadata, e.g. colour depth

    def __len__(self) -> int:
        return int(self.xyz.shape[0])


def columns(n: int, dtype: type) -> np.ndarray:
    """An (n, 3) array stored column by column, so each of x/y/z (or r/g/b) is contiguous:
    readers fill one field at a time and the Parquet writer takes the columns without copies."""
    return np.empty((3, n), dtype).T


def grey(n: int) -> np.ndarray:
    """Mid grey for points without a colour, so they look neither ripe nor unripe."""
    rgb = columns(n, np.uint8)
    rgb.fill(GREY)
    return rgb


def scale_to_uint8(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """Map ``[low, high]`` linearly onto 0..255 (rounded half up, clipped), whatever the bit depth.

    Fastest on one contiguous channel at a time (callers pass columns).
    """
    if high <= low:
        return np.zeros(values.shape, dtype=np.uint8)
    if low == 0 and high == 255 and values.dtype == np.uint8:
        return values
    if low == 0 and high == 65535 and values.dtype == np.uint16:
        # round(v * 255 / 65535) = round(v / 257) = (v + 128) // 257 exactly, in integers.
        return ((values.astype(np.uint32) + 128) // 257).astype(np.uint8)
    scaled = (values.astype(np.float64) - low) * (255.0 / (high - low))
    return np.clip(np.floor(scaled + 0.5), 0, 255).astype(np.uint8)


def scale_to_unit(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """Map ``[low, high]`` linearly onto [0, 1] as float32 (clipped)."""
    if high <= low:
        return np.zeros(values.shape, dtype=np.float32)
    scaled = np.subtract(values, low, dtype=np.float32)
    scaled *= np.float32(1.0 / (high - low))
    return np.clip(scaled, 0.0, 1.0, out=scaled)
