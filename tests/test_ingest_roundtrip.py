"""Round trips: write scans with the format libraries themselves, ingest, compare every column.

Expected values are computed independently of the readers: poses with scipy's rotation
code, colour scaling from the definition round(v * 255 / max), intensity from the limits
written into the file.
"""

from __future__ import annotations

from pathlib import Path

import laspy
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from plyfile import PlyData, PlyElement
from scipy.spatial.transform import Rotation

from fruitpipe.cli import main

RNG = np.random.default_rng(7)
POINT_COLUMNS = ["x", "y", "z", "red", "green", "blue"]


def ingest(tmp_path: Path, scan: Path, *extra: str) -> pd.DataFrame:
    out = tmp_path / "points.parquet"
    assert main(["ingest", str(scan), "--out", str(out), *extra]) == 0
    table = pq.read_table(out)
    types = {f.name: str(f.type) for f in table.schema}
    for name, kind in zip(POINT_COLUMNS, ["double"] * 3 + ["uint8"] * 3):
        assert types.pop(name) == kind
    assert types.pop("intensity", "float") == "float"
    assert types.pop("instance", "uint32") == "uint32"
    assert types == {}
    frame = table.to_pandas()
    frame.attrs = {k.decode(): v.decode() for k, v in table.schema.metadata.items()}
    return frame


def expect_columns(frame: pd.DataFrame, xyz, rgb, intensity=None, instance=None, atol=0.0) -> None:
    np.testing.assert_allclose(frame[["x", "y", "z"]].to_numpy(), xyz, rtol=0, atol=atol)
    np.testing.assert_array_equal(frame[["red", "green", "blue"]].to_numpy(), rgb)
    if intensity is None:
        assert "intensity" not in frame
    else:
        np.testing.assert_allclose(frame["intensity"].to_numpy(), intensity, rtol=0, atol=1e-6)
    if instance is None:
        assert "instance" not in frame
    else:
        np.testing.assert_array_equal(frame["instance"].to_numpy(), instance)


# ---------------------------------------------------------------------------------------- E57


def test_e57_two_scans_with_poses_and_sidecar_labels(tmp_path):
    import pye57

    scans = []
    for i, (quat_wxyz, shift) in enumerate(
        [((0.9, 0.1, -0.3, 0.2), (4.0, 5.0, 6.0)), ((1.0, 0.0, 0.0, 0.0), (-1.0, 0.5, 2.0))]
    ):
        n = 40 + 10 * i
        q = np.array(quat_wxyz) / np.linalg.norm(quat_wxyz)
        data = {
            "cartesianX": RNG.uniform(-2, 2, n),
            "cartesianY": RNG.uniform(-2, 2, n),
            "cartesianZ": RNG.uniform(0, 1, n),
            "intensity": RNG.uniform(0.1, 0.9, n),
            "colorRed": RNG.integers(0, 256, n).astype(np.uint8),
            "colorGreen": RNG.integers(0, 256, n).astype(np.uint8),
            "colorBlue": RNG.integers(0, 256, n).astype(np.uint8),
            "cartesianInvalidState": np.where(RNG.random(n) < 0.2, 2, 0).astype(np.int8),
        }
        scans.append((data, q, np.array(shift)))
    path = tmp_path / "two.e57"
    with pye57.E57(str(path), mode="w") as e57:
        for data, q, t in scans:
            e57.write_scan_raw(data, rotation=q, translation=t)
    labels = np.arange(sum(len(d["cartesianX"]) for d, _, _ in scans), dtype=np.uint32) % 7
    pd.DataFrame({"instance": labels}).to_parquet(tmp_path / "labels.parquet")

    frame = ingest(tmp_path, path, "--labels", str(tmp_path / "labels.parquet"))

    xyz, rgb, intensity, valid = [], [], [], []
    for data, q, t in scans:
        local = np.stack([data[f"cartesian{c}"] for c in "XYZ"], 1).astype(np.float32).astype(np.float64)
        rot = Rotation.from_quat([q[1], q[2], q[3], q[0]])  # scipy wants x, y, z, w
        xyz.append(rot.apply(local) + t)
        rgb.append(np.stack([data[f"color{c}"] for c in ("Red", "Green", "Blue")], 1))
        stored = data["intensity"].astype(np.float32)
        low, high = np.float32(data["intensity"].min()), np.float32(data["intensity"].max())
        intensity.append((stored - low) / (high - low))
        valid.append(data["cartesianInvalidState"] == 0)
    valid = np.concatenate(valid)
    expect_columns(
        frame,
        np.concatenate(xyz)[valid],
        np.concatenate(rgb)[valid],
        np.concatenate(intensity)[valid],
        labels[valid],
        atol=1e-9,
    )
    assert frame.attrs["fruitpipe.dropped_invalid"] == str(int((~valid).sum()))
    assert frame.attrs["fruitpipe.point_count"] == str(int(valid.sum()))
    assert frame.attrs["fruitpipe.e57_scans"] == "2"
    assert frame.attrs["fruitpipe.format"] == "e57"


