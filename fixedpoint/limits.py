"""Size limits computed from the bytes a request will allocate.

A request (``--cases``, ``--frames``, a study's seeds) is judged by what it would allocate, not by
a count: a case of ``fft2`` is 40 000 words and one of ``requantize`` 256, so one count cannot
bound both. :func:`check_bytes` refuses, before anything is allocated, a request larger than the
budget: half the machine's physical memory (at most 64 GiB), or ``VISINAV_MAX_BYTES``.
"""

from __future__ import annotations

import os

from .errors import WorkbenchError


class TooLargeError(WorkbenchError):
    """A request that would allocate more memory than the workbench allows."""


def _gib(n: float) -> str:
    return f"{n / 2 ** 30:.1f} GiB" if n >= 2 ** 30 else f"{n / 2 ** 20:.1f} MiB"


def budget_bytes() -> int:
    """The most one request may allocate: ``VISINAV_MAX_BYTES`` or half the physical memory."""
    env = os.environ.get("VISINAV_MAX_BYTES")
    if env:
        try:
            v = int(float(env))
            if v > 0:
                return v
        except ValueError:
            pass
        raise TooLargeError(f"VISINAV_MAX_BYTES must be a positive number of bytes, got {env!r}")
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        phys = 8 << 30
    return int(min(phys // 2, 64 << 30))


def check_bytes(nbytes: float, what: str) -> None:
    """Refuse ``what`` (e.g. ``"--cases 1048576 of fft2"``) if it would allocate ``nbytes``
    more than :func:`budget_bytes`.

    Raises
    ------
    TooLargeError
        one line with the estimate and the limit.
    """
    limit = budget_bytes()
    if not nbytes <= limit:  # NaN refused too
        raise TooLargeError(f"{what} would allocate about {_gib(nbytes)}, more than the {_gib(limit)} limit "
                            f"(half this machine's memory; VISINAV_MAX_BYTES sets it)")
