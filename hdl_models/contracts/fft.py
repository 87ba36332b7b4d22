"""The FFT core's contract: configuration, result type and input checks.

Shared by the bit-accurate model (:mod:`hdl_models.fft`) and the float reference
(:mod:`frontend.fft_ref`): both take raw integers in ``cfg.input`` and return an
:class:`FFTResult`, and both refuse the same input with the same :class:`FFTError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fixedpoint import Format
from fixedpoint.ops import as_raw

from ..fft_config import FFTArch, FFTConfig, FFTError, FFTScaling
from .common import check_section

__all__ = ["FFTConfig", "FFTScaling", "FFTArch", "FFTError", "FFTResult", "check_cfg", "check_inverse",
           "check_input", "check_values", "range_error"]


@dataclass
class FFTResult:
    """Output of an FFT model (fixed or float) with its status, AMD C-model style.

    Attributes
    ----------
    re, im : ndarray
        The transform, natural order, same shape as the input. Raw int64 in ``fmt`` for the
        bit-accurate model; float64 values for the float reference.
    fmt : Format or None
        Static format of ``re``/``im`` (None for float results).
    exponent : ndarray of int64, shape = batch shape
        Block exponent of each transform (BFP); 0 otherwise and for float results.
    overflow : ndarray of int64, shape = batch shape
        Overflows counted in each transform (stage registers and the transpose memory).
    status : dict
        Totals for reports: ``overflow`` per block ({"row_pass", "transpose", "col_pass"}),
        ``scaling``, ``size``, ``exponent`` min/max.
    stage_shifts : ndarray or None
        Right shift of every stage: [*batch, m] (1-D) or [*batch, N, m] (row pass of 2-D).
    col_stage_shifts : ndarray or None
        [*batch, N, m], column pass of 2-D.
    row_exponent, col_exponent : ndarray or None
        [*batch, N] exponents of the rows / columns of a 2-D transform before alignment.
    trace : dict
        With ``trace=True``: intermediate raw arrays (``row_re``, ``row_im``: row-pass output,
        [*batch, N, N]; ``col_in_re``, ``col_in_im``: column-pass input U[c, r]) and their formats.
    """

    re: np.ndarray
    im: np.ndarray
    fmt: Format | None
    exponent: np.ndarray
    overflow: np.ndarray
    status: dict = field(default_factory=dict)
    stage_shifts: np.ndarray | None = None
    col_stage_shifts: np.ndarray | None = None
    row_exponent: np.ndarray | None = None
    col_exponent: np.ndarray | None = None
    trace: dict = field(default_factory=dict)

    @property
    def is_fixed(self) -> bool:
        return self.fmt is not None

    @property
    def overflowed(self) -> np.ndarray:
        """Per transform: did anything overflow (the IP's OVFLO flag)."""
        return np.asarray(self.overflow) > 0

    def value(self) -> np.ndarray:
        """Complex values X = (re + j im) * 2**-frac * 2**exponent (float results: re + j im)."""
        if self.fmt is None:
            return np.asarray(self.re, dtype=np.float64) + 1j * np.asarray(self.im, dtype=np.float64)
        nd = self.re.ndim - np.ndim(self.exponent)
        e = np.asarray(self.exponent, dtype=np.int64).reshape(np.shape(self.exponent) + (1,) * nd)
        scale = np.ldexp(1.0, (e - self.fmt.frac).astype(np.int64))
        return (self.re.astype(np.float64) + 1j * self.im.astype(np.float64)) * scale


# -- input checks ---------------------------------------------------------------------------------
def check_cfg(cfg) -> FFTConfig:
    """``cfg`` if it is an FFTConfig; FFTError otherwise."""
    return check_section(cfg, FFTConfig, FFTError, "an FFTConfig", default=False)


def check_input(re, im, cfg: FFTConfig, ndim: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate raw inputs of a 1-D (``ndim=1``) or 2-D transform; returns them as int64 arrays.

    Both must be integer arrays of the same shape whose last ``ndim`` axes are ``cfg.size``. Their
    values must lie inside ``cfg.input``; the transforms check that in their first pass and raise
    :class:`FFTError` naming the count and the first offending index otherwise.
    """
    n = cfg.size
    arrs = []
    for name, a in (("re", re), ("im", im)):
        a = np.asarray(a)
        if a.dtype.kind not in "iu":
            raise FFTError(f"fft input {name} must hold raw integers in {cfg.input}, got dtype {a.dtype}"
                           + (" (quantize real values first)" if a.dtype.kind in "fc" else ""))
        arrs.append(a)
    if arrs[0].shape != arrs[1].shape:
        raise FFTError(f"fft inputs re {arrs[0].shape} and im {arrs[1].shape} differ in shape")
    shape = arrs[0].shape
    if len(shape) < ndim or tuple(shape[len(shape) - ndim:]) != (n,) * ndim:
        want = "N" if ndim == 1 else "N x N"
        raise FFTError(f"fft{'2' if ndim == 2 else ''} input shape {shape}: the last axes must be {want} with "
                       f"N = fft.size = {n}")
    out = []
    for name, a in zip(("re", "im"), arrs):
        if a.dtype == np.uint64 and a.size and int(a.max()) > np.iinfo(np.int64).max:
            range_error(a, cfg, name)
        # the values' range is checked by the transform's first pass (see hdl_models.fft)
        out.append(np.ascontiguousarray(a, dtype=np.int64))
    return out[0], out[1]


def check_values(re, im, cfg: FFTConfig) -> None:
    """Raise :class:`FFTError` unless every value of ``re, im`` fits ``cfg.input`` (numpy min/max;
    the bit-accurate transforms check it inside their first pass instead)."""
    for name, a in (("re", re), ("im", im)):
        if a.size and (int(a.min()) < cfg.input.min_raw or int(a.max()) > cfg.input.max_raw):
            range_error(a, cfg, name)


def range_error(a, cfg: FFTConfig, name: str):
    """Raise the FFTError that names how many values of ``a`` lie outside ``cfg.input`` and the
    first of them."""
    try:  # as_raw's message names the count and the first offending index
        as_raw(a, cfg.input, f"fft input {name}")
    except Exception as exc:  # FixedPointError: re-raised as the stage's error
        raise FFTError(str(exc)) from None
    raise AssertionError("unreachable: a value was out of range")  # pragma: no cover


def check_inverse(inverse) -> bool:
    """The ``inverse`` flag as a bool; FFTError unless it is True or False."""
    if not isinstance(inverse, (bool, np.bool_)):
        raise FFTError(f"inverse must be True or False, got {inverse!r}")
    return bool(inverse)