def write_custom_e57(path: Path, fields: dict, prototype: dict, limits: dict, pose=None) -> None:
    """One scan with any field types (pye57 itself writes only float xyz and 8-bit colour)."""
    import pye57
    from pye57 import libe57

    with pye57.E57(str(path), mode="w") as e57:
        imf = e57.image_file
        scan = libe57.StructureNode(imf)
        scan.set("guid", libe57.StringNode(imf, "{00000000-0000-0000-0000-000000000001}"))
        scan.set("name", libe57.StringNode(imf, "custom"))
        for group, values in limits.items():
            node = libe57.StructureNode(imf)
            for key, value in values.items():
                node.set(
                    key,
                    libe57.IntegerNode(imf, value)
                    if isinstance(value, int)
                    else libe57.FloatNode(imf, value),
                )
            scan.set(group, node)
        if pose is not None:
            pose_node = libe57.StructureNode(imf)
            for key, names, values in (("rotation", "wxyz", pose[0]), ("translation", "xyz", pose[1])):
                node = libe57.StructureNode(imf)
                for name, value in zip(names, values):
                    node.set(name, libe57.FloatNode(imf, float(value)))
                pose_node.set(key, node)
            scan.set("pose", pose_node)
        proto = libe57.StructureNode(imf)
        for name, make in prototype.items():
            proto.set(name, make(imf))
        points = libe57.CompressedVectorNode(imf, proto, libe57.VectorNode(imf, True))
        scan.set("points", points)
        e57.data3d.append(scan)
        n = len(next(iter(fields.values())))
        buffers = libe57.VectorSourceDestBuffer()
        arrays = {name: np.ascontiguousarray(values) for name, values in fields.items()}
        for name, values in arrays.items():
            buffers.append(libe57.SourceDestBuffer(imf, name, values, n, True, True))
        writer = points.writer(buffers)
        writer.write(n)
        writer.close()


def test_e57_spherical_16bit_colour_integer_intensity_pose(tmp_path):
    from pye57 import libe57

    n = 60
    r, az, el = RNG.uniform(1, 5, n), RNG.uniform(-np.pi, np.pi, n), RNG.uniform(-1.2, 1.2, n)
    colour = RNG.integers(0, 65536, (n, 3)).astype(np.uint16)
    colour[0] = (65535, 0, 257)
    raw_intensity = RNG.integers(0, 4096, n).astype(np.uint16)
    state = np.zeros(n, np.int8)
    state[[3, 10]] = 1
    fields = {
        "sphericalRange": r,
        "sphericalAzimuth": az,
        "sphericalElevation": el,
        "colorRed": colour[:, 0],
        "colorGreen": colour[:, 1],
        "colorBlue": colour[:, 2],
        "intensity": raw_intensity,
        "sphericalInvalidState": state,
    }
    double = lambda imf: libe57.FloatNode(imf, 0.0, libe57.FloatPrecision.E57_DOUBLE)  # noqa: E731
    prototype = {
        "sphericalRange": double,
        "sphericalAzimuth": double,
        "sphericalElevation": double,
        **{f"color{c}": (lambda imf: libe57.IntegerNode(imf, 0, 0, 65535)) for c in ("Red", "Green", "Blue")},
        "intensity": lambda imf: libe57.IntegerNode(imf, 0, 0, 4095),
        "sphericalInvalidState": lambda imf: libe57.IntegerNode(imf, 0, 0, 2),
    }
    limits = {
        "colorLimits": {
            f"color{c}{m}": v
            for c in ("Red", "Green", "Blue")
            for m, v in (("Minimum", 0), ("Maximum", 65535))
        },
        "intensityLimits": {"intensityMinimum": 0.0, "intensityMaximum": 4095.0},
    }
    q = np.array([0.5, 0.5, 0.5, 0.5])
    path = tmp_path / "spherical.e57"
    write_custom_e57(path, fields, prototype, limits, pose=(q, (1.0, 2.0, 3.0)))

    frame = ingest(tmp_path, path)

    local = np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)], 1)
    xyz = Rotation.from_quat([0.5, 0.5, 0.5, 0.5]).apply(local) + [1.0, 2.0, 3.0]
    keep = state == 0
    rgb = np.floor(colour.astype(np.float64) * 255 / 65535 + 0.5).astype(np.uint8)
    assert tuple(rgb[0]) == (255, 0, 1)
    expect_columns(frame, xyz[keep], rgb[keep], raw_intensity[keep] / 4095.0, atol=1e-9)
    assert frame.attrs["fruitpipe.dropped_invalid"] == "2"


