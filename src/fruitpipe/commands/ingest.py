"""``fruitpipe ingest``: one scan file (+ labels) -> the session's Parquet point table."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "ingest"
HELP = "read an E57/PLY/LAS/LAZ scan (and its labels) into a Parquet point table"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scan", metavar="SCAN", help="scan file: .e57, .ply, .las or .laz")
    parser.add_argument(
        "--labels",
        default=None,
        metavar="embedded|PATH",
        help="'embedded' (the file's per-point 'instance' field) or a sidecar .parquet "
        "with one 'instance' column, one row per point in file order; "
        "omitted or empty: no labels",
    )
    parser.add_argument(
        "--units",
        default="m",
        choices=["m", "cm", "mm"],
        help="unit of the scan's coordinates, converted to metres (default m; E57 files are always m)",
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="OUT.parquet",
        help="point table to write; its name (without .parquet) names the session in warnings",
    )


def run(args: argparse.Namespace) -> int:
    from concurrent.futures import ThreadPoolExecutor

    from fruitpipe.io.points import write_points
    from fruitpipe.io.read import read_scan
    from fruitpipe.io.units import unit_mismatch
    from fruitpipe.log import log, timed

    labels = args.labels or None
    with timed(f"read {args.scan}"):
        table = read_scan(args.scan, labels, args.units)
    meta = table.metadata
    columns = ["x", "y", "z", "red", "green", "blue"]
    columns += [
        name
        for name, arr in (("intensity", table.intensity), ("instance", table.instance))
        if arr is not None
    ]
    log.info(
        "%s: %s, %s points kept, %s dropped as invalid; columns %s",
        args.scan,
        meta["format"],
        meta["point_count"],
        meta["dropped_invalid"],
        ", ".join(columns),
    )
    # E57 is metres by its standard, so no other unit could be given for it. The check (a
    # neighbour search on a sample) runs beside the single-threaded Parquet write; should it
    # fail, the table just written goes too, so that no output is left.
    with ThreadPoolExecutor(max_workers=1) as pool:
        mismatch = pool.submit(
            lambda: None if meta["format"] == "e57" else unit_mismatch(table.xyz, args.units)
        )
        with timed(f"write {args.out}"):
            write_points(args.out, table)
        try:
            warning = mismatch.result()
        except BaseException:
            Path(args.out).unlink(missing_ok=True)
            raise
    if warning:
        log.warning("session %s (%s): %s", Path(args.out).stem, args.scan, warning)
    return 0
