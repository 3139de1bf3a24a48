"""Adapting the segmenter: fine-tuned and trained from nothing side by side, val keeps the better."""

import pytest
from test_segment_model import TINY, toy_row

from fruitpipe.segment import adapt
from fruitpipe.segment.adapt import better_on_val, finetune_or_scratch, from_scratch, kept_val_pq
from fruitpipe.segment.settings import segment_config
from fruitpipe.segment.train import TrainResult, train_segmenter


def result(val_pq, bandwidth=0.02, table=((0.01, 40.0), (0.02, 70.0))):
    """A training result with a val score and a bandwidth grid, no weights."""
    rows = [{"bandwidth": bw, "PQ": pq} for bw, pq in table]
    return TrainResult({}, None, bandwidth, 3, val_pq, bandwidth_table=rows)


def test_the_val_score_compared_is_the_grid_row_at_the_kept_bandwidth():
    # Epochs were scored at the preset's bandwidth (50 here), the kept one scores 70.
    assert kept_val_pq(result(50.0)) == 70.0
    assert kept_val_pq(result(50.0, bandwidth=0.015)) == 50.0  # off the grid: the epochs' score
    assert kept_val_pq(result(50.0, table=())) == 50.0


def test_the_new_weights_are_kept_only_when_strictly_better_on_val():
    tuned = result(0.0, table=((0.02, 60.0),))
    assert better_on_val(tuned, result(0.0, table=((0.02, 60.0),))) is tuned
    fresh = result(0.0, table=((0.02, 60.5),))
    assert better_on_val(tuned, fresh) is fresh


def test_without_val_sessions_or_a_scratch_length_only_fine_tuning_runs(monkeypatch):
    calls = []

    def stand_in(train, val, cfg, min_points, init=None, init_bandwidth=None):
        calls.append(init is not None)
        pq = 80.0 if init is not None else 90.0
        return result(pq, table=((0.02, pq),))

    monkeypatch.setattr(adapt, "train_segmenter", stand_in)
    cfg = segment_config(TINY)
    assert finetune_or_scratch([1], [], cfg, cfg, 20, {}, None).val_fruit_pq == 80.0
    assert finetune_or_scratch([1], [2], cfg, None, 20, {}, None).val_fruit_pq == 80.0
    assert calls == [True, True]
    assert finetune_or_scratch([1], [2], cfg, cfg, 20, {}, None).val_fruit_pq == 90.0
    assert calls == [True, True, True, False]


def test_a_good_start_is_fine_tuned_and_a_useless_one_replaced_by_training_from_nothing():
    # Oracle: the val fruit PQ of each candidate, computed by training them separately.
    table = toy_row()
    cfg = segment_config({**TINY, "train": {**TINY["train"], "epochs": 1, "lr": 1e-5}})
    good = train_segmenter(
        [table], [table], segment_config({**TINY, "train": {**TINY["train"], "epochs": 12}})
    )
    useless = train_segmenter([table], [], cfg)  # one step-starved epoch from random weights
    longer = from_scratch(cfg, 12, TINY["train"]["lr"])
    assert (longer.train.epochs, longer.train.lr, cfg.train.epochs) == (12, TINY["train"]["lr"], 1)
    fresh_pq = kept_val_pq(train_segmenter([table], [table], longer))
    for start, keeps_fresh in ((good, False), (useless, True)):
        tuned_pq = kept_val_pq(train_segmenter([table], [table], cfg, 20, start.state_dict, start.bandwidth))
        kept = finetune_or_scratch([table], [table], cfg, longer, 20, start.state_dict, start.bandwidth)
        assert (fresh_pq > tuned_pq) is keeps_fresh, (fresh_pq, tuned_pq)
        assert kept_val_pq(kept) == pytest.approx(max(fresh_pq, tuned_pq))
        assert (kept.history[0]["epoch"] != 0) is keeps_fresh  # fine-tuning scores its start as epoch 0
