"""Segments the network is unsure of are not fruit.

On rows of another generator most wrong segments are bits of leaves, petioles and calyces
that the network calls fruit by a narrow margin: their points' mean fruit probability is
0.83 at the median, against 0.97 for the segments that are a fruit (docs/segmentation.md).
Within the season family such segments are rare, so a threshold costs little there. A
segment's confidence is the mean fruit probability of its points; segments under
``min_confidence`` become background, as panoptic pipelines drop instances of a low score.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from fruitpipe.segment.shape import drop_below

#: The tune members' best (docs/segmentation.md#unsure-segments-left-out).
DEFAULT_MIN_CONFIDENCE = 0.8


def segment_confidence(instance: np.ndarray, confidence: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ids, mean)``: per non-zero instance id, the mean ``confidence`` of its points."""
    instance = np.asarray(instance).astype(np.int64, copy=False)
    fruit = instance > 0
    ids, inverse, counts = np.unique(instance[fruit], return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=np.asarray(confidence, np.float64)[fruit], minlength=len(ids))
    return ids, sums / np.maximum(counts, 1)


def drop_unsure(
    instance: np.ndarray, confidence: np.ndarray, min_confidence: float
) -> tuple[np.ndarray, int]:
    """``instance`` with every segment whose mean ``confidence`` is under ``min_confidence`` made
    background, and how many were dropped (0 keeps every segment)."""
    measure = partial(segment_confidence, instance, confidence)
    return drop_below(instance, min_confidence, "min_confidence", measure)
