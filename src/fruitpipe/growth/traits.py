"""Per-fruit traits agronomists read: size from a sphere fit, ripeness from colour.

A scanner sees one side of a fruit, so the centroid of its points sits off the true centre
and the farthest-point radius overstates the size; a least-squares sphere fitted to the
surface points recovers the centre and radius from a partial view. The volume is that of
the fitted sphere (a strawberry is a cone-ish ovoid; the sphere-equivalent volume is a
consistent index of growth, not an exact volume).
"""

from __future__ import annotations

import numpy as np

RIPE_THRESHOLD = 0.75


def fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic least-squares sphere fit (Kasa): returns centre and radius.

    Solves ``|p|^2 = 2 c.p + (r^2 - |c|^2)`` in the least-squares sense. With fewer than
    four points the radius is NaN (not measurable); degenerate (coplanar) points fall back
    to the centroid and the RMS distance to it; so does a fit whose radius exceeds 1.5x the points' spread.
    """
    points = np.asarray(points, float)
    if len(points) < 4:
        return points.mean(axis=0) if len(points) else np.full(3, np.nan), float("nan")
    centroid = points.mean(axis=0)
    fallback = centroid, float(np.sqrt(((points - centroid) ** 2).sum(axis=1).mean()))
    local = points - centroid
    design = np.hstack([2 * local, np.ones((len(local), 1))])
    target = (local**2).sum(axis=1)
    solution, _, rank, _ = np.linalg.lstsq(design, target, rcond=None)
    if rank < 4:
        return fallback
    centre = solution[:3]
    radius_sq = solution[3] + centre @ centre
    spread = float(np.sqrt((local**2).sum(axis=1).max()))
    if radius_sq <= 0 or np.sqrt(radius_sq) > 1.5 * spread:
        return fallback  # a nearly flat patch: the fit extrapolates a huge sphere
    return centroid + centre, float(np.sqrt(radius_sq))


def sphere_volume_cm3(radius_m: float | np.ndarray) -> float | np.ndarray:
    """Volume of a sphere of the given radius (metres) in cm^3."""
    return 4.0 / 3.0 * np.pi * (np.asarray(radius_m) * 100.0) ** 3


def ripeness_index(red: np.ndarray, green: np.ndarray) -> np.ndarray:
    """``(1 + (R - G) / (R + G)) / 2`` in [0, 1]: green fruit ~0, white ~0.5, red ~1.

    A ratio of channels, so a brighter or darker session (the same fruit under other light)
    gives the same index; blue carries little ripening signal in strawberries.
    """
    red = np.asarray(red, float)
    green = np.asarray(green, float)
    total = red + green
    share = np.divide(red - green, total, out=np.zeros_like(total), where=total > 0)
    return (1.0 + share) / 2.0
