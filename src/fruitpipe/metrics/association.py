"""Tying predicted fruit to ground-truth fruit of the same session at an IoU level.

At level tau every ground-truth fruit takes the predicted fruit with the highest IoU
above tau, one-to-one (highest IoU pairs first); every other predicted fruit is a
negative. Two IoUs are offered:

- ``points``: the points both instances share over the points either holds (exact,
  needs the per-point labels of both, in the same point order);
- ``sphere``: the reference implementation's choice, each fruit a ball (centre + radius
  from the fruit table) and the analytic ball-ball intersection volume.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from fruitpipe.assign import NO_MATCH, greedy_pairs

if TYPE_CHECKING:
    import pandas as pd

    from fruitpipe.io.points import PointTable


def ball_intersection_volume(r0: np.ndarray, r1: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Volume shared by balls of radii ``r0``, ``r1`` whose centres are ``d`` apart (lens formula)."""
    r0, r1, d = np.broadcast_arrays(np.asarray(r0, float), np.asarray(r1, float), np.asarray(d, float))
    volume = np.zeros(d.shape)
    contained = d <= np.abs(r0 - r1)
    volume[contained] = 4.0 / 3.0 * np.pi * np.minimum(r0, r1)[contained] ** 3
    lens = ~contained & (d < r0 + r1)
    a, b, c = r0[lens], r1[lens], d[lens]
    volume[lens] = (
        np.pi
        * (a + b - c) ** 2
        * (c * c + 2 * c * b - 3 * b * b + 2 * c * a + 6 * a * b - 3 * a * a)
        / (12 * c)
    )
    return volume


IouPairs = tuple[np.ndarray, np.ndarray, np.ndarray]  # (gt index, prediction index, IoU > 0)


def sphere_iou_pairs(c0: np.ndarray, r0: np.ndarray, c1: np.ndarray, r1: np.ndarray) -> IouPairs:
    """Overlapping balls only: (A, 3)/(A,) against (B, 3)/(B,) -> (i, j, IoU) with IoU > 0.

    A k-d tree finds the candidate pairs, so memory follows the overlaps, not A x B.
    """
    c0, c1 = np.asarray(c0, float).reshape(-1, 3), np.asarray(c1, float).reshape(-1, 3)
    r0, r1 = np.asarray(r0, float).reshape(-1), np.asarray(r1, float).reshape(-1)
    if len(c0) == 0 or len(c1) == 0:
        return _no_pairs()
    near = cKDTree(c0).query_ball_tree(cKDTree(c1), r0.max() + r1.max())
    i = np.repeat(np.arange(len(c0)), [len(n) for n in near])
    j = np.fromiter((k for n in near for k in n), dtype=np.int64, count=len(i))
    d = np.linalg.norm(c0[i] - c1[j], axis=1)
    inter = ball_intersection_volume(r0[i], r1[j], d)
    union = 4.0 / 3.0 * np.pi * (r0[i] ** 3 + r1[j] ** 3) - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, inter / union, 0.0)
    keep = iou > 0
    return i[keep], j[keep], iou[keep]


def point_iou_pairs(
    gt_instance: np.ndarray, pred_instance: np.ndarray, gt_ids: np.ndarray, pred_ids: np.ndarray
) -> IouPairs:
    """Point-level IoU of every overlapping (ground truth, prediction) pair, from per-point labels (0 = none).

    Counts co-occurring label pairs by sorting: memory follows the points, not A x B.
    """
    gt_instance = np.asarray(gt_instance, dtype=np.int64)
    pred_instance = np.asarray(pred_instance, dtype=np.int64)
    if gt_instance.shape != pred_instance.shape:
        raise ValueError(f"label arrays differ in length: {gt_instance.shape} vs {pred_instance.shape}")
    gt_ids = np.asarray(gt_ids, dtype=np.int64)
    pred_ids = np.asarray(pred_ids, dtype=np.int64)
    if len(gt_ids) == 0 or len(pred_ids) == 0:
        return _no_pairs()
    gt_index = _index_of(gt_ids, gt_instance)
    pred_index = _index_of(pred_ids, pred_instance)
    gt_size = np.bincount(gt_index[gt_index >= 0], minlength=len(gt_ids))
    pred_size = np.bincount(pred_index[pred_index >= 0], minlength=len(pred_ids))
    both = (gt_index >= 0) & (pred_index >= 0)
    pairs, shared = np.unique(np.stack([gt_index[both], pred_index[both]]), axis=1, return_counts=True)
    g, p = pairs
    return g, p, shared / (gt_size[g] + pred_size[p] - shared)


