"""Process-level performance settings for batched collection on the CPU."""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["tune_malloc"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def tune_malloc(mmap_threshold: int = 1 << 30, trim_threshold: int = 1 << 32) -> bool:
    """Keeps freed large blocks in the heap instead of returning them to the kernel (glibc).

    A batched world allocates a fresh observation batch (16 MiB at 4096 crafting envs) every
    step. With glibc's defaults such blocks are mapped and unmapped each time, and every step
    pays page faults to zero new memory; with these settings the blocks are reused. This is a
    process-wide allocator setting (the same as the ``MALLOC_MMAP_THRESHOLD_`` and
    ``MALLOC_TRIM_THRESHOLD_`` environment variables); the library never calls it on import,
    the benchmarks and the training CLI do.

    Returns:
        ``True`` if the settings were applied (glibc found), ``False`` otherwise.
    """
    if not sys.platform.startswith("linux"):
        return False
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        ok = libc.mallopt(_M_MMAP_THRESHOLD, int(min(mmap_threshold, 2**31 - 1)))
        ok &= libc.mallopt(_M_TRIM_THRESHOLD, int(min(trim_threshold, 2**31 - 1)))
    except (OSError, AttributeError):
        return False
    return bool(ok)
