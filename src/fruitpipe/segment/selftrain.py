"""Self-training: the segmenter adapted to one scan by its own segments, without labels.

A network trained on generated rows calls bits of leaves, stems and calyces of another row
fruit. The rules after clustering catch a segment only when the whole of it is wrong, and only
at a threshold chosen on the pretraining family. Fine-tuning the network for a few steps on
the scan itself, labelled by its own segments once the rules have run (what they left out is
background), lets it learn the scan's leaves, light and scanner, which no generated row showed
it; its normalisation statistics follow the scan too. The fruit-or-not losses train, the offset
loss is off: the segments' centres are the clustering's, merges included, and teaching the
offsets to point at a merge's middle would make it for good.

Each scan is adapted on its own, so a new week changes no other week's segments. The network
starts from the model given, and the kept weights are the preset's moving average of the steps'
(``train.ema_decay``), which stays near the start. The scan is then segmented again at the
model's bandwidth, with the same rules, by the adapted copy and the model given together
(:class:`Averaged`): the copy has also learnt the first pass's misses as background, and on rows
like the pretraining ones, where there is little else to learn, alone it loses fruit the model
given finds; averaged, they keep what the copy learnt off the family and lose less on it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from fruitpipe.io.points import PointTable
from fruitpipe.log import log, timed
from fruitpipe.segment.infer import RowPrediction
from fruitpipe.segment.model import PanopticNet
from fruitpipe.segment.settings import SegmentConfig, SegmenterTraining
from fruitpipe.segment.train import train_segmenter

#: Off unless asked for (the workflow asks by config ``segment.self_train``; 4 is a fine-tuning's length).
DEFAULT_EPOCHS = 0
#: A fine-tuning's lr0 (a tenth of the cpu preset's from-scratch one).
DEFAULT_LR = 0.0005


@dataclass(frozen=True)
class SelfTraining:
    """How long and how fast a scan's self-training runs (epochs 0: none)."""

    epochs: int = DEFAULT_EPOCHS
    lr: float = DEFAULT_LR
    seed: int = 0

    def __post_init__(self) -> None:
        if self.epochs < 0:
            raise ValueError(f"self-training epochs must be 0 or more, got {self.epochs}")
        if not self.lr > 0:
            raise ValueError(f"self-training lr must be positive, got {self.lr:g}")


class Averaged(nn.Module):
    """Networks that answer together: per point the mean of their fruit probabilities and of
    their centre offsets. It answers as one network does, ``(logits, offsets)``, the logits being
    the log of the mean probabilities, so tiled inference reads it unchanged."""

    def __init__(self, networks: list[PanopticNet]) -> None:
        super().__init__()
        self.members = nn.ModuleList(networks)
        self.cfg = networks[0].cfg

    def forward(
        self, xyz: torch.Tensor, rgb: torch.Tensor, batch: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        answers = [net(xyz, rgb, batch) for net in self.members]
        probability = torch.stack([torch.softmax(logits, dim=1) for logits, _ in answers]).mean(dim=0)
        offsets = torch.stack([moves for _, moves in answers]).mean(dim=0)
        return torch.log(probability.clamp_min(1e-12)), offsets


def self_train_config(cfg: SegmentConfig, train: SegmenterTraining, plan: SelfTraining) -> SegmentConfig:
    """``cfg`` (the model's) with the preset's ``train`` block at ``plan``'s length, lr and seed,
    and the offset loss off."""
    loss = dataclasses.replace(train.loss, offset=0.0)
    train = dataclasses.replace(train, epochs=plan.epochs, lr=plan.lr, seed=plan.seed, loss=loss)
    return dataclasses.replace(cfg, train=train)


def self_trained(
    net: PanopticNet,
    cfg: SegmentConfig,
    xyz: np.ndarray,
    rgb: np.ndarray,
    instance: np.ndarray,
    bandwidth: float,
) -> PanopticNet:
    """A copy of ``net`` fine-tuned by ``cfg.train`` on one scan labelled ``instance`` (0 =
    background); ``net`` itself is left as it is."""
    table = PointTable(np.asarray(xyz, np.float64), rgb, instance=np.asarray(instance).astype(np.uint32))
    result = train_segmenter([table], [], cfg, init=net.state_dict(), init_bandwidth=bandwidth)
    adapted = PanopticNet(cfg.model)
    adapted.load_state_dict(result.state_dict)
    adapted.eval()
    return adapted


def segment_self_trained(
    segment: Callable[[nn.Module], RowPrediction],
    net: PanopticNet,
    cfg: SegmentConfig,
    xyz: np.ndarray,
    rgb: np.ndarray,
    bandwidth: float,
) -> tuple[RowPrediction, RowPrediction | None]:
    """``(first, adapted)``: ``segment(net)``, and ``segment`` of ``net`` and its copy
    self-trained on those segments, averaged (None when ``cfg.train.epochs`` is 0 or the first
    pass found no fruit to learn from). ``segment`` maps a network to the scan's prediction:
    ``segment_row`` with the scan, the bandwidth and the rules bound."""
    first = segment(net)
    if cfg.train.epochs == 0:
        return first, None
    if not (first.instance > 0).any():
        log.info("self-training skipped: the first pass found no fruit to learn from")
        return first, None
    log.info(
        "first pass: %d segments (%d leaf blades and %d unsure left out, %d joins)",
        len(np.unique(first.instance)) - 1,
        first.sheets_dropped,
        first.unsure_dropped,
        first.pieces_joined,
    )
    with timed(f"self-training for {cfg.train.epochs} epochs on the scan's own segments"):
        adapted = self_trained(net, cfg, xyz, rgb, first.instance, bandwidth)
    return first, segment(Averaged([net, adapted]))
