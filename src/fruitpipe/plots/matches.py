"""Top-down picture of a row section with each fruit's re-identification decision drawn.

Every current fruit is a disc in its mean colour; the previous session's ground-truth fruit
are grey rings. A line joins a current fruit to the previous fruit its matcher chose,
coloured by the outcome judged against ground truth (the scores' CM / MM / FM); a missed
match (FN) is a dotted line to the fruit it should have matched; a correct no-match (TN)
is a ring around the current fruit. The scan, seen from above, gives the context.

Truth per current fruit: for ground-truth instances its own id (ids are kept across
sessions); for predicted fruit the ground-truth fruit it is tied to at an IoU level
(:mod:`fruitpipe.metrics.association`), exactly as the re-identification scores tie them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from fruitpipe.metrics.reid import chosen_previous, pair_labels, reid_counts
from fruitpipe.plots.style import OUTCOME_COLOURS, OUTCOME_LABELS, OUTCOMES, new_figure, save_png

RASTER_WIDTH = 600  # pixels of the scan image across the drawn section: about a scatter dot each


def outcomes(truth_previous: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """Per current fruit: CM, MM, FM, FN or TN (the counts of :func:`fruitpipe.metrics.reid.reid_counts`)."""
    gt = np.asarray(truth_previous, dtype=np.int64)
    pred = np.asarray(chosen, dtype=np.int64)
    return np.select(
        [(gt != 0) & (pred == gt), (gt != 0) & (pred != 0), (gt == 0) & (pred != 0), gt != 0],
        ["CM", "MM", "FM", "FN"],
        default="TN",
    )


def decisions(
    previous_ids: np.ndarray, current: pd.DataFrame, truth: np.ndarray, matches: pd.DataFrame
) -> pd.DataFrame:
    """One row per current fruit: its chosen and true previous id (0 = none) and the outcome.

    ``truth``: per current fruit, the ground-truth id of its own session it stands for (0 = none).
    """
    ids = current["fruit_id"].to_numpy(np.int64)
    chosen = chosen_previous(ids, matches)
    true_previous, _ = pair_labels(previous_ids, truth, chosen, np.zeros(0, np.int64), "reference")
    return pd.DataFrame(
        {
            "fruit_id": ids,
            "chosen": chosen,
            "true_previous": true_previous,
            "outcome": outcomes(true_previous, chosen),
        }
    )


@dataclass(frozen=True)
class Section:
    """The stretch of row drawn: x from ``start`` for ``length`` metres (length 0 = whole row)."""

    start: float | None
    length: float

    def bounds(self, x: np.ndarray) -> tuple[float, float]:
        lo = float(np.min(x)) if self.start is None else self.start
        hi = float(np.max(x)) if self.length <= 0 else lo + self.length
        return lo, hi


def plot_matches(
    previous: pd.DataFrame,
    current: pd.DataFrame,
    decided: pd.DataFrame,
    out: str | Path,
    title: str,
    section: Section,
    points_xyz: np.ndarray | None = None,
    points_rgb: np.ndarray | None = None,
    max_points: int = 150_000,
) -> None:
    """Write the top-down match picture of one session pair."""
    every_x = np.concatenate([current["x"].to_numpy(float), previous["x"].to_numpy(float)])
    if len(every_x) == 0 and points_xyz is not None and len(points_xyz):
        every_x = points_xyz[:, 0]
    lo, hi = section.bounds(every_x) if len(every_x) else (0.0, 1.0)
    margin = 0.02
    in_section = lambda frame: frame[(frame["x"] >= lo) & (frame["x"] <= hi)]  # noqa: E731
    cur, prev = in_section(current), in_section(previous)
    ys = np.concatenate([cur["y"].to_numpy(float), prev["y"].to_numpy(float)])
    y_lo, y_hi = (float(ys.min()), float(ys.max())) if len(ys) else (-0.1, 0.1)
    y_lo, y_hi = y_lo - 0.05, y_hi + 0.05
    width = 10.0
    height = float(np.clip(width * (y_hi - y_lo) / max(hi - lo + 2 * margin, 1e-6), 2.5, 9.0)) + 1.6
    fig, ax = new_figure(width, height)
    ax.set_facecolor("#f7f7f7")
    ax.grid(False)
    if points_xyz is not None and len(points_xyz):
        _draw_points(ax, points_xyz, points_rgb, (lo - margin, hi + margin, y_lo, y_hi), max_points)
    ax.add_collection(
        PatchCollection(
            [Circle((x, y), r) for x, y, r in prev[["x", "y", "radius"]].to_numpy()],
            facecolor="none",
            edgecolor="#6e6e6e",
            linewidth=1.0,
            linestyle="--",
            zorder=3,
        )
    )
    colours = np.clip(cur[["red", "green", "blue"]].to_numpy(float) / 255.0, 0, 1)
    ax.add_collection(
        PatchCollection(
            [Circle((x, y), r) for x, y, r in cur[["x", "y", "radius"]].to_numpy()],
            facecolor=colours,
            edgecolor="black",
            linewidth=0.6,
            alpha=0.9,
            zorder=4,
        )
    )
    where = previous.set_index("fruit_id")[["x", "y"]]
    mine = decided.set_index("fruit_id").loc[cur["fruit_id"].to_numpy(np.int64)]
    start = cur[["x", "y"]].to_numpy(float)
    section_counts = {}
    for outcome in OUTCOMES:
        chosen_rows = (mine["outcome"] == outcome).to_numpy()
        section_counts[outcome] = int(chosen_rows.sum())
        if outcome == "TN":
            tn = cur[chosen_rows]
            ax.add_collection(
                PatchCollection(
                    [Circle((x, y), r * 1.35) for x, y, r in tn[["x", "y", "radius"]].to_numpy()],
                    facecolor="none",
                    edgecolor=OUTCOME_COLOURS["TN"],
                    linewidth=2.0,
                    zorder=5,
                )
            )
            continue
        target = mine["true_previous" if outcome == "FN" else "chosen"].to_numpy(np.int64)[chosen_rows]
        ends = where.reindex(target).to_numpy(float)
        segments = np.stack([start[chosen_rows], ends], axis=1)
        ax.add_collection(
            LineCollection(
                segments,
                colors=OUTCOME_COLOURS[outcome],
                linewidths=2.2,
                linestyles=":" if outcome == "FN" else "-",
                zorder=6,
            )
        )
        ax.scatter(ends[:, 0], ends[:, 1], s=10, color=OUTCOME_COLOURS[outcome], zorder=7)
    ax.set_xlim(lo - margin, hi + margin)
    ax.set_ylim(y_lo, y_hi)
    ax.set_aspect("equal")
    ax.set_xlabel("along the row, x (m)")
    ax.set_ylabel("across the row, y (m)")
    totals = reid_counts(decided["true_previous"].to_numpy(), decided["chosen"].to_numpy())
    handles = [
        Line2D(
            [],
            [],
            color=OUTCOME_COLOURS[o],
            linewidth=2.2,
            linestyle=":" if o == "FN" else "-",
            marker="o" if o == "TN" else None,
            markerfacecolor="none",
            markersize=9,
            label=f"{OUTCOME_LABELS[o]}: {section_counts[o]} here / {totals[o]} in all",
        )
        for o in OUTCOMES
    ]
    handles += [
        Line2D(
            [],
            [],
            color="#6e6e6e",
            linestyle="--",
            marker="o",
            markerfacecolor="none",
            linewidth=0,
            markersize=9,
            label="previous session fruit (ground truth)",
        ),
        Line2D(
            [],
            [],
            color="black",
            marker="o",
            markerfacecolor="#c0504d",
            linewidth=0,
            markersize=9,
            label="current fruit (its mean colour)",
        ),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8)
    ax.set_title(f"{title}\nsection x = {lo:.2f} … {hi:.2f} m, seen from above")
    save_png(fig, out)


def _draw_points(
    ax: object,
    xyz: np.ndarray,
    rgb: np.ndarray | None,
    box: tuple[float, float, float, float],
    max_points: int,
) -> None:
    """The scan in the box seen from above, as one image: each pixel the colour of its highest
    point (of an even subsample). One image draws in milliseconds where a scatter of 10^5
    markers took a second per picture."""
    x0, x1, y0, y1 = box
    keep = (xyz[:, 0] >= x0) & (xyz[:, 0] <= x1) & (xyz[:, 1] >= y0) & (xyz[:, 1] <= y1)
    index = np.flatnonzero(keep)
    if len(index) > max_points:
        index = index[np.linspace(0, len(index) - 1, max_points).astype(np.int64)]
    pixel = (x1 - x0) / RASTER_WIDTH
    width, height = RASTER_WIDTH, max(1, int(np.ceil((y1 - y0) / pixel)))
    column = np.clip(((xyz[index, 0] - x0) / pixel).astype(np.int64), 0, width - 1)
    row = np.clip(((xyz[index, 1] - y0) / pixel).astype(np.int64), 0, height - 1)
    cell = row * width + column
    order = np.lexsort((xyz[index, 2], cell))  # by pixel, then height: each pixel's last is its top
    top = order[np.r_[cell[order][1:] != cell[order][:-1], True]] if len(order) else order
    colour = np.full((len(index), 3), 0x9A / 255.0) if rgb is None else np.asarray(rgb, float)[index] / 255.0
    image = np.zeros((height * width, 4))
    image[cell[top], :3] = colour[top]
    image[cell[top], 3] = 0.8  # as dark as the overlapping half-transparent dots it replaces
    ax.imshow(
        image.reshape(height, width, 4),
        origin="lower",
        extent=(x0, x0 + width * pixel, y0, y0 + height * pixel),
        interpolation="nearest",
        zorder=1,
    )
