"""Segments the network is unsure of left out: segment means by hand, a stand-in network."""

import numpy as np
import pytest
import torch
from test_segment_pieces import sphere_points
from test_segment_shape import EverythingFruit

from fruitpipe.segment.infer import segment_row
from fruitpipe.segment.settings import InferConfig
from fruitpipe.segment.unsure import DEFAULT_MIN_CONFIDENCE, drop_unsure, segment_confidence


def test_a_segment_confidence_is_the_mean_of_its_points():
    instance = np.array([0, 3, 3, 7, 7, 7, 0], np.uint32)
    confidence = np.array([0.1, 0.9, 0.7, 0.6, 0.9, 0.9, 0.2], np.float32)
    ids, mean = segment_confidence(instance, confidence)
    assert ids.tolist() == [3, 7]
    assert mean == pytest.approx([0.8, 0.8])


def test_segments_under_the_threshold_become_background_and_the_rest_are_kept():
    instance = np.array([1, 1, 2, 2, 5, 0], np.uint16)
    confidence = np.array([0.95, 0.85, 0.6, 0.7, 0.79, 0.99], np.float32)
    kept, dropped = drop_unsure(instance, confidence, 0.8)
    assert kept.tolist() == [1, 1, 0, 0, 0, 0] and dropped == 2
    assert kept.dtype == np.uint16 and instance.tolist() == [1, 1, 2, 2, 5, 0]
    assert drop_unsure(instance, confidence, 0.6)[1] == 0  # segment 2's mean is 0.65


def test_no_threshold_keeps_every_segment_and_one_outside_zero_to_one_is_refused():
    instance, confidence = np.array([1, 2]), np.array([0.55, 0.6])
    kept, dropped = drop_unsure(instance, confidence, 0.0)
    assert kept is instance and dropped == 0
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="min_confidence must be in"):
            drop_unsure(instance, confidence, bad)


class SureOfRed(EverythingFruit):
    """A stand-in network: every point is fruit, the more surely the redder it is."""

    def forward(self, local: torch.Tensor, colour: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        fruit = 6.0 * colour[:, 0] - 1.0  # red 1: p = 0.993; red 0.3: p = 0.69
        return torch.stack([torch.zeros_like(fruit), fruit], dim=1), torch.zeros_like(local)


def test_segment_row_leaves_out_the_fruit_the_network_is_unsure_of():
    xyz = np.vstack([sphere_points(800, 0.015, (0.1, 0.0, 0.8)), sphere_points(800, 0.015, (0.3, 0.0, 0.8))])
    rgb = np.zeros((len(xyz), 3), np.uint8)
    rgb[:800, 0], rgb[800:, 0] = 255, 77  # red 1, then red 0.3
    cfg = InferConfig(bandwidth_unit="m", bandwidth=0.05, bandwidth_grid=[0.05], turns=1, shifts=1)
    every = segment_row(SureOfRed(), xyz, rgb, cfg, 0.05)
    assert every.unsure_dropped == 0 and len(np.unique(every.instance[every.instance > 0])) == 2
    assert every.confidence[800:] == pytest.approx(1 / (1 + np.exp(-(6 * 77 / 255 - 1))), abs=1e-5)
    sure = segment_row(SureOfRed(), xyz, rgb, cfg, 0.05, 0.0, 0.0, DEFAULT_MIN_CONFIDENCE)
    assert sure.unsure_dropped == 1
    assert np.all(sure.instance[:800] == every.instance[:800]) and np.all(sure.instance[800:] == 0)
