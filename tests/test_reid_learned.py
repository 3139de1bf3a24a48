"""The learned matcher's parts on hand-made inputs: mask, assignment, loss, attention layout."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from fruitpipe.assign import NO_MATCH, greedy_assign
from fruitpipe.matcher.losses import matching_loss
from fruitpipe.matcher.network import AttentionMatcher, match_probabilities
from fruitpipe.matcher.posenc import encoding_width, positional_encoding
from fruitpipe.matcher.settings import NetworkConfig

SMALL = dict(
    descriptor_dim=8,
    model_dim=32,
    ff_dim=32,
    heads=4,
    dropout=0.0,
    pe_frequencies=2,
    fruit_summary=False,
    summary_prior=False,
)


def test_greedy_on_hand_made_matrix_with_distance_mask():
    logits = torch.tensor(
        [[0.1, 2.0, 1.9, -1.0], [0.0, 2.5, 0.3, 0.2], [3.0, 0.1, 0.2, 0.0], [0.5, 0.4, 0.3, 0.45]]
    )
    distances = torch.tensor([[0.01, 0.02, 0.20], [0.01, 0.30, 0.04], [0.02, 0.02, 0.02], [0.20, 0.20, 0.20]])
    probs = match_probabilities(logits, distances, radius=0.05)
    # Masked entries are zero, the rest keep their un-renormalised softmax value.
    assert probs[0, 3] == 0 and probs[1, 2] == 0 and torch.all(probs[3, 1:] == 0)
    assert probs[0, 1] == pytest.approx(math.exp(2.0) / sum(math.exp(v) for v in (0.1, 2.0, 1.9, -1.0)))
    choice, score = greedy_assign(probs.numpy())
    columns = np.where(choice == NO_MATCH, 0, choice + 1)
    assert columns.tolist() == [2, 1, 0, 0]
    assert score[2] == pytest.approx(math.exp(3.0) / sum(math.exp(v) for v in (3.0, 0.1, 0.2, 0.0)))


def test_positional_encoding_values_and_padding():
    code = positional_encoding(torch.tensor([[0.025, 0.0, -0.05]]), num_frequencies=1, scale=0.05, out_dim=12)
    assert encoding_width(1) == 9
    expected = [0.5, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0]
    assert code[0].tolist() == pytest.approx(expected, abs=1e-6)
    with pytest.raises(ValueError):
        positional_encoding(torch.zeros(1, 3), num_frequencies=4, scale=1.0, out_dim=16)


def test_loss_terms_match_hand_computation():
    inf = float("inf")
    logits = torch.tensor([[0.0, math.log(2.0), -inf], [0.0, math.log(3.0), -inf]])
    target = torch.tensor([1, 0])
    terms = matching_loss(logits, target, injective_weight=0.08)
    # Rows are [1/3, 2/3, 0] and [1/4, 3/4, 0].
    ce = -(math.log(2 / 3) + math.log(1 / 4)) / 2
    row = ((1 - (1 / 9 + 4 / 9)) + (1 - (1 / 16 + 9 / 16))) / 2
    col = (max(0.0, 2 / 3 + 3 / 4 - 1) + 0.0) / 2
    assert terms.cross_entropy == pytest.approx(ce)
    assert terms.row == pytest.approx(row)
    assert terms.col == pytest.approx(col)
    assert float(terms.total) == pytest.approx(ce + 0.08 * (row + col))
    weighted = matching_loss(logits, target, injective_weight=0.0, no_match_weight=2.0)
    assert weighted.cross_entropy == pytest.approx((-math.log(2 / 3) - 2 * math.log(1 / 4)) / 3)


def test_loss_skips_queries_whose_match_is_out_of_reach():
    logits = torch.tensor([[0.0, float("-inf")], [0.0, 0.0]], requires_grad=True)
    terms = matching_loss(logits, torch.tensor([1, 1]), injective_weight=0.0)
    assert terms.cross_entropy == pytest.approx(math.log(2.0))
    terms.total.backward()
    assert torch.isfinite(logits.grad).all()


def _matcher(spatial_prior: bool = False, seed: int = 0) -> AttentionMatcher:
    torch.manual_seed(seed)
    return AttentionMatcher(NetworkConfig(spatial_prior=spatial_prior, **SMALL)).eval()


def _scene(seed: int = 1):
    """Two queries 1 m apart, each with three candidates nearby and one far away."""
    g = torch.Generator().manual_seed(seed)
    q_xyz = torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    c_xyz = torch.tensor(
        [
            [0.01, 0.0, 0.0],
            [0.0, 0.02, 0.0],
            [0.0, 0.0, -0.03],
            [1.01, 0.0, 0.0],
            [1.0, 0.01, 0.01],
            [0.99, 0.0, 0.02],
            [0.5, 0.0, 0.0],
        ]
    )
    return torch.randn(2, 8, generator=g), q_xyz, torch.randn(7, 8, generator=g), c_xyz


def test_distance_mask_gives_far_candidates_zero_probability():
    q_desc, q_xyz, c_desc, c_xyz = _scene()
    logits = _matcher(spatial_prior=True)(q_desc, q_xyz, c_desc, c_xyz)
    near = torch.cdist(q_xyz, c_xyz) <= 0.05
    assert torch.isfinite(logits[:, 1:]).eq(near).all()
    assert torch.isfinite(logits[:, 0]).all()
    probs = torch.softmax(logits, dim=1)
    assert torch.allclose(probs.sum(dim=1), torch.ones(2))
    assert (probs[:, 1:][~near] == 0).all()


def test_attention_is_permutation_equivariant_over_candidates():
    model = _matcher()
    q_desc, q_xyz, c_desc, c_xyz = _scene()
    logits = model(q_desc, q_xyz, c_desc, c_xyz)
    perm = torch.tensor([5, 2, 6, 0, 3, 1, 4])
    permuted = model(q_desc, q_xyz, c_desc[perm], c_xyz[perm])
    assert torch.allclose(permuted[:, 0], logits[:, 0], atol=1e-5)
    assert torch.allclose(permuted[:, 1:], logits[:, 1:][:, perm], atol=1e-5)


def test_attention_mixes_candidates_of_one_query_only():
    model = _matcher()
    q_desc, q_xyz, c_desc, c_xyz = _scene()
    logits = model(q_desc, q_xyz, c_desc, c_xyz)
    # Changing one candidate of query 0 changes query 0's score of its *other* candidates
    # (attention across the candidates) ...
    changed = c_desc.clone()
    changed[1] += 3.0
    other = model(q_desc, q_xyz, changed, c_xyz)
    assert not torch.allclose(other[0, [0, 1, 3]], logits[0, [0, 1, 3]], atol=1e-4)
    # ... but never query 1's scores, and neither does adding a candidate next to query 0.
    assert torch.allclose(other[1], logits[1], atol=1e-5)
    extra_desc = torch.cat([changed, torch.randn(1, 8)])
    extra_xyz = torch.cat([c_xyz, torch.tensor([[0.0, -0.01, 0.0]])])
    more = model(q_desc, q_xyz, extra_desc, extra_xyz)
    assert torch.allclose(more[1, :8], logits[1], atol=1e-5)
    assert torch.isneginf(more[1, 8])


def test_matcher_handles_empty_sides():
    model = _matcher(spatial_prior=True)
    q_desc, q_xyz, c_desc, c_xyz = _scene()
    no_candidates = model(q_desc, q_xyz, c_desc[:0], c_xyz[:0])
    assert no_candidates.shape == (2, 1) and torch.isfinite(no_candidates).all()
    assert model(q_desc[:0], q_xyz[:0], c_desc, c_xyz).shape == (0, 8)


def test_a_training_step_on_one_fruit_without_candidates_normalises_by_the_running_statistics():
    """One query and no candidate in reach is a single row (its no-match token): batch statistics
    do not exist, so training scores it as evaluation does and the step's gradient is finite."""
    model = _matcher(spatial_prior=True)
    q_desc, q_xyz, c_desc, c_xyz = _scene()
    far = c_xyz[6:] + torch.tensor([0.0, 1.0, 0.0])
    evaluated = model(q_desc[:1], q_xyz[:1], c_desc[6:], far)
    trained = model.train()(q_desc[:1], q_xyz[:1], c_desc[6:], far)
    assert torch.equal(trained, evaluated) and trained.shape == (1, 2) and torch.isneginf(trained[0, 1])
    trained[0, 0].backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)


