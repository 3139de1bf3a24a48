"""Registration: transform files, applying transforms, and recovering known rigid motions."""

from __future__ import annotations

import dataclasses
import json
import logging
import re
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from fruitpipe.errors import FruitpipeError
from fruitpipe.geometry.register import (
    RegistrationSettings,
    apply_transform,
    check_quality,
    estimate_transform,
    read_transform,
    resolve_scales,
    rotation_angle_deg,
    static_mask,
    transform_error,
)
from fruitpipe.geometry.registration_settings import AUTO_SCALES
from fruitpipe.io.points import PointTable
from fruitpipe.settings import section_defaults

TOLERANCE_M = 0.002
TOLERANCE_DEG = 0.1
# Fixed scales, tuned by hand for a strawberry row (`auto` derives about the same there).
FIXED = RegistrationSettings(
    voxel_size=0.005, coarse_voxel_size=0.04, fruit_clearance=0.04, max_correspondence=0.01, max_rmse=0.006
)


def rigid(axis, degrees: float, translation) -> np.ndarray:
    """Rodrigues' formula: the rigid 4x4 rotating ``degrees`` about ``axis`` then translating."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    angle = np.radians(degrees)
    matrix = np.eye(4)
    matrix[:3, :3] = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    matrix[:3, 3] = translation
    return matrix


def random_motion(seed: int, max_translation: float, max_degrees: float) -> np.ndarray:
    """A rigid motion whose size is between half of and the full bound."""
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=3)
    translation = direction / np.linalg.norm(direction) * rng.uniform(0.5, 1.0) * max_translation
    return rigid(rng.normal(size=3), rng.uniform(0.5, 1.0) * max_degrees, translation)


def row_scene(week: int, points: int = 24000, length: float = 1.2) -> PointTable:
    """A small strawberry row: gutter with end caps, bumpy substrate, leaves, fruit.

    The layout is the same every week; the sampling and noise are new each week, and the
    fruit grow (so they are not static structure), as between two real scans.
    """
    layout = np.random.default_rng(1234)
    rng = np.random.default_rng(100 + week)
    parts, ids = [], []

    def add(xyz: np.ndarray, fruit: int = 0) -> None:
        parts.append(xyz)
        ids.append(np.full(len(xyz), fruit, np.uint32))

    m = points // 6
    add(np.c_[rng.uniform(0, length, m), rng.uniform(-0.12, 0.12, m), np.full(m, 0.8)])
    for side in (-0.12, 0.12):
        add(np.c_[rng.uniform(0, length, m // 2), np.full(m // 2, side), rng.uniform(0.8, 0.95, m // 2)])
    for end in (0.0, length):
        add(np.c_[np.full(m // 6, end), rng.uniform(-0.12, 0.12, m // 6), rng.uniform(0.8, 0.95, m // 6)])
    x, y = rng.uniform(0, length, m), rng.uniform(-0.1, 0.1, m)
    add(np.c_[x, y, 0.93 + 0.01 * np.sin(17 * x) * np.cos(23 * y)])
    for crown in np.arange(0.15, length, 0.3):
        for _ in range(8):
            centre = np.array([crown, 0.0, 1.0]) + layout.normal(scale=[0.06, 0.06, 0.04])
            normal = layout.normal(size=3)
            normal /= np.linalg.norm(normal)
            u = np.cross(normal, [0.0, 0.0, 1.0])
            u /= np.linalg.norm(u)
            v = np.cross(normal, u)
            k = m // 20
            r, a = 0.04 * np.sqrt(rng.uniform(0, 1, k)), rng.uniform(0, 2 * np.pi, k)
            add(centre + (r * np.cos(a))[:, None] * u + (r * np.sin(a))[:, None] * v)
    growth = 1.0 + 0.2 * week
    for fruit in range(1, 9):
        centre = np.array(
            [
                layout.uniform(0.05, length - 0.05),
                layout.choice([-0.16, 0.16]),
                layout.uniform(0.7, 0.85) - 0.01 * week,
            ]
        )
        radius = layout.uniform(0.012, 0.022) * growth
        direction = rng.normal(size=(400, 3))
        add(centre + radius * direction / np.linalg.norm(direction, axis=1, keepdims=True), fruit)
    xyz = np.concatenate(parts) + rng.normal(scale=0.001, size=(sum(map(len, parts)), 3))
    instance = np.concatenate(ids)
    rgb = np.where(instance[:, None] > 0, [200, 30, 30], [60, 140, 60]).astype(np.uint8)
    return PointTable(xyz, rgb, None, instance, {"units": "m"})


def as_scanned(table: PointTable, scanner_to_row: np.ndarray) -> PointTable:
    """The table as a scanner whose frame maps onto the row by ``scanner_to_row`` writes it."""
    row_to_scanner = np.linalg.inv(scanner_to_row)
    xyz = table.xyz @ row_to_scanner[:3, :3].T + row_to_scanner[:3, 3]
    return PointTable(
        np.ascontiguousarray(xyz), table.rgb, table.intensity, table.instance, dict(table.metadata)
    )


@pytest.fixture(scope="module")
def reference() -> PointTable:
    return row_scene(week=0)


# ---------------------------------------------------------------- transform files

MATRIX = rigid([0, 0, 1], 90.0, [1.0, 2.0, 3.0])


def test_read_transform_text_npy_json(tmp_path):
    text = tmp_path / "week2.txt"
    text.write_text(
        "# scanner -> row\n" + "\n".join(" ".join(f"{v:.17g}" for v in row) for row in MATRIX) + "\n"
    )
    npy = tmp_path / "week2.npy"
    np.save(npy, MATRIX)
    plain_json = tmp_path / "plain.json"
    plain_json.write_text(json.dumps(MATRIX.tolist()))
    report_json = tmp_path / "report.json"
    report_json.write_text(json.dumps({"session": "week2", "matrix": MATRIX.tolist(), "fitness": 0.9}))
    for path in (text, npy, plain_json, report_json):
        np.testing.assert_allclose(read_transform(path), MATRIX, atol=1e-15)


@pytest.mark.parametrize(
    "name, content, problem",
    [
        ("short.txt", "1 0 0\n0 1 0\n0 0 1\n", "must be 4x4, got shape (3, 3)"),
        ("words.txt", "one two three four\n", "not a readable 4x4 transform"),
        ("scaled.txt", "2 0 0 0\n0 2 0 0\n0 0 2 0\n0 0 0 1\n", "not rigid"),
        ("mirror.txt", "-1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "not rigid"),
        ("projective.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n", "last row must be 0 0 0 1"),
        ("nan.txt", "nan 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "non-finite"),
        ("broken.json", "{not json", "not a readable 4x4 transform"),
        ("nomatrix.json", '{"fitness": 1}', 'needs a 4x4 list or a "matrix" key'),
        ("ragged.json", "[[1, 0], [0, 1, 0]]", "not a readable 4x4 transform"),
    ],
)
def test_bad_transform_files_are_one_line_errors(tmp_path, name, content, problem):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(FruitpipeError) as caught:
        read_transform(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: ") and problem in message and "\n" not in message


def test_bad_npy_and_missing_file(tmp_path):
    npy = tmp_path / "vector.npy"
    np.save(npy, np.arange(16.0))
    with pytest.raises(FruitpipeError, match=r"vector\.npy: transform must be 4x4, got shape \(16,\)"):
        read_transform(npy)
    not_npy = tmp_path / "text.npy"
    not_npy.write_text("1 0 0 0")
    with pytest.raises(FruitpipeError, match=r"text\.npy: not a readable 4x4 transform"):
        read_transform(not_npy)
    with pytest.raises(FruitpipeError, match=r"absent\.txt: no such transform file"):
        read_transform(tmp_path / "absent.txt")


# ---------------------------------------------------------------- applying and measuring


def test_apply_transform_by_hand_and_records_total():
    table = PointTable(np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 5.0]]), np.zeros((2, 3), np.uint8))
    moved = apply_transform(table, MATRIX)  # 90 deg about z: (x, y) -> (-y, x); then + (1, 2, 3)
    np.testing.assert_allclose(moved.xyz, [[1.0, 3.0, 3.0], [-1.0, 2.0, 8.0]], atol=1e-12)
    np.testing.assert_allclose(json.loads(moved.metadata["transform"]), MATRIX)
    shift = rigid([1, 0, 0], 0.0, [0.0, 0.0, -3.0])
    twice = apply_transform(moved, shift)
    np.testing.assert_allclose(twice.xyz, [[1.0, 3.0, 0.0], [-1.0, 2.0, 5.0]], atol=1e-12)
    np.testing.assert_allclose(json.loads(twice.metadata["transform"]), shift @ MATRIX)
    assert "transform" not in table.metadata


def test_rotation_angle_and_transform_error_by_hand():
    assert rotation_angle_deg(rigid([1, 2, 3], 17.0, [0, 0, 0])[:3, :3]) == pytest.approx(17.0)
    box = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    # A pure 2 mm shift moves every point by 2 mm.
    shifted = rigid([0, 0, 1], 0.0, [0.002, 0.0, 0.0])
    assert transform_error(shifted, np.eye(4), box) == pytest.approx((0.002, 0.0), abs=1e-12)
    # A rotation of a about z through the origin moves the far corner (1, 1, z) by 2 sin(a/2) sqrt(2).
    turned = rigid([0, 0, 1], 1.0, [0.0, 0.0, 0.0])
    displacement, degrees = transform_error(turned, np.eye(4), box)
    assert displacement == pytest.approx(2 * np.sin(np.radians(0.5)) * np.sqrt(2))
    assert degrees == pytest.approx(1.0)
    # The error does not depend on the frame the truth happens to be in.
    truth = random_motion(3, 0.5, 20.0)
    assert transform_error(shifted @ truth, truth, box) == pytest.approx((0.002, 0.0), abs=1e-9)


def test_static_mask_keeps_points_away_from_fruit():
    xyz = np.array(
        [[0.0, 0, 0], [0.001, 0, 0], [0.03, 0, 0], [0.05, 0, 0], [1.0, 0, 0], [1.05, 0, 0], [2.0, 0, 0]]
    )
    instance = np.array([1, 1, 0, 0, 0, 0, 0], np.uint32)
    table = PointTable(xyz, np.zeros((7, 3), np.uint8), None, instance)
    expected = [False, False, False, True, True, True, True]  # within 4 cm of a fruit point: not static
    assert static_mask(table, 0.04).tolist() == expected
    assert static_mask(table, 0.04, voxel_size=0.01).tolist() == expected  # one fruit point per voxel
    # a predicted fruit of radius 0.02 at x = 1 also excludes points within 0.02 + 0.04 of its centre
    fruits = pd.DataFrame({"x": [1.0], "y": [0.0], "z": [0.0], "radius": [0.02]})
    assert static_mask(table, 0.04, [fruits]).tolist() == [False, False, False, True, False, False, True]


# ---------------------------------------------------------------- estimation


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_random_motions_up_to_half_a_metre_and_20_degrees(reference, seed):
    truth = random_motion(seed, 0.5, 20.0)
    source = as_scanned(row_scene(week=1), truth)
    result = estimate_transform(source, reference, RegistrationSettings(seed=0))
    displacement, degrees = transform_error(result.matrix, truth, reference.xyz)
    assert displacement < TOLERANCE_M and degrees < TOLERANCE_DEG
    check_quality(result, RegistrationSettings(), f"week{seed}", "week0")


def test_largest_motion_needs_and_gets_the_coarse_alignment(reference):
    truth = rigid([0.3, -0.2, 1.0], 20.0, np.array([0.3, -0.3, 0.2]) / np.linalg.norm([0.3, -0.3, 0.2]) * 0.5)
    source = as_scanned(row_scene(week=2), truth)
    result = estimate_transform(source, reference, RegistrationSettings())
    assert result.coarse_run and result.start == "coarse"
    displacement, degrees = transform_error(result.matrix, truth, reference.xyz)
    assert displacement < TOLERANCE_M and degrees < TOLERANCE_DEG
    # Without it, ICP alone cannot bridge the gap, and the quality check says so.
    stuck = estimate_transform(source, reference, RegistrationSettings(coarse="never"))
    with pytest.raises(
        FruitpipeError, match=r"^session week2: registration onto week0 is poor: fitness 0\.\d{3} < 0\.800"
    ):
        check_quality(stuck, RegistrationSettings(), "week2", "week0")


def test_slide_along_the_row_by_one_plant_is_caught(reference):
    # Shifted by exactly the plant spacing, every plant overlaps its neighbour: ICP alone
    # may settle there, so a large ICP correction has to be confirmed from feature matches.
    truth = rigid([0, 0, 1], 0.0, [0.3, 0.0, 0.0])
    source = as_scanned(row_scene(week=1), truth)
    result = estimate_transform(source, reference, RegistrationSettings())
    assert result.coarse_run
    displacement, degrees = transform_error(result.matrix, truth, reference.xyz)
    assert displacement < TOLERANCE_M and degrees < TOLERANCE_DEG


def test_small_motion_skips_coarse_and_colored_icp_agrees(reference):
    truth = rigid([0, 0, 1], 1.0, [0.01, -0.005, 0.003])
    source = as_scanned(row_scene(week=1), truth)
    for method in ("point_to_plane", "colored"):
        result = estimate_transform(source, reference, RegistrationSettings(method=method))
        assert not result.coarse_run and result.start == "given"
        displacement, degrees = transform_error(result.matrix, truth, reference.xyz)
        assert displacement < TOLERANCE_M and degrees < TOLERANCE_DEG, method


def test_works_without_annotations_and_is_deterministic(reference):
    truth = random_motion(7, 0.5, 20.0)
    scanned = as_scanned(row_scene(week=1), truth)
    unlabelled = PointTable(scanned.xyz, scanned.rgb)
    first = estimate_transform(unlabelled, reference, RegistrationSettings(coarse="always", seed=5))
    again = estimate_transform(unlabelled, reference, RegistrationSettings(coarse="always", seed=5))
    np.testing.assert_array_equal(first.matrix, again.matrix)
    displacement, degrees = transform_error(first.matrix, truth, reference.xyz)
    assert displacement < TOLERANCE_M and degrees < TOLERANCE_DEG


def test_unrelated_scene_fails_the_quality_check(reference):
    rng = np.random.default_rng(0)
    clutter = PointTable(rng.uniform(0.0, 0.6, size=(5000, 3)), np.zeros((5000, 3), np.uint8))
    result = estimate_transform(clutter, reference, RegistrationSettings(ransac_iterations=5000))
    with pytest.raises(FruitpipeError, match=r"session clutter: registration onto week0 is poor: .*fitness"):
        check_quality(result, RegistrationSettings(), "clutter", "week0")


def test_settings_are_validated():
    with pytest.raises(FruitpipeError, match="coarse must be one of"):
        RegistrationSettings(coarse="sometimes")
    with pytest.raises(FruitpipeError, match="method must be one of"):
        RegistrationSettings(method="point_to_point")
    with pytest.raises(FruitpipeError, match="voxel_size <= coarse_voxel_size"):
        RegistrationSettings(voxel_size=0.1, coarse_voxel_size=0.05)
    with pytest.raises(FruitpipeError, match="voxel_size must be a length in metres or 'auto', got 'fine'"):
        RegistrationSettings(voxel_size="fine")
    with pytest.raises(FruitpipeError, match="max_rmse must be > 0, got -0.001"):
        RegistrationSettings(max_rmse=-0.001)
    with pytest.raises(FruitpipeError, match="fruit_clearance must be >= 0, got -1"):
        RegistrationSettings(fruit_clearance=-1)
    assert not RegistrationSettings().resolved
    assert FIXED.resolved


def test_the_defaults_are_the_schema_defaults_with_every_scale_auto():
    defaults = section_defaults("registration")
    assert (defaults.pop("reference"), defaults.pop("transform")) == ("first", "none")  # the workflow's
    assert dataclasses.asdict(RegistrationSettings()) == defaults | {"seed": 0}
    assert {name: defaults[name] for name in AUTO_SCALES} == dict.fromkeys(AUTO_SCALES, "auto")


# ---------------------------------------------------------------- scales from the scene


def scaled(table: PointTable, factor: float) -> PointTable:
    return PointTable(table.xyz * factor, table.rgb, None, table.instance, dict(table.metadata))


def test_auto_scales_follow_the_scene_and_fixed_ones_stay(reference):
    row = resolve_scales(RegistrationSettings(), reference.xyz, reference.xyz)
    # On the strawberry row: about the 4 cm / 5 mm / 1 cm / 6 mm tuned by hand.
    assert 0.03 <= row.coarse_voxel_size <= 0.05 and 0.004 <= row.voxel_size <= 0.006
    assert row.max_correspondence == pytest.approx(2 * row.voxel_size, rel=0.05)
    assert row.max_rmse == pytest.approx(1.2 * row.voxel_size, rel=0.05)
    # A seedling a twentieth the size gets scales a twentieth the size.
    seedling = scaled(reference, 0.05).xyz
    small = resolve_scales(RegistrationSettings(), seedling, seedling)
    assert small.coarse_voxel_size == pytest.approx(row.coarse_voxel_size * 0.05, rel=0.05)
    assert small.voxel_size == pytest.approx(row.voxel_size * 0.05, rel=0.05)
    # Fixed values are kept; the auto ones fit around them.
    mixed = resolve_scales(
        RegistrationSettings(voxel_size=0.002, max_rmse=0.004), reference.xyz, reference.xyz
    )
    assert (mixed.voxel_size, mixed.coarse_voxel_size, mixed.max_rmse) == (
        0.002,
        row.coarse_voxel_size,
        0.004,
    )
    assert mixed.max_correspondence == 0.004
    with pytest.raises(FruitpipeError, match="no extent to derive scales from"):
        resolve_scales(RegistrationSettings(), np.zeros((50, 3)), np.zeros((50, 3)))


def test_default_scales_register_a_seedling_sized_scene(reference):
    truth = rigid([0, 0, 1], 1.0, [0.0005, -0.0003, 0.0002])
    source = as_scanned(scaled(row_scene(week=1), 0.05), truth)
    result = estimate_transform(source, scaled(reference, 0.05), RegistrationSettings())
    displacement, degrees = transform_error(result.matrix, truth, reference.xyz * 0.05)
    assert displacement < TOLERANCE_M * 0.05 and degrees < TOLERANCE_DEG
    check_quality(result, RegistrationSettings(), "seedling1", "seedling0")


# ---------------------------------------------------------------- never worse than the start


def diverging_icp(monkeypatch, at_distances=None):
    """Make open3d's point-to-plane ICP run off by 9 m at the given distances (all when None)."""
    import open3d as o3d

    registration = o3d.pipelines.registration
    real = registration.registration_icp

    def run_off(source, target, distance, init, *args):
        if at_distances is not None and not any(np.isclose(distance, d) for d in at_distances):
            return real(source, target, distance, init, *args)
        far = np.array(init, dtype=np.float64)
        far[:3, 3] += [9.0, 0.0, 0.0]
        return SimpleNamespace(transformation=far, fitness=0.0, inlier_rmse=0.0)

    monkeypatch.setattr(registration, "registration_icp", run_off)


