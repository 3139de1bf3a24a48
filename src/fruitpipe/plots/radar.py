"""Radar of F1p, F1n and mF1 per level and method, like the paper's re-identification figure.

One radar per score; spokes are the levels (ground-truth fruit, then each IoU threshold
tying predicted fruit to ground truth), one polygon per matcher and instances source.
With fewer than three levels a radar of levels says nothing, so the spokes become the
three scores instead, one radar per level.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from fruitpipe.plots.reid_series import SCORES, level_label, series_table
from fruitpipe.plots.style import (
    instance_style,
    method_colour,
    method_label,
    new_figure,
    placeholder,
    save_png,
)


def plot_radar(rows: pd.DataFrame, out: str | Path, title: str) -> None:
    """Write the radar PNG of ``rows`` (one protocol, pooled over pairs) to ``out``."""
    levels, series = series_table(rows)
    if not series:
        fig, ax = new_figure(6, 3)
        placeholder(ax, "no re-identification scores to draw")
        fig.suptitle(title)
        save_png(fig, out)
        return
    by_level = len(levels) >= 3
    panels = list(SCORES) if by_level else levels
    spokes = [level_label(lv) for lv in levels] if by_level else list(SCORES)
    fig, axes = new_figure(
        4.2 * len(panels), 4.8, ncols=len(panels), subplot_kw={"projection": "polar"}, squeeze=False
    )
    angles = np.linspace(0, 2 * np.pi, len(spokes), endpoint=False)
    methods = list(dict.fromkeys(m for m, _ in series))
    instances_known = list(dict.fromkeys(i for _, i in series))
    for ax, panel in zip(axes[0], panels):
        for (method, instances), points in series.items():
            if by_level:
                values = [float(points[lv][panel]) if lv in points else np.nan for lv in levels]
            else:
                values = [float(points[panel][s]) if panel in points else np.nan for s in SCORES]
            closed = np.append(values, values[0])
            label = method_label(method) + ("" if instances == "ground_truth" else f" · {instances}")
            ax.plot(
                np.append(angles, angles[0]),
                closed,
                instance_style(instances, instances_known),
                color=method_colour(method, methods),
                linewidth=1.8,
                marker="o",
                markersize=3.5,
                label=label,
            )
            ax.fill(
                np.append(angles, angles[0]),
                np.nan_to_num(closed),
                color=method_colour(method, methods),
                alpha=0.07,
            )
        ax.set_xticks(angles, spokes)
        ax.set_ylim(0, 100)
        ax.set_yticks([20, 40, 60, 80, 100], ["20", "40", "60", "80", "100 %"], fontsize=7, color="#555555")
        ax.set_title(panel if by_level else level_label(panel), pad=18, fontweight="bold")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        loc="lower center",
        ncol=min(4, len(labels)),
        frameon=False,
        bbox_to_anchor=(0.5, -0.02),
    )
    fig.suptitle(title, y=1.02)
    fig.subplots_adjust(bottom=0.18, wspace=0.45)
    save_png(fig, out)
