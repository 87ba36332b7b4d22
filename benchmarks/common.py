"""Shared helpers of the benchmarks: timing and the row format every benchmark reports.

Every row puts our figure next to its float (or reference) peer measured in the same run, and
their ratio. ``ratio`` is ours / peer for times (below 1: we are faster).
"""

from __future__ import annotations

import time
from contextlib import contextmanager

from studies.allocator import steady_allocator

# the whole benchmark process in warm memory, ours and the peers' alike (studies.allocator: by the
# allocator's history alone cv2.matchTemplate took 17.5 or 29 ms in one process)
STEADY_ALLOCATOR = steady_allocator()  # (at import: before the benchmarks allocate anything)


def best_time(fn, repeat: int = 5, number: int = 1) -> float:
    """Best wall time of ``number`` calls of ``fn`` over ``repeat`` tries, in seconds per call."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def best_of_turns(fns, repeat: int) -> list[float]:
    """Best wall time of each of ``fns`` over ``repeat`` rounds that call them in turn: ours and
    its peers interleaved, so that load drifts of the shared machine hit them alike."""
    rounds = [[best_time(fn, 1) for fn in fns] for _ in range(repeat)]
    return [min(times) for times in zip(*rounds)]


@contextmanager
def one_thread():
    """numba and OpenCV on one thread each (the per-core cost, which load disturbs much less than
    a parallel region whose second thread is descheduled), restored afterwards."""
    import cv2
    import numba

    nb, cv = numba.get_num_threads(), cv2.getNumThreads()
    numba.set_num_threads(1)
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        numba.set_num_threads(nb)
        cv2.setNumThreads(cv)


def row(name, value, unit, peer=None, peer_value=None, target=None, note=""):
    """A result row; ``ratio`` = value / peer_value when there is a peer."""
    ratio = (value / peer_value) if (peer_value not in (None, 0) and value is not None) else None
    return {"name": name, "value": value, "unit": unit, "peer": peer, "peer_value": peer_value,
            "ratio": ratio, "target": target, "note": note}


def fmt_value(v, unit):
    if v is None:
        return "-"
    if unit == "s":
        if v < 1e-3:
            return f"{v * 1e6:.1f} µs"
        if v < 1:
            return f"{v * 1e3:.2f} ms"
        return f"{v:.2f} s"
    if isinstance(v, float):
        return f"{v:.3g} {unit}".strip()
    return f"{v} {unit}".strip()


def markdown_table(rows) -> str:
    out = ["| benchmark | ours | peer | peer time | ratio | target |", "|---|---|---|---|---|---|"]
    for r in rows:
        ratio = f"{r['ratio']:.2f}×" if r.get("ratio") is not None else "-"
        out.append(f"| {r['name']} | {fmt_value(r['value'], r['unit'])} | {r.get('peer') or '-'} | "
                   f"{fmt_value(r.get('peer_value'), r['unit']) if r.get('peer') else '-'} | {ratio} | "
                   f"{r.get('target') or '-'} |")
    return "\n".join(out)
