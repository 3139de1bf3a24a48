"""Kernel maps: for every output voxel and kernel offset, the input voxel it reads (if any).

Built once per coordinate set and kernel shape by searching sorted 64-bit keys, then kept
in the coordinate cache so that every layer at the same stride reuses them. A map is a
table (outputs x offsets) of input rows, with `n_in` standing for "no neighbour": an
all-zero row appended to the input. Each input occurs at most once per offset column.
"""

from __future__ import annotations

import itertools

import torch

from fruitpipe.sparse.keys import KeyCodec, lookup, make_codec
from fruitpipe.sparse.parallel import run_tasks


class KernelMap:
    """Neighbour table (n_out, volume) of input rows; `n_in` marks a missing neighbour.

    `symmetric` (submanifold) maps hold offset -o in the mirrored column of +o, so the
    transposed map is the same table read with the columns reversed.
    """

    def __init__(self, table: torch.Tensor, n_in: int, symmetric: bool = False) -> None:
        self.table = table
        self.n_in = n_in
        self.symmetric = symmetric
        self._transposed: KernelMap | None = None
        self._single: torch.Tensor | bool | None = None

    @property
    def n_out(self) -> int:
        return self.table.shape[0]

    @property
    def volume(self) -> int:
        return self.table.shape[1]

    @property
    def n_pairs(self) -> int:
        """Number of (input, output, offset) triples."""
        return int((self.table < self.n_in).sum())

    def single_index(self) -> torch.Tensor | None:
        """When every output has at most one neighbour (a stride-2 kernel-2 map read from the
        fine side): each output's row `input * volume + offset` of the (inputs x offsets)
        products, `n_in * volume` for none. Otherwise None. Computed once."""
        if self._single is None:
            valid = self.table < self.n_in
            counts = valid.sum(1)
            if counts.numel() and int(counts.max()) > 1:
                self._single = False
            else:
                k = valid.to(torch.uint8).argmax(1)
                source = self.table.gather(1, k[:, None]).squeeze(1)
                self._single = torch.where(counts > 0, source * self.volume + k, self.n_in * self.volume)
        return self._single if isinstance(self._single, torch.Tensor) else None

    def transposed(self) -> KernelMap:
        """Map from this map's outputs back to its inputs, same offset columns (built once)."""
        if self._transposed is None:
            n_out, volume = self.table.shape
            dev = self.table.device
            # Offset-major while filling (each offset a contiguous row), one spare column
            # absorbing the writes of missing neighbours.
            by_offset = torch.full((volume, self.n_in + 1), n_out, dtype=torch.long, device=dev)
            rows = torch.arange(n_out, device=dev)
            columns = self.table.t().contiguous()

            def fill(k: int) -> None:
                by_offset[k].index_put_((columns[k],), rows)

            run_tasks(fill, range(volume), dev)
            self._transposed = KernelMap(by_offset[:, : self.n_in].t().contiguous(), n_out, self.symmetric)
            self._transposed._transposed = self
        return self._transposed


def kernel_offsets(kernel_size: int, dilation: int, step: int, first: int) -> list[tuple[int, int, int]]:
    """Offsets (x, y, z) of a cubic kernel, in the order of a dense conv3d weight (x slowest).

    Tap `i` along an axis sits at `(i - first) * dilation * step` finest units.
    """
    axis = [(i - first) * dilation * step for i in range(kernel_size)]
    return list(itertools.product(axis, axis, axis))


