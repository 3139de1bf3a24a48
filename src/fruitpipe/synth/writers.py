"""Writing a season as a scanner would: E57 (+ sidecar labels), PLY, LAS or LAZ per session.

Ground truth follows the design: ``instance`` per point (0 background, fruit id > 0, the
same fruit keeps its id in every session), embedded as a PLY property / LAS extra-bytes
dimension, or a sidecar Parquet (one column ``instance``, the E57's point order) for E57.
Next to every scan ``{session}.truth.json`` keeps what a scanner would not know: the true
file -> row transform, the scanner poses and every fruit's size, centre and ripeness.
Every file goes through :func:`atomic_path`.
"""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from fruitpipe.io.atomic import atomic_path
from fruitpipe.log import timed
from fruitpipe.synth.scanner import quaternion_wxyz, to_frame
from fruitpipe.synth.season import Season, Session

SHEET_COLUMNS = ["session", "date", "scan", "labels", "role", "transform"]


def scan_path(out_dir: Path, session: Session) -> Path:
    return out_dir / f"{session.name}.{session.format}"


def labels_path(out_dir: Path, session: Session) -> Path | None:
    return out_dir / f"{session.name}.labels.parquet" if session.format == "e57" else None


def truth_path(out_dir: Path, session: Session) -> Path:
    return out_dir / f"{session.name}.truth.json"


def write_e57(path: Path, session: Session, local_frames: bool = True) -> None:
    """One E57 scan per scanner position, in its own frame with its pose (or all in the file frame)."""
    import pye57

    with atomic_path(path) as tmp, pye57.E57(str(tmp), mode="w") as e57:
        for k, scan in enumerate(session.scans):
            if local_frames:
                xyz, pose = scan.local, scan.pose
            else:
                xyz, pose = to_frame(scan.pose, scan.local), np.eye(4)
            data = {
                "cartesianX": np.ascontiguousarray(xyz[:, 0]),
                "cartesianY": np.ascontiguousarray(xyz[:, 1]),
                "cartesianZ": np.ascontiguousarray(xyz[:, 2]),
                "intensity": scan.intensity.astype(np.float32),
                "colorRed": np.ascontiguousarray(scan.rgb[:, 0]),
                "colorGreen": np.ascontiguousarray(scan.rgb[:, 1]),
                "colorBlue": np.ascontiguousarray(scan.rgb[:, 2]),
                "rowIndex": scan.row,
                "columnIndex": scan.column,
            }
            in_file = to_frame(pose, xyz)
            # the header states the intensity limits as [0, 1] (not the data's range), so a
            # reader scaling by the limits gets the same intensity as from the other formats
            header = SimpleNamespace(
                name=f"{session.name} position {k + 1}",
                rotation=quaternion_wxyz(pose[:3, :3]),
                translation=pose[:3, 3].copy(),
                intensityMinimum=0.0,
                intensityMaximum=1.0,
                xMinimum=in_file[:, 0].min(),
                yMinimum=in_file[:, 1].min(),
                zMinimum=in_file[:, 2].min(),
                xMaximum=in_file[:, 0].max(),
                yMaximum=in_file[:, 1].max(),
                zMaximum=in_file[:, 2].max(),
            )
            e57.write_scan_raw(data, scan_header=header)


