"""64-bit voxel keys: sorting and searching them replaces any dense grid.

A key packs (batch, x, y, z) of a coordinate set at one stride into a single int64, relative
to the set's bounding box widened by a margin. Inside the widened box the packing is linear,
so shifting a coordinate by a kernel offset shifts its key by a constant: the neighbours of
a sorted set are found by searching a shifted copy of its sorted keys.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

_KEY_LIMIT = 2**63 - 1


@dataclass(frozen=True)
class KeyCodec:
    """Packing of coordinates at `stride` inside a box `low .. low + extent * stride`."""

    low: tuple[int, int, int]
    extent: tuple[int, int, int]
    stride: int
    n_batch: int

    @property
    def axis_step(self) -> tuple[int, int, int]:
        """Key increment for a one-stride step along x, y and z."""
        return (self.extent[1] * self.extent[2], self.extent[2], 1)

    def shift(self, offset: tuple[int, int, int]) -> int:
        """Key increment of a coordinate offset (in finest-grid units, multiples of stride)."""
        step = self.axis_step
        return sum(o // self.stride * s for o, s in zip(offset, step))

    def encode(self, coords: torch.Tensor) -> torch.Tensor:
        """Keys of (N, 4) coordinates that lie inside the box."""
        s = self.stride
        dev = coords.device
        low = torch.tensor(self.low, dtype=torch.long, device=dev)
        rel = torch.div(coords[:, 1:] - low, s, rounding_mode="floor")
        ex, ey, ez = self.extent
        return ((coords[:, 0] * ex + rel[:, 0]) * ey + rel[:, 1]) * ez + rel[:, 2]

    def decode(self, keys: torch.Tensor) -> torch.Tensor:
        """Inverse of `encode`: (N, 4) coordinates."""
        ex, ey, ez = self.extent
        z = keys % ez
        rest = keys // ez
        y = rest % ey
        rest = rest // ey
        x = rest % ex
        b = rest // ex
        s = self.stride
        lx, ly, lz = self.low
        return torch.stack((b, x * s + lx, y * s + ly, z * s + lz), dim=1)


def make_codec(coords: torch.Tensor, stride: int, margin: int = 0) -> KeyCodec:
    """Codec for `coords` (multiples of `stride`) with `margin` finest units of slack per side.

    Raises ValueError when the box is too large to pack into 63 bits.
    """
    if coords.shape[0] == 0:
        return KeyCodec((0, 0, 0), (1, 1, 1), stride, 1)
    lo = coords[:, 1:].amin(0).tolist()
    hi = coords[:, 1:].amax(0).tolist()
    n_batch = int(coords[:, 0].max()) + 1
    if int(coords[:, 0].min()) < 0:
        raise ValueError("sparse coordinates: batch indices must be >= 0")
    pad = -(-margin // stride) * stride
    low = tuple(int(v) // stride * stride - pad for v in lo)
    extent = tuple((int(h) - start + pad) // stride + 1 for h, start in zip(hi, low))
    total = n_batch * extent[0] * extent[1] * extent[2]
    if total >= _KEY_LIMIT:
        raise ValueError(
            f"sparse coordinates: bounding box {extent} x {n_batch} batches does not fit 63-bit keys"
        )
    return KeyCodec(low, extent, stride, n_batch)  # type: ignore[arg-type]


def lookup(sorted_keys: torch.Tensor, query: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Positions of `query` keys in `sorted_keys`, and which were found."""
    if sorted_keys.numel() == 0:
        zero = torch.zeros_like(query)
        return zero, torch.zeros(query.shape, dtype=torch.bool, device=query.device)
    if sorted_keys.device.type == "cpu":
        # NumPy's binary search starts each key where the previous one ended, so sorted queries
        # (a shifted copy of the keys) are found about 1.6x faster than by torch.searchsorted.
        pos = torch.from_numpy(np.searchsorted(sorted_keys.numpy(), query.numpy()))
    else:
        pos = torch.searchsorted(sorted_keys, query)
    pos.clamp_(max=sorted_keys.numel() - 1)
    found = sorted_keys[pos] == query
    return pos, found
