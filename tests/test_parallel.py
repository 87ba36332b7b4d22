"""The stage models' one parallel runner (``hdl_models.parallel``) and the thread-count rule
(``fixedpoint.threads``): every chunk runs exactly once, errors reach the caller, a forked child
runs its own helpers, the stage models give the same bits on 1 and N threads, and no other
model module starts threads or numba parallel regions."""

from __future__ import annotations

import ast
import os
import threading
import time
from pathlib import Path

import numba
import numpy as np
import pytest
from numba import njit

from fixedpoint.threads import thread_count, threads_for
from hdl_models import parallel

ROOT = Path(__file__).resolve().parent.parent
#: The most threads this process may use (the setting's ceiling).
MAX_THREADS = numba.config.NUMBA_NUM_THREADS


@pytest.fixture
def threads(request):
    """Run the test with numba's thread setting at ``request.param`` (restored afterwards)."""
    old = numba.get_num_threads()
    if request.param > MAX_THREADS:  # (tests/conftest.py gives 2 where the machine has one core)
        pytest.fail(f"this case runs on {request.param} threads: NUMBA_NUM_THREADS = {MAX_THREADS} is below it")
    numba.set_num_threads(request.param)
    yield request.param
    numba.set_num_threads(old)


@njit(nogil=True, cache=True)
def _count_block(lo, hi, hits, owner, tag):
    """hits[i] += 1 and owner[i] = tag for items [lo, hi)."""
    for i in range(lo, hi):
        hits[i] += 1
        owner[i] = tag


@njit(nogil=True, cache=True)
def _fail_block(lo, hi, bad, out):
    for i in range(lo, hi):
        if i == bad:
            raise ValueError("item is bad")
        out[i] = i


def _recorder():
    """A plain-Python block function that records each chunk and the thread that ran it."""
    seen, lock = [], threading.Lock()

    def fn(lo, hi):
        with lock:
            seen.append((lo, hi, threading.get_ident()))
        time.sleep(1e-4)  # (long enough that the helper gets chunks too)

    return fn, seen


@pytest.mark.parametrize("threads", [1, 2], indirect=True)
@pytest.mark.parametrize("n", [1, 2, 7, 16, 17, 1000])
@pytest.mark.parametrize("cpt", [1, 3, 8])
def test_every_chunk_runs_exactly_once(threads, n, cpt):
    fn, seen = _recorder()
    parallel.run(fn, n, chunks_per_thread=cpt)
    used = min(threads, n)
    expect = 1 if used == 1 else min(n, cpt * used)
    assert len(seen) == expect
    spans = sorted((lo, hi) for lo, hi, _ in seen)
    assert spans[0][0] == 0 and spans[-1][1] == n
    assert all(a[1] == b[0] and a[0] < a[1] for a, b in zip(spans, spans[1:] + [(n, n + 1)]))


@pytest.mark.parametrize("threads", [2], indirect=True)
def test_numba_kernel_items_once_over_many_calls(threads):
    # many short calls: a helper that wakes late must find nothing left and touch nothing
    n = 997
    hits = np.zeros(n, np.int64)
    owner = np.zeros(n, np.int64)
    for tag in range(300):
        parallel.run(_count_block, n, hits, owner, tag)
        assert (owner == tag).all()
    assert (hits == 300).all()


def test_no_items_runs_nothing():
    fn, seen = _recorder()
    parallel.run(fn, 0)
    assert seen == []


@pytest.mark.parametrize("threads", [1, 2], indirect=True)
def test_work_below_a_thread_runs_on_the_caller(threads):
    fn, seen = _recorder()
    parallel.run(fn, 100, work=999, per_thread=1000)
    assert [(lo, hi) for lo, hi, _ in seen] == [(0, 100)]
    assert seen[0][2] == threading.get_ident()


@pytest.mark.parametrize("threads", [1, 2], indirect=True)
def test_a_kernel_error_reaches_the_caller(threads):
    out = np.zeros(64, np.int64)
    with pytest.raises(ValueError, match="item is bad"):
        parallel.run(_fail_block, 64, 37, out)
    parallel.run(_fail_block, 64, -1, out)  # the runner still works afterwards
    assert (out == np.arange(64)).all()


@pytest.mark.parametrize("threads", [2], indirect=True)
def test_a_helper_error_reaches_the_caller_after_every_running_chunk(threads):
    running, lock = [0], threading.Lock()
    main = threading.get_ident()

    def fn(lo, hi):
        with lock:
            running[0] += 1
        try:
            if threading.get_ident() != main:
                raise KeyError(f"chunk {lo}")
            time.sleep(2e-3)  # (the caller is slow, so the helper claims chunks)
        finally:
            with lock:
                running[0] -= 1

    for _ in range(20):  # (until the helper has woken up in time to claim a chunk)
        try:
            parallel.run(fn, 64)
        except KeyError:
            assert running[0] == 0  # no chunk still runs when the error is raised
            return
    pytest.fail("the helper never claimed a chunk")


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
@pytest.mark.parametrize("threads", [2], indirect=True)
def test_a_forked_child_runs_its_own_helpers(threads):
    hits = np.zeros(500, np.int64)
    owner = np.zeros(500, np.int64)
    parallel.run(_count_block, 500, hits, owner, 1)  # the parent's helpers exist
    pid = os.fork()
    if pid == 0:  # the child: the parent's helper threads are gone
        code = 1
        try:
            fn, seen = _recorder()
            parallel.run(fn, 50)
            code = 0 if sorted(lo for lo, _, _ in seen)[0] == 0 and len(seen) == min(50, 8 * 2) else 2
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0


