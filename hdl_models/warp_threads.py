"""The warp model's shared-counter work pool (:func:`run_shared`, :func:`atomic_add`).

(How many numba threads a call uses is :func:`fixedpoint.threads.threads_for`.)
"""

from __future__ import annotations

# shared-counter work pool
#
# A numba parallel region splits its iterations statically: when a worker is descheduled (other
# work on the cores), the caller waits for its whole share. The pool below instead runs one
# nogil kernel on the calling thread and on persistent helper threads; the kernel claims chunks
# of work through an atomic counter (``claim``), so a late or descheduled helper takes fewer
# chunks and the caller only ever waits for the chunk a helper is in the middle of. Every chunk
# is computed by exactly one thread, so results do not depend on the schedule.

import os
import threading

import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def atomic_add(typingctx, ary, index, value):
    """Atomically add ``value`` to ``ary[index]`` (int64 1-D array); returns the old value."""
    if not (isinstance(ary, types.Array) and ary.dtype == types.int64 and ary.ndim == 1):
        return None
    sig = types.int64(ary, types.intp, types.int64)

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        a = context.make_array(aryty)(context, builder, args[0])
        idx = context.cast(builder, args[1], signature.args[1], types.intp)
        val = context.cast(builder, args[2], signature.args[2], types.int64)
        ptr = cgutils.get_item_pointer(context, builder, aryty, a, [idx])
        return builder.atomic_rmw("add", ptr, val, "seq_cst")

    return sig, codegen


def new_control() -> np.ndarray:
    """The control block a pooled kernel takes: [next chunk to claim, chunks done]."""
    return np.zeros(2, np.int64)


class _Helper(threading.Thread):
    def __init__(self):
        super().__init__(daemon=True, name="visinav-warp-helper")
        self.jobs = []
        self.wake = threading.Condition()

    def submit(self, job):
        with self.wake:
            self.jobs.append(job)
            self.wake.notify()

    def run(self):
        while True:
            with self.wake:
                while not self.jobs:
                    self.wake.wait()
                job = self.jobs.pop(0)
            job()


_helpers: list = []
_helpers_lock = threading.Lock()


def _forget_helpers():  # a forked child inherits the list but not the threads
    global _helpers_lock
    _helpers.clear()
    _helpers_lock = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_helpers)


def _get_helpers(n: int) -> list:
    with _helpers_lock:
        while len(_helpers) < n:
            h = _Helper()
            h.start()
            _helpers.append(h)
        return _helpers[:n]


def run_shared(kernel, args: tuple, nchunks: int, threads: int | None = None) -> None:
    """Run ``kernel(*args, ctl)`` on the calling thread and ``threads - 1`` helpers.

    ``kernel`` is a nogil numba function that claims chunk ``atomic_add(ctl, 0, 1)`` until it
    gets one >= ``nchunks``, and does ``atomic_add(ctl, 1, 1)`` after finishing each chunk. This
    returns once all ``nchunks`` chunks are done (never waiting for a helper that has not claimed
    one). ``threads`` defaults to numba's current thread count (see :func:`fixedpoint.threads.threads_for`).
    """
    import numba

    if threads is None:
        threads = numba.get_num_threads()
    threads = int(max(1, min(threads, nchunks)))
    ctl = new_control()
    if threads == 1:
        kernel(*args, ctl)
        return
    cond = threading.Condition()
    errors = []

    def job():
        try:
            kernel(*args, ctl)
        except BaseException as exc:  # pragma: no cover - kernels do not raise
            errors.append(exc)
        finally:
            with cond:
                cond.notify_all()

    for h in _get_helpers(threads - 1):
        h.submit(job)
    kernel(*args, ctl)
    with cond:
        while ctl[1] < nchunks and not errors:
            cond.wait()
    if errors:
        raise errors[0]