def test_e57_scan_without_colour_gets_grey_and_intensity_needs_every_scan(tmp_path):
    import pye57

    path = tmp_path / "mixed.e57"
    coloured = {
        "cartesianX": np.array([0.0, 1.0]),
        "cartesianY": np.array([0.0, 0.0]),
        "cartesianZ": np.array([0.0, 0.5]),
        "colorRed": np.array([10, 20], np.uint8),
        "colorGreen": np.array([30, 40], np.uint8),
        "colorBlue": np.array([50, 60], np.uint8),
    }
    plain = {
        "cartesianX": np.array([2.0]),
        "cartesianY": np.array([3.0]),
        "cartesianZ": np.array([4.0]),
        "intensity": np.array([0.5]),
    }
    with pye57.E57(str(path), mode="w") as e57:
        e57.write_scan_raw(coloured)
        e57.write_scan_raw(plain)
    frame = ingest(tmp_path, path)
    expect_columns(frame, [[0, 0, 0], [1, 0, 0.5], [2, 3, 4]], [[10, 30, 50], [20, 40, 60], [128, 128, 128]])


# ---------------------------------------------------------------------------------------- PLY


def vertex_array(n: int, colour_dtype: str, extra: bool = True) -> np.ndarray:
    dtype = [
        ("x", "f8"),
        ("y", "f8"),
        ("z", "f8"),
        ("red", colour_dtype),
        ("green", colour_dtype),
        ("blue", colour_dtype),
        ("intensity", "u2"),
        ("instance", "i4"),
    ]
    if extra:
        dtype.append(("confidence", "f4"))
    vertex = np.zeros(n, dtype)
    for c in "xyz":
        vertex[c] = RNG.normal(0, 1, n)
    top = {"u1": 255, "u2": 65535, "f4": 1.0}[colour_dtype]
    for c in ("red", "green", "blue"):
        vertex[c] = RNG.uniform(0, top, n) if colour_dtype == "f4" else RNG.integers(0, top + 1, n)
    vertex["intensity"] = RNG.integers(0, 65536, n)
    vertex["instance"] = RNG.integers(0, 5, n)
    return vertex


@pytest.mark.parametrize("encoding", ["ascii", "binary_little_endian", "binary_big_endian"])
@pytest.mark.parametrize("colour_dtype", ["u1", "u2", "f4"])
def test_ply_encodings_and_colour_types(tmp_path, encoding, colour_dtype):
    vertex = vertex_array(30, colour_dtype)
    faces = np.array([([0, 1, 2],), ([2, 3, 4],)], dtype=[("vertex_indices", "i4", (3,))])
    elements = [PlyElement.describe(vertex, "vertex"), PlyElement.describe(faces, "face")]
    path = tmp_path / "scan.ply"
    PlyData(
        elements,
        text=encoding == "ascii",
        byte_order={"ascii": "=", "binary_little_endian": "<", "binary_big_endian": ">"}[encoding],
    ).write(str(path))

    frame = ingest(tmp_path, path, "--labels", "embedded")

    colour = np.stack([vertex[c] for c in ("red", "green", "blue")], 1).astype(np.float64)
    scale = {"u1": 1.0, "u2": 255 / 65535, "f4": 255.0}[colour_dtype]
    rgb = np.floor(colour * scale + 0.5).astype(np.uint8)
    xyz = np.stack([vertex[c] for c in "xyz"], 1)
    expect_columns(frame, xyz, rgb, vertex["intensity"] / 65535.0, vertex["instance"], atol=1e-12)
    assert frame.attrs["fruitpipe.ply_format"] == encoding


