"""The NCC correlator's spec kernel: the data path of :mod:`hdl_models.ncc`, one position at a time.

Read this to know what the correlator computes; :func:`hdl_models.ncc.ncc` computes the same bits
faster (a per-configuration kernel, the MAC array accumulated over whole score rows, window sums
as running column sums, the rsqrt over a row in vectorizable passes, the score's barrel shift as a
constant shift) and ``tests/test_ncc.py`` holds the two equal bit for bit. Per template k and
position (i, j), as the module docstring of :mod:`hdl_models.ncc` states it:

1. ``St, Stt`` of the template; ``Sp, Spp, Stp`` of the window patch at (i, j) (exact sums);
2. ``num = n Stp - St Sp``, ``den_t = n Stt - St²``, ``den_w = n Spp - Sp²``;
3. ``(yt, kt) = rsqrt(den_t)``, ``(yw, kw) = rsqrt(den_w)`` (:func:`hdl_models.units.rsqrt.rsqrt_raw`,
   or :func:`~hdl_models.units.rsqrt.rsqrt_digits_raw` with M = R = F for ``rsqrt.algorithm`` =
   DIGIT_RECURRENCE);
4. ``c = requant(yt yw, F, F + 3 bits, norm_rounding, SATURATE)``, 0 for a flat window;
5. ``score = requant(num c, F + kt + kw - S, score_fmt, score_rounding, score_overflow)``;
6. the first maximum (row-major) and its subpixel offsets (:func:`hdl_models.ncc.subpixel_offsets`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fixedpoint.kernels import SATURATE, requant

from .contracts.ncc import CASE_COUNTS, NCCConfig, NCCResult, Subpixel, assemble_result, check_cfg, check_inputs
from .ncc import finish_case, template_sums
from .units.rsqrt import lut_for, rsqrt_unit_raw

__all__ = ["ncc_spec"]


@njit(cache=True)
def _spec_kernel(T, Wd, lut, L, steps, F, rround, digits, nround, sw, S, sround, sover, quadratic, pw, P, pround,
                 score, peak, sub, pscore, counts, sums_case, sums_pos):
    N, th, tw = T.shape
    r1, r2 = Wd.shape[1] - th + 1, Wd.shape[2] - tw + 1
    n = np.int64(th * tw)
    for k in range(N):
        t = T[k]
        w = Wd[k]
        st, stt = template_sums(t)
        den_t = n * stt - st * st
        yt, kt = rsqrt_unit_raw(den_t, 0, lut, L, steps, F, rround, digits)
        nflat = 0
        nnorm = 0
        nsat = 0
        for i in range(r1):
            for j in range(r2):
                sp = np.int64(0)
                spp = np.int64(0)
                stp = np.int64(0)
                for a in range(th):
                    for b in range(tw):
                        p = np.int64(w[i + a, j + b])
                        sp += p
                        spp += p * p
                        stp += np.int64(t[a, b]) * p
                num = n * stp - st * sp
                den = n * spp - sp * sp
                flat = den <= 0
                yw, kw = rsqrt_unit_raw(max(den, np.int64(1)), 0, lut, L, steps, F, rround, digits)
                c, o1 = requant(yt * yw, F, F + 3, True, nround, SATURATE)
                if flat:
                    c = np.int64(0)
                s, o2 = requant(num * c, F + kt + kw - S, sw, True, sround, sover)
                score[k, i, j] = s
                nflat += np.int64(flat)
                nnorm += np.int64(o1)
                nsat += np.int64(o2)
                sums_pos[k, 0, i, j] = sp
                sums_pos[k, 1, i, j] = spp
                sums_pos[k, 2, i, j] = stp
                sums_pos[k, 3, i, j] = num
                sums_pos[k, 4, i, j] = den
        finish_case(k, score[k], st, stt, den_t, nflat, nnorm, nsat, quadratic, P, pw, pround, peak, sub, pscore,
                    counts, sums_case, True)


def ncc_spec(templates_u8, windows_u8, cfg: NCCConfig | None = None, *, keep_sums: bool = False) -> NCCResult:
    """The correlator, one position at a time: the same arguments and the same result as
    :func:`hdl_models.ncc.ncc` (slow: for tests and for reading)."""
    cfg = check_cfg(cfg)
    t, w, single = check_inputs(templates_u8, windows_u8, cfg)
    N, th, tw = t.shape
    r1, r2 = w.shape[1] - th + 1, w.shape[2] - tw + 1
    score = np.empty((N, r1, r2), np.int64)
    peak = np.empty((N, 2), np.int64)
    sub = np.empty((N, 2), np.int64)
    pscore = np.empty(N, np.int64)
    counts = np.zeros((N, len(CASE_COUNTS)), np.int64)
    sums_case = np.zeros((N, 3), np.int64)
    sums_pos = np.zeros((N, 5, r1, r2), np.int64)
    rc = cfg.rsqrt
    _spec_kernel(t, w, lut_for(rc), rc.lut_bits, rc.newton_steps, rc.frac, int(rc.rounding), rc.digits,
                 int(cfg.norm_rounding),
                 cfg.score_fmt.word, cfg.score_fmt.frac, int(cfg.score_rounding), int(cfg.score_overflow),
                 cfg.subpixel is Subpixel.QUADRATIC, cfg.subpixel_fmt.word, cfg.subpixel_fmt.frac,
                 int(cfg.subpixel_rounding), score, peak, sub, pscore, counts, sums_case, sums_pos)
    return assemble_result(score, peak, sub, pscore, counts, sums_case, sums_pos, keep_sums, single,
                           cfg.score_fmt, cfg.subpixel_fmt)
