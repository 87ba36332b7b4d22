"""glibc's malloc thresholds fixed for a whole process: one setting for the CLI and the benchmarks.

By default glibc moves its mmap threshold as blocks are freed and trims the heap's top as soon as
twice that is free (``mallopt(3)``), so whether a buffer of some hundred kB to a few MB is mapped
fresh on every call - and every page of it faulted in again - or reused from the heap depends on
what the process did before. Both kinds of work here allocate such buffers at a high rate: the
filter's covariance products (P is 0.4-1.5 MB with the map's consider blocks, and an update makes
a dozen arrays of that order), and the image stages' and OpenCV's work memories.

Measured on this 2-core machine: ``cv2.matchTemplate`` of the benchmarks' peer table took 17.5
or 29 ms in the same process by that history alone; the gain of one update of a landing (n = 400,
k = m = 150) 2.1 or 1.0 ms; a whole ``paper`` oracle landing 6.4-6.6 s or 6.1-6.6 s.
"""

from __future__ import annotations

import ctypes

__all__ = ["steady_allocator", "MMAP_THRESHOLD", "TRIM_THRESHOLD"]

#: glibc mallopt parameters (malloc.h): M_TRIM_THRESHOLD, M_MMAP_THRESHOLD.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: Blocks up to this size come from the heap (32 MiB: the largest glibc accepts).
MMAP_THRESHOLD = 32 << 20
#: Free memory at the heap's top is returned to the system only beyond this: a process keeps what
#: it once used (its peak), rather than faulting it in again on every call.
TRIM_THRESHOLD = 1 << 30


def steady_allocator() -> bool:
    """Fix the thresholds for this process (:data:`MMAP_THRESHOLD`, :data:`TRIM_THRESHOLD`).

    Returns False where there is no glibc (the call is then a no-op). Call it before the work
    allocates; it changes no result, only where memory comes from.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
        return bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
            libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    except (OSError, AttributeError):
        return False
