"""Training loss ``L = CE(Ĥ, H*) + λinj (L_row + L_col)`` on the A × (B+1) match matrix.

``Ĥ`` is the row-wise softmax of the matcher's logits (column 0 = no match), ``H*`` the
ground-truth column per query. The two injectivity terms push the soft assignment
towards a partial one-to-one map, which the batch assignment then reads off:

- ``L_row = mean_q (1 − Σ_j Ĥ_qj²)``: zero only when each query puts all its mass on one
  column (a decisive row);
- ``L_col = mean_j max(0, Σ_q Ĥ_qj − 1)`` over the real candidates: a previous fruit can
  be claimed by at most one query (the no-match column is exempt).

The optional ``no_match_weight`` scales the cross-entropy of queries whose answer is
"no match" (the reference re-weights that class because it is rare).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.nn import functional as F


@dataclass
class LossTerms:
    """The total loss and its parts (parts detached, for logging)."""

    total: torch.Tensor
    cross_entropy: float
    row: float
    col: float


def matching_loss(
    logits: torch.Tensor,
    target: torch.Tensor,
    injective_weight: float = 0.08,
    no_match_weight: float | None = None,
) -> LossTerms:
    """Loss for logits (A, B+1) and target columns (A,) (0 = no match, j+1 = candidate j).

    Queries whose true candidate is masked (logit −inf: it moved farther than the match
    radius) cannot be answered and are left out of the cross-entropy.
    """
    log_probs = torch.log_softmax(logits, dim=-1)
    picked = log_probs.gather(1, target[:, None]).squeeze(1)
    answerable = torch.isfinite(picked)
    weights = torch.ones_like(picked)
    if no_match_weight is not None:
        weights = torch.where(target == 0, torch.full_like(weights, no_match_weight), weights)
    weights = weights * answerable
    safe = torch.where(answerable, picked, torch.zeros_like(picked))
    ce = -(weights * safe).sum() / weights.sum().clamp_min(1e-12)

    probs = log_probs.exp()
    row = (1.0 - probs.square().sum(dim=1)).mean() if probs.shape[0] else probs.sum()
    claimed = probs[:, 1:].sum(dim=0)
    col = F.relu(claimed - 1.0).mean() if claimed.numel() else probs.sum()
    total = ce + injective_weight * (row + col)
    return LossTerms(total, float(ce.detach()), float(row.detach()), float(col.detach()))
