"""``fruitpipe report table``: a metrics CSV as an HTML table."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "table"
HELP = "a metrics CSV as an HTML table"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--table", type=Path, required=True, help="CSV to show")
    parser.add_argument("--title", required=True)
    parser.add_argument("--note", default="", help="a sentence shown above the table")
    parser.add_argument("--decimals", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True, help="HTML to write")


def run(args: argparse.Namespace) -> int:
    from fruitpipe.log import timed
    from fruitpipe.plots.inputs import read_table
    from fruitpipe.plots.tables import write_table_html

    with timed(f"report {NAME} -> {args.out}"):
        frame = read_table(args.table, [], text=("session", "level", "method", "instances", "protocol"))
        write_table_html(frame, args.out, args.title, args.note, args.decimals)
    return 0