def test_ply_sized_type_names_without_colour_or_labels(tmp_path):
    vertex = np.zeros(4, [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
    vertex["x"], vertex["y"], vertex["z"] = [0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11.5]
    vertex["intensity"] = [0.0, 0.25, 0.5, 1.0]
    header = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 4\n"
        "property float32 x\nproperty float32 y\nproperty float32 z\nproperty float32 intensity\nend_header\n"
    )
    path = tmp_path / "sized.ply"
    path.write_bytes(header.encode() + vertex.tobytes())
    frame = ingest(tmp_path, path)
    expect_columns(frame, np.stack([vertex[c] for c in "xyz"], 1), np.full((4, 3), 128), vertex["intensity"])


@pytest.mark.parametrize("binary", [False, True])
def test_ply_header_lines_with_trailing_spaces_are_read(tmp_path, binary):
    """plyfile rejects such headers (PDAL keeps one as a test file); only the header is cleaned."""
    spaces = np.frombuffer(b"  \t?", "<f4")[0]  # binary data that begins with whitespace bytes
    xyz = np.array([[spaces, spaces, spaces], [-1.0, 0.5, 2.0]], "<f4")
    encoding = "binary_little_endian" if binary else "ascii"
    header = (
        f"ply \nformat {encoding} 1.0\nelement vertex 2 \n"
        "property float x\nproperty float y\nproperty float z \nend_header\n"
    )
    body = xyz.tobytes() if binary else b"".join(b" ".join(b"%.9g" % v for v in row) + b" \n" for row in xyz)
    path = tmp_path / "spaces.ply"
    path.write_bytes(header.encode() + body)
    frame = ingest(tmp_path, path)
    expect_columns(frame, xyz.astype(np.float64), np.full((2, 3), 128))


def test_ply_nan_points_are_dropped_and_counted(tmp_path, capsys):
    vertex = vertex_array(10, "u1", extra=False)
    vertex["y"][[2, 5]] = np.nan
    vertex["z"][7] = np.inf
    path = tmp_path / "nan.ply"
    PlyData([PlyElement.describe(vertex, "vertex")]).write(str(path))
    frame = ingest(tmp_path, path, "--labels", "embedded")
    keep = np.ones(10, bool)
    keep[[2, 5, 7]] = False
    rgb = np.stack([vertex[c] for c in ("red", "green", "blue")], 1)
    expect_columns(
        frame,
        np.stack([vertex[c] for c in "xyz"], 1)[keep],
        rgb[keep],
        (vertex["intensity"] / 65535.0)[keep],
        vertex["instance"][keep],
    )
    assert frame.attrs["fruitpipe.dropped_invalid"] == "3"
    assert frame.attrs["fruitpipe.dropped_nonfinite"] == "3"
    assert "dropped 3 of 10 points" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------- LAS


LAS_VERSIONS = {0: "1.2", 1: "1.2", 2: "1.2", 3: "1.2", 4: "1.3", 5: "1.3"}


def write_las(
    path: Path, point_format: int, version: str, colour_top: int, n: int = 50, instance: bool = False
) -> dict:
    header = laspy.LasHeader(point_format=point_format, version=version)
    header.scales = np.array([0.001, 0.01, 0.0001])
    header.offsets = np.array([1000.0, -2000.0, 5.0])
    if instance:
        header.add_extra_dim(laspy.ExtraBytesParams(name="instance", type=np.uint32))
    las = laspy.LasData(header)
    raw = {c: RNG.integers(-100000, 100000, n).astype(np.int32) for c in "XYZ"}
    las.X, las.Y, las.Z = raw["X"], raw["Y"], raw["Z"]
    expected = {"xyz": np.stack([raw[c] * s + o for c, s, o in zip("XYZ", header.scales, header.offsets)], 1)}
    intensity = RNG.integers(0, 65536, n).astype(np.uint16)
    las.intensity = intensity
    expected["intensity"] = intensity / 65535.0
    if "red" in las.point_format.dimension_names:
        colour = RNG.integers(0, colour_top + 1, (n, 3)).astype(np.uint16)
        colour[0] = colour_top
        las.red, las.green, las.blue = colour.T
        scale = 1.0 if colour_top == 255 else 255 / 65535
        expected["rgb"] = np.floor(colour * scale + 0.5).astype(np.uint8)
    else:
        expected["rgb"] = np.full((n, 3), 128)
    if instance:
        labels = RNG.integers(0, 2**32, n, dtype=np.uint64).astype(np.uint32)
        las.instance = labels
        expected["instance"] = labels
    las.write(str(path))
    return expected


@pytest.mark.parametrize("point_format", range(11))
def test_las_every_point_format(tmp_path, point_format):
    version = LAS_VERSIONS.get(point_format, "1.4")
    path = tmp_path / "scan.las"
    expected = write_las(path, point_format, version, colour_top=65535, instance=True)
    frame = ingest(tmp_path, path, "--labels", "embedded")
    expect_columns(
        frame, expected["xyz"], expected["rgb"], expected["intensity"], expected["instance"], atol=1e-9
    )
    assert frame.attrs["fruitpipe.las_point_format"] == str(point_format)
    assert frame.attrs["fruitpipe.las_version"] == version


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_las_8_bit_colour_in_16_bit_fields(tmp_path, suffix):
    path = tmp_path / f"scan{suffix}"
    expected = write_las(path, 3, "1.2", colour_top=255)
    frame = ingest(tmp_path, path)
    expect_columns(frame, expected["xyz"], expected["rgb"], expected["intensity"], atol=1e-9)
    assert frame.attrs["fruitpipe.colour"] == "8-bit in 16-bit fields"
    assert frame.attrs["fruitpipe.format"] == suffix[1:]


def test_laz_14_pf7_16_bit_colour_with_labels(tmp_path):
    path = tmp_path / "scan.laz"
    expected = write_las(path, 7, "1.4", colour_top=65535, n=3000, instance=True)
    frame = ingest(tmp_path, path, "--labels", "embedded")
    expect_columns(
        frame, expected["xyz"], expected["rgb"], expected["intensity"], expected["instance"], atol=1e-9
    )


def test_metadata_names_the_source(tmp_path):
    import hashlib

    path = tmp_path / "scan.las"
    write_las(path, 0, "1.2", colour_top=255, n=5)
    frame = ingest(tmp_path, path)
    meta = frame.attrs
    assert meta["fruitpipe.source"] == str(path)
    assert meta["fruitpipe.source_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert meta["fruitpipe.units"] == "m"
    assert meta["fruitpipe.point_count"] == "5"
    assert meta["fruitpipe.dropped_invalid"] == "0"


@pytest.mark.parametrize("fmt", ["e57", "las", "laz"])
def test_chunked_reads_match_whole_reads(tmp_path, monkeypatch, fmt):
    """Large files are read in chunks (with a progress bar); chunk seams must not show."""
    import pye57

    import fruitpipe.io.e57
    import fruitpipe.io.las

    n = 1000
    if fmt == "e57":
        path = tmp_path / "scan.e57"
        data = {f"cartesian{c}": RNG.uniform(-1, 1, n) for c in "XYZ"}
        data.update({f"color{c}": RNG.integers(0, 256, n).astype(np.uint8) for c in ("Red", "Green", "Blue")})
        data["cartesianInvalidState"] = np.where(np.arange(n) % 97 == 5, 2, 0).astype(np.int8)
        with pye57.E57(str(path), mode="w") as e57:
            e57.write_scan_raw(data)
        keep = data["cartesianInvalidState"] == 0
        xyz = np.stack([data[f"cartesian{c}"] for c in "XYZ"], 1).astype(np.float32)[keep]
        rgb = np.stack([data[f"color{c}"] for c in ("Red", "Green", "Blue")], 1)[keep]
        expected = dict(xyz=xyz, rgb=rgb)
    else:
        path = tmp_path / f"scan.{fmt}"
        expected = write_las(path, 7, "1.4", colour_top=65535, n=n)
        expected.pop("intensity")
    monkeypatch.setattr(fruitpipe.io.e57, "CHUNK", 64)
    monkeypatch.setattr(fruitpipe.io.las, "CHUNK", 64)
    frame = ingest(tmp_path, path)
    np.testing.assert_allclose(frame[["x", "y", "z"]].to_numpy(), expected["xyz"], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(frame[["red", "green", "blue"]].to_numpy(), expected["rgb"])
