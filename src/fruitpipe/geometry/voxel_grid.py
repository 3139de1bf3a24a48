"""Voxel keys by sorting, never a dense grid: points -> occupied voxels and back.

Used wherever a step wants one sample per voxel (the classical baseline's geometry
features and clustering); the network voxelizes through :func:`fruitpipe.sparse.voxelize`.
"""

from __future__ import annotations

import numpy as np


def voxel_coordinates(xyz: np.ndarray, voxel_size: float) -> np.ndarray:
    """Integer voxel coordinates ``floor(xyz / voxel_size)`` (int64, may be negative)."""
    return np.floor(np.asarray(xyz, np.float64) / voxel_size).astype(np.int64)


def occupied_voxels(xyz: np.ndarray, voxel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """``(voxels (M, 3) int64, inverse (N,))``: the occupied voxels in lexicographic order."""
    voxels, inverse = np.unique(voxel_coordinates(xyz, voxel_size), axis=0, return_inverse=True)
    return voxels, inverse.reshape(-1)


def voxel_means(values: np.ndarray, inverse: np.ndarray, n_voxels: int) -> np.ndarray:
    """Mean of per-point ``values (N, C)`` in each voxel."""
    counts = np.bincount(inverse, minlength=n_voxels).astype(np.float64)
    values = np.asarray(values, np.float64).reshape(len(inverse), -1)
    sums = np.stack([np.bincount(inverse, values[:, c], n_voxels) for c in range(values.shape[1])], axis=1)
    return sums / np.maximum(counts, 1)[:, None]


def downsample(xyz: np.ndarray, voxel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """``(centroids (M, 3), inverse (N,))``: one point per occupied voxel, at its points' mean."""
    voxels, inverse = occupied_voxels(xyz, voxel_size)
    return voxel_means(xyz, inverse, len(voxels)), inverse
