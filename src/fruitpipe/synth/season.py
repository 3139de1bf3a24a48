"""A whole synthetic season in memory: every session's scans, truth and bookkeeping."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitpipe.io.points import PointTable
from fruitpipe.log import progress, timed
from fruitpipe.synth.params import SynthParams, planned_sessions
from fruitpipe.synth.scanner import Light, Scan, misalignment, scan_session, to_frame
from fruitpipe.synth.scene import FruitPose, simulate


@dataclass
class Session:
    """One weekly scan: what the scanner wrote, plus the truth kept for tests."""

    name: str
    date: str
    role: str
    format: str  # e57 | ply | las | laz
    scans: list[Scan]
    to_row: np.ndarray  # 4x4: session file frame -> row frame (identity when aligned)
    fruits: list[FruitPose]
    new_ids: list[int]
    harvested_ids: list[int]
    light: Light

    def points(self) -> PointTable:
        """All scans in the file frame, concatenated in scan order (the file's point order)."""
        return PointTable(
            xyz=np.concatenate([to_frame(s.pose, s.local) for s in self.scans]),
            rgb=np.concatenate([s.rgb for s in self.scans]),
            intensity=np.concatenate([s.intensity for s in self.scans]),
            instance=np.concatenate([s.instance for s in self.scans]),
            metadata={"session": self.name, "source": "fruitpipe synth"},
        )


@dataclass
class Season:
    params: SynthParams
    seed: int
    sessions: list[Session]


def generate_season(params: SynthParams, seed: int) -> Season:
    """Simulate the row over the season and scan every session (deterministic for a seed)."""
    # separate streams: the scene, each session's scan, each session's misalignment; so turning
    # misalignment on moves the points rigidly and changes nothing else
    root = np.random.SeedSequence(seed)
    streams = root.spawn(1 + params.n_sessions)
    misalign_streams = np.random.SeedSequence(entropy=root.entropy, spawn_key=(1 << 20,)).spawn(
        params.n_sessions
    )
    with timed(f"simulating {params.n_sessions} sessions of a {params.row_length:g} m row"):
        scenes = simulate(params, np.random.default_rng(streams[0]))
    plan = planned_sessions(params)
    sessions = []
    jobs = list(zip(scenes, streams[1:], misalign_streams))
    for scene, stream, misalign_stream in progress(jobs, desc="scanning", total=len(jobs)):
        planned = plan[scene.index]
        name = planned.name
        to_row = misalignment(params, np.random.default_rng(misalign_stream))
        with timed(f"scanning {name} ({len(scene.fruits)} fruit)"):
            scans, light = scan_session(scene, params, np.random.default_rng(stream), to_row)
        sessions.append(
            Session(
                name=name,
                date=planned.date,
                role=planned.role,
                format=planned.format,
                scans=scans,
                to_row=to_row,
                fruits=scene.fruits,
                new_ids=scene.new_ids,
                harvested_ids=scene.harvested_ids,
                light=light,
            )
        )
    return Season(params, seed, sessions)
