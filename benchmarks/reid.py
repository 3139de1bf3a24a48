"""Learned re-identification speed: descriptors + matching of N fruit on this CPU.

    python benchmarks/reid.py [--sizes 100 200 400 800] [--threads 1] [--model results/models/matcher.pt]

Two sessions of the synthetic demo row are generated, tiled along the row until they hold
enough fruit, and for each N the first N fruit of both sessions are described (support
cut + sparse-conv encoder) and matched (attention matcher + greedy). Prints seconds per
stage (describe covers both sessions), the ratio to the paper's 1.2 s for 200 fruit on a
TITAN RTX GPU, and the growth relative to the smallest N; CPU s (process time) next to
wall seconds shows how much
a shared machine slowed the run. Without a trained model an untrained one with the config's
architecture is timed (the cost does not depend on the weights).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from fruitpipe.io.fruits import fruits_from_points
from fruitpipe.matcher.infer import describe, match
from fruitpipe.matcher.model import ReidModel, load_model
from fruitpipe.matcher.settings import NetworkConfig, SupportConfig
from fruitpipe.matcher.summary import fruit_summary
from fruitpipe.synth.params import make_params
from fruitpipe.synth.season import generate_season

PAPER_SECONDS_200 = 1.2  # Fusaro et al. 2026, 200 fruit, TITAN RTX GPU
ROOT = Path(__file__).resolve().parents[1]


def tiled_session(points, copies: int, spacing: float):
    """Points and fruit table of ``copies`` side-by-side copies of a session (x shifted)."""
    xyz = np.concatenate([points.xyz + [k * spacing, 0.0, 0.0] for k in range(copies)])
    rgb = np.tile(points.rgb, (copies, 1))
    inst = np.concatenate(
        [
            np.where(points.instance > 0, points.instance.astype(np.int64) + k * 100000, 0)
            for k in range(copies)
        ]
    )
    fruits = fruits_from_points(xyz, rgb, inst)
    return xyz, rgb, fruits.sort_values("x", kind="stable").reset_index(drop=True)


def default_model() -> ReidModel:
    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text()).get("matcher", {})
    return ReidModel(SupportConfig(**cfg.get("support", {})), NetworkConfig(**cfg.get("network", {})))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 200, 400, 800])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--model", default=None, help="trained model (default: untrained, config architecture)"
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model = load_model(args.model)[0] if args.model else default_model().eval()

    params = make_params("demo", {"n_sessions": 2, "harvest_rates": [0.0], "new_fruit_rate": 0.0})
    season = generate_season(params, args.seed)
    points = [s.points() for s in season.sessions]
    per_copy = min(len(s.fruits) for s in season.sessions)

    print(
        f"learned re-id on this CPU ({args.threads} torch thread(s)), support radius "
        f"{model.support.radius} m, voxel {model.support.voxel_size} m, match radius "
        f"{model.matcher.config.match_radius} m"
    )
    print(
        f"{'fruit':>6} {'describe s':>11} {'match s':>8} {'total s':>8} {'CPU s':>7} {'vs paper GPU':>13} "
        f"{'growth':>7}"
    )
    base = None
    for n in args.sizes:
        # The scan grows with the fruit count: as many row copies as N fruit need.
        copies = int(np.ceil(n / per_copy))
        sessions = [tiled_session(p, copies, params.row_length + 0.3) for p in points]
        start, cpu = time.perf_counter(), time.process_time()
        desc = []
        for xyz, rgb, fruits in sessions:
            centres = fruits[["x", "y", "z"]].to_numpy()[:n]
            desc.append((describe(model, xyz, rgb, centres, args.seed), centres, fruit_summary(fruits)[:n]))
        described = time.perf_counter()
        (prev_desc, prev_xyz, prev_summary), (cur_desc, cur_xyz, cur_summary) = desc
        match(model, cur_desc, cur_xyz, prev_desc, prev_xyz, cur_summary, prev_summary)
        total, cpu = time.perf_counter() - start, time.process_time() - cpu
        base = base or total
        print(
            f"{n:>6} {described - start:>11.2f} {total - (described - start):>8.2f} {total:>8.2f} "
            f"{cpu:>7.2f} "
            f"{total / PAPER_SECONDS_200:>12.1f}x {total / base:>6.2f}x"
        )


if __name__ == "__main__":
    main()
