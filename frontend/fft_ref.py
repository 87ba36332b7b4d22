"""Float reference of the FFT core: the ideal DFT of the same raw inputs, same signatures.

``frontend.fft_ref.fft2(re, im, cfg)`` takes exactly what :func:`hdl_models.fft.fft2` takes (raw
integers in ``cfg.input``) and returns the same :class:`~hdl_models.contracts.fft.FFTResult`, with float64
values, ``fmt = None``, exponent 0 and no overflow, so a pipeline stage can switch between the
float and the bit-accurate FFT without changing a line: read ``result.value()`` either way.
The inverse is unnormalized (no 1/N), as the hardware's.
"""

from __future__ import annotations

import numpy as np

from fixedpoint import to_float
from hdl_models.contracts.fft import FFTConfig, FFTResult, check_cfg, check_input, check_inverse, check_values

__all__ = ["fft", "fft2"]


def _result(X: np.ndarray, batch: tuple, cfg: FFTConfig, inverse: bool) -> FFTResult:
    zeros = np.zeros(batch, np.int64)
    status = {"scaling": "FLOAT", "size": cfg.size, "inverse": inverse,
              "overflow": {}, "exponent": {"min": 0, "max": 0}}
    return FFTResult(np.ascontiguousarray(X.real), np.ascontiguousarray(X.imag), None, zeros, zeros.copy(), status)


def fft(re, im, cfg: FFTConfig, inverse: bool = False) -> FFTResult:
    """Float64 1-D DFT along the last axis of raw inputs in ``cfg.input`` (see :func:`hdl_models.fft.fft`)."""
    cfg = check_cfg(cfg)
    inverse = check_inverse(inverse)
    xr, xi = check_input(re, im, cfg, 1)
    check_values(xr, xi, cfg)
    x = to_float(xr, cfg.input) + 1j * to_float(xi, cfg.input)
    X = np.fft.ifft(x, axis=-1) * cfg.size if inverse else np.fft.fft(x, axis=-1)
    return _result(X, xr.shape[:-1], cfg, inverse)


def fft2(re, im, cfg: FFTConfig, inverse: bool = False, *, trace: bool = False) -> FFTResult:
    """Float64 2-D DFT over the last two axes of raw inputs in ``cfg.input`` (see
    :func:`hdl_models.fft.fft2`); ``trace`` is accepted for signature parity and adds the
    row-transform values."""
    cfg = check_cfg(cfg)
    inverse = check_inverse(inverse)
    xr, xi = check_input(re, im, cfg, 2)
    check_values(xr, xi, cfg)
    x = to_float(xr, cfg.input) + 1j * to_float(xi, cfg.input)
    n = cfg.size
    if inverse:
        rows = np.fft.ifft(x, axis=-1) * n
        X = np.fft.ifft(rows, axis=-2) * n
    else:
        rows = np.fft.fft(x, axis=-1)
        X = np.fft.fft(rows, axis=-2)
    res = _result(X, xr.shape[:-2], cfg, inverse)
    if trace:
        res.trace = {"row_re": rows.real, "row_im": rows.imag}
    return res
