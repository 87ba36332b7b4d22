"""Fixed-point reciprocal square root: leading-one normalizer, seed ROM, Newton steps.

A reusable hardware block (``ncc`` uses it for its normalization; any stage that needs
1/sqrt of a positive integer or fixed-point value can). Given a positive raw value ``x`` with
``x_frac`` fractional bits, value X = x * 2**-x_frac, it returns a mantissa ``y`` and an exponent
``k`` with

    1/sqrt(X) ~= y * 2**-frac * 2**-k

Datapath, one result per call (all integers, ``frac`` = F, ``lut_bits`` = L):

1. **Normalize** (leading-one detector + barrel shifter): p = msb index of x (2**p <= x < 2**(p+1)),
   e = p - x_frac, k = floor(e / 2), so that X = m * 4**k with m in [1, 4). The mantissa
   m_raw = x * 2**(F - x_frac - 2k) holds F fractional bits in F + 2 bits. When bits fall off
   (a right shift) they are truncated: the mantissa register simply keeps its top F + 2 bits,
   and truncation cannot carry m up to 4, which would leave the ROM's range.
2. **Seed ROM**: address = m_raw >> (F + 2 - L), i.e. the top L bits of the mantissa; since
   m >= 1 the lowest quarter of the addresses never occurs, so the ROM holds 3 * 2**(L-2) words
   of F + 1 bits. Word a covers m in [a0, a0 + 2**(2-L)) and holds round(2**F * 2/(sqrt(a0) +
   sqrt(a0 + 2**(2-L)))), the constant whose relative error is the same (and opposite) at both
   ends of its interval - the minimax seed. (The ROM is built once from floats, as its contents
   are computed at synthesis time.)
3. **Newton steps** (``newton_steps`` times), y <- y * (3 - m * y**2) / 2, as
   t = rnd(y * y >> F), u = rnd(m * t >> F), y = rnd(y * (3 * 2**F - u) >> (F + 1)), each shift
   rounded by ``rounding``. Three multipliers of at most (F + 2) x (F + 2) bits per step.

Accuracy: the seed's relative error is at most about 2**-L (it shrinks with m: the worst
interval is the first, m in [1, 1 + 2**(2-L))); a Newton step turns an error e into about
-1.5 e**2; the datapath adds a few LSBs of 2**-F. :func:`max_relative_error` measures the bound
of a configuration exactly over a dense set of mantissas. The defaults (L = 10, one step,
F = 20) measure 2**-18.9 (seed 2**-10, after the step 1.5 * 2**-20, plus rounding).

``x <= 0`` has no reciprocal square root: the kernel returns ``(0, 0)``; callers handle zero
(e.g. a flat correlation window) before calling.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numba import njit

from fixedpoint import Rounding
from fixedpoint.errors import ConfigError
from fixedpoint.kernels import shift_round

#: Widest mantissa datapath: (F + 2) x (F + 2)-bit products must stay below 63 bits.
MAX_FRAC = 28


@dataclass(frozen=True)
class RsqrtConfig:
    """A reciprocal-square-root unit.

    Attributes
    ----------
    lut_bits : int
        Seed ROM address bits L (default 10: 768 words of F + 1 bits, one 18-kbit BRAM). Each
        extra bit halves the seed error.
    newton_steps : int
        Newton iterations after the seed (default 1: with L = 10 it turns the seed error of
        about 2**-10 into 1.5 * 2**-20; each step costs three multipliers).
    frac : int
        Fractional bits F of the mantissa, seed and result (default 20; an 18-bit-ish
        datapath that fits the DSP48 27x18 multipliers with margin).
    rounding : Rounding
        Rounding of the three products of each Newton step (default HALF_UP: add half an LSB
        and truncate, the cheapest unbiased-enough rounding in hardware).
    """

    lut_bits: int = 10
    newton_steps: int = 1
    frac: int = 20
    rounding: Rounding = Rounding.HALF_UP

    def __post_init__(self):
        check_newton_unit(self, "rsqrt", 2, 2, " (products of (frac+2)-bit words must fit 63 bits)",
                          " (at most the frac + 2 mantissa bits, and a ROM of at most 2**16 words)")


def check_newton_unit(cfg, section: str, lut_lo: int, lut_over_frac: int, frac_why: str = "",
                      lut_why: str = "") -> None:
    """The checks of a LUT-seed + Newton unit's configuration (``RsqrtConfig``, ``RecipConfig``):
    ``frac`` in 2..MAX_FRAC, ``lut_bits`` in ``lut_lo``..min(16, frac + ``lut_over_frac``),
    ``newton_steps`` in 0..4, ``rounding`` a Rounding; ConfigError ``section.field ...`` otherwise
    (``*_why``: the reason of a bound, in the message)."""
    def within(name, lo, hi, why=""):
        v = getattr(cfg, name)
        if not lo <= v <= hi:
            raise ConfigError(f"{section}.{name} must be in {lo}..{hi}{why}, got {v}")

    within("frac", 2, MAX_FRAC, frac_why)
    within("lut_bits", lut_lo, min(16, cfg.frac + lut_over_frac), lut_why)
    within("newton_steps", 0, 4)
    if not isinstance(cfg.rounding, Rounding):
        raise ConfigError(f"{section}.rounding must be a Rounding, got {cfg.rounding!r}")


@njit(cache=True, inline="always")
def _halve(x, p, s):
    """One step of the leading-one search: (x >> s, p + s) when x >= 2**s, else (x, p)."""
    t = np.int64(x >= (np.int64(1) << s)) * s
    return x >> t, p + t


@njit(cache=True, inline="always")
def msb_index(x):
    """Index of the leading one of x > 0 (2**p <= x < 2**(p+1)); a leading-one detector.

    Written as a branch-free binary search so that loops calling it vectorize.
    """
    x, p = _halve(np.int64(x), np.int64(0), 32)
    x, p = _halve(x, p, 16)
    x, p = _halve(x, p, 8)
    x, p = _halve(x, p, 4)
    x, p = _halve(x, p, 2)
    return p + np.int64(x >= 2)


@njit(cache=True, inline="always")
def rsqrt_raw(x, x_frac, lut, lut_bits, steps, frac, rounding):
    """Scalar rsqrt of raw x > 0 with ``x_frac`` fractional bits; returns (y, k).

    1/sqrt(x * 2**-x_frac) ~= y * 2**-frac * 2**-k, y in about [2**(frac-1), 2**frac].
    ``lut`` is :func:`rsqrt_lut` of the same ``lut_bits`` and ``frac``. x <= 0 gives (0, 0).
    """
    if x <= 0:
        return np.int64(0), np.int64(0)
    p = msb_index(x)
    e = p - x_frac
    k = e >> 1  # floor(e / 2), also for negative e
    sh = frac - x_frac - 2 * k
    if sh >= 0:
        m = np.int64(x) << sh
    else:
        m = np.int64(x) >> (-sh)  # truncation: keep the top frac + 2 bits
    y = lut[(m >> (frac + 2 - lut_bits)) - (np.int64(1) << (lut_bits - 2))]
    three = np.int64(3) << frac
    for _ in range(steps):
        t = shift_round(y * y, frac, rounding)
        u = shift_round(m * t, frac, rounding)
        y = shift_round(y * (three - u), frac + 1, rounding)
    return y, k


def rsqrt_lut(lut_bits: int = 10, frac: int = 20) -> np.ndarray:
    """Seed ROM contents: int64 [3 * 2**(lut_bits-2)], word i for address i + 2**(lut_bits-2)."""
    first = 1 << (lut_bits - 2)
    addr = np.arange(first, 1 << lut_bits, dtype=np.float64)
    width = 2.0 ** (2 - lut_bits)
    a0 = addr * width
    seed = 2.0 / (np.sqrt(a0) + np.sqrt(a0 + width))
    return np.round(seed * 2.0 ** frac).astype(np.int64)


def rsqrt_lut_text(lut_bits: int, frac: int) -> str:
    """The seed ROM as $readmemh text, one word of frac + 1 bits a line: what the RTL
    (``rtl/ncc_rsqrt.v``) loads and the synthesis flow writes. (Built from the model, not
    committed: its words are rounded floats.)"""
    lut = rsqrt_lut(lut_bits, frac)
    if lut.min() < 0 or int(lut.max()) >= (1 << (frac + 1)):
        raise ConfigError(f"rsqrt seed ROM ({lut_bits}, {frac}) has words beyond F + 1 bits")
    digits = (frac + 1 + 3) // 4
    return "".join(format(int(v), f"0{digits}x") + "\n" for v in lut)


@functools.lru_cache(maxsize=None)
def rom(build, lut_bits: int, frac: int) -> np.ndarray:
    """The seed ROM ``build(lut_bits, frac)``, built once and read-only (shared by every unit
    with a seed ROM: this one and :mod:`hdl_models.warp_recip`)."""
    t = build(lut_bits, frac)
    t.setflags(write=False)
    return t


def lut_for(cfg: RsqrtConfig) -> np.ndarray:
    """The (cached, read-only) seed ROM of ``cfg``."""
    return rom(rsqrt_lut, cfg.lut_bits, cfg.frac)


def array_form(scalar):
    """The array loop of a seed-ROM unit's scalar kernel ``scalar(x, x_frac, lut, lut_bits, steps,
    frac, rounding) -> (mantissa, exponent)``: ``loop(x, x_frac, lut, lut_bits, steps, frac,
    rounding, mantissa, exponent)`` over 1-D arrays (what :func:`run_unit` calls)."""
    @njit(cache=True)
    def loop(x, x_frac, lut, lut_bits, steps, frac, rounding, y, k):
        for i in range(x.size):
            y[i], k[i] = scalar(x[i], x_frac, lut, lut_bits, steps, frac, rounding)
    return loop


_rsqrt_array = array_form(rsqrt_raw)


def rsqrt(x_raw, x_frac: int = 0, cfg: RsqrtConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Array form: reciprocal square roots of raw positive values.

    Parameters
    ----------
    x_raw : int array
        Raw values (> 0; zero and negatives give mantissa 0, exponent 0).
    x_frac : int
        Fractional bits of the input format.
    cfg : RsqrtConfig

    Returns
    -------
    (y, k) : int64 arrays of x's shape, 1/sqrt(x * 2**-x_frac) ~= y * 2**-(cfg.frac + k).
    """
    cfg = cfg or RsqrtConfig()
    return run_unit(_rsqrt_array, x_raw, x_frac, cfg, lut_for(cfg), "rsqrt input")


