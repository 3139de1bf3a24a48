"""Panoptic quality against hand-computed cases (including the issue's check case)."""

import numpy as np
import pytest

from fruitpipe.metrics.panoptic import PanopticEvaluator, panoptic_scores, scores_rows


def check_case():
    gt = np.array([0] * 200 + [7] * 40 + [9] * 30 + [12] * 10)
    pred = np.zeros(280, np.int64)
    pred[200:235] = 1
    pred[0:5] = 1
    pred[240:254] = 2
    pred[254:270] = 3
    pred[270:280] = 4
    pred[5:30] = 5
    return gt, pred


def test_issue_check_case():
    s = panoptic_scores(*check_case())
    assert s["average"].pq == pytest.approx(0.744793, abs=1e-6)
    assert s["average"].sq == pytest.approx(0.799819, abs=1e-6)
    assert s["average"].rq == pytest.approx(0.928571, abs=1e-6)
    assert s["fruit"].iou == pytest.approx(0.681818, abs=1e-6)
    assert s["background"].iou == pytest.approx(0.829268, abs=1e-6)
    # By hand: fruit TP = {7~1 (35/45), 9~3 (16/30), 12~4 (10/10)}, FP = {5} (25 pts);
    # pred 2 (14 pts) is unmatched but under 20 points, so it is ignored.
    assert s["fruit"].rq == pytest.approx(3 / 3.5)
    assert s["fruit"].sq == pytest.approx((35 / 45 + 16 / 30 + 1.0) / 3)


def test_perfect_prediction_with_relabelled_ids():
    gt = np.array([0] * 50 + [3] * 25 + [8] * 25)
    pred = np.array([0] * 50 + [1] * 25 + [2] * 25)
    s = panoptic_scores(gt, pred)
    for name in ("background", "fruit", "average"):
        assert (s[name].pq, s[name].iou) == (1.0, 1.0)


def test_merged_fruit_is_one_false_positive_and_two_false_negatives():
    gt = np.array([0] * 100 + [1] * 30 + [2] * 30)
    pred = np.array([0] * 100 + [5] * 60)  # IoU 0.5 with each: not a match (needs > 0.5)
    s = panoptic_scores(gt, pred)
    assert s["fruit"].rq == 0.0 and s["fruit"].pq == 0.0
    assert s["fruit"].iou == 1.0


def test_accumulation_equals_concatenation():
    gt, pred = check_case()
    ev = PanopticEvaluator()
    ev.add(gt, pred)
    ev.add(gt, pred + (pred > 0) * 10)
    both = panoptic_scores(
        np.concatenate([gt, gt + (gt > 0) * 100]), np.concatenate([pred, pred + (pred > 0) * 10])
    )
    assert ev.scores()["average"].pq == pytest.approx(both["average"].pq)


def test_rows_in_percent():
    rows = scores_rows(panoptic_scores(*check_case()), session="s", method="m")
    assert [r["class"] for r in rows] == ["background", "fruit", "average"]
    assert rows[2]["PQ"] == pytest.approx(74.4793, abs=1e-4)
    assert rows[0]["session"] == "s"


def test_length_mismatch_is_an_error():
    with pytest.raises(ValueError):
        panoptic_scores(np.zeros(3), np.zeros(4))
