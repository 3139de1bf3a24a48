"""Sparse 3-D convolution in plain PyTorch (CPU and CUDA): tensors, layers, voxelization."""

from fruitpipe.sparse import nn
from fruitpipe.sparse.ops import cat, global_avg_pool, global_max_pool
from fruitpipe.sparse.tensor import CoordinateCache, SparseTensor
from fruitpipe.sparse.voxelize import devoxelize, voxelize

__all__ = [
    "CoordinateCache",
    "SparseTensor",
    "cat",
    "devoxelize",
    "global_avg_pool",
    "global_max_pool",
    "nn",
    "voxelize",
]
