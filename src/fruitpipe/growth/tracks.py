"""Chain per-pair matches into season-long tracks: one track id per physical fruit.

A pair's matches link each fruit of session t to a fruit of session t-1 (or to none).
Links are followed session by session; a fruit left unlinked may re-join a track that was
lost for at most ``max_gap`` sessions when its centre lies within ``gap_distance`` of the
track's last centre (greedy, nearest first), because a fruit hidden behind a leaf for one
week is the same fruit when it reappears.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from fruitpipe.settings import from_schema, section_defaults

TRACK_COLUMNS = ["track_id", "session", "fruit_id", "probability"]


@dataclass(frozen=True)
@from_schema(lambda: {k: section_defaults("growth")[k] for k in ("max_gap", "gap_distance")})
class GapRule:
    """How long and how far a lost track may be bridged."""

    max_gap: int  # sessions a fruit may be missed and still keep its track
    gap_distance: float  # metres between the last and the new centre


def chain_tracks(
    sessions: list[str],
    fruits: dict[str, pd.DataFrame],
    links: dict[str, pd.DataFrame],
    rule: GapRule = GapRule(),
) -> pd.DataFrame:
    """Assign a track id to every fruit of every session (sessions in time order).

    ``fruits[s]`` holds ``fruit_id, x, y, z``; ``links[s]`` (for every session but the first)
    holds ``fruit_id, previous_fruit_id`` (NaN/None = no match) and ``probability``.
    Track ids are 1, 2, ... in order of first appearance (fruit id order within a session),
    so the same inputs always give the same ids.
    """
    rows: list[tuple[int, str, int, float]] = []
    track_of: dict[str, dict[int, int]] = {}
    last_seen: dict[int, tuple[int, np.ndarray]] = {}  # track -> (session index, centre)
    next_track = 1
    for t, session in enumerate(sessions):
        table = fruits[session].sort_values("fruit_id")
        ids = table["fruit_id"].to_numpy(np.int64)
        centres = table[["x", "y", "z"]].to_numpy(float)
        assigned: dict[int, tuple[int, float]] = {}
        if t > 0 and session in links:
            previous = track_of[sessions[t - 1]]
            link = links[session]
            for fruit_id, prev_id, prob in zip(
                link["fruit_id"], link["previous_fruit_id"], link["probability"]
            ):
                if pd.notna(prev_id) and int(prev_id) in previous:
                    assigned[int(fruit_id)] = (
                        previous[int(prev_id)],
                        float(prob) if pd.notna(prob) else float("nan"),
                    )
        continued = {track for track, _ in assigned.values()}
        lost = [
            track
            for track, (seen, _) in last_seen.items()
            if track not in continued and 2 <= t - seen <= rule.max_gap + 1
        ]
        unlinked = [i for i, fruit_id in enumerate(ids) if int(fruit_id) not in assigned]
        for i, track in _bridge(centres, unlinked, lost, last_seen, rule.gap_distance):
            assigned[int(ids[i])] = (track, float("nan"))
        track_of[session] = {}
        for i, fruit_id in enumerate(ids):
            track, prob = assigned.get(int(fruit_id), (0, float("nan")))
            if track == 0:
                track, next_track = next_track, next_track + 1
            track_of[session][int(fruit_id)] = track
            last_seen[track] = (t, centres[i])
            rows.append((track, session, int(fruit_id), prob))
    return pd.DataFrame(rows, columns=TRACK_COLUMNS)


def _bridge(
    centres: np.ndarray,
    unlinked: list[int],
    lost: list[int],
    last_seen: dict[int, tuple[int, np.ndarray]],
    gate: float,
) -> list[tuple[int, int]]:
    """Greedy nearest-first pairing of unlinked fruit with lost tracks inside the gate."""
    if not unlinked or not lost:
        return []
    last = np.stack([last_seen[track][1] for track in lost])
    dist = np.linalg.norm(centres[unlinked][:, None, :] - last[None, :, :], axis=2)
    pairs = []
    order = np.argsort(dist, axis=None, kind="stable")
    used_fruit, used_track = set(), set()
    for flat in order:
        a, b = divmod(int(flat), len(lost))
        if dist[a, b] > gate:
            break
        if a in used_fruit or b in used_track:
            continue
        used_fruit.add(a)
        used_track.add(b)
        pairs.append((unlinked[a], lost[b]))
    return pairs
