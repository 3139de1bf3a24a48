"""Panoptic quality of each segmenter on each labelled session (grouped bars)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from fruitpipe.plots.style import FALLBACK_COLOURS, new_figure, placeholder, save_png

SEGMENTER_COLOURS = {"minkpanoptic": "#1b6ca8", "classical": "#e08a1e"}
SEGMENTER_LABELS = {"minkpanoptic": "learned (sparse U-Net)", "classical": "classical baseline"}
CLASS_ORDER = ["fruit", "background", "average"]


def plot_segmentation(rows: pd.DataFrame, out: str | Path, sessions: list[str] | None = None) -> None:
    """PQ per session (x), segmenter (bar) and class (panel); ``sessions`` fixes the x order."""
    classes = [c for c in CLASS_ORDER if c in set(rows["class"])] + sorted(
        set(rows["class"]) - set(CLASS_ORDER)
    )
    if rows.empty:
        fig, ax = new_figure(6, 3)
        placeholder(ax, "no segmentation scores (no labelled session scored)")
        fig.suptitle("Segmentation panoptic quality")
        save_png(fig, out)
        return
    sessions = [s for s in (sessions or []) if s in set(rows["session"])] or list(
        dict.fromkeys(rows["session"])
    )
    methods = list(dict.fromkeys(rows["method"]))
    fig, axes = new_figure(
        max(4.0, 1.1 * len(sessions) * len(methods) / 2 + 2.5) * len(classes) / 1.6,
        4.0,
        ncols=len(classes),
        squeeze=False,
        sharey=True,
    )
    width = 0.8 / len(methods)
    x = np.arange(len(sessions))
    for ax, cls in zip(axes[0], classes):
        mine = rows[rows["class"] == cls]
        for k, method in enumerate(methods):
            values = [mine[(mine["session"] == s) & (mine["method"] == method)]["PQ"] for s in sessions]
            heights = [float(v.iloc[0]) if len(v) else np.nan for v in values]
            colour = SEGMENTER_COLOURS.get(method, FALLBACK_COLOURS[k % len(FALLBACK_COLOURS)])
            bars = ax.bar(
                x + (k - (len(methods) - 1) / 2) * width,
                heights,
                width * 0.95,
                color=colour,
                label=SEGMENTER_LABELS.get(method, method),
            )
            ax.bar_label(bars, fmt="%.0f", fontsize=7, padding=1)
        ax.set_xticks(x, sessions)
        ax.set_ylim(0, 105)
        ax.set_title(f"{cls}")
        ax.set_xlabel("session")
    axes[0][0].set_ylabel("PQ (%)")
    axes[0][0].legend(loc="upper left", frameon=False, fontsize=8)
    fig.suptitle("Segmentation panoptic quality (PQ) per session")
    fig.tight_layout()
    save_png(fig, out)
