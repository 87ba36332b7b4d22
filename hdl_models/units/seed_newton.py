"""What the two seed-ROM + Newton units (:mod:`.rsqrt`, :mod:`.recip`) share.

Both normalize a positive raw value with the leading-one detector (:mod:`.lod`), read a seed
from a ROM addressed by the top ``lut_bits`` bits of the mantissa, and refine it with
``newton_steps`` Newton iterations on a ``frac``-fractional-bit datapath whose products are
rounded by ``rounding``. This module holds their common configuration (:class:`NewtonUnitConfig`,
its checks), the read-only ROM cache (:func:`rom`), the array form of a scalar kernel
(:func:`array_form`, :func:`run_unit`) and the sample set their error bounds are measured on
(:func:`mantissa_samples`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from fixedpoint import Rounding
from fixedpoint.errors import ConfigError
from fixedpoint.jitcache import keyed, pin

from ..contracts.common import check_int
from .params import MAX_FRAC

__all__ = ["NewtonUnitConfig", "rom", "array_form", "run_unit", "mantissa_samples"]


@dataclass(frozen=True)
class NewtonUnitConfig:
    """A seed-ROM + Newton unit (the fields every such unit has; each unit sets its defaults).

    Attributes
    ----------
    lut_bits : int
        Seed ROM address bits L. Each extra bit halves the seed error (and doubles the ROM).
    newton_steps : int
        Newton iterations after the seed, 0..4; each squares the relative error (times a small
        constant) and costs two or three multipliers.
    frac : int
        Fractional bits F of the mantissa, the seed and the result, 2..:data:`MAX_FRAC`.
    rounding : Rounding
        Rounding of the products of each Newton step (default HALF_UP: add half an LSB and
        truncate, the cheapest unbiased-enough rounding in hardware).
    """

    #: the unit's section name in messages, the lowest ``lut_bits``, how far above ``frac`` it may
    #: go, and the reasons of the bounds on ``frac`` and ``lut_bits`` (for the messages)
    SECTION: ClassVar[str] = "unit"
    LUT_LO: ClassVar[int] = 1
    LUT_OVER_FRAC: ClassVar[int] = 1
    FRAC_WHY: ClassVar[str] = ""
    LUT_WHY: ClassVar[str] = ""

    lut_bits: int = 10
    newton_steps: int = 1
    frac: int = 20
    rounding: Rounding = Rounding.HALF_UP

    def __post_init__(self):
        """``frac`` in 2..MAX_FRAC, ``lut_bits`` in LUT_LO..min(16, frac + LUT_OVER_FRAC),
        ``newton_steps`` in 0..4, ``rounding`` a Rounding; ConfigError ``section.field ...``."""
        check_int(self.SECTION, "frac", self.frac, 2, MAX_FRAC, self.FRAC_WHY)
        check_int(self.SECTION, "lut_bits", self.lut_bits, self.LUT_LO, min(16, self.frac + self.LUT_OVER_FRAC),
                  self.LUT_WHY)
        check_int(self.SECTION, "newton_steps", self.newton_steps, 0, 4)
        if not isinstance(self.rounding, Rounding):
            raise ConfigError(f"{self.SECTION}.rounding must be a Rounding, got {self.rounding!r}")


@functools.lru_cache(maxsize=None)
def rom(build, lut_bits: int, frac: int) -> np.ndarray:
    """The seed ROM ``build(lut_bits, frac)``, built once and read-only."""
    t = build(lut_bits, frac)
    t.setflags(write=False)
    return t


def array_form(scalar):
    """The array loop of a seed-ROM unit's scalar kernel ``scalar(x, x_frac, lut, lut_bits, steps,
    frac, rounding) -> (mantissa, exponent)``: ``loop(x, x_frac, lut, lut_bits, steps, frac,
    rounding, mantissa, exponent)`` over 1-D arrays (what :func:`run_unit` calls)."""
    @njit(cache=True)
    @keyed((scalar.py_func.__module__, scalar.py_func.__qualname__))
    def loop(x, x_frac, lut, lut_bits, steps, frac, rounding, y, k):
        for i in range(x.size):
            y[i], k[i] = scalar(x[i], x_frac, lut, lut_bits, steps, frac, rounding)
    pin(loop, f"hdl_models.units.seed_newton.array_form/{scalar.py_func.__module__}.{scalar.py_func.__qualname__}")
    return loop


def run_unit(array_kernel, x_raw, x_frac: int, cfg: NewtonUnitConfig, lut: np.ndarray,
             what: str) -> tuple[np.ndarray, np.ndarray]:
    """The array form of a unit with a seed ROM: ``array_kernel(x, x_frac, lut, lut_bits, steps,
    frac, rounding, mantissa, exponent)`` over the raw values ``x_raw`` (named ``what`` in
    errors); returns (mantissa, exponent), int64 arrays of x's shape."""
    from fixedpoint.ops import as_raw

    a = as_raw(x_raw, None, what)
    y = np.empty(a.shape, np.int64)
    k = np.empty(a.shape, np.int64)
    array_kernel(a.reshape(-1), int(x_frac), lut, cfg.lut_bits, cfg.newton_steps, cfg.frac, int(cfg.rounding),
                 y.reshape(-1), k.reshape(-1))
    return y, k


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
