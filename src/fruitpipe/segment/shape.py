"""Segments shaped like a sheet are leaf blades, not fruit.

A network that has learned unripe fruit as green, round surfaces calls a green leaflet standing
on edge fruit too, when its leaves are larger, flatter or more upright than any it trained on:
on rows of another generator such blades made most segments (docs/segmentation.md). A fruit is
a solid, so whatever of it the scanner sees has depth; a leaflet is a sheet. The thickness of a
segment is ``sqrt(λ3 / λ1)``, its points' smallest principal spread over their largest. The cap
of a sphere seen to half-angle θ from its pole has thickness 0.5 at θ = 90° (a hemisphere),
0.23 at 45° and 0.15 at 30°; a scanner nearly always sees more of a fruit than a 30° cap (on
the tune members 2 of 353 fruit segments are thinner: slivers behind leaves), and a leaflet's
thickness is its range noise and curl over its length (a few hundredths).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

#: Just under a 30° sphere cap: thinner than almost any fruit segment, thicker than a flat leaflet.
DEFAULT_MIN_THICKNESS = 0.15


def segment_thickness(xyz: np.ndarray, instance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ids, thickness)``: per non-zero instance id, ``sqrt(λ3 / λ1)`` of its points'
    covariance (0 for a segment of fewer than three points or no extent)."""
    instance = np.asarray(instance).astype(np.int64, copy=False)
    fruit = instance > 0
    ids, inverse, counts = np.unique(instance[fruit], return_inverse=True, return_counts=True)
    pts = np.asarray(xyz, np.float64)[fruit]
    k = len(ids)
    mean = np.zeros((k, 3))
    np.add.at(mean, inverse, pts)
    mean /= np.maximum(counts, 1)[:, None]
    centred = pts - mean[inverse]
    cov = np.zeros((k, 3, 3))
    np.add.at(cov, inverse, centred[:, :, None] * centred[:, None, :])
    eigen = np.linalg.eigvalsh(cov)  # ascending, per segment
    largest = eigen[:, 2]
    ratio = np.divide(np.clip(eigen[:, 0], 0.0, None), largest, out=np.zeros(k), where=largest > 0)
    thickness = np.where(counts >= 3, np.sqrt(ratio), 0.0)
    return ids, thickness


def drop_sheets(xyz: np.ndarray, instance: np.ndarray, min_thickness: float) -> tuple[np.ndarray, int]:
    """``instance`` with every segment thinner than ``min_thickness`` made background, and how
    many were dropped (0 keeps every segment)."""
    return drop_below(instance, min_thickness, "min_thickness", partial(segment_thickness, xyz, instance))


def drop_below(
    instance: np.ndarray,
    threshold: float,
    name: str,
    measure: Callable[[], tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, int]:
    """``instance`` with every segment whose value is under ``threshold`` made background (a copy;
    the input when none is), and how many were; ``measure()`` gives ``(ids, values)`` and is not
    called at threshold 0, which keeps every segment. ``name`` is the setting's, for the error."""
    if not 0 <= threshold < 1:
        raise ValueError(f"{name} must be in [0, 1), got {threshold}")
    if threshold == 0:
        return instance, 0
    ids, values = measure()
    under = ids[values < threshold]
    if len(under) == 0:
        return instance, 0
    out = np.asarray(instance).copy()
    out[np.isin(out, under)] = 0
    return out, len(under)
