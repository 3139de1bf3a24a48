"""Tuning the nearest-neighbour threshold epsilon with Optuna on the training pair(s).

The objective is the mF1 of the nearest-neighbour matches over all training pairs
(counts pooled, ground-truth fruit on both sides). The study lives in an SQLite file,
named after a digest of the training fruit and the search space, so re-running with the
same inputs reuses the finished trials and a change of inputs starts a fresh study.
Many epsilons tie on a plateau (every value between the largest true motion and the
nearest wrong neighbour scores the same); the median of the tied best trials is taken,
which sits inside the plateau rather than at its edge.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from fruitpipe.baselines.nearest import match_nearest
from fruitpipe.errors import input_error
from fruitpipe.log import log
from fruitpipe.metrics.reid import chosen_previous, pair_labels, reid_counts, reid_scores

FruitPair = tuple[pd.DataFrame, pd.DataFrame]


@dataclass(frozen=True)
class TuneResult:
    threshold: float
    mF1: float
    n_trials: int
    study_name: str


def pooled_mf1(pairs: list[FruitPair], threshold: float) -> float:
    """mF1 (fraction) of nearest-neighbour matching at ``threshold``, counts pooled over pairs."""
    total = dict.fromkeys(("CM", "MM", "FM", "TN", "FN"), 0)
    for previous, current in pairs:
        matches = match_nearest(previous, current, threshold)
        current_ids = current["fruit_id"].to_numpy(dtype=np.int64)
        gt, pred = pair_labels(
            previous["fruit_id"].to_numpy(dtype=np.int64),
            current_ids,
            chosen_previous(current_ids, matches),
            np.zeros(0, np.int64),
            "reference",
        )
        for key, value in reid_counts(gt, pred).items():
            total[key] += value
    return reid_scores(total)["mF1"]


def study_digest(pairs: list[FruitPair], low: float, high: float, seed: int) -> str:
    """Short digest of what the study depends on: training fruit ids and centres, search space, seed."""
    h = hashlib.sha256(f"{low!r}:{high!r}:{seed}".encode())
    for previous, current in pairs:
        for frame in (previous, current):
            h.update(np.ascontiguousarray(frame[["fruit_id"]].to_numpy(np.int64)).tobytes())
            h.update(np.ascontiguousarray(frame[["x", "y", "z"]].to_numpy(np.float64)).tobytes())
    return h.hexdigest()[:16]


def tune_threshold(
    pairs: list[FruitPair],
    storage: Path,
    *,
    low: float,
    high: float,
    n_trials: int,
    seed: int,
    start: float | None = None,
) -> TuneResult:
    """Search epsilon in [low, high] (log scale) with Optuna's TPE sampler; reuse stored trials.

    ``start`` (e.g. the shipped threshold, when fine-tuning) is the first trial of a new study,
    so the result is never below it on these pairs; it is part of the study's name."""
    import optuna

    if not 0 < low < high:
        raise ValueError(f"need 0 < low < high, got low={low}, high={high}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage.parent.mkdir(parents=True, exist_ok=True)
    name = f"nn-threshold-{study_digest(pairs, low, high, seed)}"
    if start is not None:
        name += f"-from-{start:.6g}"
    study = optuna.create_study(
        study_name=name,
        storage=f"sqlite:///{storage}",
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=seed),
        load_if_exists=True,
    )
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    remaining = max(0, n_trials - len(done))
    log.info("study %s: %d stored trials, running %d more", name, len(done), remaining)

    def objective(trial: optuna.Trial) -> float:
        return pooled_mf1(pairs, trial.suggest_float("threshold", low, high, log=True))

    if start is not None and not done:
        study.enqueue_trial({"threshold": min(max(start, low), high)})
    if remaining:
        study.optimize(objective, n_trials=remaining)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    best = max(t.value for t in done)
    tied = sorted(t.params["threshold"] for t in done if t.value >= best - 1e-12)
    threshold = float(np.median(tied))
    log.info(
        "nearest-neighbour threshold %.4f m (mF1 %.4f, %d of %d trials tie for best)",
        threshold,
        best,
        len(tied),
        len(done),
    )
    return TuneResult(threshold=threshold, mF1=float(best), n_trials=len(done), study_name=name)


def read_threshold(path: Path) -> float:
    """The epsilon of a threshold file that ``fruitpipe reid tune-nn`` wrote (JSON, key ``threshold``)."""
    if not path.exists():
        raise input_error(path, "no such file")
    try:
        value = float(json.loads(path.read_text())["threshold"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise input_error(
            path, f"not a threshold file (expected JSON with a numeric 'threshold': {exc})"
        ) from exc
    if not value > 0:
        raise input_error(path, f"threshold must be > 0, got {value}")
    return value
