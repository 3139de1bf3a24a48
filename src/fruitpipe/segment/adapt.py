"""Adapting the segmenter to a row's labelled sessions: fine-tuned or trained anew, val decides.

Which start serves a row depends on how much it looks like the pretraining rows. On held-out
members of the season family, training from nothing on one labelled week scored 8–20 fruit PQ
below the shipped weights; on independent rows of a site of another generator
(``benchmarks/foreign_site.py``) far above them, fine-tuned or not. So with
``models.finetune.segment_scratch`` fine-tuning also trains the preset from nothing on the same
sessions and keeps whichever does better on val. It is off by default because the val week of a
season is the train week's plants a week on: there the new network scores high and still fails
the later weeks (``benchmarks/foreign_season.py``, docs/models.md).
"""

from __future__ import annotations

import dataclasses

from fruitpipe.io.points import PointTable
from fruitpipe.log import log, timed
from fruitpipe.segment.settings import SegmentConfig
from fruitpipe.segment.train import TrainResult, train_segmenter


def from_scratch(cfg: SegmentConfig, epochs: int, lr: float) -> SegmentConfig:
    """``cfg`` training for ``epochs`` at lr0 ``lr``: the preset's from-scratch length beside a
    fine-tuning's shorter one."""
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, epochs=epochs, lr=lr))


def kept_val_pq(result: TrainResult) -> float:
    """Val fruit PQ (%) of the kept weights at the kept bandwidth.

    Training scores its epochs at one bandwidth and may keep another from the grid, so the
    grid's row at the kept bandwidth is the figure two results are compared on."""
    at_kept = [row["PQ"] for row in result.bandwidth_table if row["bandwidth"] == result.bandwidth]
    return at_kept[0] if at_kept else result.val_fruit_pq


def finetune_or_scratch(
    train: list[PointTable],
    val: list[PointTable],
    finetune_cfg: SegmentConfig,
    scratch_cfg: SegmentConfig | None,
    min_points: int,
    init: dict,
    init_bandwidth: float | None,
) -> TrainResult:
    """The fine-tuned result, or the one trained from nothing at ``scratch_cfg`` when it scores a
    higher val fruit PQ (ties keep the fine-tuned one). Without ``scratch_cfg`` or without val
    sessions, only fine-tuning runs."""
    with timed("fine-tuning the shipped weights"):
        tuned = train_segmenter(train, val, finetune_cfg, min_points, init, init_bandwidth)
    if scratch_cfg is None or not val:
        return tuned
    with timed("training from nothing beside it"):
        fresh = train_segmenter(train, val, scratch_cfg, min_points)
    return better_on_val(tuned, fresh)


def better_on_val(tuned: TrainResult, fresh: TrainResult) -> TrainResult:
    """``fresh`` (trained from nothing) when its kept val fruit PQ beats the fine-tuned one's,
    else ``tuned``; the log says which and why."""
    tuned_pq, fresh_pq = kept_val_pq(tuned), kept_val_pq(fresh)
    keep_fresh = fresh_pq > tuned_pq
    log.info(
        "val fruit PQ %.2f fine-tuned, %.2f trained from nothing: keeping the %s weights",
        tuned_pq,
        fresh_pq,
        "new" if keep_fresh else "fine-tuned",
    )
    return fresh if keep_fresh else tuned
