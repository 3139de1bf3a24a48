"""Every real third-party file in the shared data folder ingests with the counts and ranges
its SOURCES.md lists. Skipped when the folder is absent (the files are never copied here)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from fruitpipe.cli import main
from fruitpipe.io.points import read_points

REAL = Path(
    os.environ.get(
        "FRUITPIPE_REAL_DATA", Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real"
    )
)
pytestmark = pytest.mark.skipif(not (REAL / "SOURCES.md").is_file(), reason=f"no real data folder at {REAL}")

# Point counts from SOURCES.md (E57 XML / LAS and PLY headers, confirmed there by independent reads).
COUNTS = {
    "e57_bunny_double.e57": 30571,
    "e57_bunny_scaledint19.e57": 30571,
    "e57_bunny_scaledint32.e57": 30571,
    "e57_cloudcompare_pump_segment_rgb_intensity.e57": 1220,
    "e57_faro_subsampled_rgb.e57": 2090,
    "e57_las2e57_rgb16.e57": 153,
    "e57_pdal_two_scans_rgb_intensity.e57": 2 + 4,
    "e57_pumpA_tls_rgb_intensity_rowcol.e57": 155201,
    "e57_pye57_normals_ext.e57": 2,
    "e57_pye57_pose_translation_only.e57": 4,
    "e57_scaledint_intensity.e57": 2,
    "e57_tiny_with_images2d.e57": 2,
    "las12_pf2_rgb_single_point.las": 1,
    "las12_pf3_rgb16_offsets_lastools.las": 2732,
    "las12_pf3_rgb_simple.las": 1065,
    "las13_pf1_vegetation_mms.las": 10683,
    "las14_pf3_extrabytes.las": 1065,
    "las14_pf7_rgb16_nontrivial_scale.las": 22600,
    "laz12_pf3_autzen_110k.laz": 110000,
    "laz12_pf3_rgb_simple.laz": 1065,
    "laz14_pf7_copc_rgb.laz": 1065,
    "laz14_pf8_rgbnir_extrabytes.laz": 37805,
    "ply_ascii_diamond_normals_rgba_faces.ply": 6,
    "ply_ascii_stanford_bunny_confidence_intensity.ply": 8171,
    "ply_ascii_trailing_spaces.ply": 3,
    "ply_bin_cloudcompare_xyz.ply": 3,
    "ply_bin_diamond_rgb_normals_faces.ply": 6,
    "ply_bin_s3dis_hallway_rgb_classification.ply": 85855,
    "ply_bin_sized_types_classification.ply": 5,
}
HAS_INTENSITY = {n for n in COUNTS if n.startswith(("las", "laz"))} | {
    "e57_cloudcompare_pump_segment_rgb_intensity.e57",
    "e57_pdal_two_scans_rgb_intensity.e57",
    "e57_pumpA_tls_rgb_intensity_rowcol.e57",
    "e57_scaledint_intensity.e57",
    "ply_ascii_stanford_bunny_confidence_intensity.ply",
}
NO_COLOUR = {
    "e57_bunny_double.e57",
    "e57_bunny_scaledint19.e57",
    "e57_bunny_scaledint32.e57",
    "e57_pye57_normals_ext.e57",
    "e57_pye57_pose_translation_only.e57",
    "e57_scaledint_intensity.e57",
    "e57_tiny_with_images2d.e57",
    "las13_pf1_vegetation_mms.las",
    "ply_ascii_stanford_bunny_confidence_intensity.ply",
    "ply_ascii_trailing_spaces.ply",
    "ply_bin_cloudcompare_xyz.ply",
}


def listed_sha256() -> dict[str, str]:
    text = (REAL / "SOURCES.md").read_text()
    return {name: digest for digest, name in re.findall(r"^([0-9a-f]{64})\s+(\S+)$", text, re.M)}


_cache: dict[str, object] = {}


def ingested(name: str, tmp_path_factory) -> object:
    """Ingest once per file through the CLI and read the point table back."""
    if name not in _cache:
        out = tmp_path_factory.mktemp("real") / "points.parquet"
        assert main(["ingest", str(REAL / name), "--out", str(out)]) == 0
        _cache[name] = read_points(out)
    return _cache[name]


def test_the_folder_holds_exactly_the_listed_files():
    on_disk = {p.name for p in REAL.iterdir() if p.name != "SOURCES.md"}
    assert on_disk == set(COUNTS) == set(listed_sha256())


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_every_file_ingests_with_its_listed_count(name, tmp_path_factory):
    table = ingested(name, tmp_path_factory)
    assert len(table) == COUNTS[name]
    meta = table.metadata
    assert meta["point_count"] == str(COUNTS[name]) and meta["dropped_invalid"] == "0"
    assert meta["source_sha256"] == listed_sha256()[name]
    assert np.isfinite(table.xyz).all()
    assert (table.intensity is not None) == (name in HAS_INTENSITY)
    if table.intensity is not None:
        assert table.intensity.min() >= 0.0 and table.intensity.max() <= 1.0
    if name in NO_COLOUR:
        assert (table.rgb == 128).all()
    else:
        assert not (table.rgb == 128).all()


def test_pump_scan_ranges(tmp_path_factory):
    table = ingested("e57_pumpA_tls_rgb_intensity_rowcol.e57", tmp_path_factory)
    np.testing.assert_allclose(table.xyz.min(axis=0), [-2.90, -5.30, -1.90], atol=0.006)
    np.testing.assert_allclose(table.xyz.max(axis=0), [1.72, -0.79, 1.84], atol=0.006)
    # intensityLimits are [0, 1], so the listed scaled values come through unchanged.
    assert 0.383 <= table.intensity.min() < 0.385 and 0.698 <= table.intensity.max() < 0.699


def test_translation_only_pose_is_applied_with_identity_rotation(tmp_path_factory):
    table = ingested("e57_pye57_pose_translation_only.e57", tmp_path_factory)
    np.testing.assert_allclose(table.xyz.min(axis=0), [4, 5, 6])
    np.testing.assert_allclose(table.xyz.max(axis=0), [5, 6, 6])


def test_two_scans_are_concatenated(tmp_path_factory):
    assert ingested("e57_pdal_two_scans_rgb_intensity.e57", tmp_path_factory).metadata["e57_scans"] == "2"


@pytest.mark.parametrize(
    "name, maxima",
    [
        ("e57_las2e57_rgb16.e57", (254, 254, 254)),  # 65280 of 65535
        ("las12_pf3_rgb16_offsets_lastools.las", (198, 208, 205)),  # 50944, 53504, 52736
        ("las14_pf7_rgb16_nontrivial_scale.las", (253, 243, 239)),  # 65024, 62464, 61440
        ("laz14_pf8_rgbnir_extrabytes.laz", (254, 254, 252)),  # 65280, 65280, 64768
        ("las12_pf3_rgb_simple.las", (249, 239, 249)),  # 8-bit values in 16-bit fields, kept
        ("laz14_pf7_copc_rgb.laz", (249, 239, 249)),
    ],
)
def test_colour_depth(name, maxima, tmp_path_factory):
    assert tuple(ingested(name, tmp_path_factory).rgb.max(axis=0)) == maxima


def sorted_rows(xyz: np.ndarray) -> np.ndarray:
    return xyz[np.lexsort(xyz.T[::-1])]


@pytest.mark.parametrize(
    "other", ["laz12_pf3_rgb_simple.laz", "laz14_pf7_copc_rgb.laz", "las14_pf3_extrabytes.las"]
)
def test_same_points_in_other_containers(other, tmp_path_factory):
    reference = ingested("las12_pf3_rgb_simple.las", tmp_path_factory)
    table = ingested(other, tmp_path_factory)
    np.testing.assert_allclose(sorted_rows(table.xyz), sorted_rows(reference.xyz), rtol=0, atol=1e-6)


def test_negative_offsets(tmp_path_factory):
    vegetation = ingested("las13_pf1_vegetation_mms.las", tmp_path_factory)
    assert (np.abs(vegetation.xyz - [-98436, -55989, -81457]) < 30).all()


@pytest.mark.parametrize("name", sorted(n for n in COUNTS if n.startswith(("las", "laz"))))
def test_las_coordinates_match_laspy_scaling(name, tmp_path_factory):
    import laspy

    las = laspy.read(REAL / name)
    expected = np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1)
    np.testing.assert_allclose(ingested(name, tmp_path_factory).xyz, expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", sorted(n for n in COUNTS if n.startswith("e57")))
def test_e57_coordinates_match_pye57(name, tmp_path_factory):
    import pye57

    e57 = pye57.E57(str(REAL / name))
    scans = [e57.read_scan(i, ignore_missing_fields=True) for i in range(e57.scan_count)]
    expected = np.concatenate([np.stack([s[f"cartesian{c}"] for c in "XYZ"], axis=1) for s in scans])
    np.testing.assert_allclose(ingested(name, tmp_path_factory).xyz, expected, rtol=0, atol=1e-9)


def test_trailing_space_header_is_read(tmp_path_factory):
    table = ingested("ply_ascii_trailing_spaces.ply", tmp_path_factory)
    np.testing.assert_array_equal(table.xyz, [[-1, 0, 0], [0, 1, 0], [1, 0, 0]])
