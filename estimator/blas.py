"""Single-threaded BLAS/LAPACK for the filter's small matrices, without touching other threads.

OpenBLAS parallelizes a 135×135 Cholesky or a 400×120 QR across threads; on a loaded machine
(two pytest workers on two cores, or the lead's other jobs) its spinning threads make these calls
20–40× slower than one thread (measured: Cholesky 1.6 ms vs 0.09 ms, QR 86 ms vs 2 ms). The
filter's work is many small operations, so it runs them on the calling thread only:
:func:`single_threaded_blas` uses OpenBLAS's ``openblas_set_num_threads_local`` (thread-local,
OpenBLAS ≥ 0.3.27) on every OpenBLAS loaded in the process (numpy's and scipy's are separate
copies) and restores the previous value afterwards. Where no such library is found (another
BLAS, another OS) it does nothing.
"""

from __future__ import annotations

import ctypes
from contextlib import contextmanager

_setters: list | None = None


def _find_setters() -> list:
    paths = set()
    try:
        with open("/proc/self/maps") as fh:
            for line in fh:
                if "openblas" in line.lower():
                    parts = line.split()
                    if len(parts) >= 6 and parts[-1].startswith("/"):
                        paths.add(parts[-1])
    except OSError:
        return []
    fns = []
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
            f = lib.openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        f.restype = ctypes.c_int
        f.argtypes = [ctypes.c_int]
        fns.append(f)
    return fns


def _all_setters() -> list:
    global _setters
    if _setters is None:
        import numpy.linalg  # noqa: F401  (make sure both copies are loaded before scanning)
        import scipy.linalg  # noqa: F401
        _setters = _find_setters()
    return _setters


@contextmanager
def blas_threads_local(n: int):
    """Run the block with ``n`` (>= 1) BLAS threads on the calling thread; restores the previous count."""
    setters = _all_setters()
    prev = [f(int(n)) for f in setters]
    try:
        yield
    finally:
        for f, p in zip(setters, prev):
            f(max(int(p), 1))


def single_threaded_blas():
    """Run the block with one BLAS thread on the calling thread; restores the previous count."""
    return blas_threads_local(1)
