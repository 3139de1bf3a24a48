"""mF1 against the IoU level that ties predicted fruit to ground truth, per method.

One panel per protocol (``reference`` skips ground-truth fruit that segmentation missed,
``strict`` counts them as missed matches). The matcher's score on ground-truth fruit is
drawn at the left as a diamond: the ceiling the predicted-fruit scores are read against.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from fruitpipe.plots.reid_series import level_label, series_table
from fruitpipe.plots.style import (
    instance_style,
    method_colour,
    method_label,
    new_figure,
    placeholder,
    save_png,
)


def plot_levels(rows: pd.DataFrame, out: str | Path, protocols: list[str], score: str = "mF1") -> None:
    """Write the level plot of ``rows`` (pooled ``all`` rows of every protocol) to ``out``."""
    fig, axes = new_figure(5.2 * len(protocols), 4.2, ncols=len(protocols), squeeze=False, sharey=True)
    for ax, protocol in zip(axes[0], protocols):
        levels, series = series_table(rows[rows["protocol"] == protocol])
        if not series:
            placeholder(ax, f"no {protocol} scores")
            continue
        positions = {lv: i for i, lv in enumerate(levels)}
        methods = list(dict.fromkeys(m for m, _ in series))
        instances_known = list(dict.fromkeys(i for _, i in series))
        for (method, instances), points in series.items():
            colour = method_colour(method, methods)
            label = method_label(method) + ("" if instances == "ground_truth" else f" · {instances}")
            iou = [lv for lv in levels if lv != "GT" and lv in points]
            if iou:
                ax.plot(
                    [positions[lv] for lv in iou],
                    [float(points[lv][score]) for lv in iou],
                    instance_style(instances, instances_known),
                    color=colour,
                    marker="o",
                    linewidth=1.8,
                    label=label,
                )
            if "GT" in points:
                ax.plot(
                    [positions["GT"]],
                    [float(points["GT"][score])],
                    "D",
                    color=colour,
                    markersize=8,
                    markeredgecolor="black",
                    label=None if iou else label,
                )
        ax.set_xticks(np.arange(len(levels)), [level_label(lv).replace(" ", "\n", 1) for lv in levels])
        ax.set_xlim(-0.5, len(levels) - 0.5)
        ax.set_ylim(0, 100)
        ax.set_title(f"{protocol} protocol")
        ax.legend(loc="lower left", frameon=False)
    axes[0][0].set_ylabel(f"{score} (%)")
    fig.supxlabel(
        "◆ the matcher on ground-truth fruit;  ● on predicted fruit, tied to ground truth at IoU > level",
        fontsize=9,
    )
    fig.suptitle(f"Re-identification {score} by level, all evaluated pairs pooled")
    fig.tight_layout()
    save_png(fig, out)
