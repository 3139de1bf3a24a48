"""Test-time views: the network's outputs averaged over views of each tile turned about the
vertical axis and seen on voxel grids shifted by fractions of a voxel (segment/infer.py)."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from fruitpipe.geometry.tiles import make_tiles
from fruitpipe.segment.infer import grid_shifts, predict_tiles, turn_matrices


class LocalFunction(torch.nn.Module):
    """A stand-in network with hand-known outputs: fruit logit x, offset -local/2 + (a, b, c)."""

    CONSTANT = (0.01, 0.02, 0.03)
    cfg = SimpleNamespace(voxel_size=0.01)

    def forward(self, local: torch.Tensor, colour: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits = torch.stack([torch.zeros_like(local[:, 0]), local[:, 0]], dim=1)
        return logits, -0.5 * local + torch.tensor(self.CONSTANT)


def one_tile_scene(seed: int, n: int):
    """``n`` points in one tile: xyz, colours, the tiles, and the points about the tile's middle."""
    xyz = np.random.default_rng(seed).uniform(-0.05, 0.05, size=(n, 3)) + [1.0, 2.0, 0.5]
    local = xyz - (xyz.min(axis=0) + xyz.max(axis=0)) / 2
    return xyz, np.zeros((n, 3), np.uint8), make_tiles(xyz[:, 0], 10.0, 1.0), local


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
    xyz, rgb, tiles, local = one_tile_scene(seed=0, n=40)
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


class GridFunction(torch.nn.Module):
    """A stand-in network that sees the voxel grid: fruit logit = the point's place along x inside
    its voxel, in [0, 1); offset (0.01, 0, 0) whatever the grid."""

    cfg = SimpleNamespace(voxel_size=0.01)

    def forward(self, local: torch.Tensor, colour: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        cells = local[:, 0] / self.cfg.voxel_size
        logits = torch.stack([torch.zeros_like(cells), cells - torch.floor(cells)], dim=1)
        return logits, torch.tensor([[0.01, 0.0, 0.0]]).expand(len(local), 3)


def test_grid_shifts_are_fractions_of_a_voxel_along_each_axis():
    assert [s.tolist() for s in grid_shifts(1, 0.01)] == [[0.0, 0.0, 0.0]]
    assert np.array(grid_shifts(4, 0.01)) == pytest.approx(np.outer([0, 0.25, 0.5, 0.75], [0.01] * 3))


def test_the_shifted_grids_are_averaged_and_leave_the_offsets():
    # Hand case: a point at place f along x in its voxel has place (f + 1/2) mod 1 on the grid
    # moved by half a voxel, so with two shifts its probability is the mean of the two sigmoids;
    # the offset does not depend on the grid, so the centre stays point + offset.
    xyz, rgb, tiles, local = one_tile_scene(seed=1, n=30)
    place = np.mod(local[:, 0] / 0.01, 1.0)
    sigmoid = 1 / (1 + np.exp(-np.array([place, np.mod(place + 0.5, 1.0)])))

    (one,) = predict_tiles(GridFunction(), xyz, rgb, tiles, shifts=1)
    assert one.fruit_prob == pytest.approx(sigmoid[0], abs=1e-5)
    (two,) = predict_tiles(GridFunction(), xyz, rgb, tiles, shifts=2)
    assert two.fruit_prob == pytest.approx(sigmoid.mean(axis=0), abs=1e-5)
    assert two.centre == pytest.approx(xyz + [0.01, 0, 0], abs=1e-6)
    # With two turns as well, four views: the 180-degree view sees -x, whose place is 1 - f
    # (f > 0), and its offset turned back is (0.01, 0, 0) turned by 180 degrees.
    (four,) = predict_tiles(GridFunction(), xyz, rgb, tiles, turns=2, shifts=2)
    turned = np.mod(-local[:, 0] / 0.01, 1.0)
    views = [place, np.mod(place + 0.5, 1.0), turned, np.mod(turned + 0.5, 1.0)]
    assert four.fruit_prob == pytest.approx(np.mean([1 / (1 + np.exp(-v)) for v in views], axis=0), abs=1e-5)
    assert four.centre == pytest.approx(xyz, abs=1e-6)
