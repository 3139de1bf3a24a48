"""One-to-one assignment of current fruit ("queries") to previous fruit ("candidates").

Shared by the learned matcher and the baselines, so the baselines never import ``reid``.
Every function returns, per query, the index of the chosen candidate or ``NO_MATCH``.

- :func:`greedy_assign` takes an A x (B+1) score matrix whose column 0 is "no match"
  (the learned matcher's probabilities): repeatedly take the highest remaining
  (query, column); the query is settled, and unless the column is "no match" the
  candidate is used up too.
- :func:`greedy_pairs` is the same rule on a sparse list of allowed pairs (the nearest
  neighbour baseline: pairs within the threshold, best = closest).
- :func:`optimal_assign` takes the same matrix of probabilities and returns the one-to-one
  choice with the largest product of the chosen columns' probabilities.
- :func:`hungarian_pairs` / :func:`hungarian_assign` minimise the total cost of a
  maximum set of allowed pairs (the Riccardi baseline).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

NO_MATCH = -1


def greedy_pairs(
    rows: np.ndarray, cols: np.ndarray, scores: np.ndarray, n_queries: int
) -> tuple[np.ndarray, np.ndarray]:
    """Greedy one-to-one choice over candidate pairs, highest score first.

    ``cols`` holds a candidate index or ``NO_MATCH``; a ``NO_MATCH`` pair settles its query
    as unmatched without using up any candidate. Ties break by input order (stable sort),
    so the result is deterministic. Returns ``(choice, score)`` per query: the candidate
    index (``NO_MATCH`` when unmatched) and the score of the chosen pair (NaN for a query
    no pair settled).
    """
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    scores = np.asarray(scores, dtype=np.float64)
    choice = np.full(n_queries, NO_MATCH, dtype=np.int64)
    chosen_score = np.full(n_queries, np.nan)
    settled = np.zeros(n_queries, dtype=bool)
    used: set[int] = set()
    remaining = len(np.unique(rows))
    for k in np.argsort(-scores, kind="stable"):
        if remaining == 0:
            break
        q, c = rows[k], cols[k]
        if settled[q] or (c != NO_MATCH and c in used):
            continue
        settled[q] = True
        remaining -= 1
        chosen_score[q] = scores[k]
        if c != NO_MATCH:
            choice[q] = c
            used.add(int(c))
    return choice, chosen_score


def greedy_assign(scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Greedy assignment on an A x (B+1) matrix; column 0 = no match, column j = candidate j-1.

    Returns ``(choice, score)``: per query the candidate index in ``0..B-1`` or
    ``NO_MATCH``, and the score of the chosen column (e.g. its match probability).
    """
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 2 or scores.shape[1] < 1:
        raise ValueError(f"scores must be A x (B+1), got shape {scores.shape}")
    n_queries, n_cols = scores.shape
    rows, cols = np.divmod(np.arange(n_queries * n_cols), n_cols)
    return greedy_pairs(rows, cols - 1, scores.ravel(), n_queries)


def optimal_assign(probs: np.ndarray, floor: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """The assignment of an A x (B+1) probability matrix (column 0 = no match) that maximises
    the product of the chosen probabilities; returns ``(choice, probability)`` as
    :func:`greedy_assign`.

    Greedy takes the single most confident pair first, so a new fruit whose only candidate
    lies within reach takes it from the fruit that was there, which then has nowhere to go.
    Here each query may also take a "no match" column of its own, costs are ``-log p``
    (``floor`` keeps them finite) and zero-probability pairs (the distance mask) are not allowed.
    """
    probs = np.asarray(probs, dtype=np.float64)
    if probs.ndim != 2 or probs.shape[1] < 1:
        raise ValueError(f"probs must be A x (B+1), got shape {probs.shape}")
    n_queries, n_candidates = probs.shape[0], probs.shape[1] - 1
    q, c = np.nonzero(probs[:, 1:] > 0)
    queries = np.arange(n_queries)
    rows = np.concatenate([q, queries])
    cols = np.concatenate([c, n_candidates + queries])  # query i's own "no match" column
    costs = -np.log(np.maximum(np.concatenate([probs[q, c + 1], probs[:, 0]]), floor))
    choice = hungarian_pairs(rows, cols, costs, n_queries, n_candidates + n_queries)
    choice[choice >= n_candidates] = NO_MATCH
    return choice, probs[queries, choice + 1]


#: The learned matcher's assignments by name (``matcher.network.assignment``).
ASSIGNMENTS = {"optimal": optimal_assign, "greedy": greedy_assign}


def hungarian_pairs(
    rows: np.ndarray, cols: np.ndarray, costs: np.ndarray, n_queries: int, n_candidates: int
) -> np.ndarray:
    """Minimum-cost one-to-one assignment over a sparse list of allowed pairs.

    The allowed pairs split into connected components (a gate keeps them small); each is
    solved exactly with ``scipy.optimize.linear_sum_assignment``, where disallowed pairs
    get a cost larger than any sum of allowed ones, so the solver first maximises the
    number of allowed pairs, then minimises their total cost. Returns per query the
    candidate index or ``NO_MATCH``.
    """
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    costs = np.asarray(costs, dtype=np.float64)
    choice = np.full(n_queries, NO_MATCH, dtype=np.int64)
    if len(rows) == 0:
        return choice
    graph = coo_matrix((np.ones(len(rows)), (rows, n_queries + cols)), shape=(n_queries + n_candidates,) * 2)
    _, component = connected_components(graph, directed=False)
    pair_component = component[rows]
    big = (np.abs(costs).sum() + 1.0) * 2.0
    order = np.argsort(pair_component, kind="stable")
    bounds = np.flatnonzero(np.diff(pair_component[order])) + 1
    for group in np.split(order, bounds):
        q_ids, q_local = np.unique(rows[group], return_inverse=True)
        c_ids, c_local = np.unique(cols[group], return_inverse=True)
        block = np.full((len(q_ids), len(c_ids)), big)
        block[q_local, c_local] = costs[group]
        allowed = np.zeros(block.shape, dtype=bool)
        allowed[q_local, c_local] = True
        r, c = linear_sum_assignment(block)
        keep = allowed[r, c]
        choice[q_ids[r[keep]]] = c_ids[c[keep]]
    return choice


def hungarian_assign(cost: np.ndarray, allowed: np.ndarray | None = None) -> np.ndarray:
    """Dense form of :func:`hungarian_pairs`: pairs are the finite (and ``allowed``) entries."""
    cost = np.asarray(cost, dtype=np.float64)
    mask = np.isfinite(cost) if allowed is None else (np.asarray(allowed, bool) & np.isfinite(cost))
    rows, cols = np.nonzero(mask)
    return hungarian_pairs(rows, cols, cost[rows, cols], *cost.shape)
