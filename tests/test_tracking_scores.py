"""HOTA, IDF1 and IDSW from TrackEval on a hand-made three-week season, against arithmetic by hand.

The season: GT fruit A and B in weeks w1-w3, each three points; two background points.
Predicted fruit (ids 11, 12 | 21, 22, 23 | 31, 32, 33):
- A is found exactly every week; its w3 fruit is not linked back, so A switches track in w3;
- B is found exactly in w1 and w3; in w2 the fruit holds two of B's three points (IoU 2/3);
- a false fruit on the two background points appears in w2 and is linked on to w3.
Tracks (chain_tracks numbers them by first appearance): T1 = A w1-w2, T2 = B w1-w3, T3 = the
false fruit w2-w3, T4 = A w3. Counts: 6 GT detections, 8 tracker detections.
"""

import math

import numpy as np
import pandas as pd
import pytest

from fruitpipe.cli import main
from fruitpipe.io.fruits import fruits_from_points, write_fruits
from fruitpipe.io.instances import write_instances
from fruitpipe.io.matches import matches_frame, write_matches
from fruitpipe.io.points import PointTable, write_points

GT_LABELS = np.array([1, 1, 1, 2, 2, 2, 0, 0])  # A, B, background
XYZ = np.array(
    [[0, 0, 0], [0, 0.01, 0], [0.01, 0, 0], [1, 0, 0], [1, 0.01, 0], [1.01, 0, 0], [2, 0, 0], [2, 0.01, 0]]
)
PREDICTED = {
    "w1": np.array([11, 11, 11, 12, 12, 12, 0, 0]),
    "w2": np.array([21, 21, 21, 22, 22, 0, 23, 23]),
    "w3": np.array([31, 31, 31, 32, 32, 32, 33, 33]),
}
LINKS = {"w2": ([21, 22, 23], [11, 12, -1]), "w3": ([31, 32, 33], [-1, 22, 23])}  # (fruit, previous)
SESSIONS = ["w1", "w2", "w3"]


def write_season(tmp_path, links=LINKS, predicted=True):
    """Point, fruit, instance and link files of the season; returns the `fruitpipe growth tracking` argv."""
    argv = {"--points": [], "--fruits": [], "--instances": []}
    for session in SESSIONS:
        labels = PREDICTED[session] if predicted else GT_LABELS
        rgb = np.full((len(XYZ), 3), 128, np.uint8)
        points = PointTable(XYZ.astype(np.float64), rgb, instance=GT_LABELS.astype(np.uint32))
        write_points(tmp_path / f"{session}.points.parquet", points)
        write_fruits(tmp_path / f"{session}.fruits.parquet", fruits_from_points(points.xyz, rgb, labels))
        write_instances(tmp_path / f"{session}.instances.parquet", labels, np.ones(len(labels)))
        for flag, suffix in (("--points", "points"), ("--fruits", "fruits"), ("--instances", "instances")):
            argv[flag].append(tmp_path / f"{session}.{suffix}.parquet")
    link_files = []
    for session, (fruit, previous) in links.items():
        write_matches(
            tmp_path / f"{session}.links.parquet", matches_frame(fruit, previous, np.ones(len(fruit)))
        )
        link_files.append(tmp_path / f"{session}.links.parquet")
    if not predicted:
        del argv["--instances"]
    out = tmp_path / "tracking.csv"
    args = [
        "growth",
        "tracking",
        "--session",
        *SESSIONS,
        "--instances-name",
        "seg",
        "--method",
        "m",
        *link_files,
    ]
    for flag, files in argv.items():
        args += [flag, *files]
    return [str(a) for a in [*args, "--out", out]], out


