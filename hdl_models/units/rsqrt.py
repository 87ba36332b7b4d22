"""The reciprocal-square-root unit: one leading-one normalizer, two algorithms behind it.

Given a positive raw value ``x`` with ``x_frac`` fractional bits, value X = x * 2**-x_frac, the
unit returns a mantissa ``y`` and an exponent ``k`` with

    1/sqrt(X) ~= y * 2**-R * 2**-k,    y in about [2**(R-1), 2**R]

(R the result's fractional bits). The NCC correlator (:mod:`hdl_models.ncc`), the template
pre-filter and the FFT matcher's normalization (:mod:`hdl_models.fft_match`) use it; each stage
names its algorithm in its configuration (``ncc.rsqrt.algorithm``, ``fft_match.rsqrt_algorithm``).

**Normalize** (both algorithms; leading-one detector :func:`~.lod.msb_index` + barrel shifter),
with M mantissa fractional bits: p = msb index of x (2**p <= x < 2**(p+1)), e = p - x_frac,
k = floor(e / 2), so that X = m * 4**k with m in [1, 4); the mantissa register
m_raw = x * 2**(M - x_frac - 2k) holds M fractional bits in M + 2 bits. When bits fall off (a
right shift) they are truncated: the register keeps its top M + 2 bits, and truncation cannot
carry m up to 4.

**NEWTON** (:class:`RsqrtConfig` with ``algorithm`` NEWTON; M = R = ``frac`` = F, L = ``lut_bits``):

1. Seed ROM: address = m_raw >> (F + 2 - L), the top L bits of the mantissa; since m >= 1 the
   lowest quarter of the addresses never occurs, so the ROM holds 3 * 2**(L-2) words of F + 1
   bits. Word a covers m in [a0, a0 + 2**(2-L)) and holds round(2**F * 2/(sqrt(a0) +
   sqrt(a0 + 2**(2-L)))), the constant whose relative error is the same (and opposite) at both
   ends of its interval - the minimax seed. (Built once from floats, as ROM contents are at
   synthesis time.)
2. Newton steps (``newton_steps`` times), y <- y * (3 - m * y**2) / 2, as t = rnd(y * y >> F),
   u = rnd(m * t >> F), y = rnd(y * (3 * 2**F - u) >> (F + 1)), each shift rounded by
   ``rounding``: three multipliers of at most (F + 2) x (F + 2) bits per step, 2 + 4 s clocks
   (``rtl/ncc_rsqrt.v``).

   Accuracy: the seed's relative error is at most about 2**-L (the worst interval is the first,
   m in [1, 1 + 2**(2-L))); a step turns an error e into about -1.5 e**2; the datapath adds a few
   LSBs of 2**-F. :func:`max_relative_error` measures a configuration's bound over a dense set of
   mantissas: the defaults (L = 10, one step, F = 20) measure 2**-18.9.

**DIGIT_RECURRENCE** (the exactly rounded floor; :func:`rsqrt_digits_raw` with any M and R, or
:class:`RsqrtConfig` with ``algorithm`` DIGIT_RECURRENCE, which takes M = R = ``frac``):

1. Divide: q = floor(2**(M + 2R) / m_raw), a (M + 2R)-bit dividend by an (M + 2)-bit divisor,
   q <= 2**(2R) (a sequential divider, one quotient bit a clock).
2. Square root: y = isqrt(q) by the restoring digit recurrence, one result bit per step, R + 1
   steps (:func:`isqrt`). So y = floor(2**R / sqrt(m_raw 2**-M)) exactly (floor(sqrt(floor(z)))
   = floor(sqrt(z))): any implementation giving this floor matches, bit for bit. (The array
   kernel :func:`rsqrt_digits_block` computes it, for M + 2R <= 60 and 3 <= R <= 29, as a
   float64 seed checked by an exact integer test - a vector loop, the same bits; the digit
   recurrence elsewhere.)

   Accuracy: the floor loses less than one LSB of y > 2**(R-1), and the truncated mantissa reads
   less than 2**-M too low, so |y 2**-(R+k) sqrt(X) - 1| < max(2**-(R-1), 2**-(M+1))
   (:func:`digits_error_bound`; y is never above the exact 2**R / sqrt(m_raw 2**-M)). M + 2R
   <= 62 (the dividend fits int64), R <= 30. For F = 20 (M = R = 20): 2**-19.

``x <= 0`` has no reciprocal square root: both algorithms return ``(0, 0)``; callers handle zero
(e.g. a flat correlation window) before calling.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from fixedpoint.errors import ConfigError
from fixedpoint.kernels import shift_round
from fixedpoint.settings import RECORD_IF_SET

from .lod import msb_index
from .params import MAX_DIGITS_FRAC, MAX_FRAC, RsqrtAlgorithm
from .seed_newton import NewtonUnitConfig, array_form, mantissa_samples, rom, run_unit

__all__ = ["RsqrtAlgorithm", "RsqrtConfig", "MAX_FRAC", "MAX_DIGITS_FRAC", "normalize", "rsqrt_raw", "rsqrt_lut",
           "rsqrt_lut_text", "lut_for", "isqrt", "rsqrt_digits_raw", "rsqrt_digits_block", "seeded_ok", "rsqrt_digits", "rsqrt_unit_raw", "rsqrt",
           "max_relative_error", "digits_error_bound"]

@dataclass(frozen=True)
class RsqrtConfig(NewtonUnitConfig):
    """A reciprocal-square-root unit (the fields of :class:`~.seed_newton.NewtonUnitConfig`).

    Attributes
    ----------
    lut_bits : int
        Seed ROM address bits L (default 10: 768 words of F + 1 bits, one 18-kbit BRAM); 2..min(16,
        frac + 2). NEWTON only.
    newton_steps : int
        Newton iterations (default 1: with L = 10 it turns the seed error of about 2**-10 into
        1.5 * 2**-20). NEWTON only.
    frac : int
        Fractional bits F of the mantissa and the result (default 20; an 18-bit-ish datapath that
        fits the DSP48 27x18 multipliers with margin); at most 20 for DIGIT_RECURRENCE.
    rounding : Rounding
        Rounding of the Newton products (default HALF_UP). NEWTON only.
    algorithm : RsqrtAlgorithm
        NEWTON (default) or DIGIT_RECURRENCE (the exact floor, with M = R = F; the other fields
        are then unused). Recorded in manifests only when not NEWTON.
    """

    SECTION = "rsqrt"
    LUT_LO = 2
    LUT_OVER_FRAC = 2
    FRAC_WHY = " (products of (frac+2)-bit words must fit 63 bits)"
    LUT_WHY = " (at most the frac + 2 mantissa bits, and a ROM of at most 2**16 words)"

    frac: int = 20
    algorithm: RsqrtAlgorithm = field(default=RsqrtAlgorithm.NEWTON, metadata=RECORD_IF_SET)

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.algorithm, RsqrtAlgorithm):
            raise ConfigError(f"rsqrt.algorithm must be an RsqrtAlgorithm, got {self.algorithm!r}")
        if self.algorithm is RsqrtAlgorithm.DIGIT_RECURRENCE and self.frac > MAX_DIGITS_FRAC:
            raise ConfigError(f"rsqrt.frac must be at most {MAX_DIGITS_FRAC} with rsqrt.algorithm = "
                              f"DIGIT_RECURRENCE (the dividend 2**(3 frac) must fit 63 bits), got {self.frac}")

    @property
    def digits(self) -> bool:
        """Whether the unit is the digit recurrence."""
        return self.algorithm is RsqrtAlgorithm.DIGIT_RECURRENCE


# -- the normalizer ------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def normalize(x, x_frac, mfrac):
    """(m_raw, k) of raw x > 0: X = x 2**-x_frac = m_raw 2**-mfrac 4**k, 2**mfrac <= m_raw <
    2**(mfrac + 2) (LSBs below the register truncated)."""
    p = msb_index(x)
    e = p - x_frac
    k = e >> 1  # floor(e / 2), also for negative e
    sh = mfrac - x_frac - 2 * k
    if sh >= 0:
        m = np.int64(x) << sh
    else:
        m = np.int64(x) >> (-sh)  # truncation: keep the top mfrac + 2 bits
    return m, k


# -- NEWTON --------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def rsqrt_raw(x, x_frac, lut, lut_bits, steps, frac, rounding):
    """Scalar NEWTON rsqrt of raw x > 0 with ``x_frac`` fractional bits; returns (y, k).

    1/sqrt(x * 2**-x_frac) ~= y * 2**-frac * 2**-k, y in about [2**(frac-1), 2**frac].
    ``lut`` is :func:`rsqrt_lut` of the same ``lut_bits`` and ``frac``. x <= 0 gives (0, 0).
    """
    if x <= 0:
        return np.int64(0), np.int64(0)
    m, k = normalize(x, x_frac, frac)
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


def lut_for(cfg: RsqrtConfig) -> np.ndarray:
    """The (cached, read-only) seed ROM of ``cfg``."""
    return rom(rsqrt_lut, cfg.lut_bits, cfg.frac)


_rsqrt_array = array_form(rsqrt_raw)


# -- DIGIT_RECURRENCE ----------------------------------------------------------------------------
@njit(cache=True, inline="always")
def isqrt(q, bits):
    """floor(sqrt(q)) of an integer 0 <= q < 2**(2*bits) (bits <= 31), by the restoring digit
    recurrence: one result bit per step, ``bits`` steps, as a hardware square-rooter. Written
    branch-free (the comparisons select), so the steps pipeline."""
    r = np.int64(0)
    bit = np.int64(1) << np.int64(2 * bits - 2)
    for _ in range(bits):
        t = r + bit
        ge = np.int64(q >= t)
        q -= t * ge
        r = (r >> np.int64(1)) + bit * ge
        bit >>= np.int64(2)
    return r


@njit(cache=True, inline="always")
def rsqrt_digits_raw(x, x_frac, mfrac, rbits):
    """Scalar DIGIT_RECURRENCE rsqrt of raw x > 0; returns (y, k), 1/sqrt(x 2**-x_frac) ~=
    y 2**-(rbits + k) with y = floor(2**rbits / sqrt(m_raw 2**-mfrac)) exactly (``mfrac`` the
    mantissa's fractional bits; mfrac + 2 rbits <= 62). x <= 0 gives (0, 0)."""
    if x <= 0:
        return np.int64(0), np.int64(0)
    m, k = normalize(x, x_frac, mfrac)
    q = (np.int64(1) << (mfrac + 2 * rbits)) // m  # <= 2**(2 rbits): m >= 2**mfrac
    return isqrt(q, rbits + 1), k


#: Values per tile of :func:`rsqrt_digits_block`: the digit recurrence runs step by step over a
#: tile, so that each step is one vectorized loop (the recurrence itself is serial per value).
_TILE = 64


@njit(cache=True, inline="always")
def seeded_ok(mfrac, rbits):
    """Whether :func:`_seeded_block` is exact for these widths: the seed within 2**-21 of the
    exact value (R <= 29), and every product of the exact test, (y + 1)**2 m with y <= 2**R + 1
    and m < 2**(M + 2), below 2**63."""
    return mfrac + 2 * rbits <= 60 and 3 <= rbits <= 29


@njit(cache=True, inline="always")
def _exact_floor(y, m, lim):
    """y corrected to max{y : y**2 m <= lim}, for a y within one of it (exact integers)."""
    y -= np.int64(y * y * m > lim)
    y += np.int64((y + 1) * (y + 1) * m <= lim)
    return y


@njit(cache=True, inline="always")
def _seeded_block(lo, hi, x, x_frac, mfrac, p2, lim, c, narrow, y_out, k_out):
    """y, k of x[lo:hi] (x <= 0: y = k = 0) as a float seed and an exact test, a tile at a time.

    The unit's y = floor(2**(p2/2) / sqrt(m)) = max{y : y**2 m <= 2**p2} (p2 = M + 2R) is
    isqrt(floor(2**p2 / m)) (``y**2 <= floor(z)`` iff ``y**2 <= z``). The seed z = c / sqrt(m) in
    float64 (c = 2**(p2/2)) is within 2**-21 of the exact value (a few 2**-53 relative, on a value
    below 2**30), so floor(z) is y unless z lies within 2**-20 of an integer; such a tile (rare:
    an exact power of two, or about 2**-19 of the values) is corrected by the exact integer test
    :func:`_exact_floor`. The seed loop vectorizes (no divider, no serial recurrence): the model's
    fast form of DIGIT_RECURRENCE, with the same bits (the datapath is the floor, see the module
    docstring). ``narrow``: m and y below 2**31 (M <= 28, R <= 29), whose int32 conversions AVX2
    has as vector instructions."""
    eps = 2.0 ** -20
    mt = np.empty(_TILE, np.int64)
    for t0 in range(lo, hi, _TILE):
        nt = min(hi, t0 + _TILE) - t0
        for j in range(nt):  # (the normalizer and the seed in separate loops: each vectorizes)
            v = x[t0 + j]
            m, k = normalize(max(v, np.int64(1)), x_frac, mfrac)
            mt[j] = m
            k_out[t0 + j] = k if v > 0 else 0
        near = False
        for j in range(nt):
            if narrow:
                z = c / np.sqrt(np.float64(np.int32(mt[j])))
                y = np.int64(np.int32(z))
            else:
                z = c / np.sqrt(np.float64(mt[j]))
                y = np.int64(z)
            f = z - np.float64(y)
            near |= (f < eps) | (f > 1.0 - eps)
            y_out[t0 + j] = y if x[t0 + j] > 0 else 0
        if near:
            for j in range(nt):
                if x[t0 + j] > 0:
                    y_out[t0 + j] = _exact_floor(y_out[t0 + j], mt[j], lim)


@njit(cache=True, nogil=True)
def rsqrt_digits_block(lo, hi, x, x_frac, mfrac, rbits, y_out, k_out):
    """:func:`rsqrt_digits_raw` of x[lo:hi] into ``y_out, k_out`` (x <= 0: y = k = 0), a tile
    at a time (the same results value by value; ``tests/test_units.py`` checks them against
    Python's ``math.isqrt``). Where :func:`seeded_ok`, through :func:`_seeded_block` (a
    vectorizing loop, the same floor)."""
    if seeded_ok(mfrac, rbits):
        p2 = mfrac + 2 * rbits
        lim = np.int64(1) << p2
        c = np.sqrt(np.float64(lim))
        if mfrac <= 28 and rbits <= 29:
            _seeded_block(lo, hi, x, x_frac, mfrac, p2, lim, c, True, y_out, k_out)
        else:
            _seeded_block(lo, hi, x, x_frac, mfrac, p2, lim, c, False, y_out, k_out)
        return
    q = np.zeros(_TILE, np.int64)
    r = np.zeros(_TILE, np.int64)
    p2 = mfrac + 2 * rbits
    bits = rbits + 1  # q <= 2**(2 rbits) < 2**(2 bits)
    for t0 in range(lo, hi, _TILE):
        t1 = min(hi, t0 + _TILE)
        nt = t1 - t0
        for j in range(nt):
            v = x[t0 + j]
            if v > 0:
                m, k = normalize(v, x_frac, mfrac)
                q[j] = (np.int64(1) << p2) // m
                k_out[t0 + j] = k
            else:
                q[j] = 0
                k_out[t0 + j] = 0
            r[j] = 0
        bit = np.int64(1) << np.int64(2 * bits - 2)
        for _ in range(bits):
            for j in range(nt):
                t = r[j] + bit
                ge = q[j] >= t
                q[j] = q[j] - t if ge else q[j]
                r[j] = (r[j] >> 1) + bit if ge else r[j] >> 1
            bit >>= np.int64(2)
        for j in range(nt):
            y_out[t0 + j] = r[j]  # isqrt(0) = 0: x <= 0 keeps y = 0


def rsqrt_digits(x_raw, x_frac: int, mfrac: int, rbits: int) -> tuple[np.ndarray, np.ndarray]:
    """Array form of the DIGIT_RECURRENCE unit with ``mfrac`` mantissa and ``rbits`` result
    fractional bits: (y, k), int64 arrays of x's shape, 1/sqrt(x 2**-x_frac) ~= y 2**-(rbits + k)."""
    from fixedpoint.ops import as_raw

    if not (0 <= mfrac and 1 <= rbits <= 30 and mfrac + 2 * rbits <= 62):
        raise ConfigError(f"rsqrt digit recurrence needs 0 <= mfrac, 1 <= rbits <= 30 and mfrac + 2 rbits <= 62, "
                          f"got mfrac = {mfrac}, rbits = {rbits}")
    a = as_raw(x_raw, None, "rsqrt input")
    y = np.empty(a.shape, np.int64)
    k = np.empty(a.shape, np.int64)
    rsqrt_digits_block(0, a.size, a.reshape(-1), int(x_frac), int(mfrac), int(rbits), y.reshape(-1), k.reshape(-1))
    return y, k


def digits_error_bound(mfrac: int, rbits: int) -> float:
    """The DIGIT_RECURRENCE unit's bound on |y 2**-(rbits+k) sqrt(X) - 1|: max(2**-(rbits-1),
    2**-(mfrac+1)) (the floor, and the truncated mantissa; see the module docstring)."""
    return max(2.0 ** -(rbits - 1), 2.0 ** -(mfrac + 1))


# -- either --------------------------------------------------------------------------------------
@njit(cache=True)
def rsqrt_unit_raw(x, x_frac, lut, lut_bits, steps, frac, rounding, digits):
    """The unit of an :class:`RsqrtConfig` on one raw value, behind a plain call: (y, k) of
    :func:`rsqrt_raw`, or with ``digits`` (DIGIT_RECURRENCE) of :func:`rsqrt_digits_raw` with
    M = R = ``frac`` (``lut``, ``lut_bits``, ``steps``, ``rounding`` unused)."""
    if digits:
        return rsqrt_digits_raw(x, x_frac, frac, frac)
    return rsqrt_raw(x, x_frac, lut, lut_bits, steps, frac, rounding)


def rsqrt(x_raw, x_frac: int = 0, cfg: RsqrtConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Array form: reciprocal square roots of raw positive values by ``cfg``'s algorithm.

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
    if cfg.digits:
        return rsqrt_digits(x_raw, x_frac, cfg.frac, cfg.frac)
    return run_unit(_rsqrt_array, x_raw, x_frac, cfg, lut_for(cfg), "rsqrt input")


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
