"""Benchmark of fruitpipe.sparse against spconv 2.3.8 (CPU) on a surface-like cloud.

The scene mimics a crop row at 1 mm voxels: fruit-sized hollow spheres and curved leaf-like
sheets, so that voxels lie on 2-D surfaces as in real scans. Measured for both libraries, in
the same process and interleaved (the machine is shared, so the figures are medians):
kernel-map build, forward and backward of two submanifold k3 layers and one strided k2 s2
layer (16 -> 16 channels). A forward pass starts from a fresh tensor, so it includes the map
build, as in training where every batch has new coordinates.

spconv is only a benchmark peer: `pip install spconv==2.3.8`; it is skipped when absent.
Run: `python benchmarks/sparse_conv.py [--voxels 600000] [--repeats 5] [--scaling ...]`;
`--threads 1 --clock cpu` measures CPU time on one thread, which the load of other jobs hardly
changes.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
import torch

from fruitpipe.sparse import SparseTensor, voxelize
from fruitpipe.sparse import nn as spnn

CHANNELS = 16


def surface_scene(n_voxels: int, seed: int) -> torch.Tensor:
    """(N, 4) voxel coordinates of spheres (r 25-45 mm) and bent sheets, about `n_voxels` of them."""
    rng = np.random.default_rng(seed)
    # Voxels per object on a 1 mm grid: about 1.14 per mm^2 of surface.
    n_spheres = max(1, round(0.6 * n_voxels / (1.14 * 4 * math.pi * 35.0**2)))
    n_leaves = max(1, round(0.4 * n_voxels / (1.14 * math.pi * 45.0 * 28.0)))
    extent = np.array([2000.0, 800.0, 1500.0]) * (n_voxels / 600_000) ** (1 / 3)
    parts = []
    for _ in range(n_spheres):
        r = rng.uniform(25.0, 45.0)
        d = rng.normal(size=(int(4 * 4 * math.pi * r * r), 3))
        parts.append(rng.uniform(0, 1, 3) * extent + r * d / np.linalg.norm(d, axis=1, keepdims=True))
    for _ in range(n_leaves):
        a, b = rng.uniform(35.0, 55.0), rng.uniform(20.0, 35.0)
        n = int(4 * math.pi * a * b)
        t, rad = rng.uniform(0, 2 * math.pi, n), np.sqrt(rng.uniform(0, 1, n))
        u, v = a * rad * np.cos(t), b * rad * np.sin(t)
        sheet = np.stack([u, v, 0.004 * u * u + 0.01 * v * v], axis=1)
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        parts.append(rng.uniform(0, 1, 3) * extent + sheet @ q)
    xyz = torch.from_numpy(np.concatenate(parts))
    st, _ = voxelize(xyz, torch.zeros(xyz.shape[0], 1, dtype=torch.float64), 1.0)
    return st.coords


CLOCK = time.perf_counter


def timed(fn) -> tuple[float, object]:
    start = CLOCK()
    result = fn()
    return CLOCK() - start, result


class Ours:
    name = "fruitpipe.sparse"

    def __init__(self) -> None:
        torch.manual_seed(0)
        self.net = torch.nn.Sequential(
            spnn.SubMConv3d(CHANNELS, CHANNELS, 3),
            spnn.SubMConv3d(CHANNELS, CHANNELS, 3),
            spnn.SparseConv3d(CHANNELS, CHANNELS, 2),
        )

    def maps(self, coords: torch.Tensor) -> float:
        x = SparseTensor(coords, torch.zeros(coords.shape[0], CHANNELS))
        return timed(lambda: (x.cache.submanifold(1, 3, 1), x.cache.downsample(1, 2)))[0]

    def step(self, coords: torch.Tensor, feats: torch.Tensor) -> tuple[float, float]:
        f = feats.clone().requires_grad_()
        t_fwd, out = timed(lambda: self.net(SparseTensor(coords, f)))
        t_bwd, _ = timed(lambda: out.feats.square().sum().backward())
        return t_fwd, t_bwd


class Spconv:
    name = "spconv 2.3.8"

    def __init__(self, coords: torch.Tensor) -> None:
        import spconv.pytorch as sps
        import spconv.pytorch.ops as ops

        ops.get_current_stream = lambda: 0  # its CPU path asks for a CUDA stream otherwise
        self.sps, self.ops = sps, ops
        torch.manual_seed(0)
        self.net = sps.SparseSequential(
            sps.SubMConv3d(CHANNELS, CHANNELS, 3, bias=False, indice_key="subm1"),
            sps.SubMConv3d(CHANNELS, CHANNELS, 3, bias=False, indice_key="subm1"),
            sps.SparseConv3d(CHANNELS, CHANNELS, 2, stride=2, bias=False),
        )
        self.indices = coords.int().contiguous()
        self.shape = (coords[:, 1:].amax(0) + 1).tolist()
        self.batch_size = int(coords[:, 0].max()) + 1

    def maps(self, coords: torch.Tensor) -> float:
        from spconv.core import ConvAlgo

        def build():
            for k, s, subm in ((3, 1, True), (2, 2, False)):
                self.ops.get_indice_pairs(
                    self.indices,
                    self.batch_size,
                    self.shape,
                    ConvAlgo.Native,
                    [k] * 3,
                    [s] * 3,
                    [k // 2 if subm else 0] * 3,
                    [1] * 3,
                    [0] * 3,
                    subm,
                    False,
                )

        return timed(build)[0]

    def step(self, coords: torch.Tensor, feats: torch.Tensor) -> tuple[float, float]:
        f = feats.clone().requires_grad_()
        t_fwd, out = timed(
            lambda: self.net(self.sps.SparseConvTensor(f, self.indices, self.shape, self.batch_size))
        )
        t_bwd, _ = timed(lambda: out.features.square().sum().backward())
        return t_fwd, t_bwd


def measure(libs: list, coords: torch.Tensor, repeats: int) -> dict[str, dict[str, float]]:
    """Median timings per library, runs interleaved so that load changes hit both alike."""
    feats = torch.randn(coords.shape[0], CHANNELS, generator=torch.Generator().manual_seed(1))
    for lib in libs:  # warm-up: allocator, thread pool, lazy imports
        lib.step(coords, feats)
    runs: dict[str, dict[str, list[float]]] = {lib.name: {"maps": [], "fwd": [], "bwd": []} for lib in libs}
    for _ in range(repeats):
        for lib in libs:
            runs[lib.name]["maps"].append(lib.maps(coords))
            t_fwd, t_bwd = lib.step(coords, feats)
            runs[lib.name]["fwd"].append(t_fwd)
            runs[lib.name]["bwd"].append(t_bwd)
            runs[lib.name].setdefault("total", []).append(t_fwd + t_bwd)
    return {name: {k: statistics.median(v) for k, v in r.items()} for name, r in runs.items()}


def report(title: str, n: int, results: dict[str, dict[str, float]]) -> None:
    clock = "CPU" if CLOCK is time.process_time else "wall"
    print(
        f"\n{title}: {n} voxels, {CHANNELS}->{CHANNELS} channels, {torch.get_num_threads()} threads, "
        f"{clock} time"
    )
    print(f"{'library':<18}{'maps s':>9}{'forward s':>11}{'backward s':>12}{'fwd+bwd s':>11}")
    for name, r in results.items():
        print(f"{name:<18}{r['maps']:>9.3f}{r['fwd']:>11.3f}{r['bwd']:>12.3f}{r['total']:>11.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--voxels", type=int, default=600_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--scaling",
        default="150000,600000,2400000",
        help="voxel counts for the scaling of ours (empty: skip)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: default)")
    parser.add_argument(
        "--clock",
        choices=["wall", "cpu"],
        default="wall",
        help="cpu: process CPU time, steadier on a shared machine (use with --threads 1)",
    )
    args = parser.parse_args()
    global CLOCK
    CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    if args.threads:
        torch.set_num_threads(args.threads)

    coords = surface_scene(args.voxels, args.seed)
    ours = Ours()
    libs: list = [ours]
    try:
        libs.append(Spconv(coords))
    except ImportError:
        print("spconv is not installed (pip install spconv==2.3.8): peer comparison skipped")
    results = measure(libs, coords, args.repeats)
    report("ours vs peer", coords.shape[0], results)
    if len(libs) == 2:
        a, b = results[Ours.name], results[Spconv.name]
        print(
            f"ratio ours/spconv: maps {a['maps'] / b['maps']:.2f}x, forward {a['fwd'] / b['fwd']:.2f}x, "
            f"backward {a['bwd'] / b['bwd']:.2f}x, forward+backward {a['total'] / b['total']:.2f}x"
        )

    sizes = [int(s) for s in args.scaling.split(",") if s]
    if sizes:
        print(f"\nscaling of ours (median of {max(1, args.repeats // 2)})")
        print(f"{'voxels':>10}{'maps s':>9}{'forward s':>11}{'backward s':>12}{'us/voxel':>10}")
        for size in sizes:
            c = surface_scene(size, args.seed)
            r = measure([ours], c, max(1, args.repeats // 2))[Ours.name]
            print(
                f"{c.shape[0]:>10}{r['maps']:>9.3f}{r['fwd']:>11.3f}{r['bwd']:>12.3f}"
                f"{1e6 * r['total'] / c.shape[0]:>10.2f}"
            )


if __name__ == "__main__":
    main()
