"""Render one synthetic session (top and side view by colour, side view by instance) to a PNG.

python scripts/render_demo.py [--preset demo] [--seed 0] [--session week1] [--out docs/img/demo_session.png]
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fruitpipe.synth import generate_season, make_params  # noqa: E402
from fruitpipe.synth.scanner import to_frame  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="demo")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--session", default="week1")
    parser.add_argument("--out", default="docs/img/demo_session.png")
    parser.add_argument(
        "--zoom-from", type=float, default=0.2, help="start of the close-ups along the row (m)"
    )
    parser.add_argument("--zoom", type=float, default=0.4, help="length of row (m) in the close-ups")
    args = parser.parse_args()

    season = generate_season(make_params(args.preset), args.seed)
    session = next(s for s in season.sessions if s.name == args.session)
    points = session.points()
    xyz = to_frame(session.to_row, points.xyz)  # the row frame, whatever the misalignment
    keep = xyz[:, 2] > 0.02  # the floor hides nothing and only crowds the picture
    xyz, rgb, inst = xyz[keep], points.rgb[keep] / 255.0, points.instance[keep]

    ids = np.unique(inst[inst > 0])
    palette = np.random.default_rng(1).uniform(0.15, 1.0, (len(ids) + 1, 3))
    inst_colour = np.full((len(inst), 3), 0.82)
    fruit = inst > 0
    inst_colour[fruit] = palette[np.searchsorted(ids, inst[fruit]) + 1]

    # close-ups: the near (-y) half of the row, where the -y scanner looks at the fruit
    zoom = (xyz[:, 0] >= args.zoom_from) & (xyz[:, 0] <= args.zoom_from + args.zoom) & (xyz[:, 1] < 0)
    fig = plt.figure(figsize=(13, 12.5), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, height_ratios=[1.0, 1.0, 2.1])
    axes = [
        fig.add_subplot(grid[0, :]),
        fig.add_subplot(grid[1, :]),
        fig.add_subplot(grid[2, 0]),
        fig.add_subplot(grid[2, 1]),
    ]
    everything = np.ones(len(xyz), bool)
    span = f"x {args.zoom_from:g}-{args.zoom_from + args.zoom:g} m, y < 0, from -y"
    views = [
        ("top view, scan colour", 1, rgb, xyz[:, 2], everything, 0.5),
        ("side view from -y, scan colour", 2, rgb, -xyz[:, 1], everything, 0.5),
        (f"{span}: scan colour", 2, rgb, -xyz[:, 1], zoom, 5.0),
        (f"{span}: ground-truth fruit (grey = background)", 2, inst_colour, -xyz[:, 1], zoom, 5.0),
    ]
    for ax, (title, j, colour, depth, pick, size) in zip(axes, views):
        sel = np.flatnonzero(pick)
        sel = sel[np.argsort(depth[sel])]  # draw far points first so near ones stay on top
        ax.scatter(xyz[sel, 0], xyz[sel, j], c=colour[sel], s=size, marker=".", linewidths=0)
        ax.set_title(title, fontsize=10)
        ax.set_aspect("equal")
        ax.set_facecolor("black")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)" if j == 1 else "z (m)")
    axes[1].set_ylim(0.7, 1.25)
    for ax in axes[2:]:
        ax.set_ylim(0.72, 1.12)
    n_fruit = len(ids)
    fig.suptitle(
        f"fruitpipe synth --preset {args.preset} --seed {args.seed}: {session.name}, "
        f"{len(points):,} points, {n_fruit} visible fruit",
        fontsize=11,
    )
    fig.savefig(args.out, dpi=90)


if __name__ == "__main__":
    main()
