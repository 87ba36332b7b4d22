"""Two configurations of a stage in one process give the bits each gives alone.

The warp and NCC models build one kernel per configuration (a factory's closures, cached on disk
by numba). A study worker runs designs one after another in the same process, with kernels that
other processes compiled; an earlier attempt to load the factory kernels from the disk cache
made the second configuration run the first one's inner kernels (numba names the symbols of
such closures after their shared qualified name), and only a study that compared its local and
Dask runs noticed. This test runs each configuration in its own process (which fill the cache),
then both in one process, in both orders, and compares the bits.
"""

import hashlib
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_RUN = """
import hashlib, sys
import numpy as np
from hdl_models.contracts.warp import WarpConfig
from hdl_models.contracts.ncc import NCCConfig
from hdl_models.ncc import ncc
from hdl_models.warp import warp
rng = np.random.default_rng(0)
src = rng.integers(0, 255, (96, 96), dtype=np.uint8)
T = rng.integers(0, 255, (4, 11, 11), dtype=np.uint8)
W = rng.integers(0, 255, (4, 23, 23), dtype=np.uint8)
H = np.array([[1.01, 0.02, 3.0], [0.01, 0.99, 2.0], [1e-5, 2e-5, 1.0]])
from fixedpoint import Format
n = dict(template_size=11, window_size=23)
designs = {"a": (WarpConfig(), NCCConfig(**n)),
           "b": (WarpConfig(coord_frac=5, coef_bits=11), NCCConfig(**n, score_fmt=Format(12, 10, True)))}
for name in sys.argv[1:]:
    wc, nc = designs[name]
    r = warp(src, H, (48, 48), wc)
    s = ncc(T, W, nc)
    h = hashlib.sha1(r.dst.tobytes() + np.ascontiguousarray(s.score).tobytes() + np.asarray(s.peak).tobytes())
    print(name, h.hexdigest())
"""


def _hashes(*names):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", _RUN, *names], capture_output=True, text=True, env=env,
                       timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    return dict(line.split() for line in r.stdout.splitlines())


def test_two_designs_in_one_process_equal_each_alone():
    # each configuration alone first: their kernels, compiled (or loaded) by separate processes,
    # are then what the joint runs load from the cache
    alone = {**_hashes("a"), **_hashes("b")}
    assert alone["a"] != alone["b"]  # the two designs differ, so a mix-up would show
    assert _hashes("a", "b") == alone
    assert _hashes("b", "a") == alone


def test_kernel_cache_entries_are_stamped_with_every_kernel_source(tmp_path):
    """numba stamps a cache entry with its own file only, yet a kernel's machine code inlines the
    kernels it calls from other files: the workbench's entries also carry a digest of every kernel
    source (fixedpoint.jitcache.track_kernel_sources), which any kernel file's edit changes and an
    edit of a file without kernels does not; functions outside the workbench keep numba's stamp."""
    from numba import njit

    from fixedpoint.jitcache import KERNEL_PACKAGES, kernel_sources_digest
    from hdl_models import fft_real_kernels

    # a real kernel's entry: numba's stamp and the digest of the sources it was compiled from
    stamp = fft_real_kernels.split_rows_block._cache._cache_file._source_stamp
    assert isinstance(stamp, tuple) and stamp[1] == kernel_sources_digest()

    @njit(cache=True)
    def outside(x):  # (a function of the tests, not of the workbench)
        return x + 1

    assert not isinstance(outside._cache._cache_file._source_stamp, tuple)

    for pkg in KERNEL_PACKAGES:
        (tmp_path / pkg).mkdir()
    kern = tmp_path / "hdl_models" / "k.py"
    plain = tmp_path / "sim" / "notes.py"
    kern.write_text("from numba import njit\n")
    plain.write_text("X = 1\n")
    before = kernel_sources_digest(tmp_path)
    plain.write_text("X = 2\n")
    assert kernel_sources_digest.__wrapped__(tmp_path) == before  # (no kernel in it)
    kern.write_text("from numba import njit\n# an edit\n")
    assert kernel_sources_digest.__wrapped__(tmp_path) != before
