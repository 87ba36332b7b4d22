"""How many threads a call uses: all of them for large work, one for small work.

One rule (:func:`thread_count`) for every parallel call of the workbench: the stage models'
runner (:func:`hdl_models.parallel.run`) and numba's ``prange`` regions (:func:`threads_for`:
fixedpoint's array kernels, the NCC float reference).

The most a call uses is the setting: ``NUMBA_NUM_THREADS`` (or ``numba.set_num_threads`` in
this thread), never a guess from the machine's load, so that a
call's time does not depend on what else runs. Below that, waking a thread has to pay: on a
machine whose cores are busy with other work a wake-up takes a scheduler time slice (measured
here: 4-8 ms for a region whose work is 10 us), which dwarfs a small call such as warping 100
templates of 21x21 or quantizing nine homography coefficients. So a call gets one thread per
``per_thread`` units of its work. The choice never changes a result: the kernels are
deterministic per element.
"""

from __future__ import annotations

from contextlib import contextmanager

import numba


def thread_count(work: float | None = None, per_thread: float = 1) -> int:
    """Threads for a call of ``work`` units: ``work // per_thread``, at least one, at most the
    setting (``numba.get_num_threads()``); the setting itself when ``work`` is None.

    ``work`` and ``per_thread`` are in the caller's units (pixels, samples, multiply-accumulates);
    ``per_thread`` is the work that pays for waking a thread.
    """
    current = numba.get_num_threads()
    if work is None:
        return current
    return int(max(1, min(current, work // per_thread)))


@contextmanager
def threads_for(work: float, per_thread: float):
    """Run the body's numba parallel regions on :func:`thread_count` threads."""
    current = numba.get_num_threads()
    want = thread_count(work, per_thread)
    if want == current:
        yield
        return
    numba.set_num_threads(want)
    try:
        yield
    finally:
        numba.set_num_threads(current)
