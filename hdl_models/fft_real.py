"""Bit-accurate real-signal 2-D FFT: two real rows per complex frame, the half spectrum, and back.

The FFT map matcher transforms only real images (the map and the template) and reads only the real
part of its correlation. A hardware design that knows it halves its FFT work, as FPGA real-signal
FFTs do (the "two N-point real FFTs with one complex FFT" packing of TI SPRA291 and of Xilinx's
real-FFT application notes): the row pass carries two real rows in one complex frame and splits
its spectrum into the two rows' half spectra, the column pass runs on the N/2 + 1 columns a real
signal's spectrum does not repeat (bins N/2+1..N-1 are conjugates), and the inverse packs two
Hermitian rows into one complex frame whose real and imaginary outputs are two real rows. This is
:class:`~hdl_models.fft_config.FFTMatchConfig` ``real_fft``; the core's options are those of
:class:`~hdl_models.fft_config.FFTConfig`, and each 1-D frame is the core's frame
(:mod:`hdl_models.fft`, same ROM, stages, rounding, scaling and overflow handling).

Datapath (what the RTL must reproduce bit for bit)
--------------------------------------------------
N = 2**m, w = ``input.word``, w_1 = ``pass1_format().word``, w_T = ``transpose_width``,
d = w_T - w_1; rho and fit as in :mod:`hdl_models.fft`; e: a frame's summed stage shifts (BFP;
0 in the other modes).

**Forward**, real input x[r, c] (w-bit raw; rows from R on are zero), output the half plane:

1. Row pass, frames j = 0..N/2-1: z_j = x[2j] + i x[2j+1], the core's 1-D transform (row
   schedule) -> Z_j (w_1 bits), exponent e_j for both rows.
2. Split, k = 0..N/2, k' = -k mod N, exactly: S_2j[k] = Z_j[k] + conj Z_j[k'] and
   S_2j+1[k] = -i (Z_j[k] - conj Z_j[k']), i.e. twice the rows' spectra X_2j[k], X_2j+1[k];
   into the transpose memory M[k, r] = fit(rho(S_r[k], 1 - d), w_T) (counted as transpose
   overflows; an exact S << (d - 1) when d >= 1). M has the full transform's format.
3. Read alignment: E_1 = max_j e_j; U[k, r] = rho(M[k, r], E_1 - e_(r div 2)).
4. Column pass, k = 0..N/2: the 1-D transform of U[k, :] (w_T bits, column schedule) -> Y[k, :],
   exponent e_k.
5. Output alignment: E_2 = max_k e_k; out[k, r] = rho(Y[k, r], E_2 - e_k), exponent E_1 + E_2,
   format ``output_format(2)``: out[k, r] ~= X[r, k] 2**(exponent - frac) for k <= N/2, X the
   2-D DFT of x. Stored bin-major ([N/2 + 1, N], the column pass's output order).

**Inverse**, input a half plane P[k, r] (bin-major, w-bit raw), output real rows:

A. Pass A, frames k = 0..N/2: the 1-D inverse of P[k, :] over r (row schedule) -> G[k, y]
   (w_1 bits), exponent e_k; into the transpose memory as the full transform's step 2:
   M[y, k] = G[k, y] 2**d (d >= 0) or fit(rho(G[k, y], -d), w_T).
B. Pack, for output frames j (rows a = 2j, b = 2j + 1), E_A = max_k e_k, s_k = 1 + E_A - e_k:
   V_j[q] = fit(rho(G_a[q] + i G_b[q], s_q), w_T) for q <= N/2, and for q > N/2 the same of
   conj G_a[N-q] + i conj G_b[N-q] (each component one exact sum of two memory words, rounded
   once: re(V[q]) = rho(Ma_re - Mb_im, s), im(V[q]) = rho(Ma_im + Mb_re, s), with the signs of
   Ma_im and Mb_im flipped for q > N/2); the imaginary parts of bins 0 and N/2 are dropped (a real
   row has none). Overflows counted as ``pack``.
C. Pass B: the 1-D inverse of V_j (w_T bits, column schedule) -> v_j, exponent e_j + 1 (the pack's
   halving); E_B = max_j (e_j + 1); row a = rho(re v_j, E_B - e_j - 1), row b the same of im v_j.
   Only the frames of the rows asked for run (the matcher reads rows 0..M-T), and E_B is their
   maximum. Exponent E_A + E_B (the halving included in every mode), format ``output_format(2)``:
   out[y, x] ~= (N**2 IDFT2 of the Hermitian extension of P)[y, x] 2**(exponent - frac).

Execution as in :mod:`hdl_models.fft`: every pass through :func:`hdl_models.parallel.run`, the bits
independent of the thread count. The oracle the tests hold it to is a plain-integer evaluation
of the steps above (``tests/test_fft_real.py``).
"""

