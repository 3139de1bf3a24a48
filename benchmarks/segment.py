"""Segmentation speed on this CPU: inference seconds per 100 k points (network / clustering),
peak memory, our mean shift against scikit-learn's, and the CPU preset's training time.

    python benchmarks/segment.py [--model results/models/segmenter.pt] [--points results/points/week3.parquet]
                                 [--threads 2] [--train]

Peer for the clustering: ``sklearn.cluster.MeanShift(bin_seeding=True)`` on the same
shifted points (same algorithm; the script checks that the labels agree). Reference figure
for the network: 0.1 s per 100 k points on a TITAN RTX GPU (the paper). ``--train`` times a
fresh training of the config's CPU preset on the demo's train/val sessions (minutes).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import time
from pathlib import Path

import torch
import yaml

from fruitpipe.io.points import read_points
from fruitpipe.segment.infer import cluster_and_stitch, predict_tiles, row_tiles
from fruitpipe.segment.meanshift import mean_shift
from fruitpipe.segment.settings import bandwidth_text, segment_config, select_preset, settings_infer
from fruitpipe.segment.train import load_segmenter, train_segmenter
from fruitpipe.settings import resolve


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="results/models/segmenter.pt")
    ap.add_argument("--points", default="results/points/week3.parquet")
    ap.add_argument("--config", default="config/config.yaml")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--train", action="store_true", help="also time a fresh CPU-preset training")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"threads: {args.threads} (torch), machine cores: {__import__('os').cpu_count()}")

    net, cfg, bandwidth = load_segmenter(torch.load(args.model, map_location="cpu", weights_only=True))
    section = yaml.safe_load(Path(args.config).read_text())["segment"]
    _, preset = select_preset(resolve({"segment": section})["segment"])
    cfg = dataclasses.replace(cfg, infer=settings_infer(cfg.infer, preset))  # the views inference runs
    points = read_points(args.points)
    n = len(points)
    per = 1e5 / n
    u, tiles = row_tiles(points.xyz, cfg.infer)
    rss0 = peak_rss_mib()
    net_s, clu_s, net_cpu, clu_cpu = [], [], [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        outputs = predict_tiles(net, points.xyz, points.rgb, tiles, cfg.infer.turns, cfg.infer.shifts)
        t1, c1 = time.perf_counter(), time.process_time()
        cluster_and_stitch(u, outputs, bandwidth, cfg.infer)
        t2, c2 = time.perf_counter(), time.process_time()
        net_s.append(t1 - t0)
        clu_s.append(t2 - t1)
        net_cpu.append(c1 - c0)
        clu_cpu.append(c2 - c1)
    print(
        f"inference on {args.points}: {n} points, {len(tiles)} tiles, "
        f"bandwidth {bandwidth_text(bandwidth, cfg.infer.bandwidth_unit)}, "
        f"{cfg.infer.turns * cfg.infer.shifts} view(s) per tile"
    )
    print(
        f"  network    {min(net_s) * per:.3f} s per 100k points wall, {min(net_cpu) * per:.3f} s CPU "
        f"(paper, TITAN RTX GPU, one view: 0.1 s; wall ratio {min(net_s) * per / 0.1:.1f}x)"
    )
    print(
        f"  clustering {min(clu_s) * per:.3f} s per 100k points wall, {min(clu_cpu) * per:.3f} s CPU "
        "(mean shift + stitching)"
    )
    print(f"  load average during the run: {__import__('os').getloadavg()[0]:.1f} (wall times grow with it)")
    print(f"  peak memory {peak_rss_mib():.0f} MiB resident (before inference {rss0:.0f} MiB)")

    from sklearn.cluster import MeanShift
    from sklearn.metrics import adjusted_rand_score

    ours_s, sk_s, agree, n_fruit = 0.0, 0.0, [], 0
    for out in outputs:
        pts = out.centre[out.fruit_prob > 0.5]
        if len(pts) < 2:
            continue
        n_fruit += len(pts)
        t0 = time.perf_counter()
        labels, _ = mean_shift(pts, bandwidth)
        t1 = time.perf_counter()
        sk = MeanShift(bandwidth=bandwidth, bin_seeding=True).fit(pts)
        t2 = time.perf_counter()
        ours_s += t1 - t0
        sk_s += t2 - t1
        agree.append(adjusted_rand_score(sk.labels_, labels))
    print(
        f"mean shift on {n_fruit} shifted fruit points over {len(tiles)} tiles: ours {ours_s:.3f} s, "
        f"scikit-learn {sk_s:.3f} s (ratio {sk_s / max(ours_s, 1e-9):.1f}x faster); "
        f"label agreement (ARI) min {min(agree, default=1.0):.4f}"
    )

    ckpt = torch.load(args.model, map_location="cpu", weights_only=True)
    if "train_seconds" in ckpt:
        print(f"training time recorded in the checkpoint: {ckpt['train_seconds']:.0f} s")
    if args.train:
        config = yaml.safe_load(Path(args.config).read_text())
        name, preset = select_preset(config["segment"])
        train = [read_points(f"results/points/{s}.parquet") for s in ("week1",)]
        val = [read_points(f"results/points/{s}.parquet") for s in ("week2",)]
        t0 = time.perf_counter()
        result = train_segmenter(train, val, segment_config(json.loads(json.dumps(preset))))
        print(
            f"training the {name} preset: {time.perf_counter() - t0:.0f} s with {args.threads} threads "
            f"(val fruit PQ {result.val_fruit_pq:.1f})"
        )


if __name__ == "__main__":
    main()
