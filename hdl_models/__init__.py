"""Bit-accurate models of the FPGA blocks of the front end, and their timing/resource models.

Stage models (``fft2``, ``fft_match``, ``warp``, ``ncc``) take and return raw integers (int64
arrays) in the formats of ``fixedpoint``, read their options from one configuration object
(:mod:`hdl_models.config`) and return their status (overflow counts, block exponents) beside the
data. What a model shares with its float reference in ``frontend`` (configuration, result type,
input checks, peak rule) is its stage contract in :mod:`hdl_models.contracts`. ``rtl/`` holds
small reference Verilog that replays emitted vectors in a real simulator. See docs/architecture.md.
Builds on ``fixedpoint`` only.
"""

from fixedpoint.jitcache import track_kernel_sources as _track_kernel_sources

_track_kernel_sources()  # (before this package's kernels are defined: see fixedpoint.jitcache)
