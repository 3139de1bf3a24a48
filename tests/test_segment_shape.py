"""Leaf blades out of the learned segmenter's segments: thickness against closed forms."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from fruitpipe.segment.infer import segment_row
from fruitpipe.segment.settings import InferConfig
from fruitpipe.segment.shape import DEFAULT_MIN_THICKNESS, drop_sheets, segment_thickness


def cap(n: int, half_angle_deg: float, radius: float, rng: np.random.Generator) -> np.ndarray:
    """Points uniform by area on the cap of a sphere seen to ``half_angle_deg`` from its pole."""
    u = rng.uniform(np.cos(np.radians(half_angle_deg)), 1.0, n)  # cos of the polar angle
    psi = rng.uniform(0.0, 2 * np.pi, n)
    s = np.sqrt(1 - u**2)
    return radius * np.stack([s * np.cos(psi), s * np.sin(psi), u], axis=1)


def cap_thickness(half_angle_deg: float) -> float:
    """sqrt(var along the axis / var across it) of a uniform cap: sqrt((1 - c) / (2 (2 + c)))."""
    c = np.cos(np.radians(half_angle_deg))
    return float(np.sqrt((1 - c) / (2 * (2 + c))))


def test_a_box_of_corners_has_its_short_over_long_side_in_any_pose():
    corners = np.array([[x, y, z] for x in (-0.04, 0.04) for y in (-0.02, 0.02) for z in (-0.004, 0.004)])
    turned = corners @ Rotation.from_euler("xyz", [20, 50, -70], degrees=True).as_matrix().T + [1.0, 2.0, 0.9]
    ids, thickness = segment_thickness(turned, np.full(8, 5))
    assert ids.tolist() == [5]
    assert thickness[0] == pytest.approx(0.1, rel=1e-9)


@pytest.mark.parametrize("half_angle", [30, 45, 90])
def test_a_sphere_cap_has_the_closed_form_thickness(half_angle):
    rng = np.random.default_rng(half_angle)
    _, thickness = segment_thickness(cap(40000, half_angle, 0.015, rng), np.ones(40000, np.int64))
    assert thickness[0] == pytest.approx(cap_thickness(half_angle), abs=0.004)


def test_the_default_lies_just_under_a_30_degree_cap():
    assert cap_thickness(30) == pytest.approx(0.1529, abs=1e-4)
    assert cap_thickness(29) < DEFAULT_MIN_THICKNESS < cap_thickness(30)


class EverythingFruit(torch.nn.Module):
    """A stand-in network: every point is fruit and is its own centre (no offset)."""

    cfg = SimpleNamespace(voxel_size=0.005)

    def forward(self, local: torch.Tensor, colour: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits = torch.stack([torch.zeros_like(local[:, 0]), torch.full_like(local[:, 0], 10.0)], dim=1)
        return logits, torch.zeros_like(local)


def fruit_and_blade(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """300 points on a 60° cap of a 12 mm fruit, then 300 on a 6 x 3 cm leaflet (0.5 mm noise)."""
    fruit = cap(300, 60, 0.012, rng) + [0.2, 0.0, 0.8]
    blade = np.column_stack(
        [rng.uniform(-0.03, 0.03, 300), rng.uniform(-0.015, 0.015, 300), rng.normal(0, 0.0005, 300)]
    )
    return fruit, blade + [0.5, 0.1, 1.1]


def test_segment_row_leaves_the_blade_out_and_keeps_the_fruit():
    fruit, blade = fruit_and_blade(np.random.default_rng(1))
    xyz = np.vstack([fruit, blade])
    rgb = np.zeros((len(xyz), 3), np.uint8)
    cfg = InferConfig(bandwidth_unit="m", bandwidth=0.1, bandwidth_grid=[0.1], turns=1, shifts=1)
    every = segment_row(EverythingFruit(), xyz, rgb, cfg, 0.1)
    assert every.sheets_dropped == 0 and len(np.unique(every.instance[every.instance > 0])) == 2
    kept = segment_row(EverythingFruit(), xyz, rgb, cfg, 0.1, DEFAULT_MIN_THICKNESS)
    assert kept.sheets_dropped == 1
    assert np.array_equal(kept.instance[:300], every.instance[:300]) and (kept.instance[:300] > 0).all()
    assert (kept.instance[300:] == 0).all()


def test_a_leaf_blade_is_dropped_and_a_fruit_and_the_background_are_kept():
    rng = np.random.default_rng(0)
    fruit, blade = fruit_and_blade(rng)
    background = rng.uniform(-1, 1, (50, 3))
    xyz = np.vstack([fruit, blade, background])
    instance = np.repeat(np.array([3, 7, 0], np.uint32), [300, 300, 50])
    kept, dropped = drop_sheets(xyz, instance, DEFAULT_MIN_THICKNESS)
    assert dropped == 1
    assert kept.dtype == instance.dtype
    assert np.array_equal(kept, np.where(instance == 7, 0, instance))
    assert instance[300] == 7  # the input is left as it was
    same, none = drop_sheets(xyz, instance, 0.0)
    assert same is instance and none == 0


def test_segments_of_fewer_than_three_points_have_no_thickness():
    xyz = np.array([[0, 0, 0], [0.01, 0, 0], [0.5, 0.5, 0.5]], float)
    ids, thickness = segment_thickness(xyz, np.array([1, 1, 2]))
    assert ids.tolist() == [1, 2] and thickness.tolist() == [0.0, 0.0]
    assert segment_thickness(np.zeros((0, 3)), np.zeros(0, np.uint32))[0].size == 0


@pytest.mark.parametrize("value", [-0.1, 1.0])
def test_a_thickness_outside_zero_to_one_is_refused(value):
    with pytest.raises(ValueError, match="min_thickness must be in"):
        drop_sheets(np.zeros((1, 3)), np.ones(1, np.uint32), value)
