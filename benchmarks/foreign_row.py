"""The shipped segmenter on strawberry rows drawn by a second, independent generator.

usage: python benchmarks/foreign_row.py [--rows 6] [--row-length 1.0] [--first-seed 0] [--leaf-rise R]
                                        [--min-thickness T] [--max-piece-residual R]
                                        [--min-confidence C]

Every figure of the season family (docs/synth.md) is measured on rows of one generator, and a
network can learn a generator's habits rather than strawberries. This script builds rows
another way, sharing no geometry, colour or scanner code with ``fruitpipe.synth``:

- plants: a crown on a gutter, trifoliate leaves whose leaflets are folded, tilted ellipses on
  curved petioles; trusses hang over either edge of the gutter;
- fruit: a surface of revolution from the calyx to the tip, ``r(t) = R sin(πt)^a (1 − b t)``,
  with a green calyx disc on top and a pedicel; colour by ripeness from pale green-white to red,
  with seeds (achenes) as darker speckles;
- scanner: angular pixels from two or four tripod positions, each pixel keeping its nearest
  surface point (occlusion), range noise along the ray, and a lighting gain and tint per row.

Per row, the draws below come from the row's seed (documented ranges; not the family's).
Scored as the workflow scores (the evaluator of ``fruitpipe segment evaluate``, fruit with at
least ``segment.evaluate.min_points`` points), with the shipped model, its own turns and
bandwidth and the config's grid shifts. Prints per row: points, fruit, predicted segments,
fruit PQ / SQ / RQ, and the share of the leaf and stem points the segmenter calls fruit.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np
from checkpoint import ROOT, add_shape_arguments, config_and_checkpoint, scan_rules, segment_passes, written

from fruitpipe.metrics.panoptic import PanopticEvaluator

PARTS = ("gutter", "stem", "leaf", "calyx", "fruit")
SITE_SCANNER = ("step", "distance", "height", "noise")  # shared by a site's scans; tripod places are not
SAMPLING = 0.0008  # (m) spacing of the surface samples: finer than any scanner pixel below


@dataclass
class Surface:
    """Sampled surface points, their colour (0–1), instance (0: not fruit) and part (PARTS)."""

    xyz: np.ndarray
    rgb: np.ndarray
    instance: np.ndarray
    part: np.ndarray


def _samples(area: float) -> int:
    """How many samples cover ``area`` (m²) at ``SAMPLING``."""
    return max(int(area / SAMPLING**2), 8)


def _frame(axis: np.ndarray) -> np.ndarray:
    """An orthonormal frame (3, 3) whose third column is ``axis``."""
    axis = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(axis, u), axis], axis=1)


def gutter(length: float, height: float, width: float, depth: float, rng: np.random.Generator) -> Surface:
    """A trough along x: a flat floor under the substrate and two walls, white or black plastic."""
    grey = rng.choice([rng.uniform(0.75, 0.92), rng.uniform(0.08, 0.2)])
    parts = []
    for y0, y1, z0, z1 in ((-width / 2, width / 2, height - depth, height - depth),
                           (-width / 2, -width / 2, height - depth, height),
                           (width / 2, width / 2, height - depth, height),
                           (-width / 2, width / 2, height, height)):  # fmt: skip
        span = max(abs(y1 - y0), abs(z1 - z0))
        n = _samples(length * span)
        s = rng.random(n)
        xyz = np.stack([rng.uniform(0, length, n), y0 + s * (y1 - y0), z0 + s * (z1 - z0)], axis=1)
        parts.append(xyz)
    xyz = np.concatenate(parts)
    top = xyz[:, 2] >= height - 1e-9  # the substrate between the walls: brown coir
    rgb = np.where(top[:, None], np.array([0.35, 0.24, 0.15]), grey)
    rgb = rgb * rng.uniform(0.9, 1.1, (len(xyz), 1))
    return Surface(xyz, rgb, np.zeros(len(xyz), dtype=np.int64), np.full(len(xyz), 0))


def leaflet(base: np.ndarray, direction: np.ndarray, length: float, width: float, fold: float,
            colour: np.ndarray, rng: np.random.Generator) -> Surface:  # fmt: skip
    """A folded ellipse: its midrib along ``direction``, its halves raised by ``fold`` radians."""
    n = _samples(np.pi * length * width / 4)
    r, phi = np.sqrt(rng.random(n)), rng.uniform(0, 2 * np.pi, n)
    a, b = 0.5 * length * (1 + r * np.cos(phi)), 0.5 * width * r * np.sin(phi)
    frame = _frame(direction)
    lift = np.abs(b) * np.tan(fold)
    local = np.stack([b, lift, a], axis=1)
    xyz = base + local @ frame.T
    shade = colour * rng.uniform(0.85, 1.15) * (1 + 0.08 * rng.standard_normal((n, 1)))
    return Surface(xyz, shade, np.zeros(n, dtype=np.int64), np.full(n, 2))


def fruit(tip_top: np.ndarray, axis: np.ndarray, radius: float, length: float, ripeness: float,
          red: np.ndarray, instance: int, rng: np.random.Generator) -> list[Surface]:  # fmt: skip
    """A strawberry hanging from ``tip_top`` along ``axis``, with its calyx and no pedicel."""
    shape_a, taper = rng.uniform(0.35, 0.7), rng.uniform(0.1, 0.45)
    area = 2.2 * np.pi * radius * length
    n = _samples(area)
    t = rng.beta(1.2, 1.2, n)
    r = radius * np.sin(np.pi * np.clip(t, 1e-3, 1)) ** shape_a * (1 - taper * t)
    theta = rng.uniform(0, 2 * np.pi, n)
    lobes = 1 + 0.06 * np.sin(3 * theta + rng.uniform(0, 6))
    local = np.stack([r * lobes * np.cos(theta), r * lobes * np.sin(theta), t * length], axis=1)
    frame = _frame(axis)
    xyz = tip_top + local @ frame.T
    pale = np.array([0.82, 0.86, 0.62])
    mix = np.clip(ripeness + 0.15 * (t - 0.5) + 0.05 * rng.standard_normal(n), 0, 1)[:, None]
    rgb = (1 - mix) * pale + mix * red
    seeds = rng.random(n) < 0.06
    rgb[seeds] = rgb[seeds] * 0.55 + np.array([0.25, 0.2, 0.05])
    body = Surface(xyz, rgb, np.full(n, instance, dtype=np.int64), np.full(n, 4))
    calyx_n = _samples(np.pi * (1.3 * radius) ** 2)
    rr, pp = 1.3 * radius * np.sqrt(rng.random(calyx_n)), rng.uniform(0, 2 * np.pi, calyx_n)
    calyx_local = np.stack([rr * np.cos(pp), rr * np.sin(pp), -0.002 + 0.15 * rr], axis=1)
    calyx = Surface(tip_top + calyx_local @ frame.T, np.tile([0.2, 0.42, 0.12], (calyx_n, 1)),
                    np.zeros(calyx_n, dtype=np.int64), np.full(calyx_n, 3))  # fmt: skip
    return [body, calyx]


def stem(start: np.ndarray, end: np.ndarray, sag: float, radius: float, colour: np.ndarray,
         rng: np.random.Generator) -> Surface:  # fmt: skip
    """A thin curved stem (petiole, pedicel) from ``start`` to ``end``, bowed up by ``sag``."""
    length = float(np.linalg.norm(end - start))
    n = _samples(2 * np.pi * radius * length)
    s = rng.random(n)[:, None]
    mid = (start + end) / 2 + np.array([0.0, 0.0, sag])
    centre = (1 - s) ** 2 * start + 2 * s * (1 - s) * mid + s**2 * end
    jitter = radius * rng.standard_normal((n, 3)) * 0.7
    return Surface(centre + jitter, np.tile(colour, (n, 1)), np.zeros(n, dtype=np.int64), np.full(n, 1))


def row_draws(rng: np.random.Generator) -> dict:
    """What one row draws for its plants and fruit as a whole (a site shares them)."""
    return {
        "gutter_height": rng.uniform(0.8, 1.2),
        "gutter_width": rng.uniform(0.18, 0.3),
        "plant_spacing": rng.uniform(0.18, 0.3),
        "leaves": int(rng.integers(5, 13)),
        "leaflet_length": rng.uniform(0.04, 0.09),
        "leaf_rise": rng.uniform(0.2, 1.3),  # petiole slope: spreading to upright plants
        "leaf_green": rng.uniform([0.1, 0.3, 0.05], [0.25, 0.55, 0.2]),
        "fruit_per_plant": int(rng.integers(6, 22)),
        "fruit_radius": rng.uniform(0.007, 0.02),
        "red": rng.uniform([0.6, 0.03, 0.05], [0.95, 0.22, 0.2]),
    }


def leaves(crown: np.ndarray, draws: dict, rng: np.random.Generator) -> list[Surface]:
    """One plant's trifoliate leaves on curved petioles from ``crown``."""
    surfaces = []
    for _ in range(draws["leaves"]):
        azimuth, rise = rng.uniform(0, 2 * np.pi), draws["leaf_rise"] * rng.uniform(0.6, 1.0)
        reach = rng.uniform(0.08, 0.22)
        tip = crown + reach * np.array([np.cos(azimuth), np.sin(azimuth), rise])
        surfaces.append(stem(crown, tip, 0.03, 0.0015, np.array([0.3, 0.45, 0.18]), rng))
        out = np.array([np.cos(azimuth), np.sin(azimuth), rng.uniform(-0.6, 0.3)])
        for turn in (-0.7, 0.0, 0.7):
            c, s = np.cos(turn), np.sin(turn)
            direction = np.array([c * out[0] - s * out[1], s * out[0] + c * out[1], out[2]])
            size = draws["leaflet_length"] * rng.uniform(0.8, 1.15)
            colour = draws["leaf_green"] if rng.random() > 0.08 else np.array([0.55, 0.4, 0.12])
            surfaces.append(leaflet(tip, direction, size, size * rng.uniform(0.55, 0.85),
                                    rng.uniform(0.05, 0.5), colour, rng))  # fmt: skip
    return surfaces


