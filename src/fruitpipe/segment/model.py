"""The MinkPanoptic-style network: a sparse U-Net with a semantic and an offset head.

Input per point: RGB in [0, 1] and its position; points are voxelized, the U-Net runs on
voxels, and both heads return per-point results (the offset head concatenates each point's own
position before its MLP, so points sharing a voxel still get their own offsets).

The position is ``model.position``: ``tile``, the tile-centred (augmented) xyz in metres, as
the reference; or ``voxel``, the point's place inside its voxel in voxel units, [0, 1)³. With
``tile`` the network learns how high above a tile's middle fruit hang, and that moves with
whatever else the scan holds: cropping the floor off a held-out season's scans took its fruit
PQ from 59.9 to 17.7 (docs/experiments.md). ``voxel`` leaves the network only colour and shape,
the same wherever the row stands.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from fruitpipe.settings import from_schema, preset_defaults
from fruitpipe.sparse import SparseTensor, cat, devoxelize, voxelize
from fruitpipe.sparse import nn as spnn

IN_CHANNELS = 6  # r, g, b, x, y, z


@dataclass
@from_schema(lambda: preset_defaults("model"))
class ModelConfig:
    """Architecture knobs; the reference is ``channels=[32, 32, 64, 128, 256, 256, 128, 96, 96]``
    at 0.5 mm voxels."""

    voxel_size: float
    channels: list[int]
    offset_channels: list[int]
    offset_hidden: int
    position: str

    def __post_init__(self) -> None:
        if len(self.channels) != 9:
            raise ValueError(
                f"segment model channels must list 9 widths (stem, 4 down, 4 up), got {len(self.channels)}"
            )
        if len(self.offset_channels) < 1:
            raise ValueError("segment model offset_channels must not be empty")
        if self.position not in ("tile", "voxel"):
            raise ValueError(f"segment model position must be tile or voxel, got {self.position!r}")


def _down(cin: int, cout: int) -> nn.Module:
    return nn.Sequential(
        spnn.SparseConv3d(cin, cout, kernel_size=2, stride=2),
        spnn.BatchNorm(cout),
        spnn.LeakyReLU(),
        spnn.ResidualBlock(cout, cout),
        spnn.ResidualBlock(cout, cout),
    )


class _Up(nn.Module):
    """Transposed conv onto the skip's coordinates, concatenation, two residual blocks."""

    def __init__(self, cin: int, cskip: int, cout: int) -> None:
        super().__init__()
        self.up = spnn.SparseConvTranspose3d(cin, cout, kernel_size=2, stride=2)
        self.bn = spnn.BatchNorm(cout)
        self.act = spnn.LeakyReLU()
        self.blocks = nn.Sequential(spnn.ResidualBlock(cout + cskip, cout), spnn.ResidualBlock(cout, cout))

    def forward(self, x: SparseTensor, skip: SparseTensor) -> SparseTensor:
        return self.blocks(cat(self.act(self.bn(self.up(x, skip))), skip))


class PanopticNet(nn.Module):
    """Sparse U-Net (stem, 4 down, 4 up) + semantic head (2 logits) + offset head (3-D, metres)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        cs = cfg.channels
        self.stem = nn.Sequential(
            spnn.SubMConv3d(IN_CHANNELS, cs[0], 3),
            spnn.BatchNorm(cs[0]),
            spnn.ReLU(),
            spnn.SubMConv3d(cs[0], cs[0], 3),
            spnn.BatchNorm(cs[0]),
            spnn.ReLU(),
        )
        self.down = nn.ModuleList(_down(cs[i], cs[i + 1]) for i in range(4))
        skips = [cs[3], cs[2], cs[1], cs[0]]
        ins = [cs[4], cs[5], cs[6], cs[7]]
        self.up = nn.ModuleList(_Up(ins[j], skips[j], cs[5 + j]) for j in range(4))
        self.semantic = spnn.SubMConv3d(cs[8], 2, 3, bias=True)
        layers: list[nn.Module] = []
        width = cs[8]
        for c in cfg.offset_channels:
            layers += [spnn.SubMConv3d(width, c, 3), spnn.BatchNorm(c), spnn.LeakyReLU()]
            width = c
        self.offset_convs = nn.Sequential(*layers)
        self.offset_mlp = nn.Sequential(
            nn.Linear(width + 3, cfg.offset_hidden),
            nn.BatchNorm1d(cfg.offset_hidden),
            nn.ReLU(),
            nn.Linear(cfg.offset_hidden, 3),
        )

    def forward(
        self, xyz: torch.Tensor, rgb: torch.Tensor, batch: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-point ``(logits (N, 2), offsets (N, 3))`` for tile-centred ``xyz`` (metres) and
        ``rgb`` in [0, 1]; ``batch`` gives each point's sample index."""
        position = self.position_features(xyz)
        feats = torch.cat([rgb, position], dim=1)
        x, inverse = voxelize(xyz, feats, self.cfg.voxel_size, batch)
        x = self.stem(x)
        skips = [x]
        for stage in self.down:
            x = stage(x)
            skips.append(x)
        for j, stage in enumerate(self.up):
            x = stage(x, skips[3 - j])
        logits = devoxelize(self.semantic(x).feats, inverse)
        point_feats = devoxelize(self.offset_convs(x).feats, inverse)
        offsets = self.offset_mlp(torch.cat([point_feats, position], dim=1))
        return logits, offsets

    def position_features(self, xyz: torch.Tensor) -> torch.Tensor:
        """Each point's position as the network sees it (``model.position``)."""
        if self.cfg.position == "tile":
            return xyz
        cells = xyz / self.cfg.voxel_size
        return cells - torch.floor(cells)