def test_a_diverging_level_is_dropped_and_the_finer_levels_carry_on(reference, monkeypatch, caplog):
    diverging_icp(monkeypatch, at_distances=[2 * FIXED.coarse_voxel_size])
    truth = rigid([0, 0, 1], 1.0, [0.01, -0.005, 0.003])
    source = as_scanned(row_scene(week=1), truth)
    with caplog.at_level(logging.INFO, logger="fruitpipe"):
        result = estimate_transform(source, reference, FIXED)
    assert result.rejected_levels == 1 and result.start == "given"
    assert re.search(
        r"ICP at 0\.0400 m diverged \(fitness 1\.000, RMSE [\d.]+ m -> fitness 0\.000", caplog.text
    )
    displacement, degrees = transform_error(result.matrix, truth, reference.xyz)
    assert displacement < TOLERANCE_M and degrees < TOLERANCE_DEG


@pytest.mark.parametrize("coarse", ["never", "always"])
def test_when_every_level_diverges_the_start_is_kept(reference, monkeypatch, coarse):
    diverging_icp(monkeypatch)
    source = row_scene(week=1)  # already in the reference's frame
    result = estimate_transform(source, reference, RegistrationSettings(coarse=coarse))
    assert result.rejected_levels > 0
    assert result.fitness >= result.identity_fitness > 0.8
    displacement, degrees = transform_error(result.matrix, np.eye(4), reference.xyz)
    assert displacement < 0.01 and degrees < 1.0  # the identity, or RANSAC's start if it fits better
    if coarse == "never":
        np.testing.assert_array_equal(result.matrix, np.eye(4))


def test_icp_never_fits_worse_than_the_pose_as_given(reference):
    # An already registered pair: whatever ICP does, the result fits at least as well.
    result = estimate_transform(row_scene(week=1), reference, RegistrationSettings())
    assert result.fitness >= result.identity_fitness
    assert result.fitness > result.identity_fitness or result.inlier_rmse <= result.identity_inlier_rmse