@dataclass
class Hanging:
    """Where one fruit hangs: its pedicel from ``edge`` (the gutter's rim) to ``top``."""

    edge: np.ndarray
    top: np.ndarray
    radius: float
    axis: np.ndarray
    ripeness: float


def hanging(x: float, draws: dict, rng: np.random.Generator) -> Hanging:
    """A fruit of the plant at ``x``, hanging over either edge of the gutter."""
    h, w = draws["gutter_height"], draws["gutter_width"]
    side = rng.choice([-1.0, 1.0])
    edge = np.array([x + rng.normal(0, 0.05), side * (w / 2 + rng.uniform(0.0, 0.04)), h])
    drop = rng.uniform(0.02, 0.25)
    top = edge + np.array([rng.normal(0, 0.02), side * rng.uniform(0, 0.05), -drop])
    radius = draws["fruit_radius"] * rng.uniform(0.5, 1.3)
    axis = np.array([rng.normal(0, 0.3), side * rng.uniform(0, 0.4), -1.0])
    return Hanging(edge, top, radius, axis, rng.beta(0.8, 0.8))


def plant_row(length: float, rng: np.random.Generator, **fixed: object) -> tuple[list[Surface], dict]:
    """Gutter, plants and fruit of one row; the row's draws (``fixed`` replaces some)."""
    draws = {**row_draws(rng), **fixed}
    h, w = draws["gutter_height"], draws["gutter_width"]
    surfaces = [gutter(length, h, w, rng.uniform(0.12, 0.2), rng)]
    instance = 0
    for x in np.arange(draws["plant_spacing"] / 2, length, draws["plant_spacing"]):
        crown = np.array([x + rng.normal(0, 0.01), rng.normal(0, 0.02), h + 0.03])
        surfaces += leaves(crown, draws, rng)
        for _ in range(draws["fruit_per_plant"]):
            f = hanging(x, draws, rng)
            instance += 1
            surfaces.append(stem(f.edge, f.top, 0.01, 0.001, np.array([0.35, 0.5, 0.2]), rng))
            surfaces += fruit(f.top, f.axis, f.radius, f.radius * rng.uniform(1.1, 1.8), f.ripeness,
                              draws["red"], instance, rng)  # fmt: skip
    return surfaces, draws