def _no_pairs() -> IouPairs:
    return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)


def _index_of(ids: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Position of each label in the non-empty ``ids`` (-1 when absent or 0)."""
    order = np.argsort(ids)
    pos = np.clip(np.searchsorted(ids[order], labels), 0, len(ids) - 1)
    found = (ids[order][pos] == labels) & (labels > 0)
    return np.where(found, order[pos], -1)


def dense(pairs: IouPairs, n_gt: int, n_pred: int) -> np.ndarray:
    """The (n_gt, n_pred) matrix of IoU pairs (for inspection and small cases)."""
    g, p, iou = pairs
    out = np.zeros((n_gt, n_pred))
    out[g, p] = iou
    return out


def sphere_iou(c0: np.ndarray, r0: np.ndarray, c1: np.ndarray, r1: np.ndarray) -> np.ndarray:
    """Dense pairwise ball IoU (A, B); see :func:`sphere_iou_pairs`."""
    n0, n1 = len(np.asarray(c0, float).reshape(-1, 3)), len(np.asarray(c1, float).reshape(-1, 3))
    return dense(sphere_iou_pairs(c0, r0, c1, r1), n0, n1)


def point_iou(
    gt_instance: np.ndarray, pred_instance: np.ndarray, gt_ids: np.ndarray, pred_ids: np.ndarray
) -> np.ndarray:
    """Dense point-level IoU (len(gt_ids), len(pred_ids)); see :func:`point_iou_pairs`."""
    return dense(point_iou_pairs(gt_instance, pred_instance, gt_ids, pred_ids), len(gt_ids), len(pred_ids))


def associate_pairs(pairs: IouPairs, n_pred: int, tau: float) -> np.ndarray:
    """One-to-one tie of predictions to ground truth over pairs with IoU > tau.

    Highest-IoU pairs are taken first, so a prediction overlapping two ground-truth fruit
    goes to the one it overlaps most and the other stays missed. Returns, per prediction,
    the index of its ground-truth fruit or ``NO_MATCH``.
    """
    g, p, iou = (np.asarray(a) for a in pairs)
    keep = iou > tau
    order = np.lexsort((g[keep], p[keep]))  # fixed pair order: ties break the same way every run
    choice, _ = greedy_pairs(p[keep][order], g[keep][order], iou[keep][order], n_pred)
    return choice


def associate(iou: np.ndarray, tau: float) -> np.ndarray:
    """:func:`associate_pairs` on a dense (n_gt, n_pred) IoU matrix."""
    iou = np.asarray(iou, dtype=np.float64)
    g, p = np.nonzero(iou > 0)
    return associate_pairs((g, p, iou[g, p]), iou.shape[1], tau)


def tie_predictions(pairs: IouPairs, n_pred: int, tau: float, gt_ids: np.ndarray) -> np.ndarray:
    """Per prediction, the id of the ground-truth fruit it stands for at level tau (0 = none)."""
    choice = associate_pairs(pairs, n_pred, tau)
    gt_ids = np.asarray(gt_ids, dtype=np.int64)
    if len(gt_ids) == 0:
        return np.zeros(n_pred, dtype=np.int64)
    return np.where(choice == NO_MATCH, 0, gt_ids[np.maximum(choice, 0)])


def session_iou_pairs(
    iou_mode: str,
    gt: pd.DataFrame,
    predicted: pd.DataFrame,
    points: PointTable | None = None,
    predicted_instances: str | Path | None = None,
) -> IouPairs:
    """IoU pairs of one session's GT and predicted fruit tables, by ``iou_mode``.

    ``sphere`` needs only the fruit tables; ``points`` needs the labelled point table and the
    per-point prediction table (same row order), and says which file is wrong when not.
    """
    from fruitpipe.errors import FruitpipeError, input_error
    from fruitpipe.io.instances import read_instances

    if iou_mode == "sphere":
        centres = lambda f: f[["x", "y", "z"]].to_numpy(np.float64)  # noqa: E731
        return sphere_iou_pairs(
            centres(gt),
            gt["radius"].to_numpy(np.float64),
            centres(predicted),
            predicted["radius"].to_numpy(np.float64),
        )
    if points is None or predicted_instances is None:
        raise FruitpipeError("iou-mode points needs --points and --predicted-instances")
    if points.instance is None:
        raise input_error(
            points.metadata.get("source", "points"), "has no instance column (the session has no labels)"
        )
    labels, _ = read_instances(predicted_instances, len(points))
    return point_iou_pairs(
        points.instance, labels, gt["fruit_id"].to_numpy(np.int64), predicted["fruit_id"].to_numpy(np.int64)
    )
