"""The ``visinav`` command runs with one BLAS thread per process unless told otherwise."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _threads(**env):
    base = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                                            "VISINAV_BLAS_THREADS")}
    code = "import os, studies.cli; print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['MKL_NUM_THREADS'])"
    out = subprocess.run([sys.executable, "-c", code], env={**base, "PYTHONPATH": str(ROOT), **env},
                         capture_output=True, text=True, check=True)
    return out.stdout.split()


@pytest.mark.parametrize("env,expect", [
    ({}, ["1", "1"]),
    ({"VISINAV_BLAS_THREADS": "2"}, ["2", "2"]),
    ({"OPENBLAS_NUM_THREADS": "3"}, ["3", "1"]),
])
def test_cli_sets_blas_threads_unless_the_user_did(env, expect):
    assert _threads(**env) == expect


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_the_steady_allocator_setting_is_accepted_by_glibc():
    # mallopt returns 0 for a parameter or value it rejects: a wrong code would make this False
    from studies.allocator import steady_allocator

    assert steady_allocator() is True
