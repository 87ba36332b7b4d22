"""Scratch memories kept between model calls: internal arrays (an FFT's transpose memory, a warp's
framed source) that a call fills before it reads them, reused so that a call does not pay the page
faults of fresh memory (~0.5 ms per 4 MB here). Never for arrays a call returns."""

from __future__ import annotations

import threading

import numpy as np

#: Bytes kept in all; arrays of other shapes, oldest first, are dropped to stay below it.
MAX_BYTES = 1 << 26
_FREE: dict = {}
_LOCK = threading.Lock()


def take(shape, dtype) -> np.ndarray:
    """An uninitialized array, reused from an earlier call when one of this shape is free."""
    key = (tuple(shape), np.dtype(dtype).str)
    with _LOCK:
        free = _FREE.get(key)
        if free:
            return free.pop()
    return np.empty(shape, dtype)


def give_back(*arrays) -> None:
    """Return arrays from :func:`take` for reuse, while the kept ones stay below :data:`MAX_BYTES`
    (the latest shape is the likely next one)."""
    with _LOCK:
        for a in arrays:
            key = (a.shape, a.dtype.str)
            free = _FREE.pop(key, [])
            total = sum(x.nbytes for v in _FREE.values() for x in v) + (len(free) + 1) * a.nbytes
            for k in list(_FREE):
                if total <= MAX_BYTES:
                    break
                total -= sum(x.nbytes for x in _FREE.pop(k))
            if total <= MAX_BYTES:
                free.append(a)
            _FREE[key] = free  # (re-inserted: the most recent key)