def scanner_draws(rng: np.random.Generator, length: float) -> dict:
    """The scanner of one scan: angular step, tripod distance, height and places, range noise."""
    return {
        "step": np.radians(rng.uniform(0.06, 0.18)),
        "distance": rng.uniform(0.7, 1.4),
        "height": rng.uniform(1.2, 2.0),
        "along": [rng.uniform(0, length, int(rng.integers(1, 3))) for _ in range(2)],
        "noise": rng.uniform(0.0003, 0.0015),
    }


def scan(surfaces: list[Surface], length: float, rng: np.random.Generator, **fixed: object) -> Surface:
    """What tripods on both sides of the row return: one point per angular pixel, the nearest
    (``fixed`` replaces some of the scanner's draws)."""
    xyz = np.concatenate([s.xyz for s in surfaces])
    rgb = np.concatenate([s.rgb for s in surfaces])
    instance = np.concatenate([s.instance for s in surfaces])
    part = np.concatenate([s.part for s in surfaces])
    draws = {**scanner_draws(rng, length), **fixed}
    step, distance, height, noise = (draws[k] for k in ("step", "distance", "height", "noise"))
    pairs = zip((-1.0, 1.0), draws["along"])
    positions = [np.array([x, side * distance, height]) for side, xs in pairs for x in xs]
    kept = []
    for origin in positions:
        ray = xyz - origin
        rng_m = np.linalg.norm(ray, axis=1)
        az = np.arctan2(ray[:, 1], ray[:, 0])
        el = np.arcsin(ray[:, 2] / rng_m)
        pixel = np.round(az / step).astype(np.int64) * 1_000_003 + np.round(el / step).astype(np.int64)
        order = np.lexsort((rng_m, pixel))
        first = order[np.r_[True, pixel[order][1:] != pixel[order][:-1]]]
        shift = (ray[first] / rng_m[first, None]) * rng.normal(0, noise, (len(first), 1))
        kept.append(Surface(xyz[first] + shift, rgb[first], instance[first], part[first]))
    gain, tint = rng.uniform(0.6, 1.3), 1 + rng.normal(0, 0.06, 3)
    colour = np.concatenate([k.rgb for k in kept]) * gain * tint
    colour = colour + rng.normal(0, 0.02, colour.shape)
    return Surface(
        np.concatenate([k.xyz for k in kept]),
        (np.clip(colour, 0, 1) * 255).round().astype(np.uint8),
        np.concatenate([k.instance for k in kept]),
        np.concatenate([k.part for k in kept]),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=6)
    parser.add_argument("--row-length", type=float, default=1.0)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--model", default=str(ROOT / "models" / "segmenter.pt"))
    parser.add_argument("--leaf-rise", type=float, help="every row's leaf_rise instead of its draw "
                        "(the other draws stay the row's)")  # fmt: skip
    add_shape_arguments(parser)
    args = parser.parse_args()
    if args.rows < 1 or args.row_length <= 0:
        parser.error("--rows must be at least 1 and --row-length positive")
    fixed = {} if args.leaf_rise is None else {"leaf_rise": args.leaf_rise}
    config, net, cfg, bandwidth = config_and_checkpoint(parser, args.model)
    min_points = config["segment"]["evaluate"]["min_points"]
    shape, plan = scan_rules(parser, args, config)
    print(
        f"model {args.model}: {cfg.infer.turns} turn(s), {cfg.infer.shifts} grid(s),"
        f" bandwidth {bandwidth:g} ({cfg.infer.bandwidth_unit}),"
        f" segments under thickness {shape[0]:g} left out, pieces within residual {shape[1]:g} joined,"
        f" segments of mean fruit probability under {shape[2]:g} left out,"
        f" {plan.epochs} epochs of self-training on each scan"
    )
    print("seed  points  fruit  segments   PQ    SQ    RQ   seconds  leaf / stem points called fruit")
    pooled = PanopticEvaluator(min_points=min_points)
    for seed in range(args.first_seed, args.first_seed + args.rows):
        rng = np.random.default_rng(seed)
        surfaces, _ = plant_row(args.row_length, rng, **fixed)
        row = scan(surfaces, args.row_length, rng)
        start = time.perf_counter()
        pred = written(segment_passes(net, cfg, row.xyz, row.rgb, bandwidth, shape, plan))
        seconds = time.perf_counter() - start
        evaluator = PanopticEvaluator(min_points=min_points)
        for e in (evaluator, pooled):
            e.add(row.instance, pred.instance)
        _, counts = np.unique(row.instance[row.instance > 0], return_counts=True)
        fruit_n = int((counts >= min_points).sum())
        segments = len(np.unique(pred.instance[pred.instance > 0]))
        s = evaluator.scores()["fruit"]
        called = [100 * (pred.instance[row.part == PARTS.index(p)] > 0).mean() for p in ("leaf", "stem")]
        scores = f"{100 * s.pq:5.1f} {100 * s.sq:5.1f} {100 * s.rq:5.1f}"
        print(f"{seed:4d} {len(row.xyz):7d} {fruit_n:6d} {segments:9d} {scores} {seconds:8.1f}"
              f"  {called[0]:.0f} % / {called[1]:.0f} %", flush=True)  # fmt: skip
    s = pooled.scores()["fruit"]
    print(f"pooled fruit PQ {100 * s.pq:.1f} (SQ {100 * s.sq:.1f}, RQ {100 * s.rq:.1f})")


if __name__ == "__main__":
    main()