def _sorted_table(codec: KeyCodec, coords: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Sorted keys of `coords` and the sorting permutation (None when already sorted)."""
    keys = codec.encode(coords)
    if keys.numel() < 2 or bool((keys[1:] > keys[:-1]).all()):
        return keys, None
    sorted_keys, order = torch.sort(keys)
    return sorted_keys, order


def submanifold_map(coords: torch.Tensor, stride: int, kernel_size: int, dilation: int) -> KernelMap:
    """Map of a submanifold convolution: outputs on the input sites.

    Keys are searched for half the offsets only: offset -o is +o read backwards.
    """
    if kernel_size % 2 != 1:
        raise ValueError(f"submanifold convolution needs an odd kernel size, got {kernel_size}")
    centre = kernel_size // 2
    offsets = kernel_offsets(kernel_size, dilation, stride, centre)
    volume, mid, n = len(offsets), len(offsets) // 2, coords.shape[0]
    codec = make_codec(coords, stride, margin=centre * dilation * stride)
    sorted_keys, order = _sorted_table(codec, coords)
    # Filled offset-major in sorted order; a spare column absorbs the writes of misses.
    by_offset = torch.full((volume, n + 1), n, dtype=torch.long, device=coords.device)
    rows = torch.arange(n, device=coords.device)
    by_offset[mid, :n] = rows

    def search(k: int) -> None:
        pos, found = lookup(sorted_keys, sorted_keys + codec.shift(offsets[k]))
        column = torch.where(found, pos, n)
        by_offset[k, :n] = column
        by_offset[volume - 1 - k].index_put_((column,), rows)

    run_tasks(search, range(mid), coords.device)
    table = by_offset[:, :n].t()
    if order is not None:
        ext = torch.cat([order, torch.tensor([n], device=coords.device)])
        unsorted = torch.empty((n, volume), dtype=torch.long, device=coords.device)
        unsorted[order] = ext[table]
        table = unsorted
    return KernelMap(table.contiguous(), n, symmetric=True)


def coarsen(coords: torch.Tensor, stride: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Coordinates at stride `2 * stride` (each voxel's floor), and each input's coarse row."""
    step = 2 * stride
    coarse = coords.clone()
    coarse[:, 1:] = torch.div(coords[:, 1:], step, rounding_mode="floor") * step
    codec = make_codec(coarse, step)
    keys, inverse = torch.unique(codec.encode(coarse), sorted=True, return_inverse=True)
    return codec.decode(keys), inverse


def downsample_map(
    fine: torch.Tensor,
    stride: int,
    kernel_size: int,
    coarse: torch.Tensor,
    inverse: torch.Tensor | None = None,
) -> KernelMap:
    """Map of a stride-2 convolution from `fine` (at `stride`) onto `coarse` (at 2 * stride).

    Kernel 2 reads the 8 fine voxels of each coarse voxel; kernel 3 is centred on the coarse
    voxel's corner, like a dense conv3d with padding 1. `inverse` (each fine voxel's coarse
    row, from `coarsen`) lets kernel 2 skip the search.
    """
    if kernel_size not in (2, 3):
        raise ValueError(f"strided convolution supports kernel size 2 or 3, got {kernel_size}")
    n_fine, n_coarse = fine.shape[0], coarse.shape[0]
    dev = fine.device
    if kernel_size == 2 and inverse is not None:
        local = torch.div(fine[:, 1:] - coarse[inverse, 1:], stride, rounding_mode="floor")
        k = local[:, 0] * 4 + local[:, 1] * 2 + local[:, 2]
        table = torch.full((n_coarse, 8), n_fine, dtype=torch.long, device=dev)
        table[inverse, k] = torch.arange(n_fine, device=dev)
        return KernelMap(table, n_fine)
    offsets = kernel_offsets(kernel_size, 1, stride, 0 if kernel_size == 2 else 1)
    codec = make_codec(torch.cat([fine, coarse]), stride, margin=stride)
    fine_keys, order = _sorted_table(codec, fine)
    query = codec.encode(coarse)
    by_offset = torch.empty((len(offsets), n_coarse), dtype=torch.long, device=dev)

    def search(k: int) -> None:
        pos, found = lookup(fine_keys, query + codec.shift(offsets[k]))
        by_offset[k] = torch.where(found, pos if order is None else order[pos], n_fine)

    run_tasks(search, range(len(offsets)), dev)
    return KernelMap(by_offset.t().contiguous(), n_fine)
