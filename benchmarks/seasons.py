"""Generated seasons for the benchmarks: ``fruitpipe synth`` into a folder, read back as a sheet."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd

BIN_DIR = Path(sys.executable).parent


def synth_sheet(folder: Path, *synth_args: str) -> pd.DataFrame:
    """Write a season with ``fruitpipe synth SYNTH_ARGS`` into ``folder``; its sheet, with absolute
    paths so that a workflow can run it from any directory."""
    folder.mkdir(parents=True, exist_ok=True)
    sheet_path = folder / "sessions.tsv"
    command = [
        str(BIN_DIR / "fruitpipe"),
        "synth",
        *synth_args,
        "--out-dir",
        str(folder),
        "--sheet",
        str(sheet_path),
    ]
    subprocess.run(command, check=True)
    sheet = pd.read_csv(sheet_path, sep="\t", dtype=str, keep_default_na=False)
    sheet["scan"] = [str(Path(p).resolve()) for p in sheet.scan]
    sheet["labels"] = [p if p in ("", "embedded") else str(Path(p).resolve()) for p in sheet.labels]
    return sheet
