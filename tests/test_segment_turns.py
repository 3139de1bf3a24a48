"""Test-time turns: the network's outputs averaged over views of each tile turned about the
vertical axis (segment/infer.py)."""

import numpy as np
import pytest
import torch

from fruitpipe.geometry.tiles import make_tiles
from fruitpipe.segment.infer import predict_tiles, turn_matrices


class LocalFunction(torch.nn.Module):
    """A stand-in network with hand-known outputs: fruit logit x, offset -local/2 + (a, b, c)."""

    CONSTANT = (0.01, 0.02, 0.03)

    def forward(self, local: torch.Tensor, colour: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits = torch.stack([torch.zeros_like(local[:, 0]), local[:, 0]], dim=1)
        return logits, -0.5 * local + torch.tensor(self.CONSTANT)


def test_turns_are_exact_rotations_about_the_vertical():
    assert np.array_equal(turn_matrices(1)[0], np.eye(3))
    half = turn_matrices(2)
    assert np.array_equal(half[1], np.diag([-1.0, -1.0, 1.0]))
    quarter = turn_matrices(4)[1]
    assert np.array_equal(quarter, np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]))
    for rotation in turn_matrices(3):
        assert rotation @ rotation.T == pytest.approx(np.eye(3))
        assert np.linalg.det(rotation) == pytest.approx(1.0)
        assert rotation[2] == pytest.approx([0, 0, 1])


def test_the_views_are_turned_back_and_averaged():
    # Hand case, two turns (0 and 180 degrees): the second view sees (-x, -y, z) about the tile's
    # middle. Its fruit probability is sigmoid(-x), so the mean is 1/2 everywhere; its offset,
    # turned back, is (-x/2 - a, -y/2 - b, -z/2 + c): the part that turns with the tile stays, the
    # constant horizontal part (a, b), which no turned view agrees on, cancels.
    rng = np.random.default_rng(0)
    xyz = rng.uniform(-0.05, 0.05, size=(40, 3)) + [1.0, 2.0, 0.5]
    rgb = np.zeros((40, 3), np.uint8)
    tiles = make_tiles(xyz[:, 0], 10.0, 1.0)
    local = xyz - (xyz.min(axis=0) + xyz.max(axis=0)) / 2
    a, b, c = LocalFunction.CONSTANT

    (once,) = predict_tiles(LocalFunction(), xyz, rgb, tiles, turns=1)
    assert once.fruit_prob == pytest.approx(1 / (1 + np.exp(-local[:, 0])), abs=1e-6)
    assert once.centre == pytest.approx(xyz - local / 2 + [a, b, c], abs=1e-6)

    (twice,) = predict_tiles(LocalFunction(), xyz, rgb, tiles, turns=2)
    assert twice.fruit_prob == pytest.approx(np.full(40, 0.5), abs=1e-6)
    assert twice.centre == pytest.approx(xyz - local / 2 + [0, 0, c], abs=1e-6)
    assert np.array_equal(twice.xyz, xyz)

    # Four turns: the 90 and 270 degree views see (-y, x, z) and (y, -x, z), so they cancel (a, b)
    # again, and the probability is the mean of sigmoid(x), sigmoid(-y), sigmoid(-x), sigmoid(y): 1/2.
    (four,) = predict_tiles(LocalFunction(), xyz, rgb, tiles, turns=4)
    assert four.fruit_prob == pytest.approx(np.full(40, 0.5), abs=1e-6)
    assert four.centre == pytest.approx(xyz - local / 2 + [0, 0, c], abs=1e-6)
