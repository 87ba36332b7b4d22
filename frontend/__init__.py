"""The image front end: float references of every FPGA stage and the image pipeline.

Each FPGA stage has a float64 reference here with the same signature as its bit-accurate model in
``hdl_models``, so the pipeline (Harris corners, the mapped-landmark matcher, the opportunistic
feature tracker) can run either behind one interface. A reference shares with its model only the
stage contract (``hdl_models.contracts``: configuration, result type, input checks, peak rule);
its numbers come from its own float code (docs/architecture.md).
"""

from fixedpoint.jitcache import track_kernel_sources as _track_kernel_sources

_track_kernel_sources()  # (before this package's kernels are defined: see fixedpoint.jitcache)
