"""Run independent tasks in parallel, keep every result as it finishes, and resume.

The descents of a Monte Carlo and the designs of a study are independent runs. :func:`run_tasks`
runs ``fn(task)`` for each task dict, locally over the machine's cores (a process pool) or on a
Dask cluster (``scheduler="tcp://host:8786"``, or a ``dask.distributed.Client``), writes each
result to ``<out>/runs/<key>.json`` atomically as soon as it finishes, and skips tasks whose result
file already exists *and records the same task*, so an interrupted run resumes where it
stopped and a run made with another configuration is never reused. A task that raises is
recorded with its key and error and does not lose the other results.

Keys name what defines a run: :func:`run_key` derives them from a label and a hash of the task
(scenario, front end, configuration, seed, and the content of every file the task reads), so
two configurations never share a result file. Paths inside tasks and results are relative to
the output directory (the task function gets it as ``task["root"]``), so a study moved or
resumed from another working directory still finds its files.

Workers start warm: inside :func:`keep_workers` every :func:`run_tasks` call runs on the same
workers (one local process pool, one Dask client per scheduler), and each worker process runs a
``warm`` function once when it starts (a pool initializer locally, a Dask worker plugin on a
cluster, :mod:`studies.dask_worker`). A study's phases then pay process start-up, imports and
numba kernel loading once per worker process, not once per phase, and a worker keeps its
per-process caches (the worlds of :func:`sim.load_world`) from one phase to the next. Every run's
BLAS calls use ``VISINAV_BLAS_THREADS`` threads (default 1) on the task's own thread, wherever it
runs (:func:`_call`).
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import signal
import sys
import threading
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from pathlib import Path
from typing import Callable

from fixedpoint.errors import WorkbenchError

from .io import write_json_atomic


class RunnerError(WorkbenchError):
    """Bad tasks (duplicate or unsafe keys) or an unreachable scheduler."""


#: fields of a task that do not define its result (where it runs, how it is shown)
_NOT_DEFINING = ("key", "root")


def file_digest(path) -> str | None:
    """sha256 of a file's bytes (None for no file): part of a run's identity when it reads it."""
    if path is None or path == "":
        return None
    p = Path(path)
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except IsADirectoryError:
        raise RunnerError(f"{p}: a directory, expected a file") from None
    except OSError as exc:
        raise RunnerError(f"{p}: cannot read: {exc.strerror or exc}") from None


def canonical(obj) -> str:
    """The JSON text that identifies a task (sorted keys, no whitespace, floats by repr)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str, allow_nan=True)


def task_digest(task: dict) -> str:
    """sha256 of everything in ``task`` that defines its result (not its key or root)."""
    body = {k: v for k, v in task.items() if k not in _NOT_DEFINING}
    return hashlib.sha256(canonical(body).encode()).hexdigest()


def run_key(label: str, task: dict) -> str:
    """``<label>-<12 hex digits of the task's hash>``: the result file name of a run.

    The hash covers every field of the task but ``key`` and ``root``; a task that reads a file
    should carry that file's :func:`file_digest` as a field, so a changed file is another run.
    """
    return f"{label}-{task_digest(task)[:12]}"


def _same_task(a: dict, b: dict) -> bool:
    strip = lambda t: {k: v for k, v in t.items() if k not in _NOT_DEFINING}  # noqa: E731
    # through JSON both: a record read back has lists where the task has tuples
    return canonical(json.loads(canonical(strip(a)))) == canonical(json.loads(canonical(strip(b))))


MAX_RECORD_BYTES = 64 << 20  # a run record holds one landing's results, far below this


