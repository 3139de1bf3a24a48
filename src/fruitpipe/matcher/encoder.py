"""The fruit descriptor encoder: a sparse 3-D CNN from a support cloud to d ∈ R^z.

Stem of two k3 submanifold convs (BN, ReLU), then one block per down-sampling level
(k2 s2 conv; residual block with 1×1 projection; residual block with identity) over
channels ``[8, 8, 16, 16, 64]``, then global average pooling. Input features per voxel:
RGB in [0, 1] and the centred xyz divided by the support radius (so in [-1, 1]).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from fruitpipe.matcher.support import Support
from fruitpipe.sparse import SparseTensor, global_avg_pool, voxelize
from fruitpipe.sparse import nn as spnn

IN_CHANNELS = 6
DEFAULT_CHANNELS = (8, 8, 16, 16, 64)


class FruitEncoder(nn.Module):
    """Support clouds (one batch entry per fruit) → descriptors (fruits, channels[-1])."""

    def __init__(self, channels: Sequence[int] = DEFAULT_CHANNELS) -> None:
        super().__init__()
        channels = list(channels)
        self.descriptor_dim = channels[-1]
        self.stem = nn.Sequential(
            spnn.SubMConv3d(IN_CHANNELS, channels[0], kernel_size=3),
            spnn.BatchNorm(channels[0]),
            spnn.ReLU(),
            spnn.SubMConv3d(channels[0], channels[0], kernel_size=3),
            spnn.BatchNorm(channels[0]),
            spnn.ReLU(),
        )
        blocks = []
        for c_in, c_out in zip(channels[:-1], channels[1:]):
            blocks.append(
                nn.Sequential(
                    spnn.SparseConv3d(c_in, c_in, kernel_size=2, stride=2),
                    spnn.BatchNorm(c_in),
                    spnn.ReLU(),
                    spnn.ResidualBlock(c_in, c_out, kernel_size=3),
                    spnn.ResidualBlock(c_out, c_out, kernel_size=3),
                )
            )
        self.blocks = nn.Sequential(*blocks)

    def forward(self, x: SparseTensor) -> torch.Tensor:
        return global_avg_pool(self.blocks(self.stem(x)))


def supports_to_sparse(supports: Sequence[Support], radius: float, voxel_size: float) -> SparseTensor:
    """Voxelize supports into one batched sparse tensor (batch index = position in the list).

    An empty support (possible for a stray predicted fruit) becomes one featureless voxel
    at the centre, so every fruit still gets a descriptor.
    """
    xyz, feats, batch = [], [], []
    for i, s in enumerate(supports):
        offsets, rgb = s.offsets, s.rgb
        if len(offsets) == 0:
            offsets, rgb = np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32)
        xyz.append(offsets)
        feats.append(np.concatenate([rgb, offsets / radius], axis=1))
        batch.append(np.full(len(offsets), i, dtype=np.int64))
    st, _ = voxelize(
        torch.from_numpy(np.concatenate(xyz)),
        torch.from_numpy(np.concatenate(feats)),
        voxel_size,
        torch.from_numpy(np.concatenate(batch)),
    )
    return st


def encode_supports(
    encoder: FruitEncoder, supports: Sequence[Support], radius: float, voxel_size: float, chunk: int
) -> torch.Tensor:
    """Descriptors (len(supports), z), encoding ``chunk`` fruit at a time to bound memory."""
    if not supports:
        return torch.zeros(0, encoder.descriptor_dim)
    parts = [
        encoder(supports_to_sparse(supports[i : i + chunk], radius, voxel_size))
        for i in range(0, len(supports), chunk)
    ]
    return torch.cat(parts)
