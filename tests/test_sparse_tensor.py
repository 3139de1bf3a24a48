"""SparseTensor, voxelization, pooling, caching, batching and the layers' bookkeeping."""

from __future__ import annotations

import io

import pytest
import torch

from fruitpipe.sparse import SparseTensor, cat, devoxelize, global_avg_pool, global_max_pool, voxelize
from fruitpipe.sparse import nn as spnn
from fruitpipe.sparse.parallel import run_row_blocks

DEVICES = [
    "cpu",
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")),
]


def brute_force_submanifold(
    coords: torch.Tensor, feats: torch.Tensor, weight: torch.Tensor, kernel_size: int, dilation: int = 1
) -> torch.Tensor:
    """Oracle by a Python dict of sites: out[i] = sum over offsets of feats[neighbour] @ w[k]."""
    index = {tuple(c): i for i, c in enumerate(coords.tolist())}
    half = kernel_size // 2
    taps = [(a, b, c) for a in range(kernel_size) for b in range(kernel_size) for c in range(kernel_size)]
    out = torch.zeros(coords.shape[0], weight.shape[2], dtype=feats.dtype)
    for i, (bt, x, y, z) in enumerate(coords.tolist()):
        for k, (a, b, c) in enumerate(taps):
            j = index.get(
                (bt, x + (a - half) * dilation, y + (b - half) * dilation, z + (c - half) * dilation)
            )
            if j is not None:
                out[i] += feats[j] @ weight[k]
    return out


@pytest.mark.parametrize("device", DEVICES)
def test_voxelize_means_and_inverse_by_hand(device):
    xyz = torch.tensor(
        [[0.1, 0.2, 0.3], [0.4, 0.9, 0.0], [-0.1, 0.0, 0.0], [1.5, 0.0, 0.0], [1.9, 0.5, 0.5]], device=device
    )
    feats = torch.tensor([[1.0], [3.0], [10.0], [4.0], [6.0]], device=device)
    st, inverse = voxelize(xyz, feats, voxel_size=1.0)
    assert st.coords.tolist() == [[0, -1, 0, 0], [0, 0, 0, 0], [0, 1, 0, 0]]
    assert st.feats.squeeze(1).tolist() == [10.0, 2.0, 5.0]
    assert inverse.tolist() == [1, 1, 0, 2, 2]
    assert devoxelize(st.feats, inverse).squeeze(1).tolist() == [2.0, 2.0, 10.0, 5.0, 5.0]


def test_voxelize_keeps_batches_apart():
    xyz = torch.tensor([[0.5, 0.5, 0.5], [0.5, 0.5, 0.5], [0.6, 0.6, 0.6]])
    st, inverse = voxelize(xyz, torch.tensor([[1.0], [2.0], [3.0]]), 1.0, batch=torch.tensor([0, 1, 0]))
    assert st.coords.tolist() == [[0, 0, 0, 0], [1, 0, 0, 0]]
    assert st.feats.squeeze(1).tolist() == [2.0, 2.0]
    assert st.batch_size == 2 and inverse.tolist() == [0, 1, 0]


def test_voxelize_rejects_bad_voxel_size():
    with pytest.raises(ValueError, match="voxel size"):
        voxelize(torch.zeros(2, 3), torch.zeros(2, 1), 0.0)


def test_sparse_tensor_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        SparseTensor(torch.zeros(3, 3, dtype=torch.long), torch.zeros(3, 1))
    with pytest.raises(ValueError, match=r"\(N, C\)"):
        SparseTensor(torch.zeros(3, 4, dtype=torch.long), torch.zeros(2, 1))


def test_large_coordinates_memory_follows_occupied_voxels():
    """Sites spread over 10^6 voxels per axis, in tight clusters: exact, with no dense grid."""
    g = torch.Generator().manual_seed(5)
    centres = torch.randint(-500_000, 500_000, (40, 3), generator=g)
    local = torch.randint(0, 4, (40, 12, 3), generator=g)
    xyz = (centres[:, None, :] + local).reshape(-1, 3)
    batch = torch.randint(0, 3, (xyz.shape[0], 1), generator=g)
    coords = torch.unique(torch.cat([batch, xyz], dim=1), dim=0)
    coords = torch.cat(
        [coords, torch.tensor([[0, -500_000, -500_000, -500_000], [2, 499_999, 499_999, 499_999]])]
    )
    feats = torch.randn(coords.shape[0], 3, generator=g, dtype=torch.float64)
    layer = spnn.SubMConv3d(3, 2, 3).double()
    x = SparseTensor(coords, feats)
    out = layer(x)
    expected = brute_force_submanifold(coords, feats, layer.weight.detach(), 3)
    torch.testing.assert_close(out.feats.detach(), expected)
    kmap = x.cache.submanifold(1, 3, 1)
    assert kmap.n_pairs <= 26 * coords.shape[0]
    down = spnn.SparseConv3d(2, 2, 3).double()(out)
    assert down.coords[:, 1:].remainder(2).eq(0).all()
    assert down.coords.shape[0] <= coords.shape[0]


