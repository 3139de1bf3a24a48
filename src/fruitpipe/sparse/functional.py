"""Sparse convolution over a neighbour table, as an implicit GEMM in cache-sized chunks.

For a chunk of output rows, the input rows of all their kernel offsets are gathered into one
(rows, volume x Cin) matrix and multiplied by the (volume x Cin, Cout) weight in a single
matrix product. The chunk stays in the core's L2 cache, so each output is written once and
nothing is scattered: faster on CPU than a gather / product / scatter-add per offset, even
though missing neighbours (zero rows) are multiplied too.

The chunks are small, so on CPU blocks of them go to a private pool of single-threaded
workers (see `parallel`). A custom autograd function recomputes the gathers
in backward instead of storing them; for a submanifold map one gather of the output
gradient serves both the input and the weight gradient (see `_submanifold_backward`).
"""

from __future__ import annotations

from collections.abc import Iterator

import torch

from fruitpipe.sparse.kernel_map import KernelMap
from fruitpipe.sparse.parallel import run_row_blocks

_CHUNK_BYTES = 1 << 20  # gathered rows per chunk: half a core's L2 cache
_GPU_CHUNK_BYTES = 1 << 28


def _chunk_rows(width: int, x: torch.Tensor) -> int:
    budget = _CHUNK_BYTES if x.device.type == "cpu" else _GPU_CHUNK_BYTES
    return max(64, budget // max(1, width * x.element_size()))


def _padded(x: torch.Tensor) -> torch.Tensor:
    """`x` with a zero row appended: the row a missing neighbour reads."""
    return torch.cat([x, x.new_zeros((1, x.shape[1]))])


def _gathered_chunks(
    source: torch.Tensor, table: torch.Tensor, block: tuple[int, int], step: int
) -> Iterator[tuple[int, int, torch.Tensor]]:
    """``(start, stop, rows)`` per chunk of a row block: ``rows[i]`` is the (volume * C) row of
    ``source``'s rows at ``table[start + i]``, gathered into one buffer reused by every chunk."""
    first, last = block
    volume, width = table.shape[1], source.shape[1]
    buffer = source.new_empty((min(step, last - first) * volume, width))
    for start in range(first, last, step):
        stop = min(last, start + step)
        rows = stop - start
        gathered = torch.index_select(source, 0, table[start:stop].reshape(-1), out=buffer[: rows * volume])
        yield start, stop, gathered.view(rows, volume * width)


def _implicit_gemm(x: torch.Tensor, table: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """out[i] = sum_k x[table[i, k]] @ w[k], with `weight` flattened to (volume * Cin, Cout)."""
    n_out, volume = table.shape
    c_in = x.shape[1]
    out = x.new_empty((n_out, weight.shape[1]))
    source = _padded(x)
    step = _chunk_rows(volume * c_in, x)

    def work(block: tuple[int, int]) -> None:
        for start, stop, gathered in _gathered_chunks(source, table, block, step):
            torch.mm(gathered, weight, out=out[start:stop])

    run_row_blocks(n_out, step, x.device, work)
    return out


def _weight_gradient(x: torch.Tensor, table: torch.Tensor, grad_out: torch.Tensor) -> torch.Tensor:
    """sum_i x[table[i, k]]^T grad_out[i], flattened to (volume * Cin, Cout).

    Accumulated transposed, as grad_out^T @ gathered: a wide, short product that MKL runs
    several times faster than its transpose.
    """
    n_out, volume = table.shape
    c_in = x.shape[1]
    source = _padded(x)
    step = _chunk_rows(volume * c_in, x)

    def work(block: tuple[int, int]) -> torch.Tensor:
        grad_t = x.new_zeros((grad_out.shape[1], volume * c_in))
        for start, stop, gathered in _gathered_chunks(source, table, block, step):
            grad_t.addmm_(grad_out[start:stop].t(), gathered)
        return grad_t

    partial = run_row_blocks(n_out, step, x.device, work)
    total = partial[0] if len(partial) == 1 else torch.stack(partial).sum(0)
    return total.t()


def _convolve(x: torch.Tensor, kmap: KernelMap, weight: torch.Tensor) -> torch.Tensor:
    """out[i] = sum_k x[table[i, k]] @ weight[k] for weight (K, Cin, Cout).

    Maps with at most one neighbour per output take every product once per input (one
    matrix product) and pick each output's row: no chunks, no zero rows multiplied.
    """
    volume, c_in, c_out = weight.shape
    single = kmap.single_index()
    if single is None:
        return _implicit_gemm(x, kmap.table, weight.reshape(volume * c_in, c_out))
    # The products go straight into a buffer with the zero row already appended.
    products = x.new_empty((kmap.n_in * volume + 1, c_out))
    products[-1].zero_()
    flat = weight.permute(1, 0, 2).reshape(c_in, volume * c_out)
    torch.mm(x, flat, out=products[:-1].view(kmap.n_in, volume * c_out))
    return products.index_select(0, single)


def _submanifold_backward(
    x: torch.Tensor, table: torch.Tensor, grad_out: torch.Tensor, weight: torch.Tensor, need_feats: bool
) -> tuple[torch.Tensor | None, torch.Tensor]:
    """Input and weight gradients of a symmetric map from one gather of `grad_out` per chunk.

    With `table[i, k] = j` exactly when `table[j, K-1-k] = i`, the gradient rows
    `grad_out[table[j, :]]` that give grad_in[j] (against the flipped weight) also give the
    weight gradient: dW[K-1-k] = sum_j x[j]^T grad_out[table[j, k]]. So the input features
    are never gathered, where `_weight_gradient` gathers them a second time.
    """
    n, volume = table.shape
    c_in, c_out = x.shape[1], grad_out.shape[1]
    source = _padded(grad_out)
    flipped = weight.flip(0).transpose(1, 2).reshape(volume * c_out, c_in)
    grad_feats = x.new_empty((n, c_in)) if need_feats else None
    step = _chunk_rows(volume * c_out, x)

    def work(block: tuple[int, int]) -> torch.Tensor:
        grad_t = x.new_zeros((c_in, volume * c_out))
        for start, stop, gathered in _gathered_chunks(source, table, block, step):
            if grad_feats is not None:
                torch.mm(gathered, flipped, out=grad_feats[start:stop])
            grad_t.addmm_(x[start:stop].t(), gathered)
        return grad_t

    partial = run_row_blocks(n, step, x.device, work)
    total = partial[0] if len(partial) == 1 else torch.stack(partial).sum(0)
    return grad_feats, total.view(c_in, volume, c_out).flip(1).transpose(0, 1).contiguous()


def _weight_grad(x: torch.Tensor, kmap: KernelMap, grad_out: torch.Tensor, shape: torch.Size) -> torch.Tensor:
    """d loss / d weight, (K, Cin, Cout)."""
    volume, c_in, c_out = shape
    single = kmap.single_index()
    if single is None:
        return _weight_gradient(x, kmap.table, grad_out).reshape(volume, c_in, c_out)
    spread = grad_out.new_zeros((kmap.n_in * volume + 1, c_out)).index_add_(0, single, grad_out)
    grad = x.t() @ spread[:-1].view(kmap.n_in, volume * c_out)
    return grad.view(c_in, volume, c_out).permute(1, 0, 2).contiguous()


class _SparseConv(torch.autograd.Function):
    @staticmethod
    def forward(ctx, feats: torch.Tensor, weight: torch.Tensor, kmap: KernelMap) -> torch.Tensor:
        feats = feats.contiguous()
        ctx.kmap = kmap
        ctx.save_for_backward(feats, weight)
        return _convolve(feats, kmap, weight)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_out: torch.Tensor):
        feats, weight = ctx.saved_tensors
        kmap: KernelMap = ctx.kmap
        grad_out = grad_out.contiguous()
        grad_feats = grad_weight = None
        if kmap.symmetric and ctx.needs_input_grad[1] and kmap.single_index() is None:
            grad_feats, grad_weight = _submanifold_backward(
                feats, kmap.table, grad_out, weight, ctx.needs_input_grad[0]
            )
            return grad_feats, grad_weight, None
        if ctx.needs_input_grad[0]:
            if kmap.symmetric:  # offset -o is the mirrored column: same table, flipped weight
                grad_feats = _convolve(grad_out, kmap, weight.flip(0).transpose(1, 2))
            else:
                grad_feats = _convolve(grad_out, kmap.transposed(), weight.transpose(1, 2))
        if ctx.needs_input_grad[1]:
            grad_weight = _weight_grad(feats, kmap, grad_out, weight.shape)
        return grad_feats, grad_weight, None


def sparse_conv(feats: torch.Tensor, weight: torch.Tensor, kmap: KernelMap) -> torch.Tensor:
    """Features on the map's outputs: sum over neighbours of `feats[in] @ weight[offset]`."""
    return _SparseConv.apply(feats, weight, kmap)
