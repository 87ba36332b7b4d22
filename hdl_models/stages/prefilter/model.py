"""The coarse template pre-filter, bit-accurate (raw integers; the data path of :mod:`.contract`).

What the RTL must reproduce for one T x T template (two passes over a template buffer):

1. ``x = ROM[g]`` (``ln(1 + g)`` in ``log_frac`` bits) or ``x = g`` for the plain DoG.
2. Per blur (inner, outer): the row pass ``Σ_i q_i x[r, c + i]`` (reflect-101), dropping
   ``coef_frac - guard_bits`` LSBs by ``rounding``; the column pass ``Σ_i q_i row[r + i, c]``,
   dropping ``coef_frac``. ``q`` are the integer taps of :func:`~.contract.kernel_taps`.
3. ``d = inner - outer``; during the pass ``S = Σ d``, ``Q = Σ d²`` (exact).
4. Between the passes: ``D = n Q - S²``; ``G = round(c n y 2**(gain_frac - F - k - C_FRAC))``
   with ``(y, k)`` the rsqrt unit's ``D**-1/2 ≈ y 2**-F 2**-k``; ``D = 0`` (a flat template) gives
   ``G = 0``.
5. Second pass: ``128 + round(d G 2**-gain_frac)``, saturated to 0..255 (counted).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fixedpoint.kernels import SATURATE, fit, shift_round

from ...units.rsqrt import rsqrt
from ...shared_kernels import reflect101
from .contract import (C_FRAC, FilterShape, PrefilterConfig, PrefilterError, PrefilterResult, check_template,
                       kernel_taps, log_rom)

__all__ = ["prefilter", "prefilter_datapath", "prefilter_raw", "gain_constant"]


@njit(cache=True)
def _blur(x, q, shift_rows, shift_cols, rounding):
    """The separable blur of ``x`` (H, W) int64 with taps ``q``: rows, cast, columns, cast."""
    H, W = x.shape
    r = len(q) // 2
    rows = np.empty((H, W), np.int64)
    for i in range(H):
        for j in range(W):
            acc = np.int64(0)
            for t in range(-r, r + 1):
                acc += q[t + r] * x[i, reflect101(j + t, W)]
            rows[i, j] = shift_round(acc, shift_rows, rounding)
    out = np.empty((H, W), np.int64)
    for i in range(H):
        for j in range(W):
            acc = np.int64(0)
            for t in range(-r, r + 1):
                acc += q[t + r] * rows[reflect101(i + t, H), j]
            out[i, j] = shift_round(acc, shift_cols, rounding)
    return out


@njit(cache=True)
def _output(d, gain, gain_frac, rounding, out):
    """Second pass: ``128 + round(d gain 2**-gain_frac)`` saturated to u8 into ``out``; returns
    the number of saturated pixels."""
    over = 0
    H, W = d.shape
    for i in range(H):
        for j in range(W):
            v, o = fit(np.int64(128) + shift_round(d[i, j] * gain, gain_frac, rounding), 8, False, SATURATE)
            out[i, j] = v
            over += np.int64(o)
    return over


def gain_constant(clip_sigma: float) -> int:
    """The engine's constant ``c = round(127 / clip_sigma 2**C_FRAC)`` (a register the host loads)."""
    return int(np.floor(127.0 / clip_sigma * (1 << C_FRAC) + 0.5))


def _trim(q: np.ndarray) -> np.ndarray:
    """Taps without the zero pairs at both ends (a kernel shorter than the engine's line buffers)."""
    q = np.asarray(q, np.int64).reshape(-1)
    while len(q) > 1 and q[0] == 0 and q[-1] == 0:
        q = q[1:-1]
    return np.ascontiguousarray(q)


def prefilter_raw(template, cfg: PrefilterConfig, taps_inner, taps_outer, c: int, log: bool) -> dict:
    """The engine with its coefficient registers loaded: taps (2 r + 1,) of each blur (``coef_frac``
    bits, zero-padded symmetric up to ``2 max_radius_px + 1``), the gain constant ``c``, the log
    mode bit. Every register of one template: ``x``, ``inner``, ``outer``, ``d`` (T, T) int64, the
    statistics ``S, Q, D``, the gain ``G``, ``image`` (T, T) uint8 and ``status``."""
    qi, qo = _trim(taps_inner), _trim(taps_outer)
    r = max(len(qi), len(qo)) // 2
    if r > cfg.max_radius_px:
        raise PrefilterError(f"a kernel of radius {r} px exceeds the engine's line buffers "
                             f"(prefilter.max_radius_px = {cfg.max_radius_px})")
    t = check_template(template, r, cfg.max_template_px)
    rnd = int(cfg.rounding)
    x = log_rom(cfg.log_frac)[t] if log else t.astype(np.int64)
    shift_rows = cfg.coef_frac - cfg.guard_bits
    inner = _blur(x, qi, shift_rows, cfg.coef_frac, rnd)
    outer = _blur(x, qo, shift_rows, cfg.coef_frac, rnd)
    d = inner - outer
    n = int(d.size)
    S, Q = int(d.sum()), int((d * d).sum())
    D = n * Q - S * S
    F = cfg.rsqrt.frac
    if D <= 0:
        G = 0
    else:
        y, k = rsqrt(np.array([D], np.int64), 0, cfg.rsqrt)
        prod = int(c) * n * int(y[0])
        if prod >= 1 << 62:
            raise PrefilterError(f"gain constant {c} with a {t.shape[0]}x{t.shape[1]} template: the gain's product "
                                 f"c n / sqrt(D) exceeds 62 bits (clip_sigma >= 0.5 always fits)")
        G = int(shift_round(np.int64(prod), F + int(k[0]) + C_FRAC - cfg.gain_frac, rnd))
    img = np.empty(t.shape, np.uint8)
    over = _output(d, np.int64(G), cfg.gain_frac, rnd, img)
    return {"x": x, "inner": inner, "outer": outer, "d": d, "S": S, "Q": Q, "D": D, "G": G, "image": img,
            "status": {"overflow": {"output": int(over)}, "flat": D <= 0, "gain_raw": G}}


def prefilter_datapath(template, cfg: PrefilterConfig, shape: FilterShape) -> dict:
    """:func:`prefilter_raw` with the registers the host loads for ``shape``."""
    return prefilter_raw(template, cfg, kernel_taps(shape.inner_sigma_px, cfg.coef_frac),
                         kernel_taps(shape.outer_sigma_px, cfg.coef_frac), gain_constant(shape.clip_sigma), shape.log)


def prefilter(template, cfg: PrefilterConfig, *, inner_sigma_px: float = 1.0, outer_sigma_px: float = 4.0,
              clip_sigma: float = 3.0, log: bool = True) -> PrefilterResult:
    """The template (T, T) uint8 as the coarse step correlates it, computed by the engine."""
    shape = FilterShape(inner_sigma_px, outer_sigma_px, clip_sigma, bool(log))
    dp = prefilter_datapath(template, cfg, shape)
    return PrefilterResult(dp["image"], dp["status"])
