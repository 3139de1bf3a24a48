"""Logging and progress: log lines with timings to stderr, progress bars only on a TTY."""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import TypeVar

T = TypeVar("T")

log = logging.getLogger("fruitpipe")


def setup_logging(verbose: bool = False) -> None:
    """Send fruitpipe's log to stderr (Snakemake rules redirect it to ``{log}``)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s", "%H:%M:%S"))
    root = logging.getLogger("fruitpipe")
    root.handlers[:] = [handler]
    root.setLevel(logging.DEBUG if verbose else logging.INFO)
    root.propagate = False


@contextmanager
def timed(what: str) -> Iterator[None]:
    """Log how long a block took, so every step's log shows where the time went."""
    start = time.perf_counter()
    log.info("%s ...", what)
    yield
    log.info("%s done in %.2f s", what, time.perf_counter() - start)


def progress(iterable: Iterable[T], desc: str, total: int | None = None) -> Iterable[T]:
    """A progress bar that appears on a terminal and stays silent in logs (``disable=None``).

    tqdm is imported here, not at the top: it costs about half of a step's start-up."""
    from tqdm import tqdm

    return tqdm(iterable, desc=desc, total=total, disable=None, file=sys.stderr, leave=False)
