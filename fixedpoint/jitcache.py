"""Numba's disk cache for kernels built by factories: stable identities for the kernels they call.

A kernel a factory builds (one per configuration, its formats compile-time constants) is a
closure; numba keys its cache entry on a pickle of the closure's variables. When those include
another kernel, the pickle holds that kernel's instance identifier, a random UUID drawn in each
process, so the entry never matches in another process: every process compiled the warp and NCC
kernels anew (~2.7 s per configuration per process, measured with ``NUMBA_DEBUG_CACHE``; the
cache directories held 100+ stale entries of each). :func:`pin` gives a kernel and every kernel
it reaches (closure cells, names its code reads from its module) a deterministic identifier
derived from its module, qualified name and the factory's key, so the key is the same in every
process and the entry is loaded, not compiled.

The factory's closures must also carry the configuration in their names, :func:`keyed`: numba
names a compiled function's symbol after its qualified name, a per-process counter and its
argument types, and the closures of every configuration share one qualified name
(``kernels.<locals>.warp_kernel``). Two configurations' kernels loaded from the cache into one
process, each compiled by a different process whose counter stood at the same value, then
define the same symbol twice, and the second configuration ran the first one's inner kernels
(measured: a warp with 8 % of its pixels within one grey level instead of 99.9 %;
``tests/test_kernel_cache_isolation.py``). With the key's digest in the name, every
configuration's symbols, and its cache files, are its own.

Only names change: what is compiled, and so every bit a kernel computes, is the same.
Relies on numba's ``Dispatcher._set_uuid`` (numba 0.5x-0.6x); without it this does nothing and
kernels are compiled per process, as before.
"""

from __future__ import annotations

import hashlib

from numba.core.registry import CPUDispatcher


def keyed(key):
    """Decorator (below ``@njit``): put a digest of ``key`` (a factory's configuration, any value
    with a deterministic ``repr``) into the function's qualified name."""
    digest = hashlib.sha1(repr(key).encode()).hexdigest()[:12]

    def rename(fn):
        fn.__qualname__ = f"{fn.__qualname__}_k{digest}"
        return fn

    return rename


def _has_uuid(d) -> bool:
    return getattr(d, "_MemoMixin__uuid", None) is not None


def pin(kernel, tag: str) -> None:
    """Give ``kernel`` the identifier ``tag`` and each kernel it calls a deterministic one.

    Parameters
    ----------
    kernel : numba dispatcher
    tag : str
        Unique among the kernels of the process, the same in every process: e.g. the factory's
        qualified name and the configuration key.
    """
    if not hasattr(kernel, "_set_uuid"):
        return
    seen: set[int] = set()

    def walk(d, name):
        if id(d) in seen:
            return
        seen.add(id(d))
        if not _has_uuid(d):
            d._set_uuid(name)
        f = d.py_func
        for var, cell in zip(f.__code__.co_freevars, f.__closure__ or ()):
            try:
                x = cell.cell_contents
            except ValueError:  # an empty cell
                continue
            if isinstance(x, CPUDispatcher):
                walk(x, f"{name}/{var}")
        for g in f.__code__.co_names:
            x = f.__globals__.get(g)
            if isinstance(x, CPUDispatcher):
                walk(x, f"{x.py_func.__module__}.{x.py_func.__qualname__}")

    walk(kernel, tag)
