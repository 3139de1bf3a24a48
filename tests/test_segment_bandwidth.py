"""The mean-shift bandwidth in metres or in the row's centre spread or extent (segment/infer.py)."""

import numpy as np
import pytest

from fruitpipe.errors import FruitpipeError
from fruitpipe.geometry.tiles import make_tiles
from fruitpipe.segment.infer import (
    TileOutput,
    centre_extent,
    centre_spread,
    cluster_and_stitch,
    row_bandwidth,
)
from fruitpipe.segment.settings import InferConfig, bandwidth_text, segment_config

METRES = InferConfig(bandwidth_unit="m", bandwidth=0.015, bandwidth_grid=[0.01, 0.02])


def outputs_of(xyz: np.ndarray, centre: np.ndarray, prob: np.ndarray) -> list[TileOutput]:
    """Network outputs of a short row (one tile), from given points and centres."""
    tiles = make_tiles(xyz[:, 0], 10.0, 1.0)
    return [TileOutput(t, prob[t.points], centre[t.points], xyz[t.points]) for t in tiles]


def test_centre_spread_on_a_hand_computed_row():
    # Three fruit points (two neighbours each) and a background point that does not count.
    xyz = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [1.5, 0, 0]])
    centre = np.array([[0.0, 0, 0], [0, 0.1, 0], [0, 0.3, 0], [9, 9, 9]])
    prob = np.array([0.9, 0.9, 0.9, 0.1], np.float32)
    # Mean distance to the other two centres: 0.2, 0.15, 0.25; the median is 0.2.
    assert centre_spread(outputs_of(xyz, centre, prob)) == pytest.approx(0.2)
    cfg = InferConfig(bandwidth_unit="centre_spread")
    assert row_bandwidth(outputs_of(xyz, centre, prob), 3.0, cfg) == pytest.approx(0.6)
    assert row_bandwidth(outputs_of(xyz, centre, prob), 0.01, METRES) == 0.01


def test_a_row_without_two_fruit_points_has_no_spread():
    xyz = np.array([[0.0, 0, 0], [1, 0, 0]])
    outputs = outputs_of(xyz, xyz, np.array([0.9, 0.2], np.float32))
    assert centre_spread(outputs) == 0.0
    assert row_bandwidth(outputs, 2.0, InferConfig(bandwidth_unit="centre_spread")) > 0


def test_centre_extent_on_a_hand_computed_row():
    # Two fruit 1 m apart, 12 points each, whose predicted centres sit 1 mm (a) and 3 mm (b)
    # from their fruit's centre along the six axis directions: each fruit's mode is its centre,
    # and its root mean square distance to it is 1 mm and 3 mm. A third, 3-point fruit is
    # under min_cluster_points and does not count.
    rng = np.random.default_rng(0)
    axes = np.repeat(np.vstack([np.eye(3), -np.eye(3)]), 2, axis=0)
    xyz, centre = [], []
    for middle, offset, n in (((0.0, 0, 0), 0.001, 12), ((1.0, 0, 0), 0.003, 12), ((2.0, 0, 0), 0.01, 3)):
        surface = rng.normal(size=(n, 3))
        xyz.append(np.add(middle, 0.02 * surface / np.linalg.norm(surface, axis=1, keepdims=True)))
        centre.append(np.add(middle, offset * axes[:n]))
    xyz, centre = np.concatenate(xyz), np.concatenate(centre)
    outputs = outputs_of(xyz, centre, np.full(len(xyz), 0.9, np.float32))
    assert centre_extent(outputs, min_points=10) == pytest.approx(0.002)  # the median of 1 and 3 mm
    cfg = InferConfig(bandwidth_unit="centre_extent", bandwidth=1.5, bandwidth_grid=[1.5])
    assert row_bandwidth(outputs, 2.0, cfg) == pytest.approx(0.004)
    assert row_bandwidth(outputs, 2.0, cfg, metres_per_unit=0.01) == pytest.approx(0.02)


