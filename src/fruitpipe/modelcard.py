"""Model cards: what a shipped model learned from, with which settings and code, and its scores.

A card is the one place a user learns whether a shipped model fits their row, so it names the
exact family members (seeds and roles) it was trained and selected on, the resolved settings,
the code (a digest of every source file the training ran, plus the git commit when known) and
the scores on seasons it did not learn from.
"""

from __future__ import annotations

import hashlib
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from fruitpipe import __version__


def file_digest(path: str | Path) -> str:
    """sha256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def code_digest(files: Sequence[str | Path]) -> str:
    """sha256 over the sorted source files (name and content), independent of where they lie."""
    h = hashlib.sha256()
    for path in sorted(Path(f) for f in files):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def git_commit(folder: str | Path) -> str:
    """The checkout's commit (with ``-dirty`` for local changes), or ``unknown`` outside git."""
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"],
            cwd=folder,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def model_card(
    title: str,
    file: Path,
    purpose: str,
    training: Mapping[str, Any],
    settings: Mapping[str, Any],
    code: Mapping[str, str],
    scores: Sequence[tuple[str, str]],
) -> str:
    """The markdown card of one model file."""
    lines = [
        f"# {file.name}: {title}",
        "",
        purpose,
        "",
        "Reproduce with `snakemake --cores 2 pretrain` (docs/models.md): the code of the commit "
        "below, the same seeds, settings and thread count give the same weights.",
        "",
        "| | |",
        "|---|---|",
        f"| file | `{file.name}`, {file.stat().st_size:,} bytes |",
        f"| sha256 | `{file_digest(file)}` |",
        f"| fruitpipe | {__version__} |",
        f"| code | commit `{code['commit']}`, source digest `{code['digest'][:16]}` |",
        "",
        "## Training data",
        "",
        *[f"- {key}: {value}" for key, value in training.items()],
        "",
        "## Scores (each row says on what)",
        "",
        "| what | score |",
        "|---|---|",
        *[f"| {what} | {score} |" for what, score in scores],
        "",
        "## Resolved settings",
        "",
        "```yaml",
        yaml.safe_dump(dict(settings), sort_keys=True).rstrip(),
        "```",
        "",
    ]
    return "\n".join(lines)
