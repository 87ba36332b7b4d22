"""Bit-accurate fixed-point FFT core: 1-D and 2-D, forward and inverse.

The model of an FPGA FFT core of the LogiCORE FFT (PG109) / Intel FFT IP kind: power-of-two sizes
8..4096, configurable input and twiddle words, a quantized twiddle ROM, scaled / unscaled / block
floating point arithmetic, TRUNCATE or convergent (HALF_EVEN) rounding at the butterfly outputs,
overflow counted per transform. It returns its status beside the data, as the AMD FFT C model
does: :class:`FFTResult` carries the raw outputs, their static :class:`~fixedpoint.Format`, the
block exponent and the overflow count of every transform. Every option is one field of
:class:`~hdl_models.fft_config.FFTConfig`.

Datapath (what the RTL must reproduce bit for bit)
--------------------------------------------------
Notation: N = 2**m points; w = input word; t = ``twiddle_width``; F = t - 1; all registers are
two's complement. rho(x, k) is x / 2**k rounded by ``rounding`` (TRUNCATE: floor; HALF_EVEN: nearest,
ties to even), exactly :func:`fixedpoint.kernels.shift_round`; rho(x, 0) = x. fit(x, v) is the
overflow handling of x into a v-bit register by ``overflow`` (SATURATE or WRAP), counted when x
is out of range.

**Twiddle ROM** (built once): N/2 words per part, k = 0..N/2-1,
``C[k] = Q(cos(2 pi k / N))``, ``S[k] = Q(-sin(2 pi k / N))``, Q = quantize into s{t}.{F} by
``twiddle_rounding`` with saturation (only cos 0 = +1 saturates, to 2**F - 1; -1 = -2**F is exact).
Forward twiddle W_k = C[k] + j S[k]. The **inverse** transform uses the same ROM with conj(W_k):
the multiplier computes b * conj(W) (bit-identical to swapping re and im at the input and the
output of a forward transform). No 1/N: the inverse is unnormalized, as in the IP cores.

**1-D transform, radix-2 decimation in time** (Cooley-Tukey). The frame x[0..N-1] (w-bit re and
im) is read in bit-reversed order, y[k] = x[rev_m(k)]. Stage s = 0..m-1 has span h = 2**s; for
every group start g (a multiple of 2h) and j = 0..h-1::

    a = y[g + j],  b = y[g + j + h],  W = W_{j N / 2h}  (conj(W) for the inverse)
    P_re = b_re W_re - b_im W_im        P_im = b_re W_im + b_im W_re      exact products and sums
    A = a * 2**F                          a aligned to the binary point of P
    y[g + j]     = fit(rho(A + P, F + k_s), w_s)      (re and im separately)
    y[g + j + h] = fit(rho(A - P, F + k_s), w_s)

so every real butterfly output is one exact sum of at most w_{s-1} + t + 1 bits (a DSP48
computes it as C + A*B with C = a << F, then a second DSP subtracts the other product), rounded
**once**. There is no intermediate rounding of the product. The stage shift k_s and the width
w_s of the register the stage writes are

* SCALED: k_s = ``schedule[s]`` (0..3; default 1), w_s = w. Overflow is possible and counted.
* UNSCALED: k_s = 0, w_s = w + s + 2 (after s + 1 stages a component is below
  2**(s+1) sqrt(2) 2**(w-1), sqrt 2 times inside w_s bits: never overflows).
* BLOCK_FLOATING_POINT: w_s = w and k_s = max(0, 2 - H_s), where the headroom
  H_s = (w - 1) - bitlen(OR over the stage's w-bit input values v, re and im, of v XOR (v >> 63))
  is the number of redundant sign bits of the block's largest value, found by an OR-reduction
  while the previous stage writes (the frame's input for s = 0). A stage grows a component by at
  most (1 + sqrt 2)(1 + |W_q - W|) < 2**2, so after the shift every value stays below
  0.71 * 2**(w-1) + 1 LSB: block floating point never overflows. The block exponent is
  E = sum of k_s.

The output X[k] = y[k] is in natural order, w bits (scaled, BFP) or w + m + 1 (unscaled), and
X ~= DFT(x) * 2**-(sum of k_s). The frame's overflow count is the number of out-of-range fits
(the IP's OVFLO flag is ``count > 0``). An all-zero frame gives zeros and no shift in every mode.

**2-D transform** of an N x N frame, rows then columns:

1. Row pass: the 1-D transform of every row r (w-bit input) -> Y[r, :], w_1 bits, exponent e_r.
2. Transpose memory of w_T = ``transpose_width`` bits; with d = w_T - w_1 the pass-1 word is
   MSB-aligned: M[c, r] = Y[r, c] * 2**d (d >= 0, exact) or fit(rho(Y[r, c], -d), w_T) (d < 0,
   counted as transpose overflows).
3. Read alignment (BFP only): E_1 = max_r e_r; column-pass input U[c, r] = rho(M[c, r], E_1 - e_r).
4. Column pass: the 1-D transform of every U[c, :] (w_T-bit input, ``col_schedule``) -> Z[c, :],
   exponent e_c.
5. Output alignment (BFP only): E_2 = max_c e_c; out[r, c] = rho(Z[c, r], E_2 - e_c); the frame's
   exponent is E_1 + E_2. In scaled and unscaled mode e_r = e_c = 0 and steps 3 and 5 are identity.

**Formats.** The static output format (``FFTConfig.output_format``) has the pass's output word and
frac = input frac - (schedule shifts) + d (2-D); the block exponent is the only dynamic part:
X ~= (out_re + j out_im) * 2**-frac * 2**exponent, with X = numpy.fft.fft (fft2) of the input
values. :meth:`FFTResult.value` computes exactly that.

**Accuracy.** :func:`frontend.fft_stats.error_bound` evaluates the worst-case error bound of a
transform from its status; its derivation is there. In short, with eps the largest twiddle error
|W_q - W| of the ROM and delta the rounding error bound (1/2 LSB HALF_EVEN, 1 LSB TRUNCATE), the
l2 error after stage s obeys ||e_s|| <= 2**-k_s sqrt2 ((1 + eps) ||e_{s-1}|| + eps ||x_{s-1}||)
+ delta sqrt(2N), since an exact radix-2 stage is sqrt 2 times a unitary map (x_s: the exact,
equally scaled signal). The measured error is 10-30 % of this bound in every mode.

**Execution.** A transform's passes run through :func:`hdl_models.parallel.run`, on one thread
per :data:`SAMPLES_PER_THREAD` samples up to the setting (``NUMBA_NUM_THREADS``); the bits do not
depend on it.
"""