def test_spatial_prior_starts_from_the_gaussian_of_the_training_motion():
    from fruitpipe.matcher.data import Pair, SessionFruits
    from fruitpipe.matcher.train import motion_variance

    prev = SessionFruits(np.array([1, 2, 3]), np.zeros((3, 3)), [None] * 3)
    cur = SessionFruits(
        np.array([2, 1, 9]), np.array([[0.03, 0.0, 0.0], [0.0, 0.0, 0.04], [0.5, 0.0, 0.0]]), [None] * 3
    )
    # Fruit 1 and 2 moved 0.04 and 0.03 m; fruit 9 is new. Per-axis variance = mean(d^2) / 3.
    variance = motion_variance([Pair(prev, cur)], radius=0.1)
    assert variance == pytest.approx((0.03**2 + 0.04**2) / 2 / 3)
    assert motion_variance([Pair(prev, cur)], radius=0.035) == pytest.approx(0.03**2 / 3)
    model = AttentionMatcher(NetworkConfig(spatial_prior=True, match_radius=0.1, **SMALL))
    model.init_prior(variance)
    assert model.prior_beta() == pytest.approx(0.1**2 / (2 * variance), rel=1e-5)
    # The prior shifts each candidate's logit by exactly -beta * (d / h)^2, "no match" not at all.
    model.eval()
    args = (
        torch.zeros(1, 8),
        torch.zeros(1, 3),
        torch.randn(2, 8),
        torch.tensor([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]]),
    )
    with_prior = model(*args)
    with torch.no_grad():
        model.prior_weight.fill_(-40.0)
    without = model(*args)
    beta = 0.1**2 / (2 * variance)
    assert (without - with_prior)[0].tolist() == pytest.approx([0.0, 0.0, beta * 0.25], rel=1e-4)


