"""Scores of whole tracks against ground truth (MOT-style), for the season-long view.

Input: for every session, which GT fruit each observed track stands for. A GT fruit's
history is the sessions in which it exists in the ground truth (in time order):
- *whole* when it was observed in every one of them, always by the same track;
- an *ID switch* when two consecutive observations of it carry different tracks;
- a *fragmentation* when it goes from observed to unobserved and back.
"""

from __future__ import annotations

import pandas as pd


def score_tracks(gt_presence: pd.DataFrame, observed: pd.DataFrame, sessions: list[str]) -> dict[str, float]:
    """``gt_presence``: rows (session, gt_id) of GT fruit that exist; ``observed``: rows
    (session, gt_id, track_id) of tracks tied to a GT fruit (one row per GT fruit and session).
    Returns the number of GT fruit, the percentage with a whole track, ID switches, fragmentations.
    """
    order = {s: i for i, s in enumerate(sessions)}
    seen = {(r.session, int(r.gt_id)): int(r.track_id) for r in observed.itertuples()}
    whole = switches = fragments = 0
    histories = gt_presence.assign(_o=gt_presence["session"].map(order)).sort_values("_o")
    groups = histories.groupby("gt_id", sort=True)["session"]
    for gt_id, present in groups:
        tracks = [seen.get((s, int(gt_id))) for s in present]
        observed_tracks = [t for t in tracks if t is not None]
        if observed_tracks and len(observed_tracks) == len(tracks) and len(set(observed_tracks)) == 1:
            whole += 1
        switches += sum(a != b for a, b in zip(observed_tracks, observed_tracks[1:]))
        gaps = [t is not None for t in tracks]
        fragments += sum(
            1 for i in range(1, len(gaps) - 1) if gaps[i - 1] and not gaps[i] and any(gaps[i + 1 :])
        )
    n = groups.ngroups
    return {
        "gt_fruit": n,
        "whole_track_pct": 100.0 * whole / n if n else 0.0,
        "id_switches": switches,
        "fragmentations": fragments,
    }
