"""Growth curves of a sample of tracks: fitted radius and ripeness over the season."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd

from fruitpipe.plots.style import new_figure, placeholder, save_png


def sample_tracks(fruits: pd.DataFrame, count: int, seed: int) -> list[int]:
    """Up to ``count`` track ids seen in at least two sessions (the longest first), seeded."""
    sizes = fruits.groupby("track_id")["session"].nunique()
    candidates = sizes[sizes >= 2]
    if candidates.empty:
        return []
    rng = np.random.default_rng(seed)
    # A random key breaks ties between equally long tracks, so the sample is spread along the row.
    order = pd.DataFrame(
        {"track_id": candidates.index, "length": candidates.to_numpy(), "key": rng.random(len(candidates))}
    )
    chosen = order.sort_values(["length", "key"], ascending=[False, True], kind="stable").head(count)
    return sorted(int(t) for t in chosen["track_id"])


def plot_growth(fruits: pd.DataFrame, out: str | Path, count: int, seed: int) -> None:
    """Radius (mm) and ripeness index against date for a seeded sample of tracks."""
    tracks = sample_tracks(fruits, count, seed)
    fig, axes = new_figure(11, 4.2, ncols=2, squeeze=False)
    radius_ax, ripe_ax = axes[0]
    if not tracks:
        placeholder(radius_ax, "no track seen in two or more sessions")
        placeholder(ripe_ax, "")
    else:
        palette = matplotlib.colormaps["tab20"]
        colours = [palette(i % 20) for i in range(len(tracks))]
        for track, colour in zip(tracks, colours):
            mine = fruits[fruits["track_id"] == track].sort_values("date", kind="stable")
            dates = pd.to_datetime(mine["date"])
            radius_ax.plot(dates, mine["radius_mm"], "-o", color=colour, markersize=4, label=f"track {track}")
            ripe_ax.plot(dates, mine["ripeness_index"], "-o", color=colour, markersize=4)
        radius_ax.set_ylabel("fitted radius (mm)")
        ripe_ax.set_ylabel("ripeness index (0 green … 1 red)")
        ripe_ax.set_ylim(0, 1)
        sessions = fruits.drop_duplicates("date").sort_values("date", kind="stable")
        for ax in (radius_ax, ripe_ax):
            ax.set_xticks(
                pd.to_datetime(sessions["date"]),
                [f"{s}\n{d}" for s, d in zip(sessions["session"], sessions["date"])],
            )
            ax.set_xlabel("session and scan date")
        radius_ax.legend(loc="upper left", fontsize=7, ncol=2, frameon=False)
    fig.suptitle(f"Growth of {len(tracks)} sampled tracks (of {fruits['track_id'].nunique()})")
    fig.tight_layout()
    save_png(fig, out)