def test_batch_matching_against_an_empty_previous_session_makes_every_fruit_new():
    from fruitpipe.matcher.infer import match
    from fruitpipe.matcher.model import ReidModel
    from fruitpipe.matcher.settings import SupportConfig

    model = ReidModel(SupportConfig(), NetworkConfig())
    z = model.matcher.config.descriptor_dim
    choice, probability = match(
        model,
        np.zeros((3, z)),
        np.zeros((3, 3)),
        np.zeros((0, z)),
        np.zeros((0, 3)),
        np.ones((3, 5)),
        np.ones((0, 5)),
    )
    assert choice.tolist() == [NO_MATCH] * 3 and probability.tolist() == [1.0] * 3


@pytest.mark.parametrize(
    "assignment, expected", [("greedy", [0, NO_MATCH, 1]), ("optimal", [NO_MATCH, 0, 1])]
)
def test_batch_matching_uses_the_models_assignment(monkeypatch, assignment, expected):
    # Query 0 is a new fruit with candidate 0 alone in reach; query 1 is candidate 0's fruit,
    # which also sees candidate 1, the sure match of query 2. Greedy gives candidate 0 to the
    # surer query 0 and calls query 1 new (product 1e-4); optimal calls query 0 new (6e-3).
    from fruitpipe.matcher.infer import match
    from fruitpipe.matcher.model import ReidModel
    from fruitpipe.matcher.settings import SupportConfig

    model = ReidModel(SupportConfig(), NetworkConfig(assignment=assignment))
    probs = torch.tensor([[0.01, 0.99, 0.0], [0.0001, 0.6, 0.3999], [0.0001, 0.0, 0.9999]])
    monkeypatch.setattr(model.matcher, "forward", lambda *args, **kwargs: probs.log())
    z = model.matcher.config.descriptor_dim
    fruit = (np.zeros((3, z)), np.zeros((3, 3)), np.zeros((2, z)), np.zeros((2, 3)))
    assert match(model, *fruit)[0].tolist() == expected
    other = "greedy" if assignment == "optimal" else "optimal"  # a given assignment overrides the model's
    assert match(model, *fruit, assignment=other)[0].tolist() != expected


