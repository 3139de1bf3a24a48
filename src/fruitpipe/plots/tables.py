"""Metrics tables as small self-contained HTML pages (the report shows HTML, not CSV)."""

from __future__ import annotations

import html
from pathlib import Path

import pandas as pd

from fruitpipe.io.atomic import atomic_path

STYLE = """
body { font-family: sans-serif; font-size: 13px; margin: 1em; color: #222; }
table { border-collapse: collapse; }
th, td { padding: 3px 8px; border-bottom: 1px solid #ddd; text-align: right; }
th { background: #f2f2f2; position: sticky; top: 0; }
td.text, th.text { text-align: left; }
tr:hover td { background: #fafae0; }
p.note { color: #555; max-width: 60em; }
"""


def format_cell(value: object, decimals: int) -> str:
    """Numbers with ``decimals`` digits (0 for a column of whole numbers), empty for missing."""
    if value is None or (isinstance(value, float) and pd.isna(value)):
        return ""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{value:.{decimals}f}"
    return str(value)


def column_decimals(column: pd.Series, decimals: int) -> int:
    """Counts stay whole (0 digits); any other numeric column gets ``decimals`` digits."""
    values = column.dropna()
    if not pd.api.types.is_numeric_dtype(column) or (values == values.round()).all():
        return 0
    return decimals


def table_html(frame: pd.DataFrame, title: str, note: str = "", decimals: int = 2) -> str:
    """One HTML page holding ``frame`` (all rows, columns in file order)."""
    text = {c for c in frame.columns if not pd.api.types.is_numeric_dtype(frame[c])}
    digits = [column_decimals(frame[c], decimals) for c in frame.columns]
    head = "".join(
        f'<th class="{"text" if c in text else "num"}">{html.escape(str(c))}</th>' for c in frame.columns
    )
    body = "\n".join(
        "<tr>"
        + "".join(
            f'<td class="{"text" if c in text else "num"}">{html.escape(format_cell(v, d))}</td>'
            for c, v, d in zip(frame.columns, row, digits)
        )
        + "</tr>"
        for row in frame.itertuples(index=False, name=None)
    )
    empty = "" if len(frame) else '<p class="note">The table has no rows.</p>'
    return (
        f'<!doctype html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{STYLE}</style></head><body>\n<h2>{html.escape(title)}</h2>\n"
        + (f'<p class="note">{html.escape(note)}</p>\n' if note else "")
        + f"<table><thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table>{empty}\n</body></html>\n"
    )


def write_table_html(
    frame: pd.DataFrame, out: str | Path, title: str, note: str = "", decimals: int = 2
) -> None:
    with atomic_path(out) as tmp:
        tmp.write_text(table_html(frame, title, note, decimals), encoding="utf-8")
