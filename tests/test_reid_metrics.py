"""Re-id protocol: the issue's check vectors, IoU by hand and against oracles, hand scenes."""

import numpy as np
import pandas as pd
import pytest

from fruitpipe.io.matches import matches_frame
from fruitpipe.metrics.association import (
    associate,
    ball_intersection_volume,
    point_iou,
    sphere_iou,
    sphere_iou_pairs,
    tie_predictions,
)
from fruitpipe.metrics.reid import (
    ROW_COLUMNS,
    chosen_previous,
    evaluate_ground_truth,
    evaluate_predicted,
    pair_labels,
    reid_counts,
    reid_scores,
    reported_scores,
)

KEYS = {"method": "nn", "instances": "seg", "level": "0.10", "session": "w2", "iou_mode": "points"}


def test_check_vector():
    counts = reid_counts([0, 0, 1, 2, 3, 3, 0, 4], [0, 2, 1, 3, 0, 3, 0, 1])
    assert counts == {"CM": 2, "MM": 2, "FM": 1, "TN": 2, "FN": 1}
    scores = reid_scores(counts)
    assert scores["F1p"] == pytest.approx(0.5)
    assert scores["F1n"] == pytest.approx(0.666667, abs=1e-6)
    assert scores["mF1"] == pytest.approx(0.583333, abs=1e-6)


def test_zero_denominators_score_zero_for_objectives():
    assert reid_scores(reid_counts([], [])) == {"F1p": 0.0, "F1n": 0.0, "mF1": 0.0}


def test_f1n_without_negatives_is_undefined_and_so_is_mf1():
    # Three fruit all re-found, none new and none called new: TN + FM + FN = 0.
    counts = reid_counts([1, 2, 3], [1, 2, 3])
    assert counts == {"CM": 3, "MM": 0, "FM": 0, "TN": 0, "FN": 0}
    scores = reported_scores(counts)
    assert scores["F1p"] == pytest.approx(100.0)
    assert np.isnan(scores["F1n"]) and np.isnan(scores["mF1"])


def test_f1p_without_positives_is_undefined():
    # Two new fruit, both called new: nothing to re-find, nothing matched.
    scores = reported_scores(reid_counts([0, 0], [0, 0]))
    assert np.isnan(scores["F1p"]) and scores["F1n"] == pytest.approx(100.0) and np.isnan(scores["mF1"])


def test_one_false_negative_makes_f1n_defined_and_zero():
    # CM 2, FN 1, TN 0: F1n = 2*0 / (0 + 0 + 1) = 0, F1p = 4 / 5.
    scores = reported_scores(reid_counts([1, 2, 3], [1, 2, 0]))
    assert scores["F1n"] == 0.0 and scores["F1p"] == pytest.approx(80.0)
    assert scores["mF1"] == pytest.approx(40.0)


@pytest.mark.parametrize(
    "distance, expected", [(0.01, 0.331504), (0.03, 0.013575), (0.004, 0.421875), (0.035, 0.0)]
)
def test_sphere_iou_check_values(distance, expected):
    iou = sphere_iou([[0, 0, 0]], [0.02], [[distance, 0, 0]], [0.015])
    assert iou[0, 0] == pytest.approx(expected, abs=1e-6)
    assert sphere_iou([[distance, 0, 0]], [0.015], [[0, 0, 0]], [0.02])[0, 0] == pytest.approx(iou[0, 0])


def test_sphere_iou_against_monte_carlo():
    rng = np.random.default_rng(0)
    c0, r0, c1, r1 = np.zeros(3), 0.02, np.array([0.012, 0.01, 0.0]), 0.017
    samples = rng.uniform(-0.04, 0.04, size=(400_000, 3))
    in0 = np.linalg.norm(samples - c0, axis=1) < r0
    in1 = np.linalg.norm(samples - c1, axis=1) < r1
    estimate = (in0 & in1).sum() / (in0 | in1).sum()
    assert sphere_iou(c0, [r0], c1, [r1])[0, 0] == pytest.approx(estimate, abs=0.01)


def test_sparse_sphere_pairs_match_all_pairs():
    rng = np.random.default_rng(7)
    c0, c1 = rng.uniform(0, 0.3, (40, 3)), rng.uniform(0, 0.3, (30, 3))
    r0, r1 = rng.uniform(0.005, 0.03, 40), rng.uniform(0.005, 0.03, 30)
    d = np.linalg.norm(c0[:, None] - c1[None], axis=2)
    inter = ball_intersection_volume(r0[:, None], r1[None], d)
    expected = inter / (4 / 3 * np.pi * (r0[:, None] ** 3 + r1[None] ** 3) - inter)
    i, j, iou = sphere_iou_pairs(c0, r0, c1, r1)
    assert len(i) == np.count_nonzero(expected) > 0
    np.testing.assert_allclose(iou, expected[i, j])


def test_point_iou_by_hand():
    gt = np.array([1, 1, 1, 1, 2, 2, 0, 0])
    pred = np.array([5, 5, 5, 0, 5, 7, 7, 0])
    iou = point_iou(gt, pred, gt_ids=[1, 2], pred_ids=[5, 7])
    # gt1 & p5 share 3 of 5 points; gt2 & p5 share 1 of 5; gt2 & p7 share 1 of 3.
    np.testing.assert_allclose(iou, [[3 / 5, 0.0], [1 / 5, 1 / 3]])


