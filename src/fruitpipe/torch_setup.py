"""Torch set-up shared by the steps that run a network: threads, and reproducible kernels."""

from __future__ import annotations

import os


def configure_torch(threads: int) -> None:
    """Use ``threads`` CPU threads and only deterministic kernels.

    A re-run with the same config and seed must write the same bytes. Without this, two
    segmenter trainings with two threads drifted apart in the last bits and then in the
    model; the first difference was traced to the backward of a gather with repeated
    indices (voxel features read back per point, a CPU ``index_add_``). At one thread, or
    with deterministic kernels, runs were identical. The cost is within run-to-run noise
    (a CPU-preset segmenter step: median 1.88-1.89 s default, 1.85-2.03 s deterministic).

    The kernels' switch is set directly: ``torch.use_deterministic_algorithms`` also imports
    the compiler (``torch._inductor``, then ``torch._dynamo``) to set its flag, 2-5 s of every
    step's start, and no step compiles. The compiler still reads its flag from the
    environment, should it ever be imported.
    """
    import torch

    os.environ.setdefault("TORCHINDUCTOR_DETERMINISTIC", "1")
    torch.set_num_threads(threads)
    torch._C._set_deterministic_algorithms(True, warn_only=False)


def save_torch(obj: object, path: str | os.PathLike) -> None:
    """``torch.save`` that writes the same bytes for the same object, whatever the path.

    ``torch.save`` to a file names the zip's folder after the file, and the atomic write's
    file has a random temporary name: equal checkpoints then differed in those bytes and in
    their sha256. Saved through a buffer, the folder is always ``archive``.
    """
    import io

    import torch

    from fruitpipe.io.atomic import atomic_path

    buffer = io.BytesIO()
    torch.save(obj, buffer)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buffer.getvalue())
