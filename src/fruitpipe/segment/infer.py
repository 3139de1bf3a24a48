"""Whole-row inference: the network per tile, mean shift per tile, stitching across tiles.

Network outputs are kept per tile (:class:`TileOutput`), so that clustering can be re-run
with other bandwidths without the network (the bandwidth grid of training).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from fruitpipe.geometry.tiles import Tile, make_tiles, row_axis, stitch
from fruitpipe.segment.data import bbox_middle
from fruitpipe.segment.meanshift import mean_shift
from fruitpipe.segment.model import PanopticNet
from fruitpipe.segment.settings import InferConfig


@dataclass
class TileOutput:
    """The network's per-point output on one tile."""

    tile: Tile
    fruit_prob: np.ndarray  # (n,) float32
    centre: np.ndarray  # (n, 3) predicted fruit centre (point + offset), row frame


@dataclass
class RowPrediction:
    """Per point of the row: instance id (0 = background) and fruit probability."""

    instance: np.ndarray  # (N,) uint32
    confidence: np.ndarray  # (N,) float32
    network_seconds: float = 0.0
    clustering_seconds: float = 0.0


def row_tiles(xyz: np.ndarray, cfg: InferConfig) -> tuple[np.ndarray, list[Tile]]:
    """The row coordinate of every point and the tiles over it."""
    u = xyz[:, row_axis(xyz)]
    return u, make_tiles(u, cfg.tile_width, cfg.tile_overlap)


@torch.no_grad()
def predict_tiles(net: PanopticNet, xyz: np.ndarray, rgb: np.ndarray, tiles: list[Tile]) -> list[TileOutput]:
    """Run the network on every tile (centred like the training crops)."""
    net.eval()
    outputs = []
    for tile in tiles:
        pts = xyz[tile.points]
        if len(pts) == 0:
            outputs.append(TileOutput(tile, np.zeros(0, np.float32), np.zeros((0, 3))))
            continue
        origin = bbox_middle(pts)
        local = torch.from_numpy((pts - origin).astype(np.float32))
        colour = torch.from_numpy(rgb[tile.points].astype(np.float32) / 255.0)
        logits, offsets = net(local, colour)
        prob = torch.softmax(logits, dim=1)[:, 1].numpy()
        outputs.append(TileOutput(tile, prob.astype(np.float32), pts + offsets.numpy().astype(np.float64)))
    return outputs


def cluster_tile(out: TileOutput, bandwidth: float, min_points: int) -> np.ndarray:
    """Tile-local instance ids: mean shift on the predicted centres of points predicted fruit."""
    instance = np.zeros(len(out.fruit_prob), np.uint32)
    fruit = np.flatnonzero(out.fruit_prob > 0.5)
    if len(fruit) == 0:
        return instance
    labels, _ = mean_shift(out.centre[fruit], bandwidth)
    sizes = np.bincount(labels)
    keep = sizes >= min_points
    new_id = (np.cumsum(keep) * keep).astype(np.uint32)
    instance[fruit] = new_id[labels]
    return instance


def cluster_and_stitch(
    u: np.ndarray, outputs: list[TileOutput], bandwidth: float, cfg: InferConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Row-wide ``(instance, confidence)`` from cached network outputs."""
    instances = [cluster_tile(o, bandwidth, cfg.min_cluster_points) for o in outputs]
    return stitch(u, [o.tile for o in outputs], instances, [o.fruit_prob for o in outputs], cfg.seam_margin)


def segment_row(
    net: PanopticNet, xyz: np.ndarray, rgb: np.ndarray, cfg: InferConfig, bandwidth: float
) -> RowPrediction:
    """Instances of a whole row, with the time split between network and clustering."""
    u, tiles = row_tiles(xyz, cfg)
    start = time.perf_counter()
    outputs = predict_tiles(net, xyz, rgb, tiles)
    mid = time.perf_counter()
    instance, confidence = cluster_and_stitch(u, outputs, bandwidth, cfg)
    return RowPrediction(instance, confidence, mid - start, time.perf_counter() - mid)
