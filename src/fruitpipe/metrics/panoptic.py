"""Panoptic quality of a fruit segmentation, with the semantics of the reference evaluator.

Two classes: ``background`` (one "stuff" segment: every point with instance 0) and
``fruit`` (one "thing" segment per non-zero instance id). Semantic labels are
``instance > 0`` on both sides. A predicted segment matches a ground-truth segment of the
same class when their IoU exceeds 0.5 (so a match is unique); unmatched segments with fewer
than ``min_points`` points count neither as false positive nor as false negative (they are
too small to judge). Counts accumulate over calls, so several sessions (or tiles) can be
pooled before :meth:`PanopticEvaluator.scores`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

CLASSES = ("background", "fruit")
MATCH_IOU = 0.5


@dataclass
class ClassScores:
    """Scores of one class (fractions, not percent)."""

    iou: float
    rq: float
    sq: float
    pq: float


@dataclass
class PanopticEvaluator:
    """Accumulates per-class TP/FP/FN, matched IoU sums and the semantic confusion."""

    min_points: int = 20
    tp: np.ndarray = field(default_factory=lambda: np.zeros(2))
    fp: np.ndarray = field(default_factory=lambda: np.zeros(2))
    fn: np.ndarray = field(default_factory=lambda: np.zeros(2))
    iou_sum: np.ndarray = field(default_factory=lambda: np.zeros(2))
    confusion: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))  # [gt, pred]

    def add(self, gt_instance: np.ndarray, pred_instance: np.ndarray) -> None:
        """Add one point set's ground-truth and predicted instance ids (0 = background)."""
        gt = np.asarray(gt_instance).astype(np.int64, copy=False).ravel()
        pred = np.asarray(pred_instance).astype(np.int64, copy=False).ravel()
        if gt.shape != pred.shape:
            raise ValueError(f"ground truth has {gt.size} points, prediction {pred.size}")
        gt_sem, pred_sem = (gt > 0).astype(np.int64), (pred > 0).astype(np.int64)
        self.confusion += np.bincount(gt_sem * 2 + pred_sem, minlength=4).reshape(2, 2)
        for cls in (0, 1):
            # Stuff is one segment: background points all get segment id 1.
            gt_seg = np.where(gt_sem == cls, gt if cls else 1, 0)
            pred_seg = np.where(pred_sem == cls, pred if cls else 1, 0)
            self._match(cls, gt_seg, pred_seg)

    def _match(self, cls: int, gt_seg: np.ndarray, pred_seg: np.ndarray) -> None:
        gt_ids, gt_area = np.unique(gt_seg[gt_seg > 0], return_counts=True)
        pred_ids, pred_area = np.unique(pred_seg[pred_seg > 0], return_counts=True)
        both = (gt_seg > 0) & (pred_seg > 0)
        pairs, inter = np.unique(np.stack([gt_seg[both], pred_seg[both]]), axis=1, return_counts=True)
        gi = np.searchsorted(gt_ids, pairs[0]) if pairs.size else np.zeros(0, np.int64)
        pi = np.searchsorted(pred_ids, pairs[1]) if pairs.size else np.zeros(0, np.int64)
        union = gt_area[gi] + pred_area[pi] - inter
        iou = inter / np.maximum(union, 1)
        good = iou > MATCH_IOU
        matched_gt = np.zeros(len(gt_ids), bool)
        matched_pred = np.zeros(len(pred_ids), bool)
        matched_gt[gi[good]] = True
        matched_pred[pi[good]] = True
        self.tp[cls] += good.sum()
        self.iou_sum[cls] += iou[good].sum()
        self.fn[cls] += np.sum(~matched_gt & (gt_area >= self.min_points))
        self.fp[cls] += np.sum(~matched_pred & (pred_area >= self.min_points))

    def scores(self) -> dict[str, ClassScores]:
        """Per-class scores plus ``average`` (the mean over the two classes)."""
        out: dict[str, ClassScores] = {}
        for cls, name in enumerate(CLASSES):
            inter = self.confusion[cls, cls]
            union = self.confusion[cls, :].sum() + self.confusion[:, cls].sum() - inter
            iou = inter / union if union else 0.0
            sq = self.iou_sum[cls] / self.tp[cls] if self.tp[cls] else 0.0
            denom = self.tp[cls] + 0.5 * self.fp[cls] + 0.5 * self.fn[cls]
            rq = self.tp[cls] / denom if denom else 0.0
            out[name] = ClassScores(float(iou), float(rq), float(sq), float(sq * rq))
        per = list(out.values())
        out["average"] = ClassScores(
            *(float(np.mean([getattr(s, k) for s in per])) for k in ("iou", "rq", "sq", "pq"))
        )
        return out


def panoptic_scores(
    gt_instance: np.ndarray, pred_instance: np.ndarray, min_points: int = 20
) -> dict[str, ClassScores]:
    """Scores of one point set (see :class:`PanopticEvaluator`)."""
    ev = PanopticEvaluator(min_points=min_points)
    ev.add(gt_instance, pred_instance)
    return ev.scores()


def scores_rows(scores: dict[str, ClassScores], **keys: str) -> list[dict[str, object]]:
    """Rows ``{**keys, class, IoU, RQ, SQ, PQ}`` in percent, one per class and ``average``."""
    return [
        {**keys, "class": name, "IoU": 100 * s.iou, "RQ": 100 * s.rq, "SQ": 100 * s.sq, "PQ": 100 * s.pq}
        for name, s in scores.items()
    ]