def test_point_iou_against_set_oracle():
    rng = np.random.default_rng(4)
    gt, pred = rng.integers(0, 5, 300), rng.integers(0, 6, 300)
    gt_ids, pred_ids = np.array([4, 1, 3, 2, 9]), np.array([5, 1, 2, 3, 4])
    iou = point_iou(gt, pred, gt_ids, pred_ids)
    for a, g in enumerate(gt_ids):
        for b, p in enumerate(pred_ids):
            A, B = set(np.flatnonzero(gt == g)), set(np.flatnonzero(pred == p))
            expected = len(A & B) / len(A | B) if A | B else 0.0
            assert iou[a, b] == pytest.approx(expected)


def test_one_prediction_over_two_ground_truth_fruit():
    # prediction 0 covers most of GT fruit 0 and part of GT fruit 1; prediction 1 is a sliver of GT 1.
    iou = np.array([[0.7, 0.0], [0.25, 0.08]])
    np.testing.assert_array_equal(associate(iou, 0.05), [0, 1])
    np.testing.assert_array_equal(associate(iou, 0.10), [0, -1])  # GT 1 is missed at 0.10
    g, p = np.nonzero(iou)
    np.testing.assert_array_equal(tie_predictions((g, p, iou[g, p]), 2, 0.10, gt_ids=[11, 12]), [11, 0])


def test_association_threshold_is_strict():
    np.testing.assert_array_equal(associate(np.array([[0.10]]), 0.10), [-1])


def _matches(pairs):
    ids = [f for f, _ in pairs]
    return matches_frame(np.array(ids), np.array([-1 if p is None else p for _, p in pairs]))


def test_predicted_scene_reference_and_strict():
    previous = np.array([1, 2, 3])
    gt_ids = np.array([1, 2, 3, 4])  # 3 was there before; 4 is new
    pred_ids = np.array([10, 11, 12])
    iou = np.array(
        [
            [0.9, 0.0, 0.0],  # p10 = GT1
            [0.0, 0.6, 0.0],  # p11 = GT2 (also grazes GT4)
            [0.0, 0.0, 0.0],  # GT3 missed by segmentation
            [0.0, 0.2, 0.0],
        ]
    )  # GT4 missed too (p11 already taken)
    matches = _matches([(10, 1), (11, 3), (12, None)])  # p11 wrongly linked to 3, p12 (false fruit) new
    g, p = np.nonzero(iou)
    rows = evaluate_predicted(KEYS, previous, gt_ids, pred_ids, (g, p, iou[g, p]), 0.10, matches)
    assert list(rows.columns) == ROW_COLUMNS
    ref, strict = rows.iloc[0], rows.iloc[1]
    assert (ref["protocol"], strict["protocol"]) == ("reference", "strict")
    assert ref[["CM", "MM", "FM", "TN", "FN"]].tolist() == [1, 1, 0, 1, 0]
    # strict adds GT3 (had a predecessor) as FN; GT4 had none, so it is not counted.
    assert strict[["CM", "MM", "FM", "TN", "FN"]].tolist() == [1, 1, 0, 1, 1]
    assert ref["F1p"] == pytest.approx(100 * 2 / 3)
    assert strict["mF1"] == pytest.approx(100 * (2 / 4 + 2 / 3) / 2)


def test_empty_sessions_give_zero_counts_and_undefined_scores():
    rows = evaluate_ground_truth({**KEYS, "level": "GT"}, np.zeros(0, int), np.zeros(0, int), _matches([]))
    assert len(rows) == 2
    assert (rows[["CM", "MM", "FM", "TN", "FN"]].to_numpy() == 0).all()
    assert rows[["F1p", "F1n", "mF1"]].isna().all().all()
    no_pairs = (np.zeros(0, int), np.zeros(0, int), np.zeros(0))
    rows = evaluate_predicted(
        KEYS, np.array([1]), np.zeros(0, int), np.zeros(0, int), no_pairs, 0.1, _matches([])
    )
    assert rows["mF1"].isna().all()


def test_no_common_fruit():
    rows = evaluate_ground_truth(
        {**KEYS, "level": "GT"}, np.array([1, 2]), np.array([3, 4]), _matches([(3, None), (4, 1)])
    )
    ref = rows.iloc[0]
    assert ref[["CM", "MM", "FM", "TN", "FN"]].tolist() == [0, 0, 1, 1, 0]
    assert ref["F1p"] == 0 and ref["F1n"] == pytest.approx(100 * 2 / 3)


def test_matches_must_cover_current_fruit():
    with pytest.raises(ValueError, match="1 fruit without a row"):
        chosen_previous(np.array([1, 2]), _matches([(1, None)]))


def test_pair_labels_unknown_protocol():
    with pytest.raises(ValueError):
        pair_labels([1], [1], [1], [], "lenient")


def test_chosen_previous_aligns_by_id():
    matches = pd.concat([_matches([(5, 2)]), _matches([(3, None)])], ignore_index=True)
    np.testing.assert_array_equal(chosen_previous(np.array([3, 5]), matches), [0, 2])


def test_matches_table_round_trip(tmp_path):
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.matches import read_matches, write_matches

    table = matches_frame(np.array([3, 4, 5]), np.array([1, -1, 2]), np.array([0.9, np.nan, 0.5]))
    write_matches(tmp_path / "m.parquet", table, {"method": "nn"})
    back = read_matches(tmp_path / "m.parquet")
    assert back["previous_fruit_id"].tolist()[0] == 1 and pd.isna(back["previous_fruit_id"].iloc[1])
    assert pd.isna(back["probability"].iloc[1]) and back["probability"].iloc[2] == pytest.approx(0.5)
    write_matches(tmp_path / "dup.parquet", matches_frame(np.array([3, 3]), np.array([1, 2])))
    with pytest.raises(FruitpipeError, match="not unique"):
        read_matches(tmp_path / "dup.parquet")