def test_summary_features_on_a_hand_made_fruit():
    from fruitpipe.matcher.summary import relit, summary_features

    # 2 cm radius, 99 points, colour (200, 50, 25): log 2, log 100 / 5, 150/250, 25/75.
    summary = np.array([[0.02, 99.0, 200.0, 50.0, 25.0]], np.float32)
    features = summary_features(torch.tensor(summary))[0].tolist()
    assert features == pytest.approx([math.log(2.0), math.log(100.0) / 5, 0.6, 1 / 3], rel=1e-5)
    # A brighter scan changes the colour, not its chromaticity (nor size or count).
    brighter = summary_features(torch.tensor(relit(summary, np.array([1.2, 1.2, 1.2]))))[0].tolist()
    assert brighter == pytest.approx(features, rel=1e-5)


def test_fruit_summaries_reach_the_scores_and_are_required():
    torch.manual_seed(0)
    model = AttentionMatcher(NetworkConfig(**{**SMALL, "fruit_summary": True, "summary_prior": True})).eval()
    q_desc, q_xyz, c_desc, c_xyz = _scene()
    with pytest.raises(ValueError, match="fruit summaries"):
        model(q_desc, q_xyz, c_desc, c_xyz)
    q_sum = torch.tensor([[0.01, 50.0, 200.0, 60.0, 40.0]] * 2)
    c_sum = torch.tensor([[0.01, 50.0, 200.0, 60.0, 40.0]] * 7)
    logits = model(q_desc, q_xyz, c_desc, c_xyz, q_sum, c_sum)
    greener = c_sum.clone()
    greener[1, 2] = 60.0  # candidate 1 (query 0's) turns green: query 0's scores move, query 1's do not
    other = model(q_desc, q_xyz, c_desc, c_xyz, q_sum, greener)
    assert not torch.allclose(other[0, 2], logits[0, 2], atol=1e-4)
    assert torch.allclose(other[1], logits[1], atol=1e-5)


def test_summary_prior_starts_from_the_robust_spread_of_true_changes():
    from fruitpipe.matcher.summary import summary_features

    torch.manual_seed(0)
    model = AttentionMatcher(NetworkConfig(**{**SMALL, "fruit_summary": True, "summary_prior": True})).eval()
    # Five true changes; the fourth fruit's size was misread (5.0), which must not widen the prior.
    changes = torch.tensor(
        [
            [0.1, 0.0, 0.2, -0.1],
            [0.3, 0.2, 0.4, -0.1],
            [0.2, 0.1, 0.3, 0.1],
            [5.0, 0.1, 0.2, -0.1],
            [0.2, 0.3, 0.5, 0.0],
        ]
    )
    model.init_summary_prior(changes)
    # Column 0: median 0.2, deviations 0.1 0.1 0 4.8 0 -> MAD 0.1, s = 0.14826. Column 3 has
    # MAD 0 and gets the floor s = 0.001.
    assert model.summary_centre.tolist() == pytest.approx([0.2, 0.1, 0.3, -0.1])
    scale = (1.4826 * torch.tensor([0.1, 0.1, 0.1, 0.0])).clamp_min(1e-3)
    assert model.summary_weights() == pytest.approx((1 / (2 * scale**2)).tolist(), rel=1e-4)
    assert model.summary_cap.tolist() == pytest.approx(((3 * scale) ** 2).tolist(), rel=1e-5)
    # Each candidate's logit drops by exactly sum_k w_k min((delta_k - mu_k)^2, cap_k).
    q_sum = torch.tensor([[0.012, 40.0, 180.0, 60.0, 40.0]])
    c_sum = torch.tensor([[0.010, 35.0, 150.0, 70.0, 40.0], [0.015, 60.0, 60.0, 160.0, 40.0]])
    args = (
        torch.randn(1, 8),
        torch.zeros(1, 3),
        torch.randn(2, 8),
        torch.tensor([[0.01, 0, 0], [0, 0.01, 0]]),
        q_sum,
        c_sum,
    )
    with_prior = model(*args)
    with torch.no_grad():
        model.summary_weight.fill_(-60.0)
    without = model(*args)
    delta = summary_features(q_sum) - summary_features(c_sum) - model.summary_centre
    expected = torch.minimum(delta**2, (3 * scale) ** 2) / (2 * scale**2)
    assert (without - with_prior)[0].tolist() == pytest.approx([0.0, *expected.sum(-1).tolist()], rel=1e-4)
