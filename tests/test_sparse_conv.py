"""Sparse convolutions against dense conv3d / conv_transpose3d on small grids (the oracle)."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from fruitpipe.sparse import SparseTensor
from fruitpipe.sparse import nn as spnn

DEVICES = [
    "cpu",
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")),
]


def random_sites(
    n_batch: int, size: int, density: float, stride: int, seed: int, device: str
) -> torch.Tensor:
    """Distinct (batch, x, y, z) sites at `stride`, shifted to include negative coordinates."""
    g = torch.Generator().manual_seed(seed)
    occupied = torch.rand(n_batch, size, size, size, generator=g) < density
    coords = torch.nonzero(occupied)
    coords[:, 1:] = (coords[:, 1:] - size // 2) * stride
    return coords[torch.randperm(coords.shape[0], generator=g)].to(device)


def to_dense(
    coords: torch.Tensor,
    feats: torch.Tensor,
    low: torch.Tensor,
    step: int,
    shape: tuple[int, int, int],
    n_batch: int,
) -> torch.Tensor:
    grid = feats.new_zeros((n_batch, feats.shape[1], *shape))
    idx = (coords[:, 1:] - low) // step
    grid[coords[:, 0], :, idx[:, 0], idx[:, 1], idx[:, 2]] = feats
    return grid


def at_sites(grid: torch.Tensor, coords: torch.Tensor, low: torch.Tensor, step: int) -> torch.Tensor:
    idx = (coords[:, 1:] - low) // step
    return grid[coords[:, 0], :, idx[:, 0], idx[:, 1], idx[:, 2]]


def assert_close(actual: torch.Tensor, expected: torch.Tensor) -> None:
    """Agreement to 1e-5 relative to the largest expected magnitude (float32 sums of many terms)."""
    scale = max(1.0, float(expected.detach().abs().max())) if expected.numel() else 1.0
    torch.testing.assert_close(actual, expected, atol=1e-5 * scale, rtol=1e-5)


def dense_layout(weight: torch.Tensor, layer, transposed: bool = False) -> torch.Tensor:
    """Our (K, Cin, Cout) weight as conv3d's (Cout, Cin, k, k, k) or conv_transpose3d's layout."""
    k = layer.kernel_size
    w = weight.view(k, k, k, layer.in_channels, layer.out_channels)
    return w.permute(3, 4, 0, 1, 2) if transposed else w.permute(4, 3, 0, 1, 2)


def dense_weight(layer, transposed: bool = False) -> torch.Tensor:
    return dense_layout(layer.weight.detach(), layer, transposed).clone().requires_grad_()


def check_grads(
    out_sparse, out_dense_at_sites, feats, dense_in, layer, weight_dense, in_sites, transposed=False
):
    """Same loss through both paths: gradients of input features and weights must agree."""
    g = torch.Generator().manual_seed(7)
    probe = torch.randn(out_sparse.shape, generator=g, dtype=out_sparse.dtype).to(out_sparse.device)
    (out_sparse * probe).sum().backward()
    (out_dense_at_sites * probe).sum().backward()
    assert_close(feats.grad, in_sites(dense_in.grad))
    assert_close(dense_layout(layer.weight.grad, layer, transposed), weight_dense.grad)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize(
    "kernel_size,dilation,stride,c_in,c_out,dtype",
    [
        (3, 1, 1, 3, 5, torch.float64),
        (3, 1, 1, 16, 16, torch.float32),
        (5, 1, 1, 2, 4, torch.float64),
        (3, 2, 1, 4, 3, torch.float64),
        (1, 1, 1, 4, 6, torch.float64),
        (3, 1, 2, 3, 2, torch.float64),
        (5, 2, 2, 2, 3, torch.float32),
    ],
)
def test_submanifold_matches_dense(device, kernel_size, dilation, stride, c_in, c_out, dtype):
    n_batch, size = 2, 9
    coords = random_sites(n_batch, size, 0.3, stride, seed=kernel_size * 10 + dilation, device=device)
    torch.manual_seed(0)
    layer = spnn.SubMConv3d(c_in, c_out, kernel_size, dilation=dilation).to(device, dtype)
    feats = torch.randn(coords.shape[0], c_in, dtype=dtype, device=device, requires_grad=True)
    out = layer(SparseTensor(coords, feats, stride=stride))
    assert torch.equal(out.coords, coords) and out.stride == stride

    low = torch.full((3,), -(size // 2) * stride, device=device)
    dense_in = to_dense(coords, feats.detach(), low, stride, (size,) * 3, n_batch).requires_grad_()
    weight_dense = dense_weight(layer)
    dense_out = F.conv3d(dense_in, weight_dense, padding=(kernel_size // 2) * dilation, dilation=dilation)
    expected = at_sites(dense_out, coords, low, stride)
    assert_close(out.feats, expected)
    check_grads(
        out.feats, expected, feats, dense_in, layer, weight_dense, lambda g: at_sites(g, coords, low, stride)
    )


def coarse_geometry(coords: torch.Tensor, stride: int):
    """Origin aligned to the coarse grid, and dense sizes for the fine and coarse grids."""
    low = torch.div(coords[:, 1:].amin(0), 2 * stride, rounding_mode="floor") * 2 * stride
    span = int(((coords[:, 1:] - low) // stride).max()) + 1
    fine_size = span + span % 2
    return low, fine_size, fine_size // 2


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize(
    "kernel_size,stride,c_in,c_out,dtype",
    [
        (2, 1, 3, 5, torch.float64),
        (3, 1, 4, 2, torch.float64),
        (2, 2, 2, 3, torch.float64),
        (3, 2, 16, 8, torch.float32),
    ],
)
def test_strided_matches_dense(device, kernel_size, stride, c_in, c_out, dtype):
    n_batch = 2
    coords = random_sites(n_batch, 9, 0.25, stride, seed=kernel_size + 3 * stride, device=device)
    torch.manual_seed(1)
    layer = spnn.SparseConv3d(c_in, c_out, kernel_size, stride=2).to(device, dtype)
    feats = torch.randn(coords.shape[0], c_in, dtype=dtype, device=device, requires_grad=True)
    out = layer(SparseTensor(coords, feats, stride=stride))
    assert out.stride == 2 * stride

    expected_coords = coords.clone()
    expected_coords[:, 1:] = torch.div(coords[:, 1:], 2 * stride, rounding_mode="floor") * 2 * stride
    assert torch.equal(out.coords, torch.unique(expected_coords, dim=0))

    low, fine_size, _ = coarse_geometry(coords, stride)
    dense_in = to_dense(coords, feats.detach(), low, stride, (fine_size,) * 3, n_batch).requires_grad_()
    weight_dense = dense_weight(layer)
    dense_out = F.conv3d(dense_in, weight_dense, stride=2, padding=(kernel_size - 1) // 2)
    expected = at_sites(dense_out, out.coords, low, 2 * stride)
    assert_close(out.feats, expected)
    check_grads(
        out.feats, expected, feats, dense_in, layer, weight_dense, lambda g: at_sites(g, coords, low, stride)
    )


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize(
    "kernel_size,stride,c_in,c_out,dtype,shared",
    [
        (2, 1, 3, 4, torch.float64, True),
        (3, 1, 2, 5, torch.float64, True),
        (3, 1, 2, 5, torch.float64, False),
        (2, 2, 16, 16, torch.float32, False),
        (3, 2, 4, 3, torch.float32, True),
    ],
)
def test_transposed_matches_dense(device, kernel_size, stride, c_in, c_out, dtype, shared):
    n_batch = 2
    fine_coords = random_sites(n_batch, 9, 0.25, stride, seed=11 + kernel_size, device=device)
    fine = SparseTensor(
        fine_coords, torch.zeros(fine_coords.shape[0], 1, dtype=dtype, device=device), stride=stride
    )
    down = spnn.SparseConv3d(1, 1, 2).to(device, dtype)(fine)
    coarse_coords = down.coords if shared else down.coords.clone()
    torch.manual_seed(2)
    layer = spnn.SparseConvTranspose3d(c_in, c_out, kernel_size, stride=2).to(device, dtype)
    feats = torch.randn(coarse_coords.shape[0], c_in, dtype=dtype, device=device, requires_grad=True)
    x = down.replace(feats) if shared else SparseTensor(coarse_coords, feats, 2 * stride)
    out = layer(x, fine)
    assert torch.equal(out.coords, fine_coords) and out.stride == stride

    low, fine_size, coarse_size = coarse_geometry(fine_coords, stride)
    dense_in = to_dense(
        coarse_coords, feats.detach(), low, 2 * stride, (coarse_size,) * 3, n_batch
    ).requires_grad_()
    weight_dense = dense_weight(layer, transposed=True)
    padding = (kernel_size - 1) // 2
    dense_out = F.conv_transpose3d(dense_in, weight_dense, stride=2, padding=padding, output_padding=padding)
    expected = at_sites(dense_out, fine_coords, low, stride)
    assert_close(out.feats, expected)
    check_grads(
        out.feats,
        expected,
        feats,
        dense_in,
        layer,
        weight_dense,
        lambda g: at_sites(g, coarse_coords, low, 2 * stride),
        transposed=True,
    )


@pytest.mark.parametrize("input_grad", [True, False])
def test_submanifold_gradients_over_many_chunks_and_threads(monkeypatch, input_grad):
    """The backward that shares one gather between both gradients, split into 64-row chunks
    over two threads' blocks: the same gradients as dense conv3d."""
    import fruitpipe.sparse.functional as functional

    monkeypatch.setattr(functional, "_CHUNK_BYTES", 4096)
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        n_batch, size = 2, 9
        coords = random_sites(n_batch, size, 0.3, 1, seed=5, device="cpu")
        assert coords.shape[0] > 6 * 64
        torch.manual_seed(1)
        layer = spnn.SubMConv3d(3, 5, 3).double()
        feats = torch.randn(coords.shape[0], 3, dtype=torch.float64, requires_grad=input_grad)
        out = layer(SparseTensor(coords, feats))
        low = torch.full((3,), -(size // 2))
        dense_in = to_dense(coords, feats.detach(), low, 1, (size,) * 3, n_batch).requires_grad_()
        weight_dense = dense_weight(layer)
        expected = at_sites(F.conv3d(dense_in, weight_dense, padding=1), coords, low, 1)
        probe = torch.randn_like(expected)
        (out.feats * probe).sum().backward()
        (expected * probe).sum().backward()
        assert_close(dense_layout(layer.weight.grad, layer), weight_dense.grad)
        if input_grad:
            assert_close(feats.grad, at_sites(dense_in.grad, coords, low, 1))
        else:
            assert feats.grad is None
    finally:
        torch.set_num_threads(threads)


@pytest.fixture
def one_thread():
    """Tiny problems: thread start-up would dominate the many evaluations of gradcheck."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.mark.parametrize("device", DEVICES)
def test_gradcheck_float64(device, one_thread):
    coords = random_sites(1, 4, 0.3, 1, seed=3, device=device)
    feats = torch.randn(coords.shape[0], 1, dtype=torch.float64, device=device, requires_grad=True)
    subm = spnn.SubMConv3d(1, 2, 3, bias=True).to(device, torch.float64)
    down = spnn.SparseConv3d(2, 1, 3).to(device, torch.float64)
    up = spnn.SparseConvTranspose3d(1, 2, 2).to(device, torch.float64)
    x = SparseTensor(coords, feats)

    def net(f, w1, w2, w3):
        subm.weight, down.weight, up.weight = w1, w2, w3
        y = subm(x.replace(f))
        return up(down(y), y).feats

    weights = [torch.nn.Parameter(m.weight.detach().clone()) for m in (subm, down, up)]
    assert torch.autograd.gradcheck(net, (feats, *weights), eps=1e-6, atol=1e-6)