def read_run_record(path) -> dict:
    """A ``runs/<key>.json`` record, validated: a dict with ``key`` (str), ``ok`` (bool),
    ``task`` (dict) and ``result`` (dict, when ok) or ``error`` (str).

    Raises
    ------
    RunnerError
        naming the file, for a file that is not such a record (corrupt, truncated, edited).
    """
    from fixedpoint.files import parse_json, read_text

    p = Path(path)
    try:
        rec = parse_json(read_text(p, "run record", RunnerError, MAX_RECORD_BYTES, follow_links=False), p,
                         "run record", RunnerError, parse_constant=_no_constant)
    except RunnerError as exc:
        raise RunnerError(f"{exc}; remove it to run that task again") from None
    bad = None
    if not isinstance(rec, dict):
        bad = f"a JSON {type(rec).__name__}, expected an object"
    elif not isinstance(rec.get("key"), str) or rec["key"] != p.stem:
        bad = f"its key {rec.get('key')!r} is not its file name"
    elif not isinstance(rec.get("ok"), bool):
        bad = "'ok' is not true/false"
    elif not isinstance(rec.get("task"), dict):
        bad = "'task' is not an object"
    elif rec["ok"] and not isinstance(rec.get("result"), dict):
        bad = "'result' is not an object"
    elif not rec["ok"] and not isinstance(rec.get("error"), str):
        bad = "'error' is not a string"
    if bad:
        raise RunnerError(f"{p}: not a run record ({bad}); remove it to run that task again")
    return rec


def _flatten(d, prefix=""):
    if isinstance(d, dict):
        out = {}
        for k, v in d.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out or {prefix[:-1]: {}}
    return {prefix[:-1]: d}


def claim_out(out, name: str, identity: dict, what: str) -> None:
    """Make ``out/<name>`` record the configuration ``identity`` of the runs in ``out``, or refuse
    when ``out`` already holds runs of another configuration.

    Run keys already separate configurations (:func:`run_key`); this keeps one output directory
    to one configuration, so its summary, tables and per-run folders never mix two of them.

    Raises
    ------
    RunnerError
        naming the first fields that differ, e.g. ``frontend: 'oracle' -> 'none'``.
    """
    from .io import write_json_atomic

    p = Path(out) / name
    new = json.loads(canonical(identity))
    if os.path.lexists(p):
        try:
            old = json.loads(p.read_bytes().decode("utf-8"))
            old = old.get("identity", old.get("config")) if isinstance(old, dict) else None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise RunnerError(f"{p}: unreadable ({type(exc).__name__}); cannot tell which {what} made {out}") from None
        if not isinstance(old, dict):
            raise RunnerError(f"{p}: not a record of a {what}; cannot tell which configuration made {out}")
        if old != new:
            fo, fn = _flatten(old), _flatten(new)
            diff = [k for k in set(fo) | set(fn) if fo.get(k, "<absent>") != fn.get(k, "<absent>")]
            # the most telling first: values changed (not fields added), top-level before nested
            diff.sort(key=lambda k: (k not in fo or k not in fn, k.count("."), k))
            shown = "; ".join(f"{k}: {fo.get(k, '<absent>')!r} -> {fn.get(k, '<absent>')!r}" for k in diff[:3])
            more = f" (and {len(diff) - 3} more)" if len(diff) > 3 else ""
            raise RunnerError(f"--out {out} holds a {what} of another configuration ({shown}{more}); "
                              f"use another --out, or remove it to start over")
        return
    write_json_atomic(p, {"schema": "visinav-runs/1", "what": what, "identity": new})


def _no_constant(name):
    raise ValueError(f"{name} is not a number a result may hold")


def _safe_key(key: str) -> str:
    if not key or any(c in key for c in "/\\\0") or key.startswith("."):
        raise RunnerError(f"task key {key!r} cannot name a result file")
    return key


def blas_threads() -> int:
    """BLAS threads per run: ``VISINAV_BLAS_THREADS`` (default 1; see :mod:`studies.cli`)."""
    try:
        return max(1, int(os.environ.get("VISINAV_BLAS_THREADS", "1")))
    except ValueError:
        return 1


@contextmanager
def _task_blas():
    # A Dask worker runs tasks on threads of a process whose BLAS was loaded before any setting of
    # ours, so the count is set where the run executes: on its thread (estimator.blas).
    from estimator.blas import blas_threads_local

    with blas_threads_local(blas_threads()):
        yield