from __future__ import annotations

import functools

import numpy as np

from fixedpoint import Format, Overflow, Rounding, quantize
from fixedpoint.threads import threads_for

from . import fft2d_kernels as K2
from . import fft_kernels as K
from . import parallel, scratch
from .contracts.fft import (FFTArch, FFTConfig, FFTError, FFTResult, FFTScaling, check_cfg, check_input,
                             check_inverse, check_values)

__all__ = ["FFTConfig", "FFTScaling", "FFTArch", "FFTError", "FFTResult", "fft", "fft2", "twiddle_rom",
           "twiddle_error"]

_MODE = {FFTScaling.SCALED: K.SCALED, FFTScaling.UNSCALED: K.UNSCALED,
         FFTScaling.BLOCK_FLOATING_POINT: K.BFP}


# -- twiddle ROM ---------------------------------------------------------------------------------
def twiddle_rom(cfg: FFTConfig) -> tuple[np.ndarray, np.ndarray]:
    """The twiddle ROM: raw (C, S) int64 arrays of N/2 words in s{t}.{t-1}.

    C[k] = Q(cos(2 pi k/N)), S[k] = Q(-sin(2 pi k/N)), Q by ``cfg.twiddle_rounding`` with saturation.
    """
    c, s = _rom(cfg.size, cfg.twiddle_width, cfg.twiddle_rounding)
    return c.copy(), s.copy()