@pytest.mark.parametrize("device", DEVICES)
def test_batch_items_never_mix(device):
    g = torch.Generator().manual_seed(9)
    xyz = torch.unique(torch.randint(0, 6, (80, 3), generator=g), dim=0)
    n = xyz.shape[0]
    coords = torch.cat(
        [
            torch.cat([torch.zeros(n, 1, dtype=torch.long), xyz], 1),
            torch.cat([torch.ones(n, 1, dtype=torch.long), xyz], 1),
        ]
    ).to(device)
    feats = torch.randn(2 * n, 4, generator=g).to(device)
    torch.manual_seed(0)
    net = torch.nn.ModuleDict(
        {
            "a": spnn.SubMConv3d(4, 4),
            "down": spnn.SparseConv3d(4, 4, 3),
            "up": spnn.SparseConvTranspose3d(4, 4, 3),
        }
    ).to(device)

    def run(c, f):
        x = SparseTensor(c, f)
        y = net["a"](x)
        return net["up"](net["down"](y), y)

    together = run(coords, feats)
    alone = run(coords[:n], feats[:n])
    torch.testing.assert_close(together.feats[:n], alone.feats)
    changed = feats.clone()
    changed[n:] = torch.randn(n, 4, generator=g).to(device)
    torch.testing.assert_close(run(coords, changed).feats[:n], together.feats[:n])


@pytest.mark.parametrize("device", DEVICES)
def test_global_pools_per_batch_item(device):
    coords = torch.tensor(
        [[0, 0, 0, 0], [1, 5, 5, 5], [0, 1, 0, 0], [2, 0, 0, 1], [1, 0, 0, 0]], device=device
    )
    feats = torch.tensor([[1.0, -1.0], [2.0, 8.0], [3.0, -5.0], [4.0, 0.5], [6.0, 2.0]], device=device)
    x = SparseTensor(coords, feats)
    assert global_avg_pool(x).tolist() == [[2.0, -3.0], [4.0, 5.0], [4.0, 0.5]]
    assert global_max_pool(x).tolist() == [[3.0, -1.0], [6.0, 8.0], [4.0, 0.5]]


def test_cat_and_feature_layers_keep_coordinates():
    coords = torch.tensor([[0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 2, 0]])
    x = SparseTensor(coords, torch.tensor([[1.0, -2.0], [-3.0, 4.0], [0.5, -0.5]]))
    joined = cat(x, spnn.ReLU()(x), spnn.LeakyReLU(0.1)(x))
    assert joined.coords is x.coords and joined.cache is x.cache
    assert joined.feats[:, 2:4].tolist() == [[1.0, 0.0], [0.0, 4.0], [0.5, 0.0]]
    torch.testing.assert_close(joined.feats[:, 4:], torch.tensor([[1.0, -0.2], [-0.3, 4.0], [0.5, -0.05]]))
    other = SparseTensor(coords + 1, x.feats)
    with pytest.raises(ValueError, match="share their coordinates"):
        cat(x, other)
    drop = spnn.Dropout(0.5).eval()
    assert torch.equal(drop(x).feats, x.feats)
    lin = spnn.Linear(2, 3)
    torch.testing.assert_close(lin(x).feats, lin.linear(x.feats))


def test_kernel_maps_are_shared_across_layers_and_down_up_round_trip():
    g = torch.Generator().manual_seed(4)
    coords = torch.cat(
        [
            torch.zeros(60, 1, dtype=torch.long),
            torch.unique(torch.randint(-8, 8, (60, 3), generator=g), dim=0)[:60],
        ],
        1,
    )
    x = SparseTensor(coords, torch.randn(coords.shape[0], 4, generator=g))
    a, b = spnn.SubMConv3d(4, 4), spnn.SubMConv3d(4, 4)
    y = b(a(x))
    assert y.cache is x.cache
    assert x.cache.submanifold(1, 3, 1) is x.cache.submanifold(1, 3, 1)
    down = spnn.SparseConv3d(4, 8, 2)(y)
    up = spnn.SparseConvTranspose3d(8, 4, 2)(down, y)
    assert up.coords is coords and up.cache is x.cache
    assert down.coords is spnn.SparseConv3d(4, 8, 3)(y).coords


def test_residual_block_projects_when_channels_change():
    g = torch.Generator().manual_seed(2)
    coords = torch.cat(
        [
            torch.zeros(40, 1, dtype=torch.long),
            torch.unique(torch.randint(0, 5, (60, 3), generator=g), dim=0)[:40],
        ],
        1,
    )
    x = SparseTensor(coords, torch.randn(coords.shape[0], 3, generator=g))
    block = spnn.ResidualBlock(3, 5).eval()
    y = block(x)
    main = block.bn2(block.conv2(block.relu(block.bn1(block.conv1(x))))).feats
    skip = block.shortcut(x).feats
    torch.testing.assert_close(y.feats, torch.relu(main + skip))
    same = spnn.ResidualBlock(3, 3).eval()
    main = same.bn2(same.conv2(same.relu(same.bn1(same.conv1(x))))).feats
    torch.testing.assert_close(same(x).feats, torch.relu(main + x.feats))


