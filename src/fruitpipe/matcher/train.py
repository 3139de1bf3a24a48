"""Training the encoder and matcher together on labelled session pairs.

Each step draws a window of fruit from a training part (or, at the rate
``train.self_pairs``, from a self-pair of one of its sessions), augments it, encodes both
sessions' supports, scores the matrix and takes an AdamW step on
``CE + λinj (L_row + L_col)``; with ``train.cosine_decay`` the learning rate falls along a
cosine to 0, so the late checkpoints that validation picks from are settled weights rather
than one noisy step each. Every ``eval_every`` steps the model matches the
validation parts (no augmentation, the configured one-to-one assignment) and the weights with the best
validation **mF1** are kept — the score the method is judged by; with a few dozen
validation fruit the score often plateaus, and a tie goes to the later step. A split
without new fruit would leave F1n undefined and the choice blind to the no-match decision,
so such a split gets new and picked fruit made by dropping a seeded share of each side
(:func:`fruitpipe.matcher.data.with_negatives`), as do the pairs the no-match biases are
calibrated on. Besides the fused read-out's bias, the ``priors`` and ``network`` read-outs
get their own (:data:`fruitpipe.matcher.network.SCORES`).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence

import numpy as np
import torch

from fruitpipe.assign import ASSIGNMENTS
from fruitpipe.log import log
from fruitpipe.matcher.data import (
    MotionModel,
    Pair,
    augment_pair,
    sample_window,
    self_pair,
    split_along_row,
    with_negatives,
)
from fruitpipe.matcher.encoder import DEFAULT_CHANNELS, encode_supports
from fruitpipe.matcher.infer import chosen_ids, encode, match
from fruitpipe.matcher.losses import matching_loss
from fruitpipe.matcher.model import ReidModel
from fruitpipe.matcher.network import match_probabilities
from fruitpipe.matcher.settings import MatcherTraining, NetworkConfig, SupportConfig
from fruitpipe.matcher.summary import FEATURES, SUMMARY_COLUMNS, summary_features
from fruitpipe.metrics.reid import reid_counts, reid_scores

#: No-match biases tried by :func:`calibrate_no_match` (logit units; the fused priors put a
#: candidate at the match radius some 10-15 logits down, so the grid spans that much).
BIAS_GRID = np.round(np.arange(-16.0, 16.0 + 1e-9, 0.25), 2)
#: Share of the fruit seen in both sessions made new, and as many made picked, when the
#: validation or calibration pairs hold no new fruit (data.with_negatives).
NEGATIVE_SHARE = 0.2
#: Fine-tuning replaces the shipped weights only when a step's validation decisions beat theirs
#: by this many standard deviations of a sign test (:func:`clearly_better`).
SIGN_TEST_Z = 2.0


def validation_decisions(
    model: ReidModel, pairs: Sequence[Pair], scores: str = "fused"
) -> tuple[np.ndarray, np.ndarray]:
    """Per validation fruit of the pairs (un-augmented, the model's assignment): the previous fruit
    it truly is and the one chosen (0 = none), concatenated over the pairs."""
    truth, chosen = [], []
    for pair in pairs:
        prev_desc = encode(model, pair.previous.supports)
        cur_desc = encode(model, pair.current.supports)
        choice, _ = match(
            model,
            cur_desc,
            pair.current.centres,
            prev_desc,
            pair.previous.centres,
            pair.current.summary,
            pair.previous.summary,
            scores,
        )
        chosen.append(chosen_ids(choice, pair.previous.fruit_id))
        truth.append(
            np.where(np.isin(pair.current.fruit_id, pair.previous.fruit_id), pair.current.fruit_id, 0)
        )
    empty = np.zeros(0, np.int64)
    return (np.concatenate(truth) if truth else empty), (np.concatenate(chosen) if chosen else empty)


def validation_counts(model: ReidModel, pairs: Sequence[Pair], scores: str = "fused") -> dict[str, int]:
    """CM/MM/FM/TN/FN of matching (the model's assignment) summed over the pairs (un-augmented)."""
    return reid_counts(*validation_decisions(model, pairs, scores))


def clearly_better(candidate: np.ndarray, start: np.ndarray) -> bool:
    """Whether per-fruit correctness ``candidate`` beats ``start`` by a sign test: of the fruit
    the two decide differently, the candidate gets right at least ``SIGN_TEST_Z`` standard
    deviations more than half (normal approximation, about 5 % two-sided at 2)."""
    wins = int(np.sum(candidate & ~start))
    losses = int(np.sum(~candidate & start))
    return wins > losses and wins - losses >= SIGN_TEST_Z * np.sqrt(wins + losses)


def validation_mf1(model: ReidModel, pairs: Sequence[Pair], scores: str = "fused") -> float:
    """Validation mF1 in [0, 1] (pairs given by :func:`with_negatives`, so F1n is defined)."""
    return reid_scores(validation_counts(model, pairs, scores))["mF1"]


def calibrate_no_match(
    model: ReidModel,
    pairs: Sequence[Pair],
    grid: np.ndarray = BIAS_GRID,
    scores: str = "fused",
) -> tuple[float, list[dict]]:
    """Set the no-match bias of read-out ``scores`` to the grid value with the best mF1 on ``pairs``
    (matched by the model's assignment).

    Logits are computed once (the bias only shifts column 0), so the sweep is cheap. Among
    equally good biases the one closest to 0 wins, the smallest change to what training
    learned. Returns the chosen bias and the sweep (bias, mF1) for the summary.
    """
    model.matcher.bias(scores).zero_()
    assign = ASSIGNMENTS[model.matcher.config.assignment]
    cases = []
    for pair in pairs:
        prev_desc = torch.as_tensor(encode(model, pair.previous.supports))
        cur_desc = torch.as_tensor(encode(model, pair.current.supports))
        q_xyz = torch.tensor(pair.current.centres, dtype=torch.float32)
        c_xyz = torch.tensor(pair.previous.centres, dtype=torch.float32)
        with torch.no_grad():
            logits = model.matcher(cur_desc, q_xyz, prev_desc, c_xyz, *_summaries(pair), scores=scores)
        distances = torch.cdist(q_xyz, c_xyz) if len(c_xyz) else q_xyz.new_zeros(len(q_xyz), 0)
        gt = np.where(np.isin(pair.current.fruit_id, pair.previous.fruit_id), pair.current.fruit_id, 0)
        cases.append((logits, distances, gt, pair.previous.fruit_id))
    sweep = []
    for bias in grid:
        total = {"CM": 0, "MM": 0, "FM": 0, "TN": 0, "FN": 0}
        for logits, distances, gt, prev_ids in cases:
            shifted = logits.clone()
            shifted[:, 0] += float(bias)
            probs = match_probabilities(shifted, distances, model.matcher.config.match_radius)
            choice, _ = assign(probs.numpy())
            for key, value in reid_counts(gt, chosen_ids(choice, prev_ids)).items():
                total[key] += value
        sweep.append({"bias": float(bias), "mF1": reid_scores(total)["mF1"]})
    best = max(s["mF1"] for s in sweep)
    chosen = min((s["bias"] for s in sweep if s["mF1"] == best), key=abs)
    model.matcher.bias(scores).fill_(chosen)
    return chosen, sweep


def motion_variance(pairs: Sequence[Pair], radius: float) -> float:
    """Per-axis variance of the true displacements within ``radius`` (0 when there are none)."""
    squares = []
    for pair in pairs:
        current, previous = pair.true_matches(radius)
        squares.append(np.square(pair.current.centres[current] - pair.previous.centres[previous]).sum(axis=1))
    squares = np.concatenate(squares) if squares else np.zeros(0)
    return float(squares.mean() / 3.0) if len(squares) else 0.0


def summary_changes(pairs: Sequence[Pair], radius: float) -> torch.Tensor:
    """(M, 4) summary-feature differences (current minus previous) of the true matches within ``radius``."""
    changes = []
    for pair in pairs:
        if pair.current.summary is None or pair.previous.summary is None:
            continue
        current, previous = pair.true_matches(radius)
        changes.append(
            summary_features(_as_summary(pair.current.summary[current]))
            - summary_features(_as_summary(pair.previous.summary[previous]))
        )
    return torch.cat(changes) if changes else torch.zeros(0, FEATURES)


def _as_summary(summary: np.ndarray) -> torch.Tensor:
    return torch.tensor(summary, dtype=torch.float32).reshape(-1, len(SUMMARY_COLUMNS))


def _summaries(pair: Pair) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """The pair's (current, previous) fruit summaries as tensors (None when it has none)."""
    return tuple(
        None if side.summary is None else _as_summary(side.summary) for side in (pair.current, pair.previous)
    )


def _scorable(pairs: list[Pair], seed: int, what: str) -> tuple[list[Pair], bool]:
    """``pairs`` with new and picked fruit made when they hold no new fruit (logged), and
    whether they were made."""
    scored, made = with_negatives(pairs, NEGATIVE_SHARE, seed)
    if made:
        log.info(
            "%s: no new fruit, so F1n would be undefined; now %d new and %d unmatched previous "
            "fruit (seed %d)",
            what,
            sum(len(p.current) - int((p.target > 0).sum()) for p in scored),
            sum(len(p.previous) - int((p.target > 0).sum()) for p in scored),
            seed,
        )
    return scored, made


def _step_loss(model: ReidModel, pair: Pair, cfg: MatcherTraining):
    n_prev = len(pair.previous)
    desc = encode_supports(
        model.encoder,
        pair.previous.supports + pair.current.supports,
        model.support.radius,
        model.support.voxel_size,
        chunk=1 << 30,
    )
    q_xyz = torch.tensor(pair.current.centres, dtype=torch.float32)
    c_xyz = torch.tensor(pair.previous.centres, dtype=torch.float32)
    logits = model.matcher(desc[n_prev:], q_xyz, desc[:n_prev], c_xyz, *_summaries(pair))
    target = torch.tensor(pair.target)  # a copy: the array may be read-only
    return matching_loss(logits, target, cfg.injective_weight, cfg.no_match_weight)


def train_model(
    pairs: Sequence[Pair],
    support: SupportConfig,
    matcher: NetworkConfig,
    cfg: MatcherTraining,
    channels: Sequence[int] = DEFAULT_CHANNELS,
    init: ReidModel | None = None,
) -> tuple[ReidModel, dict]:
    """Train on the spatial training parts of ``pairs``; returns the best model and a summary.

    ``init`` (e.g. the shipped model) fine-tunes: its weights and fitted priors are the start and,
    scored as step 0, the model to beat on validation; its no-match biases are kept."""
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    # A pair whose current session has no fruit (a segmenter that found none there) has nothing
    # to match and no row to cut along.
    pairs = [p for p in pairs if len(p.current)]
    splits = [split_along_row(p, cfg.val_fraction) for p in pairs]
    train_parts = [t for t, _ in splits if len(t.current)]
    val_parts = [v for _, v in splits if len(v.current)]
    if not train_parts or not val_parts:
        raise ValueError("the spatial split left no training or no validation fruit")
    val_parts, val_made = _scorable(val_parts, cfg.seed, "validation split")
    model = ReidModel(support, matcher, init.channels if init is not None else channels)
    variance = motion_variance(train_parts, matcher.match_radius)
    if init is not None:
        model.load_state_dict(init.state_dict())
    else:
        if variance > 0:
            model.matcher.init_prior(variance)
        model.matcher.init_summary_prior(summary_changes(train_parts, matcher.match_radius))
    motion = MotionModel.observed(train_parts, matcher.match_radius)
    sessions = [side for p in train_parts for side in (p.previous, p.current) if len(side)]
    optimiser = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, cfg.steps) if cfg.cosine_decay else None

    initial = validation_mf1(model, val_parts)
    best, best_step, best_state = initial, 0, copy.deepcopy(model.state_dict())
    start_right = np.equal(*validation_decisions(model, val_parts)) if init is not None else None
    history = [{"step": 0, "val_mF1": initial}]
    log.info("%s validation mF1 %.3f", "initial (fine-tuning)" if init is not None else "untrained", initial)
    start = time.perf_counter()
    for step in range(1, cfg.steps + 1):
        model.train()
        if motion is not None and rng.random() < cfg.self_pairs:
            pair = self_pair(sessions[int(rng.integers(len(sessions)))], motion, rng)
        else:
            pair = train_parts[int(rng.integers(len(train_parts)))]
        window = sample_window(pair, cfg.window_fruit, matcher.match_radius, rng)
        terms = _step_loss(model, augment_pair(window, cfg.augment, rng), cfg)
        optimiser.zero_grad()
        terms.total.backward()
        optimiser.step()
        if schedule is not None:
            schedule.step()
        if step % cfg.eval_every == 0 or step == cfg.steps:
            score = validation_mf1(model, val_parts)
            history.append(
                {
                    "step": step,
                    "loss": float(terms.total.detach()),
                    "ce": terms.cross_entropy,
                    "row": terms.row,
                    "col": terms.col,
                    "val_mF1": score,
                }
            )
            log.info(
                "step %d loss %.4f (ce %.4f row %.4f col %.4f) val mF1 %.3f",
                step,
                float(terms.total.detach()),
                terms.cross_entropy,
                terms.row,
                terms.col,
                score,
            )
            # A tie goes to the later, longer-trained weights, but when fine-tuning to the
            # shipped ones: they learned from many pairs, the row's validation strip is small,
            # so a step replaces them only when it gets clearly more of the strip's fruit right.
            if init is None:
                better = score >= best
            else:
                better = score > best and clearly_better(
                    np.equal(*validation_decisions(model, val_parts)), start_right
                )
            if better:
                best, best_step, best_state = score, step, copy.deepcopy(model.state_dict())
    model.load_state_dict(best_state)
    model.eval()
    has_priors = matcher.spatial_prior or matcher.summary_prior
    read_outs = ["priors", "network"] if has_priors else ["network"]
    if init is None:
        calibration, _ = _scorable(list(pairs), cfg.seed + 1, "no-match calibration pairs")
        bias, sweep = calibrate_no_match(model, calibration)
        read_out_biases = {
            scores: calibrate_no_match(model, calibration, scores=scores)[0] for scores in read_outs
        }
    else:
        # The shipped biases were calibrated on every pretraining pair. On one row's pair, with a
        # handful of new fruit, the sweep moved them by up to 6 logits and cost held-out seasons
        # more than it won, so fine-tuning keeps them (they are buffers: the weights' state has them).
        bias, sweep = float(model.matcher.bias("fused")), []
        read_out_biases = {scores: float(model.matcher.bias(scores)) for scores in read_outs}
    calibrated = validation_mf1(model, val_parts)
    log.info(
        "no-match bias %+.2f (%s): validation mF1 %.3f -> %.3f",
        bias,
        f"whole pairs mF1 {max(s['mF1'] for s in sweep):.3f}" if sweep else "the shipped one, kept",
        best,
        calibrated,
    )
    log.info(
        "trained in %.1f s (kept out of the checkpoint, so equal runs give equal files)",
        time.perf_counter() - start,
    )
    info = {
        "initial_val_mF1": initial,
        "best_val_mF1": best,
        "best_step": best_step,
        "no_match_bias": bias,
        "read_out_no_match_bias": read_out_biases,
        "val_negatives_made": val_made,
        "calibrated_val_mF1": calibrated,
        "bias_sweep": sweep,
        "val_counts": validation_counts(model, val_parts),
        "history": history,
        "train_fruit": int(sum(len(p.current) for p in train_parts)),
        "val_fruit": int(sum(len(p.current) for p in val_parts)),
        "motion_sigma": float(np.sqrt(variance)),
        "prior_beta": model.matcher.prior_beta(),
        "summary_weights": model.matcher.summary_weights(),
        "summary_centre": model.matcher.summary_centre.tolist(),
    }
    return model, info
