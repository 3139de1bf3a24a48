"""Reading the project's CSV tables (metrics, growth) back, with one-line errors."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from fruitpipe.errors import input_error


def read_csv_table(
    path: str | Path, required: list[str], what: str = "table", text: tuple[str, ...] = ()
) -> pd.DataFrame:
    """A CSV with at least the ``required`` columns; ``text`` columns stay strings (a level
    ``0.10`` must not become ``0.1``). An empty file is an empty table."""
    path = Path(path)
    if not path.exists():
        raise input_error(path, "no such file")
    try:
        frame = pd.read_csv(path, dtype={c: str for c in text})
    except pd.errors.EmptyDataError:
        return pd.DataFrame(columns=required)
    except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise input_error(path, f"not a readable CSV ({exc})") from exc
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise input_error(path, f"missing columns {', '.join(missing)} (not a {what})")
    return frame
