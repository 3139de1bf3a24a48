"""Operations across tensors or across each batch item's voxels."""

from __future__ import annotations

import torch

from fruitpipe.sparse.tensor import SparseTensor


def cat(*tensors: SparseTensor) -> SparseTensor:
    """Features of tensors on the same coordinates, concatenated channel-wise (skip connections)."""
    first = tensors[0]
    for other in tensors[1:]:
        same = other.coords is first.coords or (
            other.stride == first.stride and torch.equal(other.coords, first.coords)
        )
        if not same:
            raise ValueError("sparse cat: tensors must share their coordinates")
    return first.replace(torch.cat([t.feats for t in tensors], dim=1))


def global_avg_pool(x: SparseTensor) -> torch.Tensor:
    """(batch_size, C) mean of each batch item's voxel features (zero for an empty item)."""
    batch = x.coords[:, 0]
    n = x.batch_size
    total = x.feats.new_zeros((n, x.feats.shape[1])).index_add_(0, batch, x.feats)
    counts = torch.bincount(batch, minlength=n).clamp_(min=1).to(x.feats.dtype)
    return total / counts[:, None]


def global_max_pool(x: SparseTensor) -> torch.Tensor:
    """(batch_size, C) channel-wise maximum over each batch item's voxels."""
    batch = x.coords[:, 0]
    index = batch[:, None].expand_as(x.feats)
    out = x.feats.new_zeros((x.batch_size, x.feats.shape[1]))
    return out.scatter_reduce(0, index, x.feats, reduce="amax", include_self=False)
