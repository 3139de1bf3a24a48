"""The attention matcher: scores every previous-session candidate (and "no match") per query.

For query fruit *q* and each candidate *j* within the match radius *h* the row
``G = [d_q ‖ d_j] + PE(c_q − c_j)`` is built, plus one all-zero **no-match** row; the rows
go Linear → BN → LeakyReLU → TransformerEncoderLayer → BN → LeakyReLU → Linear → one logit
each. Softmax over a query's row of logits gives its match probabilities.

Layout decision: a *sequence* is one query and its *tokens* are that query's candidates, so
self-attention compares the candidates of one query with each other (is this one more
alike than its neighbours?). The reference layout attends across the queries of one
candidate instead. Candidates farther than *h* are left out of the sequence entirely (key
padding), so they never influence the near candidates' scores, their logit is −inf (zero
probability, the distance mask) and attention costs O(A·k²) for k near candidates rather
than O(A·B²).

Fruit summaries (config ``matcher.network.fruit_summary``, :mod:`fruitpipe.matcher.summary`):
each candidate row also carries the size, point count and colour of query and candidate
from the fruit tables, so that "grew a little and ripened" and "a new green fruit where a
red one was picked" are inputs rather than something to infer from a few hundred labels.
The no-match row stays all zeros.

Summary prior (config ``matcher.network.summary_prior``): a second fused term, built like the
spatial prior. Each candidate's logit also gets ``−Σ_k w_k min((Δ_k − μ_k)², c_k)`` over the
four summary features' differences Δ (query minus candidate): a robust Gaussian
log-likelihood of how a fruit changes in a week. :meth:`AttentionMatcher.init_summary_prior`
starts it from the true matches of the training pairs — μ their median change (fruit grow
and redden), ``w = 1 / 2s²`` with s the scaled median absolute deviation, and the cap
``c = (3s)²`` so that one badly observed feature (a fruit seen by three points) costs at most
4.5 rather than vetoing the match. The weights stay learnable. With config
``matcher.network.summary_centre: pair`` (the default) μ is re-estimated for every scored
pair from its own confident mutual nearest neighbours (:mod:`fruitpipe.matcher.pair_prior`),
in training as in use, so a season whose fruit ripen faster than the labelled week's
is not penalised for it; the fitted μ is the fallback when too few pairs are confident.

Optional spatial prior (config ``matcher.network.spatial_prior``): a learned, non-negative
weight β adds ``−β (‖c_q − c_j‖ / h)²`` to each candidate's logit, a fused score of learned
similarity and proximity. β starts from the Gaussian fitted to the training pairs' true
motions (:meth:`AttentionMatcher.init_prior`), so the network has the nearest-neighbour
cue at its right strength from the first step and learns what proximity cannot tell.

Three read-outs (``scores``): ``fused`` (the method ``attention``: learned logit minus both
priors), ``priors`` (the method ``priors``: the two priors alone, the network never runs) and
``network`` (the learned logit alone, for benchmarks); each has its own no-match bias.

No-match calibration: a scalar ``no_match_bias`` (a buffer, saved with the weights) is
added to the no-match logit. Training chooses it after the weights, by the mF1 of the
labelled pairs (:func:`fruitpipe.matcher.train.calibrate_no_match`), just as the nearest-
neighbour baseline chooses its distance threshold on the training pair: the cross-entropy fits
probabilities, but the assignment's match-or-not decision is what F1n and F1p
count, and one scalar moves that decision without touching what was learned.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from fruitpipe.matcher.pair_prior import pair_centre
from fruitpipe.matcher.posenc import positional_encoding
from fruitpipe.matcher.settings import NetworkConfig
from fruitpipe.matcher.summary import FEATURES, pair_features, summary_features

#: The read-outs of :meth:`AttentionMatcher.forward`, and the buffer of each one's no-match bias.
SCORES = {"fused": "no_match_bias", "priors": "priors_no_match_bias", "network": "network_no_match_bias"}


class AttentionMatcher(nn.Module):
    """Logits (A, B+1) for A queries against B candidates; column 0 is "no match"."""

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.config = config
        row = 2 * config.descriptor_dim + (3 * FEATURES if config.fruit_summary else 0)
        self.embed = nn.Linear(row, config.model_dim)
        self.embed_norm = nn.BatchNorm1d(config.model_dim)
        self.attention = nn.TransformerEncoderLayer(
            config.model_dim,
            config.heads,
            dim_feedforward=config.ff_dim,
            dropout=config.dropout,
            batch_first=True,
        )
        self.head_norm = nn.BatchNorm1d(config.model_dim)
        self.head = nn.Linear(config.model_dim, 1)
        # softplus(0.5413) == 1.0 until :meth:`init_prior` fits it to the training motion.
        self.prior_weight = nn.Parameter(torch.tensor(0.5413)) if config.spatial_prior else None
        for bias in SCORES.values():
            self.register_buffer(bias, torch.tensor(0.0))
        if config.summary_centre not in ("pair", "training"):
            raise ValueError(f"summary_centre must be pair or training, got {config.summary_centre!r}")
        if config.summary_prior and not config.fruit_summary:
            raise ValueError("the summary prior needs fruit_summary on")
        # Until :meth:`init_summary_prior`: centre 0 and unit scale (w = softplus(-0.4328) = 1/2, cap 3²).
        self.summary_weight = nn.Parameter(torch.full((FEATURES,), -0.4328)) if config.summary_prior else None
        self.register_buffer("summary_centre", torch.zeros(FEATURES))
        self.register_buffer("summary_cap", torch.full((FEATURES,), 9.0))

    def init_prior(self, motion_variance: float) -> None:
        """Start β at ``h² / (2σ²)``: the log-likelihood of an isotropic Gaussian motion.

        ``σ²`` is the per-axis variance of true week-to-week displacements. With the right
        scale from the first step, training refines the prior instead of having to find it
        (AdamW at lr 3e-4 would move β by a few hundredths in a CPU-sized run).
        """
        if self.prior_weight is None:
            return
        beta = self.config.match_radius**2 / (2.0 * max(motion_variance, 1e-8))
        with torch.no_grad():
            self.prior_weight.copy_(_inverse_softplus(torch.tensor(beta, dtype=torch.float64)).float())

    def init_summary_prior(self, changes: torch.Tensor) -> None:
        """Fit the summary prior to ``changes`` (M, 4): feature differences of true matches.

        Median and scaled MAD rather than mean and standard deviation: a few fruit seen by a
        handful of points have wild summaries and must not widen the prior for all.
        """
        if self.summary_weight is None or len(changes) == 0:
            return
        centre = changes.median(dim=0).values
        scale = (1.4826 * (changes - centre).abs().median(dim=0).values).clamp_min(1e-3)
        with torch.no_grad():
            self.summary_centre.copy_(centre)
            self.summary_cap.copy_((3.0 * scale).square())
            self.summary_weight.copy_(_inverse_softplus(1.0 / (2.0 * scale.double().square())).float())

    def bias(self, scores: str) -> torch.Tensor:
        """The no-match bias buffer of read-out ``scores`` (see :data:`SCORES`)."""
        if scores not in SCORES:
            raise ValueError(f"unknown scores {scores!r} (one of {', '.join(SCORES)})")
        return getattr(self, SCORES[scores])

    def centre_for(
        self, dist: torch.Tensor, query_summary: torch.Tensor, cand_summary: torch.Tensor
    ) -> tuple[torch.Tensor, int | None]:
        """μ of the summary prior for one pair and the number of confident pairs behind it
        (None when μ is the training one by config)."""
        if self.config.summary_centre == "training":
            return self.summary_centre, None
        return pair_centre(
            dist,
            summary_features(query_summary),
            summary_features(cand_summary),
            self.config.match_radius,
            self.summary_centre,
            self.config.summary_centre_min_pairs,
        )

    def summary_weights(self) -> list[float] | None:
        """The current weights w of the summary prior (None when it is off)."""
        return None if self.summary_weight is None else F.softplus(self.summary_weight.detach()).tolist()

    def prior_beta(self) -> float | None:
        """The current weight β of the spatial prior (None when the prior is off)."""
        return None if self.prior_weight is None else float(F.softplus(self.prior_weight.detach()))

    def forward(
        self,
        query_desc: torch.Tensor,
        query_xyz: torch.Tensor,
        cand_desc: torch.Tensor,
        cand_xyz: torch.Tensor,
        query_summary: torch.Tensor | None = None,
        cand_summary: torch.Tensor | None = None,
        scores: str = "fused",
    ) -> torch.Tensor:
        """Score queries (A, z) at centres (A, 3) against candidates (B, z) at (B, 3).

        ``query_summary`` (A, 5) and ``cand_summary`` (B, 5) are the fruit summaries, needed
        when the config's ``fruit_summary`` is on. ``scores``: the read-out (:data:`SCORES`).
        """
        cfg = self.config
        bias = self.bias(scores)
        if cfg.fruit_summary and (query_summary is None or cand_summary is None):
            raise ValueError("this matcher uses fruit summaries: pass query_summary and cand_summary")
        use_priors = scores != "network"
        if scores == "priors" and self.prior_weight is None and self.summary_weight is None:
            raise ValueError("priors scoring needs spatial_prior or summary_prior on")
        a, b = query_desc.shape[0], cand_desc.shape[0]
        if a == 0:
            return query_desc.new_zeros(0, b + 1)
        dist = torch.cdist(query_xyz, cand_xyz) if b else query_xyz.new_zeros(a, 0)
        near = dist <= cfg.match_radius
        counts = near.sum(dim=1)
        k = int(counts.max()) if b else 0
        # Near candidates first, in their original order (stable sort keeps equivariance).
        order = torch.sort((~near).to(torch.int8), dim=1, stable=True).indices[:, :k]
        slot_valid = torch.arange(k, device=counts.device)[None, :] < counts[:, None]

        valid = torch.cat([slot_valid.new_ones(a, 1), slot_valid], dim=1)
        slot_logits = query_xyz.new_full((a, k + 1), float("-inf"))
        if scores == "priors":  # no learned logit: every valid slot starts at 0
            slot_logits[valid] = 0.0
        else:
            slot_logits[valid] = self._learned_logits(
                query_desc, query_xyz, cand_desc, cand_xyz, query_summary, cand_summary, order, valid
            )
        penalty = slot_logits.new_zeros(a, k)
        if use_priors and self.prior_weight is not None:
            near_dist = torch.gather(dist, 1, order) / cfg.match_radius
            penalty = penalty + F.softplus(self.prior_weight) * near_dist.square()
        if use_priors and self.summary_weight is not None:
            centre, _ = self.centre_for(dist, query_summary, cand_summary)
            change = summary_features(query_summary)[:, None, :] - summary_features(cand_summary[order])
            capped = torch.minimum((change - centre).square(), self.summary_cap)
            penalty = penalty + (F.softplus(self.summary_weight) * capped).sum(-1)
        if k:
            slot_logits = torch.cat([slot_logits[:, :1], slot_logits[:, 1:] - penalty], dim=1)

        logits = slot_logits.new_full((a, b + 1), float("-inf"))
        logits[:, 0] = slot_logits[:, 0] + bias
        rows = torch.arange(a, device=order.device)[:, None].expand(a, k)
        logits[rows[slot_valid], order[slot_valid] + 1] = slot_logits[:, 1:][slot_valid]
        return logits

    def _learned_logits(
        self,
        query_desc: torch.Tensor,
        query_xyz: torch.Tensor,
        cand_desc: torch.Tensor,
        cand_xyz: torch.Tensor,
        query_summary: torch.Tensor | None,
        cand_summary: torch.Tensor | None,
        order: torch.Tensor,
        valid: torch.Tensor,
    ) -> torch.Tensor:
        """The network's logit of every valid slot (no-match first per query), packed."""
        cfg = self.config
        a, k = order.shape
        offsets = query_xyz[:, None, :] - cand_xyz[order]  # (A, k, 3)
        pairs = torch.cat([query_desc[:, None, :].expand(a, k, -1), cand_desc[order]], dim=-1)
        pairs = pairs + positional_encoding(offsets, cfg.pe_frequencies, cfg.pe_scale, pairs.shape[-1])
        if cfg.fruit_summary:
            pairs = torch.cat([pairs, pair_features(query_summary, cand_summary[order])], dim=-1)
        tokens = torch.cat([pairs.new_zeros(a, 1, pairs.shape[-1]), pairs], dim=1)  # (A, k+1, row)
        packed = F.leaky_relu(_normalise(self.embed_norm, self.embed(tokens[valid])))
        hidden = packed.new_zeros(a, k + 1, cfg.model_dim)
        hidden[valid] = packed
        hidden = self.attention(hidden, src_key_padding_mask=~valid)
        return self.head(F.leaky_relu(_normalise(self.head_norm, hidden[valid]))).squeeze(-1)


