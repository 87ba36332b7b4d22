"""Run independent tasks in parallel, keep every result as it finishes, and resume.

The descents of a Monte Carlo and the designs of a study are independent runs. :func:`run_tasks`
runs ``fn(task)`` for each task dict, locally over the machine's cores (a process pool) or on a
Dask cluster (``scheduler="tcp://host:8786"``, or a ``dask.distributed.Client``), writes each
result to ``<out>/runs/<key>.json`` atomically as soon as it finishes, and skips tasks whose result
file already exists, so an interrupted run resumes where it stopped. A task that raises is
recorded with its key and error and does not lose the other results.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import sys
import threading
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Callable

from fixedpoint.errors import WorkbenchError

from .io import write_json_atomic


class RunnerError(WorkbenchError):
    """Bad tasks (duplicate or unsafe keys) or an unreachable scheduler."""


def _safe_key(key: str) -> str:
    if not key or any(c in key for c in "/\\\0") or key.startswith("."):
        raise RunnerError(f"task key {key!r} cannot name a result file")
    return key


def _call(fn, task):
    """Run one task; never raises (the error travels back as a record)."""
    try:
        return {"key": task["key"], "ok": True, "task": task, "result": fn(task)}
    except Exception as exc:  # noqa: BLE001 - recorded, reported, not lost
        return {"key": task["key"], "ok": False, "task": task,
                "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=8)}


def run_tasks(fn: Callable[[dict], dict], tasks: list[dict], out: str | Path | None = None, *,
              workers: int | None = None, scheduler=None, desc: str = "runs", progress: bool = True) -> list[dict]:
    """Run ``fn`` on every task; returns the records in task order.

    Parameters
    ----------
    fn : callable, picklable (a module-level function)
        ``fn(task) -> dict`` (JSON-serializable).
    tasks : list of dict, each with a unique ``"key"``
    out : directory or None
        Where ``runs/<key>.json`` are written; None keeps results in memory only.
    workers : int or None
        Local processes (default: the machine's cores); 1 runs in this process.
    scheduler : str, dask Client, or None
        A Dask scheduler address (or Client) to run on instead of local processes.

    Returns
    -------
    list of records ``{"key", "ok", "task", "result" | "error"}``, in the order of ``tasks``.
    """
    keys = [_safe_key(str(t.get("key", ""))) for t in tasks]
    if len(set(keys)) != len(keys):
        raise RunnerError("task keys must be unique")
    runs = Path(out) / "runs" if out is not None else None
    done: dict[str, dict] = {}
    if runs is not None:
        runs.mkdir(parents=True, exist_ok=True)
        for k in keys:
            f = runs / f"{k}.json"
            if f.exists():
                try:
                    rec = json.loads(f.read_text())
                    if rec.get("ok"):
                        done[k] = rec  # failed runs are tried again on resume
                except json.JSONDecodeError:
                    pass
    todo = [t for t in tasks if t["key"] not in done]
    bar = _bar(len(tasks), desc, progress, initial=len(done))

    def keep(rec):
        done[rec["key"]] = rec
        if runs is not None:
            write_json_atomic(runs / f"{rec['key']}.json", rec)
        if bar is not None:
            bar.update(1)
            if not rec["ok"]:
                bar.write(f"{desc}: run {rec['key']} failed: {rec['error']}")

    try:
        if scheduler is not None:
            _run_dask(fn, todo, scheduler, keep)
        elif (workers or os.cpu_count() or 1) <= 1 or len(todo) <= 1:
            for t in todo:
                keep(_call(fn, t))
        else:
            _run_local(fn, todo, min(workers or os.cpu_count() or 1, len(todo)), keep)
    finally:
        if bar is not None:
            bar.close()
    return [done[k] for k in keys if k in done]


class Terminated(KeyboardInterrupt):
    """SIGTERM while local runs were going: handled like Ctrl-C (the CLI exits 130)."""


def _raise_terminated(signum, frame):
    raise Terminated()


def _run_local(fn, todo, workers, keep):
    """The tasks on a pool of ``workers`` spawned processes. Ctrl-C or SIGTERM stops the workers
    too (a worker would otherwise finish its descent, minutes, after its parent was gone); the
    results kept so far stay, and the same command resumes."""
    ctx = mp.get_context("spawn")  # numba's worker threads and fork do not mix
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _raise_terminated) if main else None
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    try:
        futs = [pool.submit(_call, fn, t) for t in todo]
        for f in as_completed(futs):
            keep(f.result())
    except BaseException:
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        pool.shutdown()
    finally:
        if main:
            signal.signal(signal.SIGTERM, old)


def _run_dask(fn, todo, scheduler, keep):
    try:
        from dask.distributed import Client, as_completed as dask_completed
    except ImportError:
        raise RunnerError("--scheduler needs dask.distributed: pip install 'visinav-workbench[cluster]'") from None
    own = not hasattr(scheduler, "submit")
    try:
        client = Client(scheduler, timeout=10) if own else scheduler
    except (OSError, TimeoutError) as exc:
        raise RunnerError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    try:
        futs = [client.submit(_call, fn, t, key=f"visinav-{t['key']}", pure=False) for t in todo]
        for f in dask_completed(futs):
            keep(f.result())
    finally:
        if own:
            client.close()


def _bar(total, desc, progress, initial=0):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="run", file=sys.stderr,
                disable=not sys.stderr.isatty() and os.environ.get("VISINAV_PROGRESS") != "1")
