"""Ingest throughput per format against the floor of the format libraries themselves.

For each format a synthetic scan of N points (default 5 M: x, y, z, colour, intensity and
per-point labels) is written with the format's own library. Then, best of R runs each, the two alternating:

- ours:  ``fruitpipe ingest SCAN --labels ... --out OUT`` (in-process ``fruitpipe.cli.main``:
         read, validate, scale colour and intensity, drop invalid points, hash the source,
         write the point table atomically);
- floor: the same library doing only the read (pye57 ``read_scan_raw``, plyfile
         ``PlyData.read``, laspy ``read``) plus a bare ``pyarrow.parquet.write_table`` of the
         same columns in the same types, with no checks or scaling.

Prints points/s (wall clock) for both and the ratio ours/floor (goal >= 0.8), and the CPU
seconds of each (all threads), whose ratio is the fairer one on a machine other jobs share.
Usage: ``nice -n 10 python benchmarks/ingest.py [--points N] [--repeats R] [--formats e57,ply,las,laz]``
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from fruitpipe.cli import main as fruitpipe

FORMATS = ("e57", "ply", "las", "laz")


def synthetic_columns(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """A row-shaped cloud in scan order (sorted along the row), mm-quantised like a scanner."""
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(0.0, 2.0, n))
    y = rng.normal(0.0, 0.15, n)
    z = 0.8 + rng.gamma(2.0, 0.1, n)
    return {
        "x": np.round(x, 3),
        "y": np.round(y, 3),
        "z": np.round(z, 3),
        "red": rng.integers(0, 256, n).astype(np.uint8),
        "green": rng.integers(0, 256, n).astype(np.uint8),
        "blue": rng.integers(0, 256, n).astype(np.uint8),
        "intensity": rng.uniform(0.0, 1.0, n).astype(np.float32),
        "instance": rng.integers(0, 300, n).astype(np.uint32),
    }


def write_scan(fmt: str, folder: Path, cols: dict[str, np.ndarray]) -> tuple[Path, str]:
    """Write the scan with the format's library; returns (path, --labels value)."""
    path = folder / f"scan.{fmt}"
    if fmt == "e57":
        import pye57

        data = {
            "cartesianX": cols["x"],
            "cartesianY": cols["y"],
            "cartesianZ": cols["z"],
            "intensity": cols["intensity"],
            "colorRed": cols["red"],
            "colorGreen": cols["green"],
            "colorBlue": cols["blue"],
        }
        with pye57.E57(str(path), mode="w") as e57:
            e57.write_scan_raw(data)
        labels = folder / "labels.parquet"
        pq.write_table(pa.table({"instance": cols["instance"]}), labels)
        return path, str(labels)
    if fmt == "ply":
        from plyfile import PlyData, PlyElement

        vertex = np.empty(
            len(cols["x"]),
            [
                ("x", "f4"),
                ("y", "f4"),
                ("z", "f4"),
                ("red", "u1"),
                ("green", "u1"),
                ("blue", "u1"),
                ("intensity", "f4"),
                ("instance", "u4"),
            ],
        )
        for name in vertex.dtype.names:
            vertex[name] = cols[name]
        PlyData([PlyElement.describe(vertex, "vertex")]).write(str(path))
        return path, "embedded"
    import laspy

    header = laspy.LasHeader(point_format=7, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.zeros(3)
    header.add_extra_dim(laspy.ExtraBytesParams(name="instance", type=np.uint32))
    las = laspy.LasData(header)
    las.x, las.y, las.z = cols["x"], cols["y"], cols["z"]
    las.red, las.green, las.blue = (cols[c].astype(np.uint16) * 257 for c in ("red", "green", "blue"))
    las.intensity = (cols["intensity"] * 65535).astype(np.uint16)
    las.instance = cols["instance"]
    las.write(str(path))
    return path, "embedded"


def floor(fmt: str, path: Path, labels: str, out: Path) -> None:
    """The library's read and a bare Parquet write of the same columns and types."""
    if fmt == "e57":
        import pye57

        with pye57.E57(str(path)) as e57:
            raw = e57.read_scan_raw(0)
        columns = {
            "x": raw["cartesianX"],
            "y": raw["cartesianY"],
            "z": raw["cartesianZ"],
            "red": raw["colorRed"],
            "green": raw["colorGreen"],
            "blue": raw["colorBlue"],
            "intensity": raw["intensity"],
            "instance": pq.read_table(labels, columns=["instance"]).column("instance"),
        }
    elif fmt == "ply":
        from plyfile import PlyData

        v = PlyData.read(str(path))["vertex"].data
        columns = {
            "x": v["x"].astype(np.float64),
            "y": v["y"].astype(np.float64),
            "z": v["z"].astype(np.float64),
            "red": v["red"],
            "green": v["green"],
            "blue": v["blue"],
            "intensity": v["intensity"],
            "instance": v["instance"],
        }
    else:
        import laspy

        las = laspy.read(str(path))
        columns = {
            "x": np.asarray(las.x),
            "y": np.asarray(las.y),
            "z": np.asarray(las.z),
            "red": (las.red >> 8).astype(np.uint8),
            "green": (las.green >> 8).astype(np.uint8),
            "blue": (las.blue >> 8).astype(np.uint8),
            "intensity": las.intensity.astype(np.float32),
            "instance": np.asarray(las.instance),
        }
    pq.write_table(
        pa.table(
            {
                k: pa.array(np.ascontiguousarray(v)) if isinstance(v, np.ndarray) else v
                for k, v in columns.items()
            }
        ),
        out,
    )


def ours(path: Path, labels: str, out: Path) -> None:
    if fruitpipe(["ingest", str(path), "--labels", labels, "--out", str(out)]) != 0:
        raise SystemExit(f"fruitpipe ingest failed on {path}")


def best_of_interleaved(repeats: int, *jobs) -> list[tuple[float, float]]:
    """Best (wall, CPU) seconds of each job, alternating them so that load changes hit both
    alike. CPU time (all threads) shows the work done even when other jobs share the cores."""
    best = [(float("inf"), float("inf"))] * len(jobs)
    for _ in range(repeats):
        for i, job in enumerate(jobs):
            wall, cpu = time.perf_counter(), time.process_time()
            job()
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            best[i] = (min(best[i][0], wall), min(best[i][1], cpu))
    return best


def run(points: int, repeats: int, formats: list[str]) -> None:
    cols = synthetic_columns(points)
    print(f"ingest benchmark: {points:,} points, best of {repeats}")
    print(
        f"{'format':<7}{'ours pts/s':>14}{'floor pts/s':>14}{'ratio':>8}"
        f"{'ours CPU s':>12}{'floor CPU s':>13}{'CPU ratio':>11}"
    )
    with tempfile.TemporaryDirectory(prefix="fruitpipe-bench-") as tmp:
        folder = Path(tmp)
        for fmt in formats:
            path, labels = write_scan(fmt, folder, cols)
            out = folder / "out.parquet"
            ours(path, labels, out)  # warm-up: imports and page cache, for both sides
            (t_ours, c_ours), (t_floor, c_floor) = best_of_interleaved(
                repeats, lambda: ours(path, labels, out), lambda: floor(fmt, path, labels, out)
            )
            print(
                f"{fmt:<7}{points / t_ours:>14,.0f}{points / t_floor:>14,.0f}{t_floor / t_ours:>8.2f}"
                f"{c_ours:>12.2f}{c_floor:>13.2f}{c_floor / c_ours:>11.2f}",
                flush=True,
            )
            path.unlink()


def cli() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=5_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--formats", default=",".join(FORMATS))
    args = parser.parse_args()
    logging.disable(logging.INFO)  # the step's own log lines would interleave with the table
    run(args.points, args.repeats, [f for f in args.formats.split(",") if f])


if __name__ == "__main__":
    cli()
