"""E57 reader on pye57's libE57 bindings, with our own buffers.

pye57's ``read_scan`` reads colours into 8-bit buffers (16-bit colour fails) and rejects
extension fields (``las:``, ``nor:``), so the compressed vectors are read here directly:
each field into a buffer of a type that holds it, in chunks (progress on long reads).

Rules (docs/formats.md, "Ingest"):
- every scan in ``/data3D``, in file order, transformed to the file frame by its pose
  (unit quaternion w,x,y,z + translation; a missing rotation or translation is identity);
- Cartesian coordinates when present, else spherical (range, azimuth, elevation) converted;
- points whose ``cartesianInvalidState``/``sphericalInvalidState`` is non-zero are invalid;
- colour scaled to uint8 by the scan's ``colorLimits`` (else the field's own bounds), at any
  bit depth; ``isColorInvalid`` points and scans without colour get grey 128;
- intensity scaled to [0, 1] by the scan's ``intensityLimits`` (else the field's bounds,
  else the data range); ``isIntensityInvalid`` points get 0; the intensity column exists
  only when every scan has intensity.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fruitpipe.errors import input_error
from fruitpipe.io.raw_scan import GREY, RawScan, columns, grey, scale_to_uint8, scale_to_unit
from fruitpipe.log import log, progress

CHUNK = 1 << 23  # points per read call: smaller scans are read in one go, larger ones with progress
CARTESIAN = ("cartesianX", "cartesianY", "cartesianZ")
SPHERICAL = ("sphericalRange", "sphericalAzimuth", "sphericalElevation")
COLOURS = ("colorRed", "colorGreen", "colorBlue")


def read_e57(path: Path, embedded_labels: bool = False) -> RawScan:
    """Read every scan of an E57 file into one raw scan (scans concatenated in file order)."""
    from pye57 import libe57

    if embedded_labels:
        raise input_error(
            path, "E57 has no per-point instance field; give a sidecar labels file instead of 'embedded'"
        )
    try:
        image = libe57.ImageFile(str(path), "r")
    except libe57.E57Exception as exc:
        raise input_error(path, f"not a readable E57 file ({_first_line(exc)})") from exc
    try:
        root = image.root()
        if not root.isDefined("data3D"):
            raise input_error(path, "the file holds no points (no /data3D)")
        data3d = root["data3D"]
        scans = [_read_one(image, data3d[i], i, path) for i in range(data3d.childCount())]
    except libe57.E57Exception as exc:
        raise input_error(path, f"corrupt or truncated E57 file ({_first_line(exc)})") from exc
    finally:
        image.close()
    return _combine(scans, path)


def _first_line(exc: Exception) -> str:
    """libE57 messages carry pages of debug context after the first line."""
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


@dataclass
class _Scan:
    xyz: np.ndarray
    rgb: np.ndarray | None
    intensity: np.ndarray | None
    valid: np.ndarray | None
    name: str


def _combine(scans: list[_Scan], path: Path) -> RawScan:
    """Concatenate scans; the multi-scan field rule lives here."""
    if not scans:
        return RawScan(np.empty((0, 3)), grey(0), None, None, None, "e57")
    no_colour = [s.name for s in scans if s.rgb is None]
    if no_colour and len(no_colour) < len(scans):
        log.warning("%s: scans without colour get grey %d: %s", path, GREY, ", ".join(no_colour))
    no_intensity = [s.name for s in scans if s.intensity is None]
    keep_intensity = not no_intensity
    if no_intensity and len(no_intensity) < len(scans):
        log.warning(
            "%s: intensity dropped for the whole file because some scans lack it: %s",
            path,
            ", ".join(no_intensity),
        )
    rgbs = [grey(len(s.xyz)) if s.rgb is None else s.rgb for s in scans]
    valids = [np.ones(len(s.xyz), bool) if s.valid is None else s.valid for s in scans]
    any_flags = any(s.valid is not None for s in scans)
    join = (lambda arrays: arrays[0]) if len(scans) == 1 else np.concatenate  # noqa: E731
    return RawScan(
        xyz=join([s.xyz for s in scans]),
        rgb=join(rgbs),
        intensity=join([s.intensity for s in scans]) if keep_intensity else None,
        instance=None,
        valid=join(valids) if any_flags else None,
        format="e57",
        notes={"e57_scans": str(len(scans))},
    )


def _node_value(node) -> float:
    from pye57 import libe57

    node = _typed(node)
    if isinstance(node, libe57.ScaledIntegerNode):
        return float(node.scaledValue())
    return float(node.value())


def _typed(node):
    """Down-cast a generic libE57 node to its concrete class."""
    from pye57 import libe57

    cast = {
        libe57.NodeType.E57_FLOAT: libe57.FloatNode,
        libe57.NodeType.E57_INTEGER: libe57.IntegerNode,
        libe57.NodeType.E57_SCALED_INTEGER: libe57.ScaledIntegerNode,
        libe57.NodeType.E57_STRUCTURE: libe57.StructureNode,
        libe57.NodeType.E57_VECTOR: libe57.VectorNode,
        libe57.NodeType.E57_COMPRESSED_VECTOR: libe57.CompressedVectorNode,
        libe57.NodeType.E57_STRING: libe57.StringNode,
        libe57.NodeType.E57_BLOB: libe57.BlobNode,
    }
    return cast[node.type()](node) if hasattr(node, "type") else node


def _field_bounds(node) -> tuple[float, float] | None:
    """The value range a prototype field declares (None for floats left at the type extremes)."""
    from pye57 import libe57

    node = _typed(node)
    if isinstance(node, libe57.ScaledIntegerNode):
        return float(node.scaledMinimum()), float(node.scaledMaximum())
    if isinstance(node, libe57.IntegerNode):
        return float(node.minimum()), float(node.maximum())
    low, high = float(node.minimum()), float(node.maximum())
    if high >= libe57.E57_FLOAT_MAX or low <= -libe57.E57_FLOAT_MAX:
        return None
    return low, high


def _limits(scan, group: str, lo_name: str, hi_name: str) -> tuple[float, float] | None:
    if not scan.isDefined(group):
        return None
    limits = scan[group]
    if not (limits.isDefined(lo_name) and limits.isDefined(hi_name)):
        return None
    return _node_value(limits[lo_name]), _node_value(limits[hi_name])


def _buffer_dtype(node, name: str) -> np.dtype:
    """The smallest NumPy type that holds a field exactly (colours stay integers).

    Non-integer intensity is read as float32, the type it is stored in the point table.
    """
    from pye57 import libe57

    node = _typed(node)
    if name == "intensity" and not isinstance(node, libe57.IntegerNode):
        return np.dtype(np.float32)
    if isinstance(node, libe57.IntegerNode):
        low, high = node.minimum(), node.maximum()
        if low >= 0 and high <= 255:
            return np.dtype(np.uint8)
        if low >= 0 and high <= 65535:
            return np.dtype(np.uint16)
        if low >= -128 and high <= 127:
            return np.dtype(np.int8)
    return np.dtype(np.float64)


def _pose(scan) -> tuple[np.ndarray, np.ndarray]:
    """Rotation matrix and translation of a scan (identity for whatever is missing)."""
    rotation = np.eye(3)
    translation = np.zeros(3)
    if not scan.isDefined("pose"):
        return rotation, translation
    pose = scan["pose"]
    if pose.isDefined("rotation"):
        q = pose["rotation"]
        w, x, y, z = (_node_value(q[k]) for k in ("w", "x", "y", "z"))
        norm = np.sqrt(w * w + x * x + y * y + z * z)
        if norm > 0:
            w, x, y, z = w / norm, x / norm, y / norm, z / norm
            rotation = np.array(
                [
                    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                ]
            )
    if pose.isDefined("translation"):
        t = pose["translation"]
        translation = np.array([_node_value(t[k]) for k in ("x", "y", "z")])
    return rotation, translation


def _read_one(image, scan_node, index: int, path: Path) -> _Scan:
    from pye57 import libe57

    scan = _typed(scan_node)
    name = _node_value_str(scan, "name") or f"scan {index}"
    if not scan.isDefined("points"):
        raise input_error(path, f"scan {name!r} has no points node")
    points = _typed(scan["points"])
    proto = libe57.StructureNode(points.prototype())
    have = {proto.get(i).elementName() for i in range(proto.childCount())}
    n = points.childCount()
    if all(f in have for f in CARTESIAN):
        coords, state_field = CARTESIAN, "cartesianInvalidState"
    elif all(f in have for f in SPHERICAL):
        coords, state_field = SPHERICAL, "sphericalInvalidState"
    else:
        raise input_error(path, f"scan {name!r} has neither Cartesian nor spherical coordinates")

    xyz = columns(n, np.float64)
    fields: dict[str, np.ndarray] = {}
    targets: list[tuple[str, np.ndarray]] = [(c, xyz[:, i]) for i, c in enumerate(coords)]
    wanted = [state_field, "intensity", "isIntensityInvalid", "isColorInvalid"]
    if all(c in have for c in COLOURS):
        wanted += list(COLOURS)
    for f in wanted:
        if f in have:
            fields[f] = np.empty(n, _buffer_dtype(proto[f], f))
            targets.append((f, fields[f]))
    if n:
        _read_fields(image, points, targets, n, f"{path.name} {name}", path)

    if coords is SPHERICAL:
        xyz = _spherical_to_cartesian(xyz)
    xyz = _to_file_frame(xyz, *_pose(scan))

    valid = None
    if state_field in fields:
        valid = fields[state_field] == 0
    rgb = None
    if all(c in fields for c in COLOURS):
        rgb = columns(n, np.uint8)
        for i, c in enumerate(COLOURS):
            channel = c[len("color") :]
            bounds = (
                _limits(scan, "colorLimits", f"color{channel}Minimum", f"color{channel}Maximum")
                or _field_bounds(proto[c])
                or (0.0, 1.0)
            )
            rgb[:, i] = scale_to_uint8(fields[c], *bounds)
        if "isColorInvalid" in fields:
            rgb[fields["isColorInvalid"] != 0] = GREY
    intensity = None
    if "intensity" in fields:
        raw = fields["intensity"]
        bounds = _limits(scan, "intensityLimits", "intensityMinimum", "intensityMaximum") or _field_bounds(
            proto["intensity"]
        )
        if bounds is None or bounds[1] <= bounds[0]:
            ok = raw[np.isfinite(raw)]
            bounds = (float(ok.min()), float(ok.max())) if ok.size else (0.0, 0.0)
        intensity = scale_to_unit(raw, *bounds)
        if "isIntensityInvalid" in fields:
            intensity[fields["isIntensityInvalid"] != 0] = 0.0
    return _Scan(xyz=xyz, rgb=rgb, intensity=intensity, valid=valid, name=name)


def _read_fields(image, points, targets: list[tuple[str, np.ndarray]], n: int, desc: str, path: Path) -> None:
    """Fill each target array (one per field, n long) from the compressed vector.

    Small scans are read straight into the targets. Larger ones go through fixed staging
    buffers of CHUNK points, copied out after each read, which gives a progress bar; the
    bindings' ``read(new_buffers)`` overload does not fill the new buffers, so the same
    buffers are reused for every read.
    """
    from pye57 import libe57

    direct = n <= CHUNK
    capacity = n if direct else CHUNK
    staging = [arr if direct else np.empty(capacity, arr.dtype) for _, arr in targets]
    buffers = libe57.VectorSourceDestBuffer()
    for (field_name, _), buf in zip(targets, staging):
        buffers.append(libe57.SourceDestBuffer(image, field_name, buf, capacity, True, True, buf.strides[0]))
    reader = points.reader(buffers)
    done = 0
    try:
        for _ in progress(range(-(-n // capacity)), desc=desc, total=-(-n // capacity)):
            got = reader.read()
            if got == 0 or done + got > n:
                break
            if not direct:
                for (_, arr), buf in zip(targets, staging):
                    arr[done : done + got] = buf[:got]
            done += got
    finally:
        reader.close()
    if done != n:
        raise input_error(path, f"{desc}: read {done} of {n} points (truncated file?)")


def _node_value_str(scan, key: str) -> str:
    from pye57 import libe57

    if not scan.isDefined(key):
        return ""
    node = scan[key]
    return node.value() if isinstance(node, libe57.StringNode) else ""


def _spherical_to_cartesian(rae: np.ndarray) -> np.ndarray:
    """E57 spherical (range, azimuth, elevation; radians) to x, y, z."""
    r, azimuth, elevation = rae[:, 0], rae[:, 1], rae[:, 2]
    xyz = columns(len(rae), np.float64)
    r_cos = r * np.cos(elevation)
    np.multiply(r_cos, np.cos(azimuth), out=xyz[:, 0])
    np.multiply(r_cos, np.sin(azimuth), out=xyz[:, 1])
    np.multiply(r, np.sin(elevation), out=xyz[:, 2])
    return xyz


def _to_file_frame(xyz: np.ndarray, rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """p' = R p + t, column by column (keeps the column layout; skips identity parts)."""
    if not np.array_equal(rotation, np.eye(3)):
        local = xyz
        xyz = columns(len(local), np.float64)
        for j in range(3):
            np.multiply(local[:, 0], rotation[j, 0], out=xyz[:, j])
            xyz[:, j] += rotation[j, 1] * local[:, 1]
            xyz[:, j] += rotation[j, 2] * local[:, 2]
    for j in range(3):
        if translation[j]:
            xyz[:, j] += translation[j]
    return xyz