class _Kept:
    """The workers :func:`keep_workers` keeps: a local pool (and its size) and Dask clients."""

    def __init__(self, warm):
        self.warm, self.pool, self.size, self.clients = warm, None, 0, {}

    def close(self):
        if self.pool is not None:
            self.pool.shutdown()
            self.pool = None
        for c in self.clients.values():
            c.close()
        self.clients = {}


_kept: _Kept | None = None


@contextmanager
def keep_workers(warm: Callable[[], None] | None = None):
    """Run every :func:`run_tasks` call inside the block on the same, warm workers.

    Parameters
    ----------
    warm : callable or None, picklable (a module-level function)
        Run once in each worker process when it starts (imports, kernels), before its first
        task. Locally it is the pool's initializer; on Dask a worker plugin (it also runs on
        workers that join later).

    A nested block uses the outer block's workers. The workers are shut down when the block ends.
    """
    global _kept
    if _kept is not None:
        yield
        return
    _kept = _Kept(warm)
    try:
        yield
    finally:
        k, _kept = _kept, None
        k.close()


def _call(fn, task, root=None):
    """Run one task; never raises (the error travels back as a record). ``root`` (the output
    directory, absolute) is handed to ``fn`` as ``task["root"]`` but not recorded."""
    try:
        with _task_blas():
            result = fn(task if root is None else {**task, "root": root})
        return {"key": task["key"], "ok": True, "task": task, "result": result}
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
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise RunnerError(f"workers must be an integer >= 1, got {workers!r}")
    runs = Path(out) / "runs" if out is not None else None
    root = str(Path(out).resolve()) if out is not None else None
    done: dict[str, dict] = {}
    if runs is not None:
        runs.mkdir(parents=True, exist_ok=True)
        by_key = {t["key"]: t for t in tasks}
        for k in keys:
            f = runs / f"{k}.json"
            if os.path.lexists(f):
                rec = read_run_record(f)
                # failed runs are tried again on resume; a record of another task under this key
                # (a key that does not carry the configuration's hash) is never reused
                if rec["ok"] and _same_task(rec["task"], by_key[k]):
                    done[k] = rec
    todo = [t for t in tasks if t["key"] not in done]
    bar = progress_bar(len(tasks), desc, progress, initial=len(done))

    def keep(rec):
        done[rec["key"]] = rec
        if runs is not None:
            write_json_atomic(runs / f"{rec['key']}.json", rec)
        if bar is not None:
            bar.update(1)
            if not rec["ok"]:
                bar.write(f"{desc}: run {rec['key']} failed: {rec['error']}")

    from fixedpoint.outdir import signals_as_exceptions

    # SIGTERM stops in-process runs like Ctrl-C too (the results kept so far stay, the command
    # resumes), and lets every atomic write remove its temporary file instead of leaving it
    try:
        with signals_as_exceptions():
            if scheduler is not None:
                _run_dask(fn, todo, scheduler, keep, root)
            elif (workers or os.cpu_count() or 1) <= 1 or len(todo) <= 1:
                for t in todo:
                    keep(_call(fn, t, root))
            else:
                # kept workers serve later calls too: their pool has the full size
                n = workers or os.cpu_count() or 1
                _run_local(fn, todo, n if _kept is not None else min(n, len(todo)), keep, root)
    finally:
        if bar is not None:
            bar.close()
    return [done[k] for k in keys if k in done]


from fixedpoint.outdir import Terminated, raise_terminated  # noqa: E402,F401 - one SIGTERM policy


