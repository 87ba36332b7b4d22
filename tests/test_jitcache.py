"""Kernels built by factories are loaded from numba's disk cache in a new process, not compiled
again (fixedpoint.jitcache.pin)."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CALLS = """
import numpy as np
from hdl_models.contracts.warp import WarpConfig
from hdl_models.ncc import ncc
from hdl_models.warp import warp
rng = np.random.default_rng(0)
src = rng.integers(0, 255, (64, 64), dtype=np.uint8)
warp(src, np.array([[1.01, 0.02, 3.0], [0.01, 0.99, 2.0], [1e-5, 2e-5, 1.0]]), (32, 32), WarpConfig())
ncc(rng.integers(0, 255, (3, 9, 9), dtype=np.uint8), rng.integers(0, 255, (3, 17, 17), dtype=np.uint8))
"""


def _run():
    env = {**os.environ, "NUMBA_DEBUG_CACHE": "1", "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", _CALLS], capture_output=True, text=True, env=env, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    return [ln for ln in (r.stdout + r.stderr).splitlines() if "index saved" in ln]


def test_warp_and_ncc_kernels_load_from_the_cache_in_a_new_process():
    _run()  # compiles what this checkout's cache lacks
    saved = _run()
    assert saved == [], "compiled again in a new process:\n" + "\n".join(saved[:10])


def test_pin_gives_every_reached_kernel_a_deterministic_identity():
    from numba import njit

    from fixedpoint.jitcache import pin

    @njit
    def inner(x):
        return x + 1

    @njit
    def outer(x):
        return inner(x) * 2

    pin(outer, "tests.outer[1]")
    assert outer._uuid == "tests.outer[1]" and inner._uuid == "tests.outer[1]/inner"
    assert outer(1) == 4
