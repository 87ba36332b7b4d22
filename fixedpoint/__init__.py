"""The number system of the workbench: fixed-point formats, rounding and overflow.

Contract 1 of docs/architecture.md. Values travel as raw two's-complement integers in ``int64`` numpy arrays;
value = raw * 2**-frac. Every quantization point names its rounding and overflow mode, and every
quantizing call counts its overflows. Scalar ``numba.njit`` primitives (``fixedpoint.kernels``) serve
the stage kernels in ``hdl_models``.

This package is the ground floor: it imports nothing else of the workbench. It also holds the
workbench's base exception, :class:`WorkbenchError`, which every package's errors derive from, so
the command line can answer any of them with one line.
"""

from .jitcache import track_kernel_sources

track_kernel_sources()  # (before any kernel of the workbench is defined: see jitcache)

from .errors import WorkbenchError, FormatError, FixedPointError, ProductTooWideError  # noqa: E402
from .format import Format, Rounding, Overflow
from .ops import (
    OverflowCounter,
    quantize,
    to_float,
    requantize,
    mul,
    add,
    sub,
    mul_format,
    add_format,
)

__all__ = [
    "WorkbenchError", "FormatError", "FixedPointError", "ProductTooWideError",
    "Format", "Rounding", "Overflow", "OverflowCounter",
    "quantize", "to_float", "requantize", "mul", "add", "sub", "mul_format", "add_format",
]
