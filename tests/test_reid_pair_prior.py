"""The pair's own summary-prior centre, the ``priors`` read-out, and validation negatives."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from fruitpipe.assign import NO_MATCH, greedy_assign
from fruitpipe.matcher.data import Pair, SessionFruits, with_negatives
from fruitpipe.matcher.network import AttentionMatcher, match_probabilities
from fruitpipe.matcher.pair_prior import confident_pairs, pair_centre
from fruitpipe.matcher.settings import NetworkConfig
from fruitpipe.matcher.summary import summary_features
from fruitpipe.matcher.support import Support

RADIUS = 0.05


def _matcher(centre: str, seed: int = 0) -> AttentionMatcher:
    torch.manual_seed(seed)
    config = NetworkConfig(
        descriptor_dim=8,
        pe_frequencies=1,
        model_dim=16,
        ff_dim=16,
        heads=2,
        match_radius=RADIUS,
        spatial_prior=True,
        summary_prior=True,
        summary_centre=centre,
        summary_centre_min_pairs=5,
    )
    matcher = AttentionMatcher(config).eval()
    # Trained on a week without change: mu = 0, s = 0.02 per feature (w = 1250, cap = 0.0036).
    changes = torch.tensor(np.random.default_rng(0).normal(0.0, 0.02, (200, 4)), dtype=torch.float32)
    changes = changes - changes.median(dim=0).values
    matcher.init_summary_prior(changes)
    matcher.init_prior(0.005**2)
    return matcher


def _ripening_pair(n: int = 12, seed: int = 3):
    """A row of fruit that all moved a few mm, grew 20 % and reddened by +0.2 chromaticity."""
    rng = np.random.default_rng(seed)
    prev_xyz = np.stack([0.1 * np.arange(n), np.zeros(n), np.zeros(n)], axis=1)
    cur_xyz = prev_xyz + rng.normal(0.0, 0.003, prev_xyz.shape)
    prev_summary = np.tile([0.02, 200.0, 100.0, 100.0, 100.0], (n, 1))
    cur_summary = np.tile([0.024, 200.0, 120.0, 80.0, 80.0], (n, 1))
    tensor = lambda a: torch.tensor(a, dtype=torch.float32)  # noqa: E731
    return tensor(cur_xyz), tensor(prev_xyz), tensor(cur_summary), tensor(prev_summary)


def _priors_choice(matcher: AttentionMatcher, cur_xyz, prev_xyz, cur_s, prev_s) -> np.ndarray:
    desc = lambda k: torch.zeros(k, 8)  # noqa: E731  (unused by the priors read-out)
    with torch.no_grad():
        logits = matcher(desc(len(cur_xyz)), cur_xyz, desc(len(prev_xyz)), prev_xyz, cur_s, prev_s, "priors")
    probs = match_probabilities(logits, torch.cdist(cur_xyz, prev_xyz), RADIUS)
    return greedy_assign(probs.numpy())[0]


def test_confident_pairs_are_unambiguous_mutual_nearest_neighbours():
    # Queries 0 and 1 sit next to candidates 0 and 1; query 2 lies between candidates 2 and 3.
    cur = torch.tensor([[0.0, 0, 0], [1.0, 0, 0], [2.05, 0, 0]])
    prev = torch.tensor([[0.001, 0, 0], [1.002, 0, 0], [2.0, 0, 0], [2.1, 0, 0], [5.0, 0, 0]])
    queries, cands = confident_pairs(torch.cdist(cur, prev), RADIUS)
    assert queries.tolist() == [0, 1] and cands.tolist() == [0, 1]
    far = confident_pairs(torch.cdist(cur, prev + 0.2), RADIUS)  # nothing within the radius
    assert len(far[0]) == 0


def test_pair_centre_recovers_growth_and_ripening_or_falls_back():
    cur_xyz, prev_xyz, cur_s, prev_s = _ripening_pair()
    dist = torch.cdist(cur_xyz, prev_xyz)
    fallback = torch.zeros(4)
    centre, n = pair_centre(dist, summary_features(cur_s), summary_features(prev_s), RADIUS, fallback, 5)
    assert n == 12
    assert centre.tolist() == pytest.approx([math.log(1.2), 0.0, 0.2, 0.0], abs=1e-5)
    few, n = pair_centre(dist[:4], summary_features(cur_s[:4]), summary_features(prev_s), RADIUS, fallback, 5)
    assert n == 4 and few is fallback


def test_trained_centre_calls_ripened_fruit_new_and_the_pair_centre_keeps_them():
    pair = _ripening_pair()
    truth = np.arange(12)
    trained, own = _matcher("training"), _matcher("pair")
    for matcher in (trained, own):
        matcher.priors_no_match_bias.fill_(-5.0)  # a candidate must score above -5 to be taken
    # Growth and reddening each pay the capped penalty 4.5: -9 < -5, so all are "new".
    assert (_priors_choice(trained, *pair) == NO_MATCH).all()
    assert np.array_equal(_priors_choice(own, *pair), truth)


def test_priors_rank_by_distance_and_summary_change_only():
    matcher = _matcher("training")
    beta, weights = matcher.prior_beta(), torch.tensor(matcher.summary_weights())
    cur_xyz = torch.tensor([[0.0, 0.0, 0.0]])
    # Candidate 0: 1 cm away, same fruit summary; candidate 1: 0.5 cm away but red -> green.
    prev_xyz = torch.tensor([[0.01, 0.0, 0.0], [0.0, 0.005, 0.0]])
    cur_s = torch.tensor([[0.02, 200.0, 150.0, 60.0, 50.0]])
    prev_s = torch.tensor([[0.02, 200.0, 150.0, 60.0, 50.0], [0.02, 200.0, 60.0, 150.0, 50.0]])
    rng = torch.Generator().manual_seed(1)
    logits = []
    for _ in range(2):  # any descriptors: the priors read-out never looks at them
        q_desc, c_desc = torch.randn(1, 8, generator=rng), torch.randn(2, 8, generator=rng)
        with torch.no_grad():
            logits.append(matcher(q_desc, cur_xyz, c_desc, prev_xyz, cur_s, prev_s, "priors"))
    assert torch.equal(logits[0], logits[1])
    change = summary_features(cur_s) - summary_features(prev_s)
    capped = torch.minimum(change.square(), matcher.summary_cap)
    expected = -(beta * torch.tensor([0.2, 0.1]).square() + (weights * capped).sum(-1))
    assert logits[0][0, 1:].tolist() == pytest.approx(expected.tolist(), rel=1e-5)
    assert logits[0][0, 0] == pytest.approx(0.0)  # no-match: its bias alone
    assert logits[0][0, 1] > logits[0][0, 2]  # the farther candidate with the same colour wins


def test_read_outs_each_have_their_own_bias_and_differ():
    matcher = _matcher("pair")
    cur_xyz, prev_xyz, cur_s, prev_s = _ripening_pair()
    q_desc, c_desc = torch.randn(12, 8), torch.randn(12, 8)
    matcher.no_match_bias.fill_(1.0)
    matcher.priors_no_match_bias.fill_(2.0)
    matcher.network_no_match_bias.fill_(3.0)
    with torch.no_grad():
        out = {
            s: matcher(q_desc, cur_xyz, c_desc, prev_xyz, cur_s, prev_s, s)
            for s in ("fused", "priors", "network")
        }
    assert out["priors"][:, 0].tolist() == pytest.approx([2.0] * 12)
    assert torch.allclose(out["fused"][:, 0] - 1.0, out["network"][:, 0] - 3.0, atol=1e-5)
    assert not torch.allclose(out["fused"][:, 1:].nan_to_num(), out["network"][:, 1:].nan_to_num())
    with pytest.raises(ValueError, match="unknown scores"):
        matcher(q_desc, cur_xyz, c_desc, prev_xyz, cur_s, prev_s, "other")
    with pytest.raises(ValueError, match="summary_centre"):
        AttentionMatcher(dataclasses.replace(matcher.config, summary_centre="median"))


def _sessions(ids: list[int]) -> SessionFruits:
    k = len(ids)
    supports = [Support(np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32)) for _ in ids]
    return SessionFruits(np.array(ids, np.int64), np.zeros((k, 3)), supports, np.ones((k, 5), np.float32))


def test_validation_without_new_fruit_gets_seeded_new_and_picked_fruit():
    full = Pair(_sessions(list(range(1, 11))), _sessions(list(range(1, 11))))
    (made,), changed = with_negatives([full], 0.2, seed=4)
    assert changed
    new = set(made.current.fruit_id) - set(made.previous.fruit_id)
    picked = set(made.previous.fruit_id) - set(made.current.fruit_id)
    assert len(new) == 2 and len(picked) == 2 and not new & picked
    assert int((made.target == 0).sum()) == 2 and len(made.current) == 8
    (again,), _ = with_negatives([full], 0.2, seed=4)
    assert np.array_equal(again.current.fruit_id, made.current.fruit_id)
    with_new = Pair(_sessions([1, 2, 3]), _sessions([2, 3, 4]))
    kept, changed = with_negatives([with_new], 0.2, seed=4)
    assert not changed and kept[0] is with_new
