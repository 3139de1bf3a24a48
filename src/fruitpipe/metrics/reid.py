"""Re-identification scores for one session pair (the paper's CM/MM/FM/TN/FN protocol).

Each row is a current fruit with two labels: ``gt`` (the previous fruit it truly is,
0 = a new fruit) and ``pred`` (the previous fruit the matcher chose, 0 = no match).
TN: both 0; FM: gt 0, pred some; CM: pred == gt != 0; MM: both some, different;
FN: gt some, pred 0. ``F1p = 2CM/(2CM+MM+FM+FN)``, ``F1n = 2TN/(2TN+FM+FN)``,
``mF1 = (F1p+F1n)/2``. An F1 whose denominator is 0 is *undefined*: F1n of a pair with no
new fruit where none was called new, F1p of one where nothing was re-found, matched or
missed. Reported scores (:func:`score_rows`, :func:`summary_table`) make it NaN (an empty
CSV cell), and mF1 with it, since half of the pair's outcomes were never tested; the pooled
``session = all`` rows score summed counts and so are almost always defined. Objectives
that rank settings (threshold tuning) keep 0, which leaves the ranking unchanged.

Protocols: ``reference`` ignores ground-truth fruit that segmentation missed (as the
paper's code); ``strict`` adds every missed ground-truth fruit that had a predecessor
as an FN, since that fruit's history is lost to the grower.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from fruitpipe.metrics.association import IouPairs, tie_predictions

COUNT_COLUMNS = ["CM", "MM", "FM", "TN", "FN"]
SCORE_COLUMNS = ["F1p", "F1n", "mF1"]
KEY_COLUMNS = ["method", "instances", "level", "session", "protocol", "iou_mode"]
ROW_COLUMNS = KEY_COLUMNS + COUNT_COLUMNS + SCORE_COLUMNS
PROTOCOLS = ("reference", "strict")


def reid_counts(gt: np.ndarray, pred: np.ndarray) -> dict[str, int]:
    """Count the five outcomes over rows of (true previous id, chosen previous id)."""
    gt = np.asarray(gt, dtype=np.int64)
    pred = np.asarray(pred, dtype=np.int64)
    if gt.shape != pred.shape:
        raise ValueError(f"gt and pred differ in length: {gt.shape} vs {pred.shape}")
    has_gt, has_pred = gt != 0, pred != 0
    return {
        "CM": int(np.sum(has_gt & has_pred & (gt == pred))),
        "MM": int(np.sum(has_gt & has_pred & (gt != pred))),
        "FM": int(np.sum(~has_gt & has_pred)),
        "TN": int(np.sum(~has_gt & ~has_pred)),
        "FN": int(np.sum(has_gt & ~has_pred)),
    }


def reid_scores(counts: dict[str, float], undefined: float = 0.0) -> dict[str, float]:
    """F1p, F1n and mF1 as fractions in [0, 1] from the five counts.

    ``undefined`` is the value of an F1 with a zero denominator: NaN for reported scores
    (mF1 is then NaN too), 0 for objectives that must stay comparable numbers.
    """
    cm, mm, fm, tn, fn = (counts[c] for c in COUNT_COLUMNS)
    f1p = _ratio(2 * cm, 2 * cm + mm + fm + fn, undefined)
    f1n = _ratio(2 * tn, 2 * tn + fm + fn, undefined)
    return {"F1p": f1p, "F1n": f1n, "mF1": (f1p + f1n) / 2}


def reported_scores(counts: dict[str, float]) -> dict[str, float]:
    """F1p, F1n and mF1 in percent, NaN where undefined (as written to results/reid_metrics.csv)."""
    return {k: 100.0 * v for k, v in reid_scores(counts, undefined=math.nan).items()}


def _ratio(num: float, den: float, undefined: float) -> float:
    return float(num) / float(den) if den > 0 else undefined


def pair_labels(
    previous_ids: np.ndarray, truth: np.ndarray, chosen: np.ndarray, missed: np.ndarray, protocol: str
) -> tuple[np.ndarray, np.ndarray]:
    """Rows of (gt, pred) for one pair.

    ``truth``: per current fruit, the ground-truth id of session t it stands for (0 for a
    prediction tied to no ground truth, which gets a fresh id and so is a true no-match);
    ``chosen``: per current fruit, the previous id the matcher chose (0 = none);
    ``missed``: ground-truth ids of session t that no current fruit stands for.
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}")
    previous = np.asarray(previous_ids, dtype=np.int64)
    truth = np.asarray(truth, dtype=np.int64)
    gt = np.where(np.isin(truth, previous) & (truth != 0), truth, 0)
    pred = np.asarray(chosen, dtype=np.int64)
    if protocol == "strict":
        lost = np.asarray(missed, dtype=np.int64)
        lost = lost[np.isin(lost, previous)]
        gt = np.concatenate([gt, lost])
        pred = np.concatenate([pred, np.zeros(len(lost), dtype=np.int64)])
    return gt, pred


def score_rows(
    keys: dict[str, str], previous_ids: np.ndarray, truth: np.ndarray, chosen: np.ndarray, missed: np.ndarray
) -> pd.DataFrame:
    """One row per protocol with counts and F1 scores in percent."""
    rows = []
    for protocol in PROTOCOLS:
        gt, pred = pair_labels(previous_ids, truth, chosen, missed, protocol)
        counts = reid_counts(gt, pred)
        scores = reported_scores(counts)
        rows.append({**keys, "protocol": protocol, **counts, **scores})
    return pd.DataFrame(rows, columns=ROW_COLUMNS)


