"""Test-session setup that must happen before numba is imported."""

import os

# The multi-threaded cases (tests/test_parallel.py: outputs identical on 1 and 2 threads, a
# forked child's helpers) need a thread ceiling of at least 2. numba's ceiling is the number of
# cores this process may use unless NUMBA_NUM_THREADS says otherwise, fixed at import: on a
# one-core machine it is raised to 2 (more threads than cores is allowed, only slower).
_CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
if "NUMBA_NUM_THREADS" not in os.environ and _CORES < 2:
    os.environ["NUMBA_NUM_THREADS"] = "2"
