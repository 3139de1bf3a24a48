"""Pieces of one fruit joined again: sphere fits against closed forms, joins on made-up fruit."""

import numpy as np
import pytest
from test_segment_shape import EverythingFruit

from fruitpipe.segment.infer import segment_row
from fruitpipe.segment.pieces import DEFAULT_MAX_RESIDUAL, fit_sphere, merge_pieces, piece_residual
from fruitpipe.segment.settings import InferConfig


def sphere_points(n: int, radius: float, centre=(0.0, 0.0, 0.0)) -> np.ndarray:
    """``n`` points spread evenly over a sphere (Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5**0.5) * k
    s = np.sqrt(1 - z**2)
    return radius * np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1) + centre


def test_the_fit_finds_a_sphere_and_its_pieces_lie_on_it():
    pts = sphere_points(2000, 0.015, (0.3, -0.2, 0.9))
    centre, radius = fit_sphere(pts)
    assert np.allclose(centre, [0.3, -0.2, 0.9], atol=1e-9) and radius == pytest.approx(0.015, rel=1e-9)
    left, right = pts[pts[:, 0] < 0.3], pts[pts[:, 0] >= 0.3]
    assert piece_residual([left, right]) < 1e-9


def test_two_touching_spheres_have_the_closed_form_residual():
    """Unit spheres centred at ±d on x: by symmetry the fit is centred at 0 with R² = 1 + d², and
    the mean distance of a unit sphere's points from a point d ≥ 1 away is d + 1 / (3 d), so
    each sphere's RMS residual over R is sqrt(2 R² − 2 R (d + 1 / (3 d))) / R (0.338 at d = 1)."""
    for d in (1.0, 1.5):
        right = sphere_points(20000, 1.0, (d, 0.0, 0.0))
        radius = np.sqrt(1 + d**2)
        expected = np.sqrt(2 * radius**2 - 2 * radius * (d + 1 / (3 * d))) / radius
        assert piece_residual([right, -right]) == pytest.approx(expected, rel=1e-3)
    assert expected > DEFAULT_MAX_RESIDUAL


def fruit_row() -> tuple[np.ndarray, np.ndarray]:
    """A 15 mm fruit cut in three, two 12 mm fruit touching, a 5 mm fruit touching a 15 mm one,
    and background, with instance ids as mean shift might give them."""
    whole = sphere_points(1500, 0.015, (0.1, 0.0, 0.8))
    cut = np.where(whole[:, 0] < 0.095, 11, np.where(whole[:, 2] < 0.8, 12, 13))
    pair = [sphere_points(800, 0.012, (0.3 + dx, 0.0, 0.8)) for dx in (0.0, 0.024)]
    big, small = sphere_points(1500, 0.015, (0.5, 0.0, 0.8)), sphere_points(150, 0.005, (0.52, 0.0, 0.8))
    background = np.random.default_rng(0).uniform([0, 0.1, 0], [0.6, 0.3, 0.5], (200, 3))
    xyz = np.vstack([whole, *pair, big, small, background])
    instance = np.concatenate([cut, np.full(800, 21), np.full(800, 22), np.full(1500, 31), np.full(150, 32)])
    return xyz, np.concatenate([instance, np.zeros(200, np.int64)]).astype(np.uint32)


def test_the_pieces_of_one_fruit_are_joined_and_touching_fruit_are_not():
    xyz, instance = fruit_row()
    joined, joins = merge_pieces(xyz, instance, DEFAULT_MAX_RESIDUAL)
    assert joins == 2
    assert joined.dtype == instance.dtype
    assert len(np.unique(joined[:1500])) == 1 and joined[0] in (11, 12, 13)
    assert np.array_equal(joined[1500:], instance[1500:])
    assert len(np.unique(instance[:1500])) == 3  # the input is left as it was


def test_no_residual_joins_nothing_and_a_residual_outside_zero_to_one_is_refused():
    xyz, instance = fruit_row()
    same, joins = merge_pieces(xyz, instance, 0.0)
    assert same is instance and joins == 0
    for value in (-0.1, 1.0):
        with pytest.raises(ValueError, match="max_residual must be in"):
            merge_pieces(xyz, instance, value)


def test_pieces_apart_are_not_joined():
    """Opposite caps of one sphere lie on it, but 30 mm apart they do not touch."""
    pts = sphere_points(1500, 0.015)
    keep = np.abs(pts[:, 2]) > 0.012
    instance = np.where(pts[keep, 2] > 0, 1, 2).astype(np.uint32)
    joined, joins = merge_pieces(pts[keep], instance, DEFAULT_MAX_RESIDUAL)
    assert joins == 0 and np.array_equal(joined, instance)


def test_segment_row_joins_a_fruit_that_a_narrow_bandwidth_cut_up():
    """The stand-in network puts every point at its own centre, so a bandwidth far under the
    fruit's radius cuts its surface into patches; on one sphere they are joined again."""
    xyz = np.vstack(
        [sphere_points(3000, 0.015, (0.1, 0.0, 0.8)), sphere_points(3000, 0.015, (0.2, 0.0, 0.8))]
    )
    rgb = np.zeros((len(xyz), 3), np.uint8)
    cfg = InferConfig(bandwidth_unit="m", bandwidth=0.012, bandwidth_grid=[0.012], turns=1, shifts=1)
    cut = segment_row(EverythingFruit(), xyz, rgb, cfg, 0.012)
    assert cut.pieces_joined == 0 and len(np.unique(cut.instance[cut.instance > 0])) > 2
    joined = segment_row(EverythingFruit(), xyz, rgb, cfg, 0.012, 0.0, DEFAULT_MAX_RESIDUAL)
    fruit_ids = [
        np.unique(joined.instance[s][joined.instance[s] > 0]) for s in (slice(0, 3000), slice(3000, None))
    ]
    assert [len(ids) for ids in fruit_ids] == [1, 1] and fruit_ids[0][0] != fruit_ids[1][0]
    assert joined.pieces_joined == len(np.unique(cut.instance[cut.instance > 0])) - 2
