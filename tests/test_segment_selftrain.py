"""Self-training on a scan's own segments: its settings, that it learns the labels it is given
and leaves the network it started from alone, when it runs at all, and that the second pass is
the two networks' mean."""

import numpy as np
import pytest
import torch
from test_segment_model import TINY, toy_row

from fruitpipe.segment import selftrain
from fruitpipe.segment.infer import RowPrediction, predict_tiles, row_tiles
from fruitpipe.segment.model import PanopticNet
from fruitpipe.segment.selftrain import (
    Averaged,
    SelfTraining,
    segment_self_trained,
    self_train_config,
    self_trained,
)
from fruitpipe.segment.settings import segment_config


class Fixed(torch.nn.Module):
    """A stand-in network: the same fruit probability and centre offset at every point."""

    def __init__(self, probability: float, offset: float) -> None:
        super().__init__()
        self.cfg = segment_config(TINY).model
        self.probability, self.offset = probability, offset

    def forward(self, xyz, rgb, batch=None):
        logits = torch.log(torch.tensor([1 - self.probability, self.probability])).expand(len(xyz), 2)
        return logits, torch.full((len(xyz), 3), self.offset)


def test_the_length_rate_and_seed_are_the_plans_the_offset_loss_is_off_and_the_rest_the_presets():
    model_cfg = segment_config(TINY)
    preset_train = segment_config({**TINY, "train": {**TINY["train"], "batch_size": 2}}).train
    tuned = self_train_config(model_cfg, preset_train, SelfTraining(3, 0.002, 7))
    assert (tuned.train.epochs, tuned.train.lr, tuned.train.seed) == (3, 0.002, 7)
    assert tuned.train.loss.offset == 0 and preset_train.loss.offset > 0
    assert (tuned.train.loss.ce, tuned.train.loss.lovasz) == (preset_train.loss.ce, preset_train.loss.lovasz)
    assert tuned.train.batch_size == 2 and tuned.train.steps_per_epoch == preset_train.steps_per_epoch
    assert tuned.model == model_cfg.model and tuned.infer == model_cfg.infer


@pytest.mark.parametrize(
    ("epochs", "lr", "message"),
    [(-1, 0.001, "epochs must be 0 or more, got -1"), (4, 0.0, "lr must be positive, got 0")],
)
def test_a_negative_length_or_a_rate_that_is_not_positive_is_refused(epochs, lr, message):
    with pytest.raises(ValueError, match=message):
        SelfTraining(epochs, lr)


def fruit_probability(net: PanopticNet, table, cfg) -> np.ndarray:
    """Per point of the row, the network's fruit probability (tiles as at inference)."""
    probability = np.zeros(len(table.xyz))
    _, tiles = row_tiles(table.xyz, cfg.infer)
    for out in predict_tiles(net, table.xyz, table.rgb, tiles):
        probability[out.tile.points] = out.fruit_prob
    return probability


def test_the_copy_learns_the_scans_labels_and_the_network_it_started_from_is_left_as_it_was():
    table = toy_row()
    cfg = segment_config(TINY)
    torch.manual_seed(0)
    start = PanopticNet(cfg.model).eval()
    before = {k: v.clone() for k, v in start.state_dict().items()}
    plan = self_train_config(cfg, cfg.train, SelfTraining(4, 0.01, 0))
    adapted = self_trained(start, plan, table.xyz, table.rgb, table.instance, 0.015)
    assert all(torch.equal(v, before[k]) for k, v in start.state_dict().items())
    fruit = table.instance > 0
    gap = lambda p: p[fruit].mean() - p[~fruit].mean()  # noqa: E731
    assert gap(fruit_probability(adapted, table, cfg)) > gap(fruit_probability(start, table, cfg)) + 0.2
    again = self_trained(start, plan, table.xyz, table.rgb, table.instance, 0.015)  # the same, to rounding
    assert all(torch.allclose(v, again.state_dict()[k], atol=1e-5) for k, v in adapted.state_dict().items())


def test_the_scan_is_segmented_again_only_when_there_is_something_to_learn(monkeypatch):
    seen, trained = [], []

    def segment(network, found):
        seen.append(network)
        return RowPrediction(np.array(found, np.uint32), np.zeros(len(found), np.float32), 0.01)

    start, copy = Fixed(0.5, 0.0), Fixed(0.9, 0.0)

    def stand_in(net, cfg, xyz, rgb, instance, bandwidth):
        trained.append(instance.tolist())
        return copy

    monkeypatch.setattr(selftrain, "self_trained", stand_in)
    cfg = segment_config(TINY)
    off = self_train_config(cfg, cfg.train, SelfTraining(0))
    on = self_train_config(cfg, cfg.train, SelfTraining(2))
    xyz, rgb = np.zeros((3, 3)), np.zeros((3, 3), np.uint8)
    first, adapted = segment_self_trained(lambda n: segment(n, [0, 1, 1]), start, off, xyz, rgb, 0.01)
    assert adapted is None and first.instance.tolist() == [0, 1, 1] and seen == [start]
    first, adapted = segment_self_trained(lambda n: segment(n, [0, 0, 0]), start, on, xyz, rgb, 0.01)
    assert adapted is None and trained == []  # no fruit found: nothing to learn from
    first, adapted = segment_self_trained(lambda n: segment(n, [0, 2, 2]), start, on, xyz, rgb, 0.01)
    assert adapted is not None and seen[-2] is start and trained == [[0, 2, 2]]
    assert isinstance(seen[-1], Averaged) and list(seen[-1].members) == [start, copy]


def test_the_second_pass_is_the_mean_of_the_two_networks_probabilities_and_offsets():
    table = toy_row()
    _, tiles = row_tiles(table.xyz, segment_config(TINY).infer)
    both = Averaged([Fixed(0.5, 0.0), Fixed(0.9, 0.02)])
    for out in predict_tiles(both, table.xyz, table.rgb, tiles, turns=1, shifts=2):
        np.testing.assert_allclose(out.fruit_prob, 0.7, atol=1e-6)  # (0.5 + 0.9) / 2
        np.testing.assert_allclose(out.centre - out.xyz, 0.01, atol=1e-6)  # (0 + 0.02) / 2