def test_trackeval_scores_match_the_arithmetic(tmp_path):
    argv, out = write_season(tmp_path)
    assert main(argv) == 0
    row = pd.read_csv(out).iloc[0]

    # HOTA sweeps alpha = 0.05, 0.10, ..., 0.95 (19 levels) and reports the mean of each score.
    # A detection pairs at alpha when its IoU >= alpha: B's w2 fruit (IoU 2/3) pairs at the 13 levels
    # 0.05..0.65 and not at the 6 levels 0.70..0.95; every other true pair has IoU 1.
    #
    # Low alpha: TP = 6 (all GT detections), FN = 0, FP = 2 (the false fruit in w2, w3).
    #   DetA = TP / (TP + FN + FP) = 6 / 8 = 3/4.
    #   Per matched pair (GT, track): TPA / (|GT dets| + |track dets| - TPA)
    #     (A, T1): 2 / (3 + 2 - 2) = 2/3 for 2 TPs; (A, T4): 1 / (3 + 1 - 1) = 1/3 for 1 TP;
    #     (B, T2): 3 / (3 + 3 - 3) = 1 for 3 TPs.
    #   AssA = (2 * 2/3 + 1 * 1/3 + 3 * 1) / 6 = (14/3) / 6 = 7/9.
    #   LocA = mean IoU of the TPs = (5 * 1 + 2/3) / 6 = 17/18.
    # High alpha: B's w2 fruit no longer pairs: TP = 5, FN = 1, FP = 3; DetA = 5/9.
    #     (A, T1): 2/3 for 2 TPs; (A, T4): 1/3 for 1 TP; (B, T2): 2 / (3 + 3 - 2) = 1/2 for 2 TPs.
    #   AssA = (2 * 2/3 + 1/3 + 2 * 1/2) / 5 = (8/3) / 5 = 8/15; LocA = 1.
    # HOTA_alpha = sqrt(DetA * AssA): sqrt(3/4 * 7/9) = sqrt(7/12) low, sqrt(5/9 * 8/15) = sqrt(8/27) high.
    low, high = 13 / 19, 6 / 19
    assert row["hota"] == pytest.approx(100 * (low * math.sqrt(7 / 12) + high * math.sqrt(8 / 27)), abs=1e-4)
    assert row["deta"] == pytest.approx(100 * (low * 3 / 4 + high * 5 / 9), abs=1e-4)
    assert row["assa"] == pytest.approx(100 * (low * 7 / 9 + high * 8 / 15), abs=1e-4)
    assert row["loca"] == pytest.approx(100 * (low * 17 / 18 + high * 1), abs=1e-4)
    assert row["hota"] == pytest.approx(69.4468, abs=1e-4)  # 100 * (13 * 0.76376 + 6 * 0.54433) / 19

    # IDF1 (a detection counts at IoU >= 0.5): the best one-to-one map of GT fruit to tracks is
    # A -> T1 (2 weeks), B -> T2 (3 weeks): IDTP = 5, IDFN = 6 - 5 = 1 (A in w3),
    # IDFP = 8 - 5 = 3 (T3 twice, T4 once); IDF1 = 2 IDTP / (2 IDTP + IDFN + IDFP) = 10 / 14 = 5/7.
    assert row["idf1"] == pytest.approx(100 * 5 / 7, abs=1e-4)
    # IDSW: A goes from T1 to T4 in w3, once.
    assert row["idsw"] == 1

    # The whole-track view beside them: B is one track throughout, A is not.
    assert (row["gt_fruit"], row["whole_track_pct"], row["id_switches"], row["fragmentations"]) == (
        2,
        50,
        1,
        0,
    )


def test_ground_truth_fruit_followed_perfectly_score_full_marks(tmp_path):
    # GT fruit as instances: a predicted fruit is the GT fruit of the same id (similarity 1).
    argv, out = write_season(
        tmp_path, links={"w2": ([1, 2], [1, 2]), "w3": ([1, 2], [1, 2])}, predicted=False
    )
    assert main(argv) == 0
    row = pd.read_csv(out).iloc[0]
    assert [row[c] for c in ("hota", "deta", "assa", "loca", "idf1", "idsw")] == [100, 100, 100, 100, 100, 0]
    assert row["whole_track_pct"] == 100


def test_links_that_merge_two_fruit_into_one_track_are_refused(tmp_path, capsys):
    argv, out = write_season(tmp_path, links={"w2": ([21, 22, 23], [11, 11, -1]), "w3": LINKS["w3"]})
    assert main(argv) == 2
    assert "--method m: links give two fruit of w2 one track" in capsys.readouterr().err
    assert not out.exists()
