"""Shared look of the report's figures, and the one way they are written.

Colours are fixed per method and per re-identification outcome, so a method has the same
colour in every figure. The outcome colours follow the paper's match pictures: correct
match green, wrong match red; the two no-match mistakes and the correct no-match get
their own colours so every decision can be told apart.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display, same pixels everywhere

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from fruitpipe.io.atomic import atomic_path  # noqa: E402

DPI = 120
METHOD_COLOURS = {"attention": "#1b6ca8", "nn": "#e08a1e", "riccardi": "#6a3d9a"}
FALLBACK_COLOURS = ["#2a9d8f", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]
INSTANCE_STYLES = {"ground_truth": "-", "minkpanoptic": "-", "classical": "--"}
FALLBACK_STYLES = [":", "-."]
METHOD_LABELS = {"attention": "learned (attention)", "nn": "nearest neighbour", "riccardi": "Riccardi et al."}

OUTCOMES = ("CM", "MM", "FM", "FN", "TN")
OUTCOME_COLOURS = {"CM": "#2ca02c", "MM": "#d62728", "FM": "#ff7f0e", "FN": "#9467bd", "TN": "#17becf"}
OUTCOME_LABELS = {
    "CM": "correct match",
    "MM": "wrong match (other fruit)",
    "FM": "wrong match (fruit is new)",
    "FN": "missed match (dotted: true fruit)",
    "TN": "correct no-match (new fruit)",
}

RC = {
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
}
matplotlib.rcParams.update(RC)


def method_colour(method: str, known: list[str]) -> str:
    """The method's fixed colour; unknown methods take the fallback colours in ``known`` order."""
    if method in METHOD_COLOURS:
        return METHOD_COLOURS[method]
    others = [m for m in known if m not in METHOD_COLOURS]
    return FALLBACK_COLOURS[others.index(method) % len(FALLBACK_COLOURS)] if method in others else "#333333"


def instance_style(instances: str, known: list[str]) -> str:
    """Line style of an instances source (ground truth and the learned segmenter solid)."""
    if instances in INSTANCE_STYLES:
        return INSTANCE_STYLES[instances]
    others = [i for i in known if i not in INSTANCE_STYLES]
    return FALLBACK_STYLES[others.index(instances) % len(FALLBACK_STYLES)] if instances in others else ":"


def method_label(method: str) -> str:
    return METHOD_LABELS.get(method, method)


def new_figure(width: float, height: float, **subplots: object) -> tuple[Figure, object]:
    """A figure with the report's style and its axes (``plt.subplots`` arguments)."""
    return plt.subplots(figsize=(width, height), dpi=DPI, **subplots)


def placeholder(ax: object, message: str) -> None:
    """An empty panel that says why it is empty."""
    ax.set_axis_off()
    ax.text(
        0.5,
        0.5,
        message,
        ha="center",
        va="center",
        fontsize=11,
        color="#555555",
        wrap=True,
        transform=ax.transAxes,
    )


def save_png(fig: Figure, path: str | Path) -> None:
    """Write the figure as PNG atomically, without a timestamp (same inputs, same bytes)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