def _run_local(fn, todo, workers, keep, root=None):
    """The tasks on a pool of ``workers`` spawned processes. Ctrl-C or SIGTERM stops the workers
    too (a worker would otherwise finish its descent, minutes, after its parent was gone); the
    results kept so far stay, and the same command resumes."""
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, raise_terminated) if main else None
    kept = _kept
    if kept is not None and kept.pool is not None and kept.size != workers:
        kept.pool.shutdown()
        kept.pool = None
    if kept is not None and kept.pool is not None:
        pool = kept.pool
    else:
        ctx = mp.get_context("spawn")  # numba's worker threads and fork do not mix
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                   initializer=kept.warm if kept is not None else None)
        if kept is not None:
            kept.pool, kept.size = pool, workers
    broken = False
    try:
        futs = {pool.submit(_call, fn, t, root): t for t in todo}
        for f in as_completed(futs):
            try:
                rec = f.result()
            except BrokenProcessPool:
                # a worker killed (OOM killer, kill -9): the run is recorded as failed with its
                # task, the others' results stay; a broken pool fails the runs still pending too
                broken = True
                t = futs[f]
                rec = {"key": t["key"], "ok": False, "task": t,
                       "error": "worker process died (killed, or out of memory) during this run or one beside "
                                "it; the same command runs it again"}
            keep(rec)
    except BaseException:
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        if kept is not None:
            kept.pool = None
        raise
    else:
        if kept is None or broken:  # a broken pool runs nothing more: the next call starts a new one
            pool.shutdown()
            if kept is not None:
                kept.pool = None
    finally:
        if main:
            signal.signal(signal.SIGTERM, old)


def _run_dask(fn, todo, scheduler, keep, root=None):
    try:
        from dask.distributed import Client, as_completed as dask_completed
    except ImportError:
        raise RunnerError("--scheduler needs dask.distributed: pip install 'visinav-workbench[cluster]'") from None
    from .dask_worker import register_warm

    kept = _kept
    own = not hasattr(scheduler, "submit")
    client = kept.clients.get(scheduler) if (kept is not None and own) else None
    if client is None:
        try:
            client = Client(scheduler, timeout=10) if own else scheduler
        except (OSError, TimeoutError) as exc:
            raise RunnerError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        register_warm(client, kept.warm if kept is not None else None)
        if kept is not None and own:
            kept.clients[scheduler] = client
    try:
        futs = [client.submit(_call, fn, t, root, key=f"visinav-{t['key']}", pure=False) for t in todo]
        for f in dask_completed(futs):
            keep(f.result())
    finally:
        if own and (kept is None or kept.clients.get(scheduler) is not client):
            client.close()


def progress_bar(total, desc, progress, initial=0):
    if not progress:
        return None
    if not sys.stderr.isatty() and os.environ.get("VISINAV_PROGRESS") != "1":
        return _LineProgress(total, desc, initial)
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="run", file=sys.stderr)


class _LineProgress:
    """Progress for a log file or a pipe (no terminal to redraw a bar in): one line every
    ``VISINAV_PROGRESS_S`` seconds (default 60), from a timer thread so that it comes even while
    every worker is inside a long run, and one at the end: a long study shows it is alive without
    flooding the log."""

    def __init__(self, total, desc, initial=0):
        import time

        self.total, self.desc, self.n, self.start = total, desc, initial, initial
        self._time = time.monotonic
        self.t0 = self._time()
        try:
            self.every = max(0.0, float(os.environ.get("VISINAV_PROGRESS_S", "60")))
        except ValueError:
            self.every = 60.0
        self._stop = threading.Event()
        if self.every > 0:
            threading.Thread(target=self._tick, daemon=True).start()

    def _tick(self):
        while not self._stop.wait(self.every):
            self._line()

    def _line(self):
        el = self._time() - self.t0
        done = self.n - self.start
        eta = f", ~{(self.total - self.n) * el / done / 60:.1f} min left" if done and self.n < self.total else ""
        print(f"{self.desc}: {self.n}/{self.total} runs, {el / 60:.1f} min{eta}", file=sys.stderr, flush=True)

    def update(self, k=1):
        self.n += k

    def write(self, msg):
        print(msg, file=sys.stderr, flush=True)

    def close(self):
        self._stop.set()
        if self.total and self.n > self.start:
            self._line()
