"""How many numba threads a call uses: all of them for large work, one for small work.

A numba parallel region has to wake its worker threads; on a machine whose cores are busy with
other work that takes a scheduler time slice (measured here: 4-8 ms for a region whose work is
10 us), which dwarfs a small call such as warping 100 templates of 21x21 or quantizing nine
homography coefficients. The warp and NCC models (and the NCC float reference) therefore run
small calls on the calling thread alone. The choice never changes a result: the kernels are
deterministic per element.
"""

from __future__ import annotations

from contextlib import contextmanager

import numba


@contextmanager
def threads_for(work: float, per_thread: float):
    """Run the body with at most ``work / per_thread`` numba threads (at least one).

    ``work`` and ``per_thread`` are in the caller's units (pixels, multiply-accumulates);
    ``per_thread`` is the work that pays for waking a thread.
    """
    current = numba.get_num_threads()
    want = int(max(1, min(current, work // per_thread)))
    if want == current:
        yield
        return
    numba.set_num_threads(want)
    try:
        yield
    finally:
        numba.set_num_threads(current)
