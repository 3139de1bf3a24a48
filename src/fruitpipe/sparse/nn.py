"""Layers on SparseTensor: sparse convolutions, and feature-wise layers that keep coordinates."""

from __future__ import annotations

import math

import torch
from torch import nn

from fruitpipe.sparse.functional import sparse_conv
from fruitpipe.sparse.kernel_map import KernelMap, downsample_map
from fruitpipe.sparse.tensor import SparseTensor


class _Conv(nn.Module):
    """Weight (kernel volume, Cin, Cout), Kaiming-uniform for ReLU, optional bias."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, bias: bool) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.kernel_size = kernel_size
        volume = kernel_size**3
        self.weight = nn.Parameter(torch.empty(volume, in_channels, out_channels))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Kaiming-uniform with fan-in = Cin x kernel volume and the ReLU gain."""
        fan_in = self.in_channels * self.weight.shape[0]
        bound = math.sqrt(6.0 / fan_in)
        with torch.no_grad():
            self.weight.uniform_(-bound, bound)
            if self.bias is not None:
                self.bias.zero_()

    def _run(self, feats: torch.Tensor, kmap: KernelMap) -> torch.Tensor:
        out = sparse_conv(feats, self.weight, kmap)
        return out if self.bias is None else out + self.bias

    def extra_repr(self) -> str:
        return (
            f"{self.in_channels}, {self.out_channels}, kernel_size={self.kernel_size}, "
            f"bias={self.bias is not None}"
        )


class SubMConv3d(_Conv):
    """Submanifold convolution: outputs on exactly the input sites (any odd kernel, dilation)."""

    def __init__(
        self, in_channels: int, out_channels: int, kernel_size: int = 3, dilation: int = 1, bias: bool = False
    ) -> None:
        if kernel_size % 2 != 1:
            raise ValueError(f"SubMConv3d needs an odd kernel size, got {kernel_size}")
        super().__init__(in_channels, out_channels, kernel_size, bias)
        self.dilation = dilation

    def forward(self, x: SparseTensor) -> SparseTensor:
        kmap = x.cache.submanifold(x.stride, self.kernel_size, self.dilation)
        return x.replace(self._run(x.feats, kmap))


class SparseConv3d(_Conv):
    """Stride-2 convolution onto the coarser set (each voxel's floor at twice the stride)."""

    def __init__(
        self, in_channels: int, out_channels: int, kernel_size: int = 2, stride: int = 2, bias: bool = False
    ) -> None:
        if stride != 2 or kernel_size not in (2, 3):
            raise ValueError(f"SparseConv3d supports kernel 2 or 3 with stride 2, got {kernel_size}/{stride}")
        super().__init__(in_channels, out_channels, kernel_size, bias)

    def forward(self, x: SparseTensor) -> SparseTensor:
        kmap = x.cache.downsample(x.stride, self.kernel_size)
        coarse = x.cache.coords[2 * x.stride]
        return SparseTensor(coarse, self._run(x.feats, kmap), 2 * x.stride, x.cache)


class SparseConvTranspose3d(_Conv):
    """Transposed stride-2 convolution back onto a finer set (`target`, e.g. a U-Net skip)."""

    def __init__(
        self, in_channels: int, out_channels: int, kernel_size: int = 2, stride: int = 2, bias: bool = False
    ) -> None:
        if stride != 2 or kernel_size not in (2, 3):
            raise ValueError(
                f"SparseConvTranspose3d supports kernel 2 or 3 with stride 2, got {kernel_size}/{stride}"
            )
        super().__init__(in_channels, out_channels, kernel_size, bias)

    def forward(self, x: SparseTensor, target: SparseTensor) -> SparseTensor:
        if x.stride != 2 * target.stride:
            raise ValueError(
                f"transposed convolution from stride {x.stride} to {target.stride}: "
                "the target must have half the input's stride"
            )
        cache = target.cache
        if x.cache is cache and cache.coords.get(x.stride) is x.coords:
            kmap = cache.downsample(target.stride, self.kernel_size)
        else:
            kmap = downsample_map(target.coords, target.stride, self.kernel_size, x.coords)
        return target.replace(self._run(x.feats, kmap.transposed()))


class Linear(nn.Module):
    """Per-voxel linear layer (a 1x1x1 convolution)."""

    def __init__(self, in_channels: int, out_channels: int, bias: bool = True) -> None:
        super().__init__()
        self.linear = nn.Linear(in_channels, out_channels, bias=bias)

    def forward(self, x: SparseTensor) -> SparseTensor:
        return x.replace(self.linear(x.feats))


class _FeatureWise(nn.Module):
    """Wraps a layer that acts on the (N, C) feature matrix alone."""

    def __init__(self, layer: nn.Module) -> None:
        super().__init__()
        self.layer = layer

    def forward(self, x: SparseTensor) -> SparseTensor:
        return x.replace(self.layer(x.feats))


class BatchNorm(_FeatureWise):
    """Batch normalisation over all voxels of the batch."""

    def __init__(self, channels: int, momentum: float = 0.1, eps: float = 1e-5) -> None:
        super().__init__(nn.BatchNorm1d(channels, momentum=momentum, eps=eps))


class ReLU(_FeatureWise):
    def __init__(self) -> None:
        super().__init__(nn.ReLU())


class LeakyReLU(_FeatureWise):
    def __init__(self, negative_slope: float = 0.01) -> None:
        super().__init__(nn.LeakyReLU(negative_slope))


class Dropout(_FeatureWise):
    def __init__(self, p: float = 0.5) -> None:
        super().__init__(nn.Dropout(p))


class ResidualBlock(nn.Module):
    """Two submanifold conv + BN layers with a skip path (1x1 projection when Cin != Cout)."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3) -> None:
        super().__init__()
        self.conv1 = SubMConv3d(in_channels, out_channels, kernel_size)
        self.bn1 = BatchNorm(out_channels)
        self.conv2 = SubMConv3d(out_channels, out_channels, kernel_size)
        self.bn2 = BatchNorm(out_channels)
        self.relu = ReLU()
        if in_channels != out_channels:
            self.shortcut: nn.Module = nn.Sequential(
                Linear(in_channels, out_channels, bias=False), BatchNorm(out_channels)
            )
        else:
            self.shortcut = nn.Identity()

    def forward(self, x: SparseTensor) -> SparseTensor:
        y = self.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return y.replace(torch.relu(y.feats + self.shortcut(x).feats))
