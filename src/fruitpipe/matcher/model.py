"""The trained re-identification model: encoder + matcher + the support settings they saw.

Saved as one file (``results/models/matcher.pt``) so that descriptors are always computed
with the radius and voxel size the model was trained on.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
from torch import nn

from fruitpipe.errors import input_error
from fruitpipe.matcher.encoder import DEFAULT_CHANNELS, FruitEncoder
from fruitpipe.matcher.network import AttentionMatcher
from fruitpipe.matcher.settings import NetworkConfig, SupportConfig
from fruitpipe.torch_setup import save_torch

FORMAT = "fruitpipe-matcher-3"


class ReidModel(nn.Module):
    """Descriptor encoder and attention matcher, trained together."""

    def __init__(
        self, support: SupportConfig, matcher: NetworkConfig, channels: Sequence[int] = DEFAULT_CHANNELS
    ) -> None:
        super().__init__()
        if channels[-1] != matcher.descriptor_dim:
            raise ValueError(
                f"encoder ends with {channels[-1]} channels, matcher expects {matcher.descriptor_dim}"
            )
        self.support = support
        self.channels = list(channels)
        self.encoder = FruitEncoder(channels)
        self.matcher = AttentionMatcher(matcher)


def save_model(path: str | Path, model: ReidModel, info: dict) -> None:
    """Write weights, architecture and ``info`` (training figures) atomically."""
    payload = {
        "format": FORMAT,
        "support": model.support.to_dict(),
        "matcher": model.matcher.config.to_dict(),
        "channels": model.channels,
        "state_dict": model.state_dict(),
        "info": info,
    }
    save_torch(payload, path)


def load_model(path: str | Path) -> tuple[ReidModel, dict]:
    """Read a model written by :func:`save_model`, in eval mode; returns (model, info)."""
    path = Path(path)
    if not path.exists():
        raise input_error(path, "no such file (train it with `fruitpipe reid train`)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a foreign or truncated file
        raise input_error(path, f"not a readable matcher model ({exc.__class__.__name__})") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise input_error(path, f"not a matcher model (expected format {FORMAT})")
    model = ReidModel(
        SupportConfig(**payload["support"]), NetworkConfig(**payload["matcher"]), payload["channels"]
    )
    model.load_state_dict(payload["state_dict"])
    model.eval()
    return model, payload["info"]


# What a model's weights are bound to: the support's scale and the network's shapes and inputs.
# Match-time choices (match radius, the priors' centre, dropout) may differ from training.
FITTED_KNOBS = {
    "support": ("radius", "voxel_size"),
    "network": (
        "descriptor_dim",
        "model_dim",
        "ff_dim",
        "heads",
        "pe_frequencies",
        "pe_scale",
        "fruit_summary",
    ),
}


def check_fits(path: str | Path, model: ReidModel, support: dict, network: dict) -> None:
    """Refuse a model whose support scale or network (:data:`FITTED_KNOBS`) is not the config's
    ``matcher.support`` / ``matcher.network``: its descriptors and weights would be read as
    something they never learned."""
    trained = {"support": model.support.to_dict(), "network": model.matcher.config.to_dict()}
    wanted = {"support": support, "network": network}
    for section, keys in FITTED_KNOBS.items():
        for key in keys:
            if trained[section][key] != wanted[section][key]:
                raise input_error(
                    path,
                    f"model {key} {trained[section][key]}, but config matcher.{section}.{key} is "
                    f"{wanted[section][key]}",
                )