@functools.lru_cache(maxsize=64)
def _rom(n: int, t: int, rounding: Rounding):
    k = np.arange(n // 2)
    ang = 2.0 * np.pi * k / n
    fmt = Format(t, t - 1)
    # The ROM is generated once from float cos/sin, then quantized: it is a constant of the design.
    c = quantize(np.cos(ang), fmt, rounding, Overflow.SATURATE)
    s = quantize(-np.sin(ang), fmt, rounding, Overflow.SATURATE)
    c.flags.writeable = False
    s.flags.writeable = False
    return c, s


def twiddle_error(cfg: FFTConfig) -> float:
    """Largest |W_q - W| over the ROM (in units of 1), the eps of the error bound."""
    c, s = _rom(cfg.size, cfg.twiddle_width, cfg.twiddle_rounding)
    k = np.arange(cfg.size // 2)
    ang = 2.0 * np.pi * k / cfg.size
    F = cfg.twiddle_width - 1
    return float(np.max(np.hypot(np.ldexp(c.astype(np.float64), -F) - np.cos(ang),
                                 np.ldexp(s.astype(np.float64), -F) + np.sin(ang))))


def _rev(m: int) -> np.ndarray:
    n = 1 << m
    r = np.zeros(n, dtype=np.int64)
    for b in range(m):
        r |= ((np.arange(n) >> b) & 1) << (m - 1 - b)
    return r


def _zs(m: int) -> int:
    # the first half of the stages run in z order (long contiguous runs there), the rest in y order
    return (m + 1) // 2


@functools.lru_cache(maxsize=64)
def twiddle_tables(n: int, t: int, rounding: Rounding, inverse: bool):
    """Twiddles of every butterfly of every stage in the kernel's loop order, and the bit reversal.

    Row s of the [m, N/2] tables is stage s (h = 2**s, D = N/2h): in z order (s < zs) block b of
    D butterflies uses W_{rev_s(b) D}; in y order group g's butterfly j uses W_{j D}. The inverse
    holds conj(W): the same integers the multiplier's b * conj(W) uses (a +2**F imaginary part is
    never stored in the ROM, it only appears inside the product).
    """
    c, s = _rom(n, t, rounding)
    m = n.bit_length() - 1
    zs = _zs(m)
    twr = np.empty((m, n // 2), np.int64)
    twi = np.empty((m, n // 2), np.int64)
    sign = -1 if inverse else 1
    for st in range(m):
        h = 1 << st
        d = n // (2 * h)
        if st < zs:
            k = np.repeat(_rev(st)[np.arange(h)] * d if st else np.zeros(1, np.int64), d)
        else:
            k = np.tile(np.arange(h) * d, d)
        twr[st] = c[k]
        twi[st] = sign * s[k]
    rev = _rev(m)
    for a in (twr, twi, rev):
        a.flags.writeable = False
    return twr, twi, rev


@functools.lru_cache(maxsize=64)
def _ctables(n: int, t: int, rounding: Rounding, inverse: bool):
    """Compact twiddle tables of the fast stage loops: the h = 2**s distinct twiddles of stage s at
    [h - 1, 2h - 1) of one flat array (N - 1 words): in z order (s < zs) the twiddle of block b,
    W_{rev_s(b) D}, in y order that of butterfly j, W_{j D} (D = N/2h) - the values of the rows of
    :func:`twiddle_tables`, each stored once. int32 when a (conjugated) twiddle fits it, so that the
    multiplier is a 32 x 32 -> 64 bit product."""
    c, s = _rom(n, t, rounding)
    m = n.bit_length() - 1
    zs = _zs(m)
    dt = np.int32 if t <= 31 else np.int64  # conj(-2**F) = +2**F needs t + 1 bits
    cwr = np.zeros(max(n - 1, 1), dt)
    cwi = np.zeros(max(n - 1, 1), dt)
    sign = -1 if inverse else 1
    for st in range(m):
        h = 1 << st
        d = n // (2 * h)
        k = (_rev(st)[np.arange(h)] if st < zs else np.arange(h)) * d
        cwr[h - 1:2 * h - 1] = c[k]
        cwi[h - 1:2 * h - 1] = sign * s[k]
    for a in (cwr, cwi):
        a.flags.writeable = False
    return cwr, cwi


def kernel_tables(cfg: FFTConfig, inverse: bool) -> tuple:
    """The constant arguments every frame kernel takes after the stage count m, in order:
    (zs, rev, cwr, cwi, twr, twi, F, mode) - the z-order stage count, the bit reversal, the compact
    and full twiddle tables of the direction, the twiddle frac F and the scaling mode."""
    n = cfg.size
    twr, twi, rev = twiddle_tables(n, cfg.twiddle_width, cfg.twiddle_rounding, inverse)
    cwr, cwi = _ctables(n, cfg.twiddle_width, cfg.twiddle_rounding, inverse)
    return _zs(cfg.stages), rev, cwr, cwi, twr, twi, cfg.twiddle_width - 1, _MODE[cfg.scaling]


def frame_exponents(totals: np.ndarray, cfg: FFTConfig) -> np.ndarray:
    """The block exponents of frames from their summed stage shifts: the sums in
    BLOCK_FLOATING_POINT, zeros in the other modes (whose shifts the format already counts)."""
    return totals if cfg.scaling == FFTScaling.BLOCK_FLOATING_POINT else np.zeros_like(totals)


def transpose_dtype(cfg: FFTConfig):
    """Word type of a transpose memory: int32 when ``transpose_width`` fits it, else int64."""
    return np.int32 if cfg.transpose_width <= 32 else np.int64


def check_out_dtype(out_dtype, cfg: FFTConfig):
    """``out_dtype`` of a 2-D transform: int64, or int32 when ``cfg.output_format(2)`` fits it
    (the same bits); FFTError otherwise."""
    dt = np.dtype(out_dtype)
    if dt == np.int64 or (dt == np.int32 and cfg.output_format(2).word <= 32):
        return dt
    raise FFTError(f"out_dtype {dt} cannot hold the outputs ({cfg.output_format(2)}): use int64"
                   + (" or int32" if cfg.output_format(2).word <= 32 else ""))


def storage_proto(scaling: FFTScaling, w: int, m: int):
    """The ``proto`` of the stage kernels of a pass: a (1,) int32 array when every register of the
    pass (its w-bit input and every stage's output) has at most 32 bits - the kernels then use
    32 x 32 -> 64 bit multiplies - else int64 (see fft_kernels.frame_fast)."""
    widest = w + m + 1 if scaling == FFTScaling.UNSCALED else w
    return np.zeros(1, np.int32 if widest <= 32 else np.int64)



def _raise_if_out_of_range(counts: np.ndarray, re, im, cfg: FFTConfig) -> None:
    """The kernels flag a frame whose input does not fit ``cfg.input`` with a count of -1."""
    if counts.size and int(counts.min()) < 0:
        check_values(re, im, cfg)
        raise FFTError(f"fft input does not fit {cfg.input}")  # pragma: no cover


#: Samples of a transform that pay for a thread (:func:`hdl_models.parallel.run`): handing work
#: to another thread costs more than a small FFT takes, and far more when another process holds
#: the other core; below 2**17 samples a transform runs on the calling thread alone.
SAMPLES_PER_THREAD = 1 << 16


def align_args(sa: np.ndarray, rnd: int):
    """(sa, ca, ma) of fft2d_kernels.rnd_var for the right shifts ``sa`` >= 0 under rounding ``rnd``."""
    sa = np.ascontiguousarray(sa, dtype=np.int64)
    if rnd == int(Rounding.HALF_EVEN):
        pos = sa > 0
        ca = np.where(pos, (np.int64(1) << np.maximum(sa - 1, 0)) - 1, 0).astype(np.int64)
        ma = pos.astype(np.int64)
    else:
        ca = np.zeros_like(sa)
        ma = np.zeros_like(sa)
    return sa, ca, ma


def _run_pass(re2d, im2d, cfg: FFTConfig, w: int, sched, inverse: bool):
    """1-D transforms of every row of [frames, N] int64 arrays, in place. Returns (counts, totals, shifts)."""
    m = cfg.stages
    nf = re2d.shape[0]
    counts = np.zeros(nf, np.int64)
    totals = np.zeros(nf, np.int64)
    shifts = np.zeros((nf, m), np.int64)
    parallel.run(K.frames_block, nf, re2d, im2d, storage_proto(cfg.scaling, w, m), m, *kernel_tables(cfg, bool(inverse)),
                 np.asarray(sched, dtype=np.int64), w, int(cfg.rounding), int(cfg.overflow), counts, totals, shifts,
                 per_thread=SAMPLES_PER_THREAD, work=re2d.size)
    return counts, totals, shifts


# -- public transforms ---------------------------------------------------------------------------
def fft(re, im, cfg: FFTConfig, inverse: bool = False) -> FFTResult:
    """Bit-accurate 1-D FFT (or unnormalized inverse) along the last axis.

    Parameters
    ----------
    re, im : int arrays, shape (..., N)
        Raw input samples in ``cfg.input`` (N = ``cfg.size``); leading axes are independent
        transforms (frames), each with its own block exponent and overflow count.
    cfg : FFTConfig
    inverse : bool
        Unnormalized inverse DFT (conjugate twiddles) instead of the forward DFT.

    Returns
    -------
    FFTResult with raw int64 outputs in ``cfg.output_format(1)``; ``exponent`` and ``overflow``
    have the batch shape, ``stage_shifts`` [..., m].
    """
    with threads_for(int(np.size(re)), SAMPLES_PER_THREAD):
        return _fft(re, im, cfg, inverse)


def fft2(re, im, cfg: FFTConfig, inverse: bool = False, *, trace: bool = False) -> FFTResult:
    """Bit-accurate 2-D FFT (or unnormalized inverse) over the last two axes: rows, then columns.

    Parameters
    ----------
    re, im : int arrays, shape (..., N, N)
        Raw input samples in ``cfg.input``; leading axes are independent frames.
    cfg : FFTConfig
    inverse : bool
        Unnormalized inverse 2-D DFT.
    trace : bool
        Also return the row-pass output and the column-pass input in ``result.trace``.

    Returns
    -------
    FFTResult with raw int64 outputs in ``cfg.output_format(2)``, natural order [..., N, N];
    ``exponent`` (E_1 + E_2) and ``overflow`` per frame; row/column exponents and stage shifts.
    """
    with threads_for(int(np.size(re)), SAMPLES_PER_THREAD):
        return fft2_core(re, im, cfg, inverse, trace=trace)


def _fft(re, im, cfg: FFTConfig, inverse: bool = False) -> FFTResult:
    """The body of :func:`fft` (inputs not yet checked)."""
    cfg = check_cfg(cfg)
    inverse = check_inverse(inverse)
    xr, xi = check_input(re, im, cfg, 1)
    shape = xr.shape
    n = cfg.size
    yr = np.array(xr.reshape(-1, n), dtype=np.int64, order="C", copy=True)
    yi = np.array(xi.reshape(-1, n), dtype=np.int64, order="C", copy=True)
    counts, totals, shifts = _run_pass(yr, yi, cfg, cfg.input.word, cfg.row_schedule(), inverse)
    _raise_if_out_of_range(counts, xr, xi, cfg)
    exponent = frame_exponents(totals, cfg).reshape(shape[:-1])
    counts = counts.reshape(shape[:-1])
    status = {"scaling": cfg.scaling.name, "size": n, "inverse": inverse,
              "overflow": {"row_pass": int(counts.sum())},
              "exponent": {"min": int(exponent.min()) if exponent.size else 0,
                           "max": int(exponent.max()) if exponent.size else 0}}
    return FFTResult(yr.reshape(shape), yi.reshape(shape), cfg.output_format(1), exponent, counts, status,
                     stage_shifts=shifts.reshape(shape[:-1] + (cfg.stages,)))


def fft2_core(re, im, cfg: FFTConfig, inverse: bool = False, *, trace: bool = False, out_dtype=np.int64,
              real_only: bool = False, raw: bool = False, rows: int | None = None) -> FFTResult:
    """The body of :func:`fft2` (inputs not yet checked), with storage options.

    For the matcher (:mod:`hdl_models.fft_match`), bits unchanged: ``out_dtype`` int32 stores the
    outputs in 32-bit words (when ``cfg.output_format(2)`` fits them), ``real_only`` skips writing
    the imaginary output (``im`` is then an empty array), ``raw`` takes C-contiguous int32/int64
    inputs of the right shape as they are (no int64 copy; their range is still checked).
    ``rows`` (with ``raw``): the inputs are [..., rows, N], the first rows of frames whose other
    rows are zero (a template at the top of a zero frame; trace off)."""
    cfg = check_cfg(cfg)
    inverse = check_inverse(inverse)
    if raw:
        xr, xi = re, im
    else:
        xr, xi = check_input(re, im, cfg, 2)
    n = cfg.size
    if rows is not None:
        if not raw or trace or not 0 < rows <= n or xr.shape[-2:] != (rows, n) or xi.shape != xr.shape:
            raise AssertionError("rows needs raw [..., rows, N] inputs and no trace")  # pragma: no cover
    shape = xr.shape[:-2] + (n, n)
    batch = shape[:-2]
    m = cfg.stages
    nf = int(np.prod(batch, dtype=np.int64))
    rnd, ovf = int(cfg.rounding), int(cfg.overflow)
    out_dtype = check_out_dtype(out_dtype, cfg)

    p1 = cfg.pass1_format()
    tfmt = cfg.transpose_format()
    d = cfg.transpose_width - p1.word
    zs, rev, cwr, cwi, twr, twi, F, mode = kernel_tables(cfg, inverse)
    x3r = xr.reshape(nf, xr.shape[-2], n)
    x3i = xi.reshape(nf, xr.shape[-2], n)
    empty = np.zeros((0, 0, 0), np.int64)

    # 1.-2. row pass, written straight into the transpose memory M (panels of B columns, see
    # fft2d_kernels); its words are int32 when the transpose memory is at most 32 bits wide
    tdt = transpose_dtype(cfg)
    cproto = storage_proto(cfg.scaling, cfg.transpose_width, m)  # the column pass's storage type
    B = min(n, 64 // max(np.dtype(tdt).itemsize, cproto.itemsize))
    mr, mi = scratch.take((nf, n // B, n, B), tdt), scratch.take((nf, n // B, n, B), tdt)
    yr, yi = (np.empty((nf, n, n), np.int64), np.empty((nf, n, n), np.int64)) if trace else (empty, empty)
    c1 = np.zeros(nf * n, np.int64)
    ct = np.zeros(nf * n, np.int64)
    t1 = np.zeros(nf * n, np.int64)
    s1 = np.zeros((nf * n, m), np.int64)
    parallel.run(K2.row_block, nf * (n // min(K2.G, n)), x3r, x3i, mr, mi, yr, yi, trace,
                 storage_proto(cfg.scaling, cfg.input.word, m), m, zs, rev, cwr, cwi, twr, twi, F, mode,
                 np.asarray(cfg.row_schedule(), np.int64), cfg.input.word, rnd, ovf, d, cfg.transpose_width, c1, ct,
                 t1, s1, per_thread=SAMPLES_PER_THREAD, work=nf * n * n)
    _raise_if_out_of_range(c1, xr, xi, cfg)
    er = frame_exponents(t1, cfg).reshape(nf, n)
    e1 = er.max(axis=1) if n else np.zeros(nf, np.int64)

    # 3.-4. aligned read of M, column pass into panels Z of the column pass's storage type
    zr, zi = scratch.take((nf, n // B, n, B), cproto.dtype), scratch.take((nf, n // B, n, B), cproto.dtype)
    ur, ui = (np.empty((nf, n, n), np.int64), np.empty((nf, n, n), np.int64)) if trace else (empty, empty)
    c2 = np.zeros(nf * n, np.int64)
    t2 = np.zeros(nf * n, np.int64)
    s2 = np.zeros((nf * n, m), np.int64)
    parallel.run(K2.col_block, nf * (n // B), mr, mi, zr, zi, ur, ui, trace, *align_args(e1[:, None] - er, rnd),
                 cproto, m, zs, rev, cwr, cwi, twr, twi, F, mode, np.asarray(cfg.column_schedule(), np.int64),
                 cfg.transpose_width, rnd, ovf, c2, t2, s2, per_thread=SAMPLES_PER_THREAD, work=nf * n * n)
    scratch.give_back(mr, mi)
    ec = frame_exponents(t2, cfg).reshape(nf, n)
    e2 = ec.max(axis=1) if n else np.zeros(nf, np.int64)
    # 5. natural layout, every column aligned to the frame's exponent (only BFP has any shift)
    outr = np.empty((nf, n, n), out_dtype)
    outi = np.empty((0, 0, 0) if real_only else (nf, n, n), out_dtype)
    parallel.run(K2.align_block, nf * n, zr, zi, outr, outi, *align_args(e2[:, None] - ec, rnd),
                 per_thread=SAMPLES_PER_THREAD, work=nf * n * n)
    scratch.give_back(zr, zi)
    tr = {}
    if trace:
        tr = {"row_re": yr.reshape(shape), "row_im": yi.reshape(shape), "row_format": p1,
              "col_in_re": ur.reshape(shape), "col_in_im": ui.reshape(shape), "col_in_format": tfmt}
    ct = ct.reshape(nf, n).sum(axis=1)
    counts = c1.reshape(nf, n).sum(axis=1) + ct + c2.reshape(nf, n).sum(axis=1)
    exponent = (e1 + e2).reshape(batch)
    status = {"scaling": cfg.scaling.name, "size": n, "inverse": inverse,
              "overflow": {"row_pass": int(c1.sum()), "transpose": int(ct.sum()), "col_pass": int(c2.sum())},
              "exponent": {"min": int(exponent.min()) if exponent.size else 0,
                           "max": int(exponent.max()) if exponent.size else 0}}
    return FFTResult(outr.reshape(shape), outi if real_only else outi.reshape(shape), cfg.output_format(2), exponent, counts.reshape(batch),
                     status, stage_shifts=s1.reshape(batch + (n, m)), col_stage_shifts=s2.reshape(batch + (n, m)),
                     row_exponent=er.reshape(batch + (n,)), col_exponent=ec.reshape(batch + (n,)), trace=tr)
