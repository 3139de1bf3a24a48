"""One-to-one assignment: hand cases and independent brute-force oracles."""

import itertools

import numpy as np
from scipy.optimize import linear_sum_assignment

from fruitpipe.assign import (
    NO_MATCH,
    greedy_assign,
    greedy_pairs,
    hungarian_assign,
    hungarian_pairs,
    optimal_assign,
)


def test_greedy_assign_by_hand():
    scores = np.array(
        [
            [0.1, 0.8, 0.1],  # query 0: candidate 0 (0.8)
            [0.2, 0.7, 0.1],  # query 1: candidate 0 taken; no-match 0.2 beats candidate 1
            [0.05, 0.05, 0.9],
        ]
    )  # query 2: candidate 1
    choice, score = greedy_assign(scores)
    np.testing.assert_array_equal(choice, [0, NO_MATCH, 1])
    np.testing.assert_allclose(score, [0.8, 0.2, 0.9])


def test_no_match_does_not_use_up_a_candidate():
    scores = np.array(
        [
            [0.9, 0.1],  # query 0 prefers no match
            [0.2, 0.8],
        ]
    )  # query 1 still gets candidate 0
    choice, _ = greedy_assign(scores)
    np.testing.assert_array_equal(choice, [NO_MATCH, 0])


def _greedy_oracle(scores):
    """Literal reading of the rule: take the global max, strike out, repeat."""
    s = scores.astype(float).copy()
    choice = np.full(len(s), NO_MATCH)
    for _ in range(len(s)):
        q, c = np.unravel_index(np.argmax(s), s.shape)
        if c > 0:
            choice[q] = c - 1
            s[:, c] = -np.inf
        s[q, :] = -np.inf
    return choice


def test_greedy_assign_matches_oracle_on_random_matrices():
    rng = np.random.default_rng(1)
    for _ in range(50):
        a, b = rng.integers(1, 7, size=2)
        scores = rng.random((a, b + 1))
        np.testing.assert_array_equal(greedy_assign(scores)[0], _greedy_oracle(scores))


def test_greedy_pairs_leaves_queries_without_pairs_unmatched():
    choice, score = greedy_pairs([0], [1], [0.5], n_queries=3)
    np.testing.assert_array_equal(choice, [1, NO_MATCH, NO_MATCH])
    assert np.isnan(score[1:]).all()


def _hungarian_oracle(cost, allowed):
    """Most allowed pairs first, then least cost, over all injective maps (tiny sizes only)."""
    a, b = cost.shape
    best_key = None
    for targets in itertools.product(range(-1, b), repeat=a):
        used = [t for t in targets if t >= 0]
        if len(used) != len(set(used)) or any(t >= 0 and not allowed[q, t] for q, t in enumerate(targets)):
            continue
        key = (-len(used), sum(cost[q, t] for q, t in enumerate(targets) if t >= 0))
        if best_key is None or key < best_key:
            best_key = key
    return best_key


def test_hungarian_matches_oracle_with_gates():
    rng = np.random.default_rng(2)
    for _ in range(40):
        a, b = rng.integers(1, 5, size=2)
        cost = rng.random((a, b))
        allowed = rng.random((a, b)) < 0.6
        choice = hungarian_assign(cost, allowed)
        used = choice[choice >= 0]
        assert len(used) == len(set(used))
        assert all(allowed[q, t] for q, t in enumerate(choice) if t >= 0)
        key = (-len(used), sum(cost[q, t] for q, t in enumerate(choice) if t >= 0))
        oracle = _hungarian_oracle(cost, allowed)
        assert key[0] == oracle[0]
        assert np.isclose(key[1], oracle[1])


def test_hungarian_without_gate_equals_scipy():
    rng = np.random.default_rng(3)
    cost = rng.random((6, 8))
    r, c = linear_sum_assignment(cost)
    np.testing.assert_array_equal(hungarian_assign(cost)[r], c)


def test_hungarian_pairs_empty():
    np.testing.assert_array_equal(hungarian_pairs([], [], [], 2, 3), [NO_MATCH, NO_MATCH])


def test_optimal_assign_does_not_let_a_new_fruit_take_an_old_one():
    probs = np.array(
        [
            [0.01, 0.99],  # query 0, a new fruit: its one candidate is the only fruit in reach
            [0.0001, 0.9],  # query 1, the fruit that was there: also sure of it, with nowhere else to go
        ]
    )
    np.testing.assert_array_equal(greedy_assign(probs)[0], [0, NO_MATCH])  # 0.99 first
    choice, probability = optimal_assign(probs)  # 0.01 * 0.9 = 0.009 > 0.99 * 0.0001
    np.testing.assert_array_equal(choice, [NO_MATCH, 0])
    np.testing.assert_allclose(probability, [0.01, 0.9])


def _optimal_oracle(probs):
    """Largest product of chosen probabilities over all one-to-one choices (tiny sizes only)."""
    a, b = probs.shape[0], probs.shape[1] - 1
    best, best_targets = -1.0, None
    for targets in itertools.product(range(-1, b), repeat=a):
        used = [t for t in targets if t >= 0]
        if len(used) != len(set(used)):
            continue
        product = float(np.prod([probs[q, t + 1] for q, t in enumerate(targets)]))
        if product > best:
            best, best_targets = product, targets
    return best, best_targets


def test_optimal_assign_matches_oracle_on_random_matrices():
    rng = np.random.default_rng(4)
    for _ in range(60):
        a, b = rng.integers(1, 5, size=2)
        probs = rng.random((a, b + 1)) * (rng.random((a, b + 1)) < 0.7)  # zeros: masked candidates
        probs[:, 0] = rng.random(a) + 1e-3  # no match is never masked
        choice, probability = optimal_assign(probs)
        used = choice[choice >= 0]
        assert len(used) == len(set(used))
        assert all(probs[q, t + 1] > 0 for q, t in enumerate(choice) if t >= 0)
        np.testing.assert_allclose(probability, probs[np.arange(a), choice + 1])
        best, _ = _optimal_oracle(probs)
        assert np.isclose(np.prod(probability), best)


def test_optimal_assign_without_candidates_calls_every_fruit_new():
    choice, probability = optimal_assign(np.array([[0.3], [1.0]]))
    np.testing.assert_array_equal(choice, [NO_MATCH, NO_MATCH])
    np.testing.assert_allclose(probability, [0.3, 1.0])


def test_the_cli_the_schema_and_the_code_offer_the_same_assignments():
    # The CLI lists its choices literally (importing fruitpipe.assign would load scipy at start).
    import argparse

    import yaml

    from fruitpipe.assign import ASSIGNMENTS
    from fruitpipe.commands.reid import match
    from fruitpipe.settings import SCHEMA_PATH

    parser = argparse.ArgumentParser()
    match.add_arguments(parser)
    cli = next(action.choices for action in parser._actions if action.dest == "assignment")
    schema = yaml.safe_load(SCHEMA_PATH.read_text())
    enum = schema["properties"]["matcher"]["properties"]["network"]["properties"]["assignment"]["enum"]
    assert set(cli) == set(ASSIGNMENTS) == set(enum)