def test_state_dict_round_trip():
    torch.manual_seed(0)

    def make():
        return torch.nn.ModuleList(
            [
                spnn.SubMConv3d(3, 4, 3, bias=True),
                spnn.BatchNorm(4),
                spnn.SparseConv3d(4, 6, 2),
                spnn.SparseConvTranspose3d(6, 4, 2),
                spnn.ResidualBlock(4, 2),
                spnn.Linear(2, 2),
            ]
        )

    src = make()
    buffer = io.BytesIO()
    torch.save(src.state_dict(), buffer)
    torch.manual_seed(1)
    dst = make()
    assert not torch.equal(dst[0].weight, src[0].weight)
    buffer.seek(0)
    dst.load_state_dict(torch.load(buffer))
    for key, value in src.state_dict().items():
        assert torch.equal(dst.state_dict()[key], value), key
    assert src[0].weight.shape == (27, 3, 4) and src[0].bias.shape == (4,)


def test_kaiming_initialisation():
    torch.manual_seed(0)
    layer = spnn.SubMConv3d(64, 64, 3)
    expected_std = (2.0 / (64 * 27)) ** 0.5
    assert abs(float(layer.weight.detach().std()) / expected_std - 1.0) < 0.02
    assert abs(float(layer.weight.detach().mean())) < 0.05 * expected_std
    assert spnn.SubMConv3d(2, 2, 3).bias is None


def test_invalid_kernel_sizes_are_rejected():
    with pytest.raises(ValueError, match="odd"):
        spnn.SubMConv3d(1, 1, 2)
    with pytest.raises(ValueError, match="kernel 2 or 3"):
        spnn.SparseConv3d(1, 1, 4)
    with pytest.raises(ValueError, match="kernel 2 or 3"):
        spnn.SparseConvTranspose3d(1, 1, 3, stride=3)


def test_to_device_copy_keeps_values():
    x = SparseTensor(torch.tensor([[0, 1, 2, 3]]), torch.tensor([[1.5]]))
    y = x.to("cpu")
    assert torch.equal(y.coords, x.coords) and torch.equal(y.feats, x.feats) and y.cache is not x.cache


def test_row_blocks_cover_every_row_once():
    for n_rows, step in [(0, 64), (1, 64), (1000, 64), (4097, 512), (10, 3)]:
        blocks = run_row_blocks(n_rows, step, torch.device("cpu"), lambda block: block)
        covered = [r for start, stop in blocks for r in range(start, stop)]
        assert covered == list(range(n_rows))


def test_results_do_not_depend_on_thread_count():
    """Chunks run on a thread pool: outputs row by row identical, gradients equal to rounding."""
    g = torch.Generator().manual_seed(8)
    xyz = torch.unique(torch.randint(0, 30, (3000, 3), generator=g), dim=0)
    coords = torch.cat([torch.zeros(xyz.shape[0], 1, dtype=torch.long), xyz], 1)
    feats = torch.randn(coords.shape[0], 8, generator=g)
    torch.manual_seed(0)
    layer = spnn.SubMConv3d(8, 8, 3)
    results = []
    threads = torch.get_num_threads()
    try:
        for n in (1, 2):
            torch.set_num_threads(n)
            layer.weight.grad = None
            f = feats.clone().requires_grad_()
            out = layer(SparseTensor(coords, f)).feats
            out.square().sum().backward()
            results.append((out.detach(), f.grad, layer.weight.grad.clone()))
    finally:
        torch.set_num_threads(threads)
    assert torch.equal(results[0][0], results[1][0])
    torch.testing.assert_close(results[0][1], results[1][1])
    torch.testing.assert_close(results[0][2], results[1][2])


@pytest.mark.parametrize("n", [0, 1])
def test_empty_and_single_voxel_tensors(n):
    coords = torch.zeros(n, 4, dtype=torch.long)
    feats = torch.randn(n, 3, requires_grad=True)
    torch.manual_seed(0)
    sub, down, up = spnn.SubMConv3d(3, 4), spnn.SparseConv3d(4, 2, 3), spnn.SparseConvTranspose3d(2, 5, 2)
    y = sub(SparseTensor(coords, feats))
    out = up(down(y), y)
    out.feats.sum().backward()
    assert out.feats.shape == (n, 5) and feats.grad.shape == (n, 3)
    if n:  # a lone voxel only sees itself through the kernel centre
        torch.testing.assert_close(y.feats, feats @ sub.weight[13])
