"""Scores of whole tracks against ground truth (MOT-style), for the season-long view.

Input: for every session, which GT fruit each observed track stands for. A GT fruit's
history is the sessions in which it exists in the ground truth (in time order):
- *whole* when it was observed in every one of them, always by the same track;
- an *ID switch* when two consecutive observations of it carry different tracks;
- a *fragmentation* when it goes from observed to unobserved and back.

Beside these, the field's standard scores come from ``trackeval`` (the reference
implementation of HOTA), so they compare with published trackers: the season is one
sequence, each session one frame, GT fruit ids and track ids the two sides' identities,
and the IoU of a (GT fruit, predicted fruit) pair their similarity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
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


@dataclass(frozen=True)
class Frame:
    """One session seen as a MOT frame."""

    gt_ids: np.ndarray  # (G,) GT fruit present in the session
    track_ids: np.ndarray  # (T,) track of every predicted fruit, each track at most once
    similarity: np.ndarray  # (G, T) IoU of each (GT fruit, predicted fruit); 1 for the same GT fruit


def trackeval_scores(frames: list[Frame], threshold: float = 0.5) -> dict[str, float]:
    """HOTA, DetA, AssA, LocA (each the mean over TrackEval's 19 alpha levels), IDF1 (all in %)
    and IDSW of one season; ``threshold`` is the IoU a detection needs for IDF1 and IDSW.
    """
    from trackeval.metrics import CLEAR, HOTA, Identity

    data = _sequence(frames)
    hota = HOTA().eval_sequence(data)
    identity = Identity({"THRESHOLD": threshold, "PRINT_CONFIG": False}).eval_sequence(data)
    clear = CLEAR({"THRESHOLD": threshold, "PRINT_CONFIG": False}).eval_sequence(data)
    return {
        "hota": 100.0 * float(np.mean(hota["HOTA"])),
        "deta": 100.0 * float(np.mean(hota["DetA"])),
        "assa": 100.0 * float(np.mean(hota["AssA"])),
        "loca": 100.0 * float(np.mean(hota["LocA"])),
        "idf1": 100.0 * float(identity["IDF1"]),
        "idsw": int(clear["IDSW"]),
    }


def _sequence(frames: list[Frame]) -> dict:
    """TrackEval's per-sequence input: ids renumbered 0..n-1 over the season, as its datasets do."""
    gt_all = np.unique(np.concatenate([np.zeros(0, np.int64), *(f.gt_ids for f in frames)]))
    tracks_all = np.unique(np.concatenate([np.zeros(0, np.int64), *(f.track_ids for f in frames)]))
    gt_ids = [np.searchsorted(gt_all, f.gt_ids).astype(np.int64) for f in frames]
    tracker_ids = [np.searchsorted(tracks_all, f.track_ids).astype(np.int64) for f in frames]
    return {
        "num_timesteps": len(frames),
        "num_gt_ids": len(gt_all),
        "num_tracker_ids": len(tracks_all),
        "num_gt_dets": sum(len(ids) for ids in gt_ids),
        "num_tracker_dets": sum(len(ids) for ids in tracker_ids),
        "gt_ids": gt_ids,
        "tracker_ids": tracker_ids,
        "similarity_scores": [
            np.asarray(f.similarity, np.float64).reshape(len(g), len(t))
            for f, g, t in zip(frames, gt_ids, tracker_ids)
        ],
    }