def write_labels(path: Path, instance: np.ndarray) -> None:
    table = pa.table({"instance": pa.array(instance.astype(np.uint32))})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def write_ply(path: Path, session: Session) -> None:
    """Binary little-endian PLY with colour, intensity and the embedded ``instance`` label."""
    from plyfile import PlyData, PlyElement

    points = session.points()
    vertex = np.empty(
        len(points),
        dtype=[
            ("x", "f8"),
            ("y", "f8"),
            ("z", "f8"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
            ("intensity", "f4"),
            ("instance", "u4"),
        ],
    )
    for i, axis in enumerate("xyz"):
        vertex[axis] = points.xyz[:, i]
    for i, channel in enumerate(("red", "green", "blue")):
        vertex[channel] = points.rgb[:, i]
    vertex["intensity"] = points.intensity
    vertex["instance"] = points.instance
    ply = PlyData(
        [PlyElement.describe(vertex, "vertex")],
        byte_order="<",
        comments=[f"fruitpipe synthetic strawberry row, session {session.name}"],
    )
    with atomic_path(path) as tmp:
        ply.write(str(tmp))


def write_las(path: Path, session: Session, compress: bool) -> None:
    """LAS 1.4 point format 7 (16-bit colour), 0.1 mm scale, extra-bytes ``instance``."""
    import laspy

    points = session.points()
    las = laspy.create(point_format=7, file_version="1.4")
    las.add_extra_dim(
        laspy.ExtraBytesParams(name="instance", type=np.uint32, description="fruit id, 0 = background")
    )
    las.header.scales = np.array([1e-4, 1e-4, 1e-4])
    las.header.offsets = np.floor(points.xyz.min(axis=0))
    las.header.creation_date = dt.date.fromisoformat(session.date)
    las.x, las.y, las.z = points.xyz[:, 0], points.xyz[:, 1], points.xyz[:, 2]
    las.red, las.green, las.blue = (points.rgb[:, i].astype(np.uint16) * 257 for i in range(3))
    las.intensity = np.round(points.intensity.astype(np.float64) * 65535).astype(np.uint16)
    las.point_source_id = np.concatenate(
        [np.full(len(s.local), k + 1, np.uint16) for k, s in enumerate(session.scans)]
    )
    las.gps_time = np.arange(len(points), dtype=np.float64) * 1e-6
    las.instance = points.instance
    with atomic_path(path) as tmp, open(tmp, "wb") as out:
        las.write(out, do_compress=compress)  # a path would pick compression from the temp name


def truth_record(session: Session) -> dict:
    """What a scanner would not know, for tests and for checking registration and growth."""
    return {
        "session": session.name,
        "matrix": session.to_row.tolist(),
        "matrix_maps": "session file frame -> row frame",
        "scanner_poses": [(session.to_row @ s.pose).tolist() for s in session.scans],
        "light": {
            "direction": session.light.direction.tolist(),
            "ambient": session.light.ambient,
            "gain": session.light.gain,
            "tint": session.light.tint.tolist(),
        },
        "new_fruit": session.new_ids,
        "harvested_fruit": session.harvested_ids,
        "fruits": [
            {
                "id": f.id,
                "centre": f.centre.tolist(),
                "calyx": f.calyx.tolist(),
                "axis": (f.rotation @ np.array([0.0, 0.0, -1.0])).tolist(),
                "radius": f.shape.radius,
                "equatorial_radius": f.shape.max_radius,
                "ripeness": f.ripeness,
            }
            for f in session.fruits
        ],
    }


def write_session(out_dir: Path, session: Session, e57_local_frames: bool = True) -> None:
    path = scan_path(out_dir, session)
    with timed(f"writing {path}"):
        if session.format == "e57":
            write_e57(path, session, e57_local_frames)
            write_labels(labels_path(out_dir, session), session.points().instance)
        elif session.format == "ply":
            write_ply(path, session)
        else:
            write_las(path, session, compress=session.format == "laz")
        with atomic_path(truth_path(out_dir, session)) as tmp:
            tmp.write_text(json.dumps(truth_record(session), indent=1))


def sheet_rows(season: Season, out_dir: Path) -> list[dict[str, str]]:
    rows = []
    for session in season.sessions:
        labels = labels_path(out_dir, session)
        rows.append(
            {
                "session": session.name,
                "date": session.date,
                "scan": str(scan_path(out_dir, session)),
                "labels": str(labels) if labels else "embedded",
                "role": session.role,
                "transform": "",
            }
        )
    return rows


def write_season(season: Season, out_dir: str | Path, sheet: str | Path | None = None) -> list[Path]:
    """Write every session's scan (+ labels, + truth) into ``out_dir``; optionally a sessions sheet.

    Paths in the sheet are ``out_dir`` joined with the file name, so a relative ``out_dir``
    gives paths relative to the working directory, as the sheet's convention is.
    """
    out_dir = Path(out_dir)
    written = []
    for session in season.sessions:
        write_session(out_dir, session, season.params.e57_local_frames)
        written.append(scan_path(out_dir, session))
    if sheet is not None:
        lines = ["\t".join(SHEET_COLUMNS)]
        lines += ["\t".join(row[c] for c in SHEET_COLUMNS) for row in sheet_rows(season, out_dir)]
        with atomic_path(sheet) as tmp:
            tmp.write_text("\n".join(lines) + "\n")
    return written