def test_a_row_without_a_whole_fruit_has_its_spread_as_extent():
    xyz = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [1.5, 0, 0]])
    centre = np.array([[0.0, 0, 0], [0, 0.1, 0], [0, 0.3, 0], [9, 9, 9]])
    outputs = outputs_of(xyz, centre, np.array([0.9, 0.9, 0.9, 0.1], np.float32))
    assert centre_extent(outputs, min_points=10) == pytest.approx(centre_spread(outputs))


def fruit_row(scale: float, seed: int = 0):
    """Fruit along a 1 m row whose predicted centres scatter by 3 % of the fruit spacing."""
    rng = np.random.default_rng(seed)
    centres = np.column_stack([np.linspace(0.05, 0.95, 12), np.zeros(12), np.zeros(12)])
    xyz, centre = [], []
    for c in centres:
        v = rng.normal(size=(80, 3))
        xyz.append(c + 0.02 * v / np.linalg.norm(v, axis=1, keepdims=True))
        centre.append(c + rng.normal(scale=0.0025, size=(80, 3)))
    xyz, centre = np.concatenate(xyz) * scale, np.concatenate(centre) * scale
    return xyz, centre, np.ones(len(xyz), np.float32)


@pytest.mark.parametrize(("unit", "bandwidth"), [("centre_spread", 3.0), ("centre_extent", 2.0)])
def test_a_bandwidth_in_a_row_scale_does_not_depend_on_the_scene_scale(unit, bandwidth):
    cfg = InferConfig(
        tile_width=0.3, tile_overlap=0.1, seam_margin=0.004, bandwidth_unit=unit, bandwidth=bandwidth,
        bandwidth_grid=[bandwidth],
    )  # fmt: skip
    found = {}
    for scale in (1.0, 2.5):
        xyz, centre, prob = fruit_row(scale)
        width = cfg.tile_width * scale
        tiles = make_tiles(xyz[:, 0], width, cfg.tile_overlap * scale)
        outputs = [TileOutput(t, prob[t.points], centre[t.points], xyz[t.points]) for t in tiles]
        scaled = InferConfig(**{**vars(cfg), "tile_width": width, "tile_overlap": cfg.tile_overlap * scale,
                                "seam_margin": cfg.seam_margin * scale})  # fmt: skip
        fixed = InferConfig(
            **{**vars(scaled), "bandwidth_unit": "m", "bandwidth": 0.01, "bandwidth_grid": [0.01]}
        )
        found[scale] = (
            len(np.unique(cluster_and_stitch(xyz[:, 0], outputs, bandwidth, scaled)[0])),
            len(np.unique(cluster_and_stitch(xyz[:, 0], outputs, 0.01, fixed)[0])),
        )  # every point is fruit: each id is one
    # Three centre spreads, or two extents, bridge one fruit's scatter at either scale: the 12 fruit.
    assert found[1.0][0] == found[2.5][0] == 12
    # A bandwidth of 0.01 m that bridges it at scale 1 splits the fruit at scale 2.5.
    assert found[1.0][1] == 12 and found[2.5][1] > 12


def test_bandwidths_print_with_their_unit():
    assert bandwidth_text(0.0075, "m") == "0.0075 m"
    assert bandwidth_text(2.5, "centre_spread") == "2.5 × centre spread"
    assert bandwidth_text(1.5, "centre_extent") == "1.5 × centre extent"


@pytest.mark.parametrize(
    ("infer", "message"),
    [
        ({"bandwidth_unit": "m"}, r"bandwidth 1\.5 is not in 0\.0005 m … 0\.2 m \(bandwidth_unit m\)"),
        ({"bandwidth_grid": [2, 0.01]}, r"bandwidth 0\.01 is not in 0\.2 × centre extent"),
        (
            {"bandwidth_unit": "centre_spread", "bandwidth": 2.5, "bandwidth_grid": [0.1]},
            r"bandwidth 0\.1 is not in 0\.2 × centre spread",
        ),
    ],
)
def test_a_bandwidth_in_the_other_unit_is_refused(infer, message):
    with pytest.raises(FruitpipeError, match=message):
        segment_config({"infer": infer})
