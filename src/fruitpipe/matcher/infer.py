"""Using a trained model: descriptors per session, and matches per session pair."""

from __future__ import annotations

import numpy as np
import torch

from fruitpipe.assign import ASSIGNMENTS, NO_MATCH
from fruitpipe.matcher.encoder import encode_supports
from fruitpipe.matcher.model import ReidModel
from fruitpipe.matcher.network import match_probabilities
from fruitpipe.matcher.support import Support, extract_supports


def describe(
    model: ReidModel, xyz: np.ndarray, rgb: np.ndarray, centres: np.ndarray, seed: int, chunk: int = 1024
) -> np.ndarray:
    """Descriptors (K, z) float32 of the fruit at ``centres`` in a scan (xyz, rgb)."""
    cfg = model.support
    supports = extract_supports(xyz, rgb, centres, cfg.radius, cfg.max_points, seed)
    return encode(model, supports, chunk)


def encode(model: ReidModel, supports: list[Support], chunk: int = 1024) -> np.ndarray:
    """Descriptors of ready-made support clouds, in eval mode without gradients."""
    model.eval()
    with torch.no_grad():
        return (
            encode_supports(model.encoder, supports, model.support.radius, model.support.voxel_size, chunk)
            .numpy()
            .astype(np.float32)
        )


def match(
    model: ReidModel,
    current_desc: np.ndarray,
    current_xyz: np.ndarray,
    previous_desc: np.ndarray,
    previous_xyz: np.ndarray,
    current_summary: np.ndarray | None = None,
    previous_summary: np.ndarray | None = None,
    scores: str = "fused",
    assignment: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Batch matching of current to previous fruit, one to one, by ``assignment`` (a name of
    :data:`fruitpipe.assign.ASSIGNMENTS`; None: the model's ``matcher.network.assignment``).

    The summaries (K, 5) (:mod:`fruitpipe.matcher.summary`) are needed by a model trained with
    them; ``scores`` is the read-out (:data:`fruitpipe.matcher.network.SCORES`). Returns per
    current fruit the index of the chosen previous fruit (``NO_MATCH`` = -1) and the
    probability of the chosen column (of "no match" when unmatched).
    """
    if len(current_desc) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    if len(previous_desc) == 0:  # nothing to re-find: every fruit is new, with certainty
        return np.full(len(current_desc), NO_MATCH, dtype=np.int64), np.ones(len(current_desc))
    as_tensor = lambda a, width: torch.tensor(np.asarray(a), dtype=torch.float32).reshape(-1, width)  # noqa: E731
    z = model.matcher.config.descriptor_dim
    q_desc, q_xyz = as_tensor(current_desc, z), as_tensor(current_xyz, 3)
    c_desc, c_xyz = as_tensor(previous_desc, z), as_tensor(previous_xyz, 3)
    summaries = [None if a is None else as_tensor(a, 5) for a in (current_summary, previous_summary)]
    model.eval()
    with torch.no_grad():
        logits = model.matcher(q_desc, q_xyz, c_desc, c_xyz, *summaries, scores=scores)
        distances = torch.cdist(q_xyz, c_xyz) if len(c_xyz) else q_xyz.new_zeros(len(q_xyz), 0)
        probs = match_probabilities(logits, distances, model.matcher.config.match_radius)
    return ASSIGNMENTS[assignment or model.matcher.config.assignment](probs.numpy())


def chosen_ids(choice: np.ndarray, previous_ids: np.ndarray) -> np.ndarray:
    """Previous fruit id per query (0 = no match) from candidate indices."""
    previous_ids = np.asarray(previous_ids, dtype=np.int64)
    if len(previous_ids) == 0:
        return np.zeros(len(choice), dtype=np.int64)
    return np.where(choice == NO_MATCH, 0, previous_ids[np.maximum(choice, 0)])
