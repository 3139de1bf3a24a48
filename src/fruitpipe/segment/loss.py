"""The segmentation loss: λce·CE + λlov·Lovász-softmax + λoff·L1 offset.

Cross-entropy supervises both classes (the reference passed ``ignore_index=0`` and so never
saw a background point). Lovász-softmax (Berman et al., 2018) optimises the per-class IoU
directly, which is what the panoptic metric rewards. The offset term is the L1 distance of
the predicted offset to (instance centre - point) over ground-truth fruit points only.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from fruitpipe.settings import from_schema, preset_defaults


def lovasz_grad(gt_sorted: torch.Tensor) -> torch.Tensor:
    """Gradient of the Lovász extension of the Jaccard loss w.r.t. sorted errors."""
    gts = gt_sorted.sum()
    intersection = gts - gt_sorted.cumsum(0)
    union = gts + (1.0 - gt_sorted).cumsum(0)
    jaccard = 1.0 - intersection / union
    if gt_sorted.numel() > 1:
        jaccard[1:] = jaccard[1:] - jaccard[:-1]
    return jaccard


def lovasz_softmax(probs: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Lovász-softmax loss of per-point class probabilities ``(N, C)`` and labels ``(N,)``.

    Averaged over the classes present in ``labels`` (the reference's ``classes='present'``).
    """
    losses = []
    for c in range(probs.shape[1]):
        fg = (labels == c).to(probs.dtype)
        if fg.sum() == 0:
            continue
        errors = (fg - probs[:, c]).abs()
        # Stable: tied errors (common) keep a fixed order, and with it the subgradient, whatever
        # the sort's implementation would do with ties.
        errors_sorted, perm = torch.sort(errors, descending=True, stable=True)
        losses.append(torch.dot(errors_sorted, lovasz_grad(fg[perm])))
    if not losses:
        return probs.sum() * 0.0
    return torch.stack(losses).mean()


@dataclass
@from_schema(lambda: preset_defaults("train")["loss"])
class LossWeights:
    """The three terms' weights (paper 2 / 10 / 10; the reference code used 6 for Lovász)."""

    ce: float
    lovasz: float
    offset: float


def segmentation_loss(
    logits: torch.Tensor,
    offsets: torch.Tensor,
    semantic: torch.Tensor,
    offset_target: torch.Tensor,
    weights: LossWeights,
) -> dict[str, torch.Tensor]:
    """The weighted loss and its terms; all inputs are per point.

    ``semantic`` is 0/1 per point, ``offset_target`` is centre − point (metres) and is only
    used where ``semantic`` is 1.
    """
    ce = F.cross_entropy(logits, semantic)
    lov = lovasz_softmax(F.softmax(logits, dim=1), semantic)
    fruit = semantic > 0
    if fruit.any():
        off = (offsets[fruit] - offset_target[fruit]).abs().sum(dim=1).mean()
    else:
        off = offsets.sum() * 0.0
    total = weights.ce * ce + weights.lovasz * lov + weights.offset * off
    return {"loss": total, "ce": ce.detach(), "lovasz": lov.detach(), "offset": off.detach()}
