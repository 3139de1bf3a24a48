"""Torch set-up shared by the steps that run a network: threads, and reproducible kernels."""

from __future__ import annotations


def configure_torch(threads: int) -> None:
    """Use ``threads`` CPU threads and only deterministic kernels.

    A re-run with the same config and seed must write the same bytes. With more than one
    thread, torch's default CPU ``index_add_`` (the backward of every gather with repeated
    indices, e.g. voxel features read back per point) sums in an order that differs between
    processes, so two trainings drift apart in the last bits and then in the model. The
    deterministic kernels cost no measurable time here (a CPU-preset segmenter step: 1.85 s
    either way).
    """
    import torch

    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True)
