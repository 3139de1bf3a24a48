"""Track scores on a hand-made season of three GT fruit."""

import pandas as pd

from fruitpipe.metrics.tracking import score_tracks


def test_whole_tracks_switches_and_fragmentations():
    sessions = ["w1", "w2", "w3", "w4"]
    presence = pd.DataFrame([(s, g) for g in (1, 2, 3) for s in sessions], columns=["session", "gt_id"])
    observed = pd.DataFrame(
        [
            # fruit 1: one track throughout -> whole
            ("w1", 1, 10),
            ("w2", 1, 10),
            ("w3", 1, 10),
            ("w4", 1, 10),
            # fruit 2: track 20, then 21 from w3 -> one ID switch
            ("w1", 2, 20),
            ("w2", 2, 20),
            ("w3", 2, 21),
            ("w4", 2, 21),
            # fruit 3: missed in w2, found again by the same track -> one fragmentation, not whole
            ("w1", 3, 30),
            ("w3", 3, 30),
            ("w4", 3, 30),
        ],
        columns=["session", "gt_id", "track_id"],
    )
    scores = score_tracks(presence, observed, sessions)
    assert scores == {"gt_fruit": 3, "whole_track_pct": 100 / 3, "id_switches": 1, "fragmentations": 1}


def test_no_ground_truth_is_well_defined():
    empty = pd.DataFrame(columns=["session", "gt_id"])
    scores = score_tracks(empty, pd.DataFrame(columns=["session", "gt_id", "track_id"]), ["w1"])
    assert scores == {"gt_fruit": 0, "whole_track_pct": 0.0, "id_switches": 0, "fragmentations": 0}
