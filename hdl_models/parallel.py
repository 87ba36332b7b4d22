"""The stage models' one parallel runner: :func:`run` a nogil block kernel over [0, n) in chunks.

Every multi-threaded stage model (the FFT's passes, the FFT matcher's map-side and score passes,
the warp's rows, the NCC's templates) calls :func:`run`; nothing else in ``hdl_models`` starts
a thread or a numba parallel region. A kernel is a ``@njit(nogil=True)`` function
``fn(lo, hi, *args)`` that computes items [lo, hi) and writes only their outputs (disjoint
slices of the output arrays; per-item counters, summed by the caller). Each chunk is computed
by exactly one thread, so the bits never depend on the thread count or the schedule.

How many threads: :func:`fixedpoint.threads.thread_count` of the call's work, i.e. the setting
(``NUMBA_NUM_THREADS``, ``numba.set_num_threads``), or fewer for small work; never the machine's
load.

How (and why this design, of the two the models had):

- **Threads that block when idle**, rather than numba's parallel regions (``prange``), which
  split the iterations statically and spin: the machine's two cores are shared, and a region
  that waits for a descheduled thread's fixed share made 2 threads slower than 1.
- **Dynamic chunks**: [0, n) is cut into ``chunks_per_thread`` chunks per thread, and each
  thread takes the next unclaimed chunk until none is left, so a thread that another process
  slows down simply takes fewer.
- **The caller works too, and waits only for claimed chunks**: it runs chunks itself and then
  waits until every chunk is finished, never for a helper that has not woken up yet (a helper
  that wakes after the last chunk is claimed finds nothing and returns). Waiting for every helper
  to report, as a ``ThreadPoolExecutor``'s futures do, costs a scheduler time slice whenever a
  helper is descheduled.
- **Chunks are claimed in Python** (a counter under the GIL), one kernel call per chunk. The
  warp's old pool claimed them inside the kernel through an LLVM atomic counter, which saves
  that call (some microseconds) per chunk but needs a claim loop in every kernel; and a generic
  jitted claim loop calling ``fn`` is not kept by numba's disk cache (a closure over, or an
  argument of, dispatcher type is recompiled in every process). A chunk's call costs about
  1.3 us, under 1 % of a chunk of a call big enough for two threads.
- Measured on this 2-core machine under load (about 9 runnable processes), one kernel of 1024
  items on 2 threads, median of 150 interleaved calls: for 1.3 ms of serial work, the FFT's old
  ``ThreadPoolExecutor`` pool 10.7 ms, the warp's atomic pool (4 items a chunk) 1.43 ms, this
  runner 1.58 ms (64 chunks) and 4.1 ms (16 chunks); for 43 ms of work 47.8, 39.4, 43.5 and
  40.1 ms. (Below about 0.5 ms of work a thread does not pay at all under such load, hence
  ``per_thread``.)
- **Fork-safe**: a forked child forgets the parent's helper threads (which it does not have)
  and starts its own.
- **Errors propagate**: an exception in any chunk stops the claiming of new chunks, and
  :func:`run` raises it in the caller once the chunks in progress have finished (so no thread
  still writes into the outputs when it returns).
"""

from __future__ import annotations

import itertools
import os
import threading

from fixedpoint.threads import thread_count

__all__ = ["run", "CHUNKS_PER_THREAD"]

#: Chunks per thread of a parallel call: enough that a thread another process slows down leaves
#: little to wait for, few enough that the kernel call per chunk stays negligible.
CHUNKS_PER_THREAD = 8


class _Job:
    """One :func:`run` call: its chunks, their claim counter and the count of finished ones."""

    def __init__(self, fn, n_items: int, nchunks: int, args: tuple):
        self.fn, self.n_items, self.nchunks, self.args = fn, n_items, nchunks, args
        self.claim = itertools.count().__next__  # atomic under the GIL
        self.done = threading.Condition()
        self.finished = 0
        self.error: BaseException | None = None

    def work(self) -> None:
        """Run unclaimed chunks until none is left (on any thread)."""
        n, m = self.n_items, self.nchunks
        while True:
            i = self.claim()
            if i >= m:
                return
            try:
                if self.error is None:  # after an error the remaining chunks are only counted
                    self.fn(i * n // m, (i + 1) * n // m, *self.args)
            except BaseException as exc:
                with self.done:
                    if self.error is None:
                        self.error = exc
            finally:
                with self.done:
                    self.finished += 1
                    if self.finished == m:
                        self.done.notify_all()

    def wait(self) -> None:
        """Block until every chunk is finished; raise the first error of any of them."""
        with self.done:
            while self.finished < self.nchunks:
                self.done.wait()
        if self.error is not None:
            raise self.error


class _Helper(threading.Thread):
    """A persistent worker thread: runs the jobs handed to it, sleeping when it has none."""

    def __init__(self):
        super().__init__(daemon=True, name="hdl-models-worker")
        self.jobs: list = []
        self.wake = threading.Condition()

    def submit(self, job: _Job) -> None:
        with self.wake:
            self.jobs.append(job)
            self.wake.notify()

    def run(self) -> None:
        while True:
            with self.wake:
                while not self.jobs:
                    self.wake.wait()
                job = self.jobs.pop(0)
            job.work()  # (work() keeps every exception in the job)


_helpers: list[_Helper] = []
_helpers_lock = threading.Lock()


def _forget_helpers() -> None:  # a forked child inherits the list but not the threads
    global _helpers_lock
    _helpers.clear()
    _helpers_lock = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_helpers)


def _get_helpers(n: int) -> list[_Helper]:
    with _helpers_lock:
        while len(_helpers) < n:
            h = _Helper()
            h.start()
            _helpers.append(h)
        return _helpers[:n]


def run(fn, n_items: int, *args, work: float | None = None, per_thread: float = 1,
        chunks_per_thread: int = CHUNKS_PER_THREAD) -> None:
    """Run ``fn(lo, hi, *args)`` over [0, ``n_items``) in chunks, on the calling thread and helpers.

    Parameters
    ----------
    fn : numba ``nogil`` kernel
        Computes items [lo, hi) and writes only their outputs.
    n_items : int
        Items of the call (frames, rows, templates); at most one thread per item.
    *args
        Passed to every call of ``fn``.
    work, per_thread : float
        The call's work and the work that pays for a thread, in the caller's units: the call uses
        ``fixedpoint.threads.thread_count(work, per_thread)`` threads (the setting when ``work``
        is None).
    chunks_per_thread : int
        Chunks per thread (:data:`CHUNKS_PER_THREAD`).

    Raises
    ------
    Whatever ``fn`` raised (the first error of any chunk), once no chunk is running.
    """
    n_items = int(n_items)
    if n_items <= 0:
        return
    threads = min(thread_count(work, per_thread), n_items)
    if threads <= 1:
        fn(0, n_items, *args)
        return
    job = _Job(fn, n_items, min(n_items, int(chunks_per_thread) * threads), args)
    for h in _get_helpers(threads - 1):
        h.submit(job)
    try:
        job.work()
    finally:
        job.wait()
