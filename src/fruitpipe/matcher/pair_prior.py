"""The summary prior's centre μ from the matched pair itself, without labels.

The summary prior expects a true match to change by μ (grow, gain points, redden). Fitted
on the one labelled pair, μ is that week's weather; in a week when fruit ripen faster or
slower, every true match pays the capped penalty and is called new. Yet most fruit of any
pair are easy: a fruit whose nearest neighbour in the other session has it as nearest
neighbour too, well within the match radius, while every other fruit is much farther, is
almost surely the same fruit. The median change of those *confident* pairs is the pair's own
μ; positions alone choose them, so the estimate never looks at the summaries it centres.
A picked fruit replaced by a new one on the same spot slips in now and then, which is why
the centre is a median. With fewer than ``min_pairs`` confident pairs the training μ stays.
"""

from __future__ import annotations

import torch

#: A pair is confident when the second-nearest fruit, on either side, is this many times
#: farther than the pair's own distance.
AMBIGUITY_RATIO = 1.5


def confident_pairs(dist: torch.Tensor, radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(query, candidate) indices of unambiguous mutual nearest neighbours within ``radius``.

    ``dist`` (A, B): centre distances of queries (current fruit) to candidates (previous).
    """
    a, b = dist.shape
    if a == 0 or b == 0:
        empty = torch.zeros(0, dtype=torch.long)
        return empty, empty
    nearest_cand = dist.argmin(dim=1)
    nearest_query = dist.argmin(dim=0)
    queries = torch.arange(a)
    own = dist[queries, nearest_cand]
    inf = dist.new_tensor(float("inf"))
    second_per_query = dist.topk(2, dim=1, largest=False).values[:, 1] if b > 1 else inf.expand(a)
    second_per_cand = dist.topk(2, dim=0, largest=False).values[1] if a > 1 else inf.expand(b)
    keep = (
        (nearest_query[nearest_cand] == queries)
        & (own <= radius)
        & (second_per_query >= AMBIGUITY_RATIO * own)
        & (second_per_cand[nearest_cand] >= AMBIGUITY_RATIO * own)
    )
    return queries[keep], nearest_cand[keep]


def pair_centre(
    dist: torch.Tensor,
    query_features: torch.Tensor,
    cand_features: torch.Tensor,
    radius: float,
    fallback: torch.Tensor,
    min_pairs: int,
) -> tuple[torch.Tensor, int]:
    """(μ, number of confident pairs): the median feature change (query minus candidate) of
    the confident pairs, or ``fallback`` when there are fewer than ``min_pairs``."""
    queries, cands = confident_pairs(dist.detach(), radius)
    if len(queries) < min_pairs:
        return fallback, len(queries)
    change = (query_features[queries] - cand_features[cands]).detach()
    return change.median(dim=0).values, len(queries)
