"""The reciprocal unit: leading-one normalizer, seed ROM, Newton steps (the warp's divider).

The projective divide of :mod:`hdl_models.warp` (x = u / w) is a multiplication by 1/w; this is
the unit that makes 1/w, reusable by any stage. Given a positive raw value ``x`` with ``x_frac``
fractional bits, value X = x * 2**-x_frac, it returns a mantissa ``r`` and an exponent ``e`` with

    1/X ~= r * 2**-frac * 2**-e

Datapath (``frac`` = F, ``lut_bits`` = L):

1. **Normalize** (:func:`~.lod.msb_index`): p = msb index of x, e = p - x_frac, so X = m * 2**e
   with m in [1, 2); m_raw = x * 2**(F - p) keeps the top F + 1 bits of x (truncating any below:
   the register keeps its width, and truncation cannot carry m up to 2).
2. **Seed ROM**: address m_raw >> (F + 1 - L), the top L bits of the mantissa; the lower half of
   the addresses never occurs (m >= 1), so the ROM holds 2**(L-1) words of F + 1 bits. Word a
   covers m in [a0, a0 + 2**(1-L)) and holds round(2**F * 2 / (2 a0 + 2**(1-L))), the minimax
   constant of its interval (equal and opposite relative error at both ends). Built once from
   floats, as ROM contents are at synthesis time.
3. **Newton steps**: r <- r * (2 - m * r) as t = rnd(m * r >> F), r = rnd(r * (2**(F+1) - t) >> F),
   each shift rounded by ``rounding``: two (F + 2) x (F + 2)-bit multipliers per step.

Accuracy: the seed's relative error is at most about 2**-L; a step turns e into -e**2; the
datapath adds a few LSBs of 2**-F. The defaults (L = 10, one step, F = 24) measure 2**-19.9
(:func:`max_relative_error`): 0.004 px at a coordinate of 4000 px. ``x <= 0`` gives ``(0, 0)``;
the warp never divides by w <= 0 (it refuses homographies that map an output pixel behind the
camera).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from fixedpoint.kernels import shift_round

from .lod import msb_index
from .seed_newton import NewtonUnitConfig, array_form, mantissa_samples, rom, run_unit

__all__ = ["RecipConfig", "recip_raw", "recip_lut", "lut_for", "reciprocal", "max_relative_error"]


@dataclass(frozen=True)
class RecipConfig(NewtonUnitConfig):
    """A reciprocal unit (the fields of :class:`~.seed_newton.NewtonUnitConfig`).

    Attributes
    ----------
    lut_bits : int
        Seed ROM address bits L (default 10: 512 words of F + 1 bits, one BRAM); 1..min(16, frac + 1).
    newton_steps : int
        Newton iterations (default 1: the seed error of about 2**-10 becomes about 2**-20).
    frac : int
        Fractional bits F of mantissa, seed and result (default 24: a few LSBs of 2**-24 stay far
        below the 2**-20 of one Newton step; 26-bit operands fit a DSP48's 27-bit port).
    rounding : Rounding
        Rounding of the Newton products (default HALF_UP).
    """

    SECTION = "recip"
    frac: int = 24


@njit(cache=True, inline="always")
def recip_raw(x, x_frac, lut, lut_bits, steps, frac, rounding):
    """Scalar reciprocal of raw x > 0 with ``x_frac`` fractional bits; returns (r, e).

    1/(x * 2**-x_frac) ~= r * 2**-frac * 2**-e with r in about [2**(frac-1), 2**frac].
    x <= 0 gives (0, 0).
    """
    if x <= 0:
        return np.int64(0), np.int64(0)
    p = msb_index(x)
    sh = frac - p
    if sh >= 0:
        m = np.int64(x) << sh
    else:
        m = np.int64(x) >> (-sh)
    r = lut[(m >> (frac + 1 - lut_bits)) - (np.int64(1) << (lut_bits - 1))]
    two = np.int64(2) << frac
    for _ in range(steps):
        t = shift_round(m * r, frac, rounding)
        r = shift_round(r * (two - t), frac, rounding)
    return r, p - x_frac


def recip_lut(lut_bits: int = 10, frac: int = 24) -> np.ndarray:
    """Seed ROM contents: int64 [2**(lut_bits-1)], word i for address i + 2**(lut_bits-1)."""
    first = 1 << (lut_bits - 1)
    addr = np.arange(first, 1 << lut_bits, dtype=np.float64)
    width = 2.0 ** (1 - lut_bits)
    a0 = addr * width
    return np.round(2.0 / (2.0 * a0 + width) * 2.0 ** frac).astype(np.int64)


def lut_for(cfg: RecipConfig) -> np.ndarray:
    """The (cached, read-only) seed ROM of ``cfg``."""
    return rom(recip_lut, cfg.lut_bits, cfg.frac)


_recip_array = array_form(recip_raw)


def reciprocal(x_raw, x_frac: int = 0, cfg: RecipConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Array form: reciprocals of raw positive values.

    Returns
    -------
    (r, e) : int64 arrays of x's shape, 1/(x * 2**-x_frac) ~= r * 2**-(cfg.frac + e).
    """
    cfg = cfg or RecipConfig()
    return run_unit(_recip_array, x_raw, x_frac, cfg, lut_for(cfg), "reciprocal input")


def max_relative_error(cfg: RecipConfig | None = None, samples: int = 1 << 18) -> float:
    """Largest |r * 2**-(F+e) * X - 1| of ``cfg`` over mantissas covering [1, 2) (measured)."""
    cfg = cfg or RecipConfig()
    F = cfg.frac
    m = mantissa_samples(F, 1, cfg.lut_bits, samples)
    r, e = reciprocal(m, F, cfg)
    approx = r.astype(np.float64) * 2.0 ** -F * 2.0 ** -e.astype(np.float64)
    return float(np.max(np.abs(approx * (m.astype(np.float64) * 2.0 ** -F) - 1.0)))
