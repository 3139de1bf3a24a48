"""A random change of a scan's lighting, shared by the trainings that must not learn one light.

Scans are lit differently each week and at each site (sun, cloud, the camera's white balance),
so both the segmenter and the matcher see colours scaled by a random gain and tint while they
train.
"""

from __future__ import annotations

import numpy as np


def random_light(gain: float, tint: float, rng: np.random.Generator) -> np.ndarray:
    """A colour factor (3,): brightness U(1 − gain, 1 + gain) times (1 + N(0, tint)) per channel."""
    return rng.uniform(1.0 - gain, 1.0 + gain) * (1.0 + rng.normal(0, tint, 3))