def test_thread_count_follows_the_setting_not_the_load(monkeypatch):
    def no_load():
        raise AssertionError("the load average must not be read")

    monkeypatch.setattr(os, "getloadavg", no_load)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        assert thread_count() == 1 and thread_count(1e12, 1) == 1
        numba.set_num_threads(MAX_THREADS)
        assert thread_count() == MAX_THREADS
        assert thread_count(1e12, 1) == MAX_THREADS
        assert thread_count(5, 10) == 1 and thread_count(0, 10) == 1
        assert thread_count(2 * 10, 10) == min(2, MAX_THREADS)
        with threads_for(5, 10):
            assert numba.get_num_threads() == 1
        assert numba.get_num_threads() == MAX_THREADS
    finally:
        numba.set_num_threads(old)


# -- the stage models: the same bits on 1 and N threads -------------------------------------------
def _stage_outputs():
    """Outputs of every model on the runner, with inputs large enough for several threads."""
    from frontend.fft_stats import gaussian_input, match_cases
    from hdl_models.fft import FFTConfig, SAMPLES_PER_THREAD, fft, fft2
    from hdl_models.fft_config import FFTMatchConfig
    from hdl_models.fft_match import fft_match
    from hdl_models.ncc import MACS_PER_THREAD, NCCConfig, ncc
    from hdl_models.warp import PIXELS_PER_THREAD, WarpConfig, interpolate, warp

    rng = np.random.default_rng(5)
    out = {}
    cfg = FFTConfig(size=256)
    re, im = gaussian_input(cfg, (3, 256, 256), rng)
    assert re.size >= 2 * SAMPLES_PER_THREAD
    r = fft2(re, im, cfg)
    out["fft2"] = (r.re, r.im, r.exponent, r.overflow)
    r = fft(re.reshape(-1, 256), im.reshape(-1, 256), cfg)
    out["fft"] = (r.re, r.im, r.exponent, r.overflow, r.stage_shifts)
    mcfg = FFTMatchConfig(template_size=64, fft=FFTConfig(size=512))
    tp, mp, _, _ = match_cases(mcfg, 1, seed=2, images=("moon",))[0]
    r = fft_match(tp, mp, mcfg, trace=True)
    out["fft_match"] = (r.offset, r.peak, r.second, r.score, str(r.status), r.trace)
    src = rng.integers(0, 256, (2, 300, 300), dtype=np.uint8)
    H = np.array([[[0.92, 0.12, 30.0], [-0.1, 0.95, 20.0], [2e-5, 3e-5, 1.0]],
                  [[1.05, -0.03, 5.0], [0.02, 0.97, 9.0], [-1e-5, 2e-5, 1.0]]])
    assert 2 * 256 * 256 >= 2 * PIXELS_PER_THREAD
    r = warp(src, H, (256, 256), WarpConfig())
    out["warp"] = (r.dst, r.coords, r.border, str(r.status), str(r.per_case))
    out["interpolate"] = interpolate(src, r.coords, WarpConfig())
    t = rng.integers(0, 256, (12, 21, 21), dtype=np.uint8)
    w = rng.integers(0, 256, (12, 100, 100), dtype=np.uint8)
    assert 12 * 80 * 80 * 441 >= 2 * MACS_PER_THREAD
    r = ncc(t, w, NCCConfig(), keep_sums=True)
    out["ncc"] = (r.score, r.peak, r.subpixel, str(r.status), r.sums)
    return out


def _flat(value):
    if isinstance(value, dict):
        return [x for k in sorted(value) for x in [k] + _flat(value[k])]
    if isinstance(value, (tuple, list)):
        return [x for v in value for x in _flat(v)]
    return [value]


@pytest.mark.skipif(MAX_THREADS < 2, reason="needs NUMBA_NUM_THREADS >= 2")
def test_stage_models_give_the_same_bits_on_one_and_n_threads():
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = _stage_outputs()
        numba.set_num_threads(MAX_THREADS)
        many = _stage_outputs()
    finally:
        numba.set_num_threads(old)
    for stage in one:
        a, b = _flat(one[stage]), _flat(many[stage])
        assert len(a) == len(b), stage
        for x, y in zip(a, b):
            if isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), stage
            else:
                assert x == y, stage


# -- no other threading in the model layer --------------------------------------------------------
#: Modules of ``hdl_models`` that may start threads: the runner, and the synthesis driver (which
#: waits on Yosys processes; no model arithmetic).
THREAD_OWNERS = {"hdl_models/parallel.py", "hdl_models/synth.py"}


def test_only_the_runner_starts_threads_in_the_models():
    """No other module of ``hdl_models`` starts a thread or pool, or uses numba's parallel
    regions (``prange``, ``parallel=True``)."""
    offenders = []
    for path in sorted((ROOT / "hdl_models").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for node in ast.walk(ast.parse(path.read_text(), rel)):
            name = None
            if isinstance(node, ast.Name):
                name = node.id
            elif isinstance(node, ast.Attribute):
                name = node.attr
            elif isinstance(node, ast.alias):
                name = node.name.split(".")[-1]
            if name in ("prange",):
                offenders.append(f"{rel}: prange")
            if name in ("Thread", "ThreadPoolExecutor", "ProcessPoolExecutor", "Pool", "start_new_thread") \
                    and rel not in THREAD_OWNERS:
                offenders.append(f"{rel}: {name}")
            if (isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", None)) in ("njit", "jit")
                    and any(k.arg == "parallel" for k in node.keywords)):
                offenders.append(f"{rel}:{node.lineno}: parallel=")
    assert not offenders, offenders
