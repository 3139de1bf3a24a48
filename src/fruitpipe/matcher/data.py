"""Training data for the matcher: labelled session pairs, the spatial split, augmentation.

A *pair* is (previous session, current session) of ground-truth fruit; the same physical
fruit carries the same id in both, so the target column of a current fruit is 1 + the
index of the previous fruit with its id, or 0 (no match). The fruit of a pair are split
along the row (its longest horizontal axis) into a training part and a validation part
(~80 / 20 %), so validation measures fruit the model never saw. Training samples are
windows of consecutive fruit along the row, augmented per support cloud, with random
fruit dropout at a random rate, so that the model meets both no-match cases and
candidates that have no counterpart (picked fruit).

*Self-pairs* (:func:`self_pair`) stretch the one labelled pair further: a scan is paired
with itself, its fruit moved, grown and ripened by changes drawn from the true pairs of
the training part, each side keeping a disjoint random half of every support's
points (so identity cannot be read off identical points). They add new queries — every
fruit of both training sessions — without new labels.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fruitpipe.lighting import random_light
from fruitpipe.matcher.settings import MatcherAugmentation
from fruitpipe.matcher.summary import relit
from fruitpipe.matcher.support import Support

UNTIED_IDS = 1 << 31  # fruit ids from here up: predicted fruit tied to no ground truth (reid tie)
_CURRENT_UNTIED = 1 << 30  # their offset on a pair's current side, so they match no previous one


@dataclass
class SessionFruits:
    """The fruit of one session: ids (K,), centres (K, 3), support clouds and summaries.

    ``summary`` (K, 5): the fruit table's radius, point count and mean colour
    (:mod:`fruitpipe.matcher.summary`); None where a matcher does not use them.
    """

    fruit_id: np.ndarray
    centres: np.ndarray
    supports: list[Support]
    summary: np.ndarray | None = None

    def take(self, index: np.ndarray) -> SessionFruits:
        summary = None if self.summary is None else self.summary[index]
        return SessionFruits(
            self.fruit_id[index], self.centres[index], [self.supports[i] for i in index], summary
        )

    def __len__(self) -> int:
        return len(self.fruit_id)


@dataclass
class Pair:
    """A previous/current pair with the ground-truth column of every current fruit."""

    previous: SessionFruits
    current: SessionFruits

    @classmethod
    def of_sessions(cls, previous: SessionFruits, current: SessionFruits) -> Pair:
        """The pair of two sessions' tables; untied fruit (ids from :data:`UNTIED_IDS`) are
        numbered apart on the current side, as they stand for no fruit of the other session."""
        ids = current.fruit_id.astype(np.int64)
        untied = ids >= UNTIED_IDS
        if untied.any():
            current = replace(current, fruit_id=np.where(untied, ids + _CURRENT_UNTIED, ids))
        return cls(previous, current)

    @property
    def target(self) -> np.ndarray:
        """Column per current fruit: 0 = no match, j + 1 = previous fruit j."""
        column = {int(fid): j + 1 for j, fid in enumerate(self.previous.fruit_id)}
        return np.array([column.get(int(fid), 0) for fid in self.current.fruit_id], dtype=np.int64)

    def true_matches(self, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """(current, previous) index arrays of the same fruit in both sessions, moved at most ``radius``."""
        target = self.target
        current = np.flatnonzero(target > 0)
        previous = target[current] - 1
        moved = np.linalg.norm(self.current.centres[current] - self.previous.centres[previous], axis=1)
        near = moved <= radius
        return current[near], previous[near]


def row_direction(centres: np.ndarray) -> np.ndarray:
    """Unit horizontal vector along which the fruit spread most (the row direction)."""
    xy = centres[:, :2] - centres[:, :2].mean(axis=0)
    if len(xy) < 2:
        return np.array([1.0, 0.0, 0.0])
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    return np.array([vt[0, 0], vt[0, 1], 0.0])


def split_along_row(pair: Pair, val_fraction: float) -> tuple[Pair, Pair]:
    """Cut the pair across the row: the first ``1 - val_fraction`` of current fruit train.

    Both sessions are cut at the same position, so a fruit and its previous self land on
    the same side (up to fruit that moved across the cut by millimetres).
    """
    axis = row_direction(pair.current.centres)
    cut = np.quantile(pair.current.centres @ axis, 1.0 - val_fraction)
    parts = []
    for side in (np.less, np.greater_equal):
        parts.append(
            Pair(
                pair.previous.take(np.flatnonzero(side(pair.previous.centres @ axis, cut))),
                pair.current.take(np.flatnonzero(side(pair.current.centres @ axis, cut))),
            )
        )
    return parts[0], parts[1]


def with_negatives(pairs: list[Pair], share: float, seed: int) -> tuple[list[Pair], bool]:
    """``pairs`` as they are when some current fruit is new; otherwise with negatives made.

    A split without new fruit leaves F1n undefined (nothing new, nothing called new), so
    choosing weights by mF1 would be blind to the no-match decision. Then, per pair, a seeded
    ``share`` of the fruit seen in both sessions loses its previous self (the current one
    becomes new) and another ``share`` its current self (the previous one was picked).
    Returns the pairs and whether negatives were made.
    """
    if any((pair.target == 0).any() for pair in pairs):
        return pairs, False
    rng = np.random.default_rng(seed)
    made = []
    for pair in pairs:
        common = np.intersect1d(pair.previous.fruit_id, pair.current.fruit_id)
        n_drop = max(1, int(round(share * len(common)))) if len(common) >= 2 else 0
        chosen = rng.permutation(common)
        new, picked = chosen[:n_drop], chosen[n_drop : 2 * n_drop]
        previous = pair.previous.take(np.flatnonzero(~np.isin(pair.previous.fruit_id, new)))
        current = pair.current.take(np.flatnonzero(~np.isin(pair.current.fruit_id, picked)))
        made.append(Pair(previous, current))
    return made, True


@dataclass
class MotionModel:
    """What the training part shows of week-to-week change, as samples to redraw from.

    One sample per true match within the match radius: ``moves`` (M, 3) displacements,
    ``growth`` (M,) ratios of the support's spread (median point distance from its centre)
    now and before, and ``summary_ratio`` (M, 5) ratios of the fruit summaries (growth,
    ripening, visibility), or None when the pairs carry no summaries.
    """

    moves: np.ndarray
    growth: np.ndarray
    summary_ratio: np.ndarray | None

    @classmethod
    def observed(cls, pairs: list[Pair], radius: float) -> MotionModel | None:
        """Samples from the true matches of ``pairs``; None when there are none."""
        moves, growth, ratios = [], [], []
        for pair in pairs:
            for i, j in zip(*pair.true_matches(radius)):
                moves.append(pair.current.centres[i] - pair.previous.centres[j])
                before, now = _spread(pair.previous.supports[j]), _spread(pair.current.supports[i])
                growth.append(now / before if before > 0 and now > 0 else 1.0)
                if pair.previous.summary is not None and pair.current.summary is not None:
                    ratios.append(_ratio(pair.current.summary[i], pair.previous.summary[j]))
        if not moves:
            return None
        return cls(np.array(moves), np.array(growth), np.array(ratios) if len(ratios) == len(moves) else None)


def _spread(support: Support) -> float:
    return float(np.median(np.linalg.norm(support.offsets, axis=1))) if len(support.offsets) else 0.0


def _ratio(now: np.ndarray, before: np.ndarray) -> np.ndarray:
    """Element-wise now / before, 1 where before is 0 (nothing to scale)."""
    return np.where(before > 0, now / np.where(before > 0, before, 1.0), 1.0)


def self_pair(fruits: SessionFruits, motion: MotionModel, rng: np.random.Generator) -> Pair:
    """One session against itself: the current side moved, grown and ripened as the training
    part shows (one observed change per fruit, drawn whole so its parts stay consistent).

    Every fruit keeps its id, so every query has its answer; no-match cases come from the
    usual fruit dropout of :func:`augment_pair`.
    """
    n = len(fruits)
    draw = rng.integers(len(motion.moves), size=n)
    before, now = [], []
    for support, factor in zip(fruits.supports, motion.growth[draw]):
        order = rng.permutation(len(support.offsets))
        half, rest = order[: len(order) // 2], order[len(order) // 2 :]
        before.append(Support(support.offsets[half], support.rgb[half]))
        now.append(Support((support.offsets[rest] * factor).astype(np.float32), support.rgb[rest]))
    summary_before = summary_now = None
    if fruits.summary is not None and motion.summary_ratio is not None:
        summary_before = fruits.summary.copy()
        summary_now = (fruits.summary * motion.summary_ratio[draw]).astype(np.float32)
        summary_now[:, 2:5] = np.clip(summary_now[:, 2:5], 0.0, 255.0)
    return Pair(
        SessionFruits(fruits.fruit_id, fruits.centres, before, summary_before),
        SessionFruits(fruits.fruit_id, fruits.centres + motion.moves[draw], now, summary_now),
    )


def sample_window(pair: Pair, n_fruit: int, margin: float, rng: np.random.Generator) -> Pair:
    """A random window of ``n_fruit`` consecutive current fruit along the row.

    Previous fruit are kept within the window's extent plus ``margin`` (the match radius),
    so every current fruit sees all its candidates.
    """
    if len(pair.current) <= n_fruit:
        return pair
    axis = row_direction(pair.current.centres)
    along = pair.current.centres @ axis
    order = np.argsort(along, kind="stable")
    start = int(rng.integers(0, len(order) - n_fruit + 1))
    chosen = np.sort(order[start : start + n_fruit])
    lo, hi = along[chosen].min() - margin, along[chosen].max() + margin
    prev_along = pair.previous.centres @ axis
    keep_prev = np.flatnonzero((prev_along >= lo) & (prev_along <= hi))
    return Pair(pair.previous.take(keep_prev), pair.current.take(chosen))


def _random_rotation(max_deg: float, rng: np.random.Generator) -> np.ndarray:
    """Rotation by independent angles U(-max, max) about x, y and z."""
    ax, ay, az = np.deg2rad(rng.uniform(-max_deg, max_deg, size=3))
    rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


def augment_support(
    support: Support, aug: MatcherAugmentation, rng: np.random.Generator, light: np.ndarray | None = None
) -> Support:
    """Rotate about the centre, jitter xyz per point, relight, shift and jitter colour.

    ``light`` (3,) multiplies the colours: the session's illumination, drawn once per
    session by :func:`augment_pair` so colours within a session stay comparable.
    """
    rot = _random_rotation(aug.rotation_deg, rng).astype(np.float32)
    offsets = support.offsets @ rot.T + rng.normal(0, aug.xyz_jitter, support.offsets.shape).astype(
        np.float32
    )
    shift = rng.normal(0, aug.colour_jitter, (1, 3))
    rgb = support.rgb * (1.0 if light is None else light) + shift
    rgb = rgb + rng.normal(0, aug.colour_jitter / 2, support.rgb.shape)
    return Support(offsets.astype(np.float32), np.clip(rgb, 0.0, 1.0).astype(np.float32))


def session_light(aug: MatcherAugmentation, rng: np.random.Generator) -> np.ndarray:
    """A session's colour gain (3,): brightness U(1 − g, 1 + g) times a per-channel tint."""
    return random_light(aug.light_gain, aug.light_tint, rng)


def augment_pair(pair: Pair, aug: MatcherAugmentation, rng: np.random.Generator) -> Pair:
    """Fruit dropout in both sessions, a lighting change per session, then per-support
    augmentation and centre noise.

    The dropout rate itself is drawn per step from U(0, max): weeks differ wildly in how
    many fruit are picked (dropped current fruit leave unmatched previous ones) or newly
    set (dropped previous fruit leave current ones without a match), and the matcher must
    work across that range, not at one rate.
    """

    def perturb(fruits: SessionFruits, max_dropout: float) -> SessionFruits:
        dropout = rng.uniform(0.0, max_dropout)
        keep = np.flatnonzero(rng.random(len(fruits)) >= dropout)
        if len(keep) == 0:
            keep = np.arange(len(fruits))
        kept = fruits.take(keep)
        centres = kept.centres + rng.normal(0, aug.centre_noise, kept.centres.shape)
        light = session_light(aug, rng)
        summary = None if kept.summary is None else relit(kept.summary, light)
        return replace(
            kept,
            centres=centres,
            supports=[augment_support(s, aug, rng, light) for s in kept.supports],
            summary=summary,
        )

    return Pair(perturb(pair.previous, aug.dropout_previous), perturb(pair.current, aug.dropout_current))