from __future__ import annotations

import numpy as np

from fixedpoint.threads import threads_for

from . import fft_real_kernels as KR
from . import parallel, scratch
from .contracts.fft import FFTConfig, FFTError, FFTResult, check_cfg, check_values, range_error
from .fft import (SAMPLES_PER_THREAD, align_args, check_out_dtype, frame_exponents, kernel_tables, storage_proto,
                  transpose_dtype)

__all__ = ["rfft2", "irfft2", "half_width"]


def half_width(n: int) -> int:
    """Bins of a real signal's half spectrum: N/2 + 1."""
    return n // 2 + 1


def _panel(n: int, dtype) -> int:
    """Columns per panel of a transpose memory of ``dtype`` words (one 64-byte line per row)."""
    return min(n, 64 // np.dtype(dtype).itemsize)


def _design(cfg: FFTConfig, inverse: bool):
    """(N, m, N/2 + 1, rounding, overflow, the kernels' tables, d = w_T - w_1, the transpose
    memory's word type) of a transform."""
    return (cfg.size, cfg.stages, half_width(cfg.size), int(cfg.rounding), int(cfg.overflow),
            kernel_tables(cfg, inverse), cfg.transpose_width - cfg.pass1_format().word, transpose_dtype(cfg))


def _check_raw(a, cfg: FFTConfig, where: str, shape_ok, shape: str) -> np.ndarray:
    """``a`` as a C-contiguous int32/int64 array, or FFTError naming ``where`` unless it holds
    integers and ``shape_ok(a.shape)`` (``shape``: what it must be, in the message)."""
    a = np.asarray(a)
    if a.dtype.kind not in "iu":
        raise FFTError(f"{where} must hold raw integers in {cfg.input}, got dtype {a.dtype}")
    if not shape_ok(a.shape):
        raise FFTError(f"{where} shape {a.shape}: must be {shape}")
    if a.dtype not in (np.int32, np.int64):  # (one kernel specialization per word type)
        a = a.astype(np.int64)
    return np.ascontiguousarray(a)


def rfft2(x, cfg: FFTConfig, *, out_dtype=np.int64) -> FFTResult:
    """Bit-accurate 2-D FFT of a real frame: its half spectrum, bin-major.

    Parameters
    ----------
    x : int array [R, N]
        Raw real samples in ``cfg.input``: the first R <= N rows of an N x N frame whose other rows
        are zero (a template at the top of a zero frame needs only its own rows).
    cfg : FFTConfig
    out_dtype : int32 or int64
        Storage of the outputs (int32 only when ``cfg.output_format(2)`` fits it; the same bits).

    Raises
    ------
    FFTError: a non-integer input, a wrong shape, a value outside ``cfg.input``, an out_dtype
    that cannot hold the outputs.

    Returns
    -------
    FFTResult: ``re, im`` [N/2 + 1, N] with re[k, r] + j im[k, r] ~= X[r, k] 2**(exponent - frac)
    (``fmt`` = ``cfg.output_format(2)``); ``exponent``, ``overflow`` scalars; ``row_exponent``
    [N/2] (per packed row pair), ``col_exponent`` [N/2 + 1]; ``status["overflow"]`` per block.
    """
    cfg = check_cfg(cfg)
    n = cfg.size
    x = _check_raw(x, cfg, "rfft2 input x", lambda s: len(s) == 2 and s[1] == n and 0 < s[0] <= n,
                   f"[R, N], 0 < R <= N = fft.size = {n}")
    out_dtype = check_out_dtype(out_dtype, cfg)
    with threads_for(n ** 2 // 2, SAMPLES_PER_THREAD):
        return _rfft2(x, cfg, out_dtype)


def _rfft2(x: np.ndarray, cfg: FFTConfig, out_dtype) -> FFTResult:
    n, m, hp, rnd, ovf, tab, d, tdt = _design(cfg, False)
    work = n * n // 2
    # 1.-2. packed row pass and split into the transpose memory (panels of B bins)
    B = _panel(n, tdt)
    mr, mi = scratch.take((hp // B + 1, n, B), tdt), scratch.take((hp // B + 1, n, B), tdt)
    nj = n // 2
    c1, ct, t1 = np.zeros(nj, np.int64), np.zeros(nj, np.int64), np.zeros(nj, np.int64)
    s1 = np.zeros((nj, m), np.int64)
    parallel.run(KR.split_rows_block, nj // min(KR.GF, nj), x, np.zeros(n, x.dtype), mr, mi,
                 storage_proto(cfg.scaling, cfg.input.word, m), m, *tab, np.asarray(cfg.row_schedule(), np.int64),
                 cfg.input.word, rnd, ovf, 1 - d, cfg.transpose_width, c1, ct, t1, s1, work=work,
                 per_thread=SAMPLES_PER_THREAD)
    if c1.size and int(c1.min()) < 0:
        scratch.give_back(mr, mi)
        range_error(x, cfg, "x")
    er = frame_exponents(t1, cfg)
    e1 = int(er.max())

    # 3.-4. aligned read, column pass on the N/2 + 1 bins
    yr, yi = scratch.take((hp, n), np.int64), scratch.take((hp, n), np.int64)
    c2, t2 = np.zeros(hp, np.int64), np.zeros(hp, np.int64)
    s2 = np.zeros((hp, m), np.int64)
    # the rows of the frames past x's rows are zeros, which the row pass did not write (in whole
    # groups); an odd last row's partner is not: its split holds the frame's rounding residue
    nrows = x.shape[0] + (x.shape[0] & 1)
    parallel.run(KR.half_cols_block, hp, mr, mi, nrows, yr, yi, *align_args(np.repeat(e1 - er, 2), rnd),
                 storage_proto(cfg.scaling, cfg.transpose_width, m), m, *tab,
                 np.asarray(cfg.column_schedule(), np.int64), cfg.transpose_width, rnd, ovf, c2, t2, s2, work=work,
                 per_thread=SAMPLES_PER_THREAD)
    scratch.give_back(mr, mi)
    ec = frame_exponents(t2, cfg)
    e2 = int(ec.max())

    # 5. every bin's column aligned to the frame's exponent
    outr, outi = np.empty((hp, n), out_dtype), np.empty((hp, n), out_dtype)
    parallel.run(KR.align_rows_block, hp, yr, yi, outr, outi, *align_args(e2 - ec, rnd), work=work,
                 per_thread=SAMPLES_PER_THREAD)
    scratch.give_back(yr, yi)
    counts = {"row_pass": int(c1.sum()), "transpose": int(ct.sum()), "col_pass": int(c2.sum())}
    return _result(outr, outi, cfg, e1 + e2, counts, s1, s2, er, ec, inverse=False)


def irfft2(re, im, cfg: FFTConfig, rows: int | None = None, *, out_dtype=np.int64) -> FFTResult:
    """Bit-accurate inverse 2-D FFT of a half spectrum to real rows (unnormalized, as the core).

    Parameters
    ----------
    re, im : int arrays [N/2 + 1, N]
        Raw half plane in ``cfg.input``, bin-major as :func:`rfft2` returns it: element [k, r] is
        bin (r, k) of a spectrum whose bins k > N/2 are the conjugates of its bins N - k.
    cfg : FFTConfig
    rows : int, optional
        Output rows 0..rows-1 only (default N): the frames of the other rows do not run.
    out_dtype : int32 or int64
        As :func:`rfft2`'s.

    Returns
    -------
    FFTResult: ``re`` [rows, N] real output (``im`` empty), out ~= x 2**(exponent - frac), x the
    unnormalized inverse DFT (N**2 times numpy's ``irfft2``); ``row_exponent`` [N/2 + 1] (pass
    A), ``col_exponent`` per packed output row pair (pass B, the halving included).
    """
    cfg = check_cfg(cfg)
    n = cfg.size
    rows = n if rows is None else rows
    if isinstance(rows, bool) or not isinstance(rows, (int, np.integer)) or not 0 < rows <= n:
        raise FFTError(f"irfft2 rows must be an integer in 1..{n}, got {rows!r}")
    hp = half_width(n)
    arrs = [_check_raw(a, cfg, f"irfft2 input {name}", lambda s: s == (hp, n), f"[N/2 + 1, N] = [{hp}, {n}]")
            for name, a in (("re", re), ("im", im))]
    out_dtype = check_out_dtype(out_dtype, cfg)
    with threads_for(n * n // 2, SAMPLES_PER_THREAD):
        return _irfft2(arrs[0], arrs[1], cfg, int(rows), out_dtype)


def _irfft2(xr: np.ndarray, xi: np.ndarray, cfg: FFTConfig, rows: int, out_dtype) -> FFTResult:
    n, m, hp, rnd, ovf, tab, d, tdt = _design(cfg, True)
    work = n * n // 2
    # A. pass A over the bins, into the transpose memory (panels of B output rows)
    B = _panel(n, tdt)
    qr, qi = scratch.take((n // B, hp, B), tdt), scratch.take((n // B, hp, B), tdt)
    c1, ct, t1 = np.zeros(hp, np.int64), np.zeros(hp, np.int64), np.zeros(hp, np.int64)
    s1 = np.zeros((hp, m), np.int64)
    parallel.run(KR.spectrum_rows_block, hp, xr, xi, qr, qi, storage_proto(cfg.scaling, cfg.input.word, m), m, *tab,
                 np.asarray(cfg.row_schedule(), np.int64), cfg.input.word, rnd, ovf, d, cfg.transpose_width, c1, ct,
                 t1, s1, work=work, per_thread=SAMPLES_PER_THREAD)
    if int(c1.min()) < 0:
        scratch.give_back(qr, qi)
        check_values(xr, xi, cfg)
        raise AssertionError("a frame was flagged out of range but every value fits")  # pragma: no cover
    ea = frame_exponents(t1, cfg)
    e_a = int(ea.max())

    # B.-C. pack two Hermitian rows per frame, pass B on the frames of the rows asked for
    nj = (rows + 1) // 2
    raw = scratch.take((rows, n), np.int64)
    c2, cp, t2 = np.zeros(nj, np.int64), np.zeros(nj, np.int64), np.zeros(nj, np.int64)
    s2 = np.zeros((nj, m), np.int64)
    parallel.run(KR.pack_rows_block, nj, qr, qi, raw, *align_args(1 + e_a - ea, rnd),
                 storage_proto(cfg.scaling, cfg.transpose_width, m), m, *tab,
                 np.asarray(cfg.column_schedule(), np.int64), cfg.transpose_width, rnd, ovf, c2, cp, t2, s2,
                 work=rows * n, per_thread=SAMPLES_PER_THREAD)
    scratch.give_back(qr, qi)
    eb = frame_exponents(t2, cfg) + 1
    e_b = int(eb.max())
    out = np.empty((rows, n), out_dtype)
    parallel.run(KR.align_rows_block, rows, raw, raw[:0], out, np.zeros((0, 0), out_dtype),
                 *align_args(np.repeat(e_b - eb, 2)[:rows], rnd), work=rows * n, per_thread=SAMPLES_PER_THREAD)
    scratch.give_back(raw)
    counts = {"row_pass": int(c1.sum()), "transpose": int(ct.sum()), "pack": int(cp.sum()), "col_pass": int(c2.sum())}
    return _result(out, np.zeros((0, 0), out_dtype), cfg, e_a + e_b, counts, s1, s2, ea, eb, inverse=True)


def _result(re, im, cfg: FFTConfig, exponent: int, counts: dict, s1, s2, er, ec, inverse: bool) -> FFTResult:
    status = {"scaling": cfg.scaling.name, "size": cfg.size, "inverse": inverse, "real": True,
              "overflow": counts, "exponent": {"min": exponent, "max": exponent}}
    return FFTResult(re, im, cfg.output_format(2), np.int64(exponent), np.int64(sum(counts.values())), status,
                     stage_shifts=s1, col_stage_shifts=s2, row_exponent=er, col_exponent=ec)
