"""A private thread pool for many small, independent tensor operations on CPU.

Cache-sized chunks mean thousands of small operations per layer. Run one by one, each opens
an OpenMP team and waits at its barrier for the slowest thread, which on a shared machine
may not even be scheduled. Instead, independent pieces go to a pool of threads that each run
single-threaded operations (which release the GIL), taken dynamically, so a descheduled
thread only delays its own piece. Results are combined in a fixed order: deterministic.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import torch

T = TypeVar("T")
A = TypeVar("A")

_BLOCKS_PER_THREAD = 4
_pool: ThreadPoolExecutor | None = None
_pool_size = 0


def _drop_pool() -> None:
    """A forked child inherits the pool object but not its threads."""
    global _pool, _pool_size
    _pool, _pool_size = None, 0


os.register_at_fork(after_in_child=_drop_pool)


def _single_thread() -> None:
    torch.set_num_threads(1)


def _executor(threads: int) -> ThreadPoolExecutor:
    global _pool, _pool_size
    if _pool is None or _pool_size != threads:
        if _pool is not None:
            _pool.shutdown(wait=False)
        _pool = ThreadPoolExecutor(threads, thread_name_prefix="fruitpipe-sparse", initializer=_single_thread)
        _pool_size = threads
        # Start every worker now, then undo what their set-up did to the process-wide default
        # that later threads start with (the calling thread keeps its own setting).
        barrier = threading.Barrier(threads)
        list(_pool.map(lambda _: barrier.wait(), range(threads)))
        torch.set_num_threads(threads)
    return _pool


def _without_grad(fn: Callable[..., T]) -> Callable[..., T]:
    """Grad mode is per thread and on by default: the pool's threads must not record."""

    def run(*args):
        with torch.no_grad():
            return fn(*args)

    return run


def run_tasks(fn: Callable[[A], T], items: Sequence[A], device: torch.device) -> list[T]:
    """`[fn(item) for item in items]`, spread over the pool on CPU (in order on other devices)."""
    threads = torch.get_num_threads()
    if device.type != "cpu" or threads <= 1 or len(items) <= 1:
        return [fn(item) for item in items]
    return list(_executor(threads).map(_without_grad(fn), items))


def run_row_blocks(
    n_rows: int, step: int, device: torch.device, work: Callable[[tuple[int, int]], T]
) -> list[T]:
    """`work((start, stop))` over contiguous row blocks of whole `step`-row chunks."""
    n_chunks = -(-n_rows // step) if n_rows else 0
    n_blocks = min(n_chunks, _BLOCKS_PER_THREAD * torch.get_num_threads()) if device.type == "cpu" else 1
    n_blocks = max(1, n_blocks)
    per_block = -(-n_chunks // n_blocks) * step if n_chunks else n_rows
    bounds = [(start, min(n_rows, start + per_block)) for start in range(0, n_rows, max(1, per_block))]
    return run_tasks(work, bounds or [(0, 0)], device)
