"""Point cloud <-> sparse voxels, keeping the point-to-voxel map to return per-point results."""

from __future__ import annotations

import torch

from fruitpipe.sparse.keys import make_codec
from fruitpipe.sparse.tensor import SparseTensor


def voxelize(
    xyz: torch.Tensor, feats: torch.Tensor, voxel_size: float, batch: torch.Tensor | None = None
) -> tuple[SparseTensor, torch.Tensor]:
    """Voxels of side `voxel_size` holding the mean feature of their points.

    Returns the tensor (stride 1, voxels sorted by batch, x, y, z) and `inverse`, each point's
    voxel row, so that `devoxelize(out.feats, inverse)` gives per-point features.
    """
    if voxel_size <= 0:
        raise ValueError(f"voxel size must be positive, got {voxel_size}")
    if xyz.dim() != 2 or xyz.shape[1] != 3 or feats.shape[0] != xyz.shape[0]:
        raise ValueError(
            f"voxelize: xyz must be (N, 3) and feats (N, C); got {tuple(xyz.shape)}, {tuple(feats.shape)}"
        )
    n = xyz.shape[0]
    if batch is None:
        batch = torch.zeros(n, dtype=torch.long, device=xyz.device)
    cells = torch.floor(xyz / voxel_size).long()
    coords = torch.cat([batch.long()[:, None], cells], dim=1)
    codec = make_codec(coords, 1)
    keys, inverse, counts = torch.unique(
        codec.encode(coords), sorted=True, return_inverse=True, return_counts=True
    )
    sums = feats.new_zeros((keys.numel(), feats.shape[1])).index_add_(0, inverse, feats)
    means = sums / counts[:, None].to(feats.dtype)
    return SparseTensor(codec.decode(keys), means, stride=1), inverse


def devoxelize(voxel_feats: torch.Tensor, inverse: torch.Tensor) -> torch.Tensor:
    """Per-point features: each point takes its voxel's row."""
    return voxel_feats[inverse]
