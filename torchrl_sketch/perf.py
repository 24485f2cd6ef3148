"""Process-level performance settings for batched collection on the CPU."""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["tune_malloc", "chunk_bounds", "run_split", "machine_reference", "reference_line"]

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


_pool = None
_pool_pid: int | None = None


def chunk_bounds(n: int, min_chunk: int, threads: int | None = None) -> list[tuple[int, int]]:
    """``[0, n)`` in one chunk per thread (``threads``; ``None``: torch's intra-op threads),
    each at least ``min_chunk`` long (below that a chunk costs more to hand out than it saves)."""
    import torch

    if threads is None:
        threads = torch.get_num_threads()
    k = max(1, min(threads, n // max(1, min_chunk)))
    bounds = [n * i // k for i in range(k + 1)]
    return list(zip(bounds[:-1], bounds[1:]))


def run_split(kernel, n: int, min_chunk: int, *args, threads: int | None = None) -> None:
    """Runs ``kernel(lo, hi, *args)`` over the chunks of :func:`chunk_bounds` (``threads`` of
    them at most; ``None``: torch's intra-op threads) on a small thread pool (the kernels
    release the GIL); the calling thread takes the first chunk."""
    import os
    from concurrent.futures import ThreadPoolExecutor

    global _pool, _pool_pid
    chunks = chunk_bounds(n, min_chunk, threads)
    if len(chunks) == 1:
        kernel(0, n, *args)
        return
    if _pool is None or _pool_pid != os.getpid() or _pool._max_workers < len(chunks) - 1:
        _pool, _pool_pid = ThreadPoolExecutor(len(chunks) - 1, "torchrl-sketch"), os.getpid()
    futures = [_pool.submit(kernel, lo, hi, *args) for lo, hi in chunks[1:]]
    kernel(*chunks[0], *args)
    for f in futures:
        f.result()


def machine_reference(seconds: float = 0.3) -> dict[str, float]:
    """What this machine does now, to read a benchmark's figures against: the fill bandwidth
    of a 16 MiB ``zero_()`` (GB/s) with 1 and 2 torch threads, and a 512x512 float32 matmul's
    GFLOP/s on 1 thread. Machines of one class differ, and a busy neighbour slows all three."""
    import time

    import torch

    def rate(fn, work: float) -> float:
        fn()
        n, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            fn()
            n += 1
        return work * n / (time.perf_counter() - start)

    old = torch.get_num_threads()
    buf = torch.empty(4 << 20)  # 16 MiB of float32
    a, b = torch.randn(512, 512), torch.randn(512, 512)
    out = {}
    try:
        for threads in (1, 2):
            torch.set_num_threads(threads)
            out[f"fill_gbps_{threads}t"] = rate(buf.zero_, buf.numel() * 4 / 1e9)
        torch.set_num_threads(1)
        out["matmul_gflops_1t"] = rate(lambda: torch.mm(a, b), 2 * 512**3 / 1e9)
    finally:
        torch.set_num_threads(old)
    return out


def reference_line(ref: dict[str, float]) -> str:
    """:func:`machine_reference` in one line."""
    return (f"machine now: 16 MiB fill {ref['fill_gbps_1t']:.1f} GB/s on 1 thread, "
            f"{ref['fill_gbps_2t']:.1f} on 2; 512x512 matmul {ref['matmul_gflops_1t']:.0f} "
            "GFLOP/s on 1 thread")  # fmt: skip