def chosen_previous(fruit_ids: np.ndarray, matches: pd.DataFrame) -> np.ndarray:
    """The matcher's previous id per current fruit (0 = none), aligned to ``fruit_ids``.

    Raises ValueError when the matches table does not hold exactly these fruit.
    """
    fruit_ids = np.asarray(fruit_ids, dtype=np.int64)
    match_ids = matches["fruit_id"].to_numpy(dtype=np.int64)
    if len(match_ids) != len(fruit_ids) or not np.array_equal(np.sort(match_ids), np.sort(fruit_ids)):
        extra = np.setdiff1d(match_ids, fruit_ids)
        absent = np.setdiff1d(fruit_ids, match_ids)
        raise ValueError(
            f"matches do not cover the current fruit table ({len(absent)} fruit without a row, "
            f"{len(extra)} rows for unknown fruit)"
        )
    prev = matches["previous_fruit_id"].fillna(0).to_numpy(dtype=np.int64)
    order = np.argsort(match_ids)
    return prev[order][np.searchsorted(match_ids[order], fruit_ids)]


def evaluate_ground_truth(
    keys: dict[str, str], previous_ids: np.ndarray, current_ids: np.ndarray, matches: pd.DataFrame
) -> pd.DataFrame:
    """Level ``GT``: the current side is the ground-truth fruit themselves (nothing missed)."""
    chosen = chosen_previous(current_ids, matches)
    return score_rows(keys, previous_ids, current_ids, chosen, np.zeros(0, dtype=np.int64))


def evaluate_predicted(
    keys: dict[str, str],
    previous_ids: np.ndarray,
    gt_ids: np.ndarray,
    pred_ids: np.ndarray,
    iou_pairs: IouPairs,
    tau: float,
    matches: pd.DataFrame,
) -> pd.DataFrame:
    """Level tau: predictions tied to ground truth by IoU > tau, then scored.

    ``iou_pairs`` = (index into gt_ids, index into pred_ids, IoU) within session t.
    """
    truth = tie_predictions(iou_pairs, len(pred_ids), tau, gt_ids)
    chosen = chosen_previous(pred_ids, matches)
    missed = np.setdiff1d(np.asarray(gt_ids, dtype=np.int64), truth)
    return score_rows(keys, previous_ids, truth, chosen, missed)


def summary_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per-pair rows + pooled ``all``-session rows + ``avg``-level rows, in a stable order.

    Per method, instances source, level and protocol, the ``session = all`` row sums the
    pairs' counts and scores the pooled counts; per method, instances source, session and
    protocol, the ``avg`` row averages counts and scores over the IoU levels (as in the
    paper's table; none for ground-truth instances, which have only level ``GT``); a score
    undefined at every level stays NaN, otherwise the average is over the levels where it
    is defined.
    """
    pooled = []
    for keys, group in rows.groupby(["method", "instances", "level", "protocol"], sort=False):
        counts = {c: int(group[c].sum()) for c in COUNT_COLUMNS}
        scores = reported_scores(counts)
        pooled.append(
            {
                **dict(zip(["method", "instances", "level", "protocol"], keys)),
                "session": "all",
                "iou_mode": _one_mode(group["iou_mode"]),
                **counts,
                **scores,
            }
        )
    with_pooled = pd.concat([rows, pd.DataFrame(pooled, columns=ROW_COLUMNS)], ignore_index=True)
    levels = with_pooled[with_pooled["level"] != "GT"]
    averaged = []
    for keys, group in levels.groupby(["method", "instances", "session", "protocol"], sort=False):
        values = {c: float(group[c].mean()) for c in COUNT_COLUMNS + SCORE_COLUMNS}
        averaged.append(
            {
                **dict(zip(["method", "instances", "session", "protocol"], keys)),
                "level": "avg",
                "iou_mode": _one_mode(group["iou_mode"]),
                **values,
            }
        )
    parts = [with_pooled] + ([pd.DataFrame(averaged, columns=ROW_COLUMNS)] if averaged else [])
    table = pd.concat(parts, ignore_index=True)
    numeric = COUNT_COLUMNS + SCORE_COLUMNS
    table[numeric] = table[numeric].astype(float)  # written with %.6g: whole counts print without decimals
    sessions = list(dict.fromkeys(rows["session"])) + ["all"]
    table["_level"] = table["level"].map(_level_rank)
    table["_session"] = table["session"].map(sessions.index)
    table = table.sort_values(["method", "instances", "protocol", "_level", "_session"], kind="stable")
    return table[ROW_COLUMNS].reset_index(drop=True)


def _one_mode(values: pd.Series) -> str:
    """The IoU mode shared by the rows pooled into one, or ``mixed``."""
    unique = list(dict.fromkeys(values))
    return unique[0] if len(unique) == 1 else "mixed"


def _level_rank(level: str) -> float:
    """GT first, IoU levels ascending, avg last."""
    if level == "GT":
        return -1.0
    if level == "avg":
        return 2.0
    return float(level)
