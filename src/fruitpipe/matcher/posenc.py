"""NeRF-style positional encoding of the offset between a query fruit and a candidate.

The matcher adds this code to the concatenated descriptors, so the network sees *where*
a candidate lies relative to the query, at several spatial frequencies, not only how it
looks. Offsets are divided by ``scale`` (the match radius by default), so with
frequencies ``2^0 .. 2^(L-1)`` the coarsest band spans the whole search ball.
"""

from __future__ import annotations

import math

import torch


def encoding_width(num_frequencies: int) -> int:
    """Channels used by the code: the scaled offset itself plus sin and cos per band and axis."""
    return 3 + 6 * num_frequencies


def positional_encoding(
    offsets: torch.Tensor, num_frequencies: int, scale: float, out_dim: int
) -> torch.Tensor:
    """Encode ``offsets`` (..., 3) in metres as (..., out_dim) features.

    The first :func:`encoding_width` channels hold ``[p, sin(2^k π p), cos(2^k π p)]`` with
    ``p = offsets / scale``; the remaining channels are zero, so the code can be added to a
    wider row without a learned projection.
    """
    width = encoding_width(num_frequencies)
    if width > out_dim:
        raise ValueError(f"{num_frequencies} frequencies need {width} channels, the row has {out_dim}")
    p = offsets / scale
    bands = (2.0 ** torch.arange(num_frequencies, dtype=p.dtype, device=p.device)) * math.pi
    angles = p.unsqueeze(-1) * bands  # (..., 3, L)
    parts = [p, torch.sin(angles).flatten(-2), torch.cos(angles).flatten(-2)]
    pad = out_dim - width
    if pad:
        parts.append(p.new_zeros(*p.shape[:-1], pad))
    return torch.cat(parts, dim=-1)