def run_unit(array_kernel, x_raw, x_frac: int, cfg, lut: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """The array form of a unit with a seed ROM (this one, :mod:`hdl_models.warp_recip`):
    ``array_kernel(x, x_frac, lut, lut_bits, steps, frac, rounding, mantissa, exponent)`` over
    the raw values ``x_raw`` (named ``what`` in errors); returns (mantissa, exponent), int64
    arrays of x's shape."""
    from fixedpoint.ops import as_raw

    a = as_raw(x_raw, None, what)
    y = np.empty(a.shape, np.int64)
    k = np.empty(a.shape, np.int64)
    array_kernel(a.reshape(-1), int(x_frac), lut, cfg.lut_bits, cfg.newton_steps, cfg.frac, int(cfg.rounding),
                 y.reshape(-1), k.reshape(-1))
    return y, k


def max_relative_error(cfg: RsqrtConfig | None = None, samples: int = 1 << 18) -> float:
    """Largest |y * 2**-(F+k) * sqrt(X) - 1| of ``cfg`` over mantissas covering [1, 4).

    Every seed interval's two ends and ``samples`` evenly spread mantissas are evaluated (all of
    them when the mantissa has fewer values), so the figure is the measured worst case.
    """
    cfg = cfg or RsqrtConfig()
    F = cfg.frac
    m = mantissa_samples(F, 2, cfg.lut_bits, samples)
    y, k = rsqrt(m, F, cfg)
    approx = y.astype(np.float64) * 2.0 ** -F * 2.0 ** -k.astype(np.float64)
    exact = 1.0 / np.sqrt(m.astype(np.float64) * 2.0 ** -F)
    return float(np.max(np.abs(approx / exact - 1.0)))


def mantissa_samples(frac: int, int_bits: int, lut_bits: int, samples: int) -> np.ndarray:
    """Raw mantissas (``frac`` fractional bits) covering [1, 2**int_bits) for an error bound:
    all of them when there are at most ``samples``, else ``samples`` evenly spread ones and
    both ends of every seed interval (of ``lut_bits`` address bits)."""
    lo, hi = 1 << frac, 1 << (frac + int_bits)
    if hi - lo <= samples:
        return np.arange(lo, hi, dtype=np.int64)
    step = 1 << (frac + int_bits - lut_bits)
    ends = np.concatenate([np.arange(lo, hi, step), np.arange(lo + step - 1, hi, step)])
    return np.unique(np.concatenate([np.linspace(lo, hi - 1, samples).astype(np.int64), ends]))