def _normalise(norm: nn.BatchNorm1d, rows: torch.Tensor) -> torch.Tensor:
    """``norm(rows)``, but by the running statistics when training on a single row: a window
    of one fruit with no candidate in reach (a row whose labelled pair holds a handful of fruit
    seen well) has no batch to take statistics from."""
    if norm.training and len(rows) < 2:
        return F.batch_norm(
            rows, norm.running_mean, norm.running_var, norm.weight, norm.bias, training=False, eps=norm.eps
        )
    return norm(rows)


def _inverse_softplus(x: torch.Tensor) -> torch.Tensor:
    """The raw parameter whose softplus is ``x`` (> 0), stable for large ``x`` too."""
    return x + torch.log(-torch.expm1(-x))


def match_probabilities(logits: torch.Tensor, distances: torch.Tensor, radius: float) -> torch.Tensor:
    """Softmax over each query's B+1 logits, then zero every candidate farther than ``radius``.

    Column 0 (no match) is never masked. The mask is not re-normalised, as in the paper:
    a query whose mass sat on far candidates keeps a low, honest probability.
    """
    probs = torch.softmax(logits, dim=-1)
    keep = torch.cat([torch.ones_like(distances[:, :1], dtype=torch.bool), distances <= radius], dim=1)
    return probs * keep
