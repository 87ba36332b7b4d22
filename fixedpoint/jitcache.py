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

One more hole, :func:`track_kernel_sources`: numba stamps a cache entry with its own source file
only, yet LLVM inlines the kernels a kernel calls from other files into its machine code. Edit
``hdl_models/fft_kernels.py`` and the FFT's 2-D passes (``fft2d_kernels``, ``fft_real_kernels``)
kept loading the old butterflies from their cache entries - tests passed on code that no longer
existed (seen while changing the stage loops). The workbench's kernels are therefore stamped with
a digest of every kernel source of the workbench as well: changing any of them recompiles them
all, once.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from numba.core.extending import _Intrinsic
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
    """Give ``kernel`` the identifier ``tag`` and each kernel (and intrinsic) it calls a
    deterministic one.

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
            elif isinstance(x, _Intrinsic) and getattr(x, "_Intrinsic__uuid", None) is None:
                # an intrinsic pickles with a random identity too: a closure that reaches one
                # (the warp's tap-pair load) would get a new cache key in every process
                x._set_uuid(f"{f.__module__}.{g}")

    walk(kernel, tag)


#: The workbench's packages that hold numba kernels, under the directory that holds this package.
KERNEL_PACKAGES = ("fixedpoint", "hdl_models", "frontend", "sim", "estimator")
_ROOT = Path(__file__).resolve().parent.parent


@functools.lru_cache(maxsize=None)
def kernel_sources_digest(root: Path = _ROOT) -> bytes:
    """sha256 over the kernel sources under ``root``: each ``.py`` file of
    :data:`KERNEL_PACKAGES` that mentions numba, by relative path and content (once per process)."""
    h = hashlib.sha256()
    for pkg in KERNEL_PACKAGES:
        for p in sorted((root / pkg).rglob("*.py")):
            data = p.read_bytes()
            if b"numba" in data or b"njit" in data:
                h.update(p.relative_to(root).as_posix().encode() + b"\0" + hashlib.sha256(data).digest())
    return h.digest()


def _in_workbench(py_file) -> bool:
    try:
        path = Path(py_file).resolve()
    except (OSError, TypeError, ValueError):
        return False
    return any(path.is_relative_to(_ROOT / pkg) for pkg in KERNEL_PACKAGES)


def track_kernel_sources() -> None:
    """Stamp the numba cache entries of the workbench's kernels with :func:`kernel_sources_digest`
    beside numba's own stamp (a hash of the function's file), so that an entry is used only while
    every kernel source is the one it was compiled from. Idempotent; call it before a package's
    kernels are defined (every kernel package's ``__init__`` does). Functions outside the
    workbench keep numba's stamp. Relies on numba's ``_SourceFileBackedLocatorMixin`` (numba
    0.5x-0.6x); without it this does nothing."""
    try:
        from numba.core import caching
        mixin = caching._SourceFileBackedLocatorMixin
    except (ImportError, AttributeError):  # pragma: no cover - another numba
        return
    own = mixin.get_source_stamp
    if getattr(own, "tracks_kernel_sources", False):
        return

    def get_source_stamp(self):
        stamp = own(self)
        if _in_workbench(getattr(self, "_py_file", None)):
            return (stamp, kernel_sources_digest())
        return stamp

    get_source_stamp.tracks_kernel_sources = True
    mixin.get_source_stamp = get_source_stamp
