"""SparseTensor: voxel coordinates, their features, and a cache of kernel maps.

Coordinates are (batch, x, y, z) in units of the finest voxel grid; at stride s, x, y, z are
multiples of s. Tensors derived from one another (by convolutions, `replace`, ...) share one
`CoordinateCache`, which holds one coordinate set per stride and the kernel maps between
them, so a network builds each map once per forward pass.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from fruitpipe.sparse.kernel_map import KernelMap, coarsen, downsample_map, submanifold_map


class CoordinateCache:
    """Coordinate sets per stride and the kernel maps built on them."""

    def __init__(self) -> None:
        self.coords: dict[int, torch.Tensor] = {}
        self._inverse: dict[int, torch.Tensor] = {}
        self._maps: dict[tuple, KernelMap] = {}

    def _memo(self, key: tuple, build: Callable[[], KernelMap]) -> KernelMap:
        kmap = self._maps.get(key)
        if kmap is None:
            kmap = self._maps[key] = build()
        return kmap

    def submanifold(self, stride: int, kernel_size: int, dilation: int) -> KernelMap:
        """Map of a submanifold convolution on the set at `stride`."""
        return self._memo(
            ("subm", stride, kernel_size, dilation),
            lambda: submanifold_map(self.coords[stride], stride, kernel_size, dilation),
        )

    def coarser(self, stride: int) -> torch.Tensor:
        """The set at `2 * stride` covering the set at `stride` (built on first use)."""
        coarse = self.coords.get(2 * stride)
        if coarse is None:
            coarse, inverse = coarsen(self.coords[stride], stride)
            self.coords[2 * stride] = coarse
            self._inverse[stride] = inverse
        return coarse

    def downsample(self, stride: int, kernel_size: int) -> KernelMap:
        """Map of a stride-2 convolution from the set at `stride` to the set at `2 * stride`."""
        coarse = self.coarser(stride)
        return self._memo(
            ("down", stride, kernel_size),
            lambda: downsample_map(
                self.coords[stride], stride, kernel_size, coarse, self._inverse.get(stride)
            ),
        )


class SparseTensor:
    """Features (N, C) on voxel coordinates (N, 4) = (batch, x, y, z) at a tensor stride."""

    def __init__(
        self, coords: torch.Tensor, feats: torch.Tensor, stride: int = 1, cache: CoordinateCache | None = None
    ) -> None:
        if coords.dim() != 2 or coords.shape[1] != 4:
            raise ValueError(f"sparse coordinates must have shape (N, 4), got {tuple(coords.shape)}")
        if feats.dim() != 2 or feats.shape[0] != coords.shape[0]:
            raise ValueError(
                f"sparse features must have shape (N, C) with N = {coords.shape[0]}, got {tuple(feats.shape)}"
            )
        if coords.dtype != torch.long:
            coords = coords.long()
        if cache is None or cache.coords.get(stride) is not coords:
            cache = CoordinateCache()
            cache.coords[stride] = coords
        self.coords = coords
        self.feats = feats
        self.stride = int(stride)
        self.cache = cache
        self._batch_size: int | None = None

    def replace(self, feats: torch.Tensor) -> SparseTensor:
        """Same coordinates, stride and cache; new features."""
        out = SparseTensor(self.coords, feats, self.stride, self.cache)
        out._batch_size = self._batch_size
        return out

    @property
    def batch_size(self) -> int:
        """Number of batch items (largest batch index + 1)."""
        if self._batch_size is None:
            self._batch_size = int(self.coords[:, 0].max()) + 1 if self.coords.shape[0] else 0
        return self._batch_size

    @property
    def device(self) -> torch.device:
        return self.feats.device

    def to(self, device: torch.device | str) -> SparseTensor:
        """Copy onto `device`; kernel maps are rebuilt there on first use."""
        return SparseTensor(self.coords.to(device), self.feats.to(device), self.stride)

    def __len__(self) -> int:
        return self.coords.shape[0]

    def __repr__(self) -> str:
        return (
            f"SparseTensor(n={len(self)}, channels={self.feats.shape[1]}, stride={self.stride}, "
            f"batch_size={self.batch_size})"
        )
