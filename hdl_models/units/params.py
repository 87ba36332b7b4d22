"""The units' choices and bounds that configurations name, without numba (a design loads cheaply:
:mod:`hdl_models.fft_config` reads these; the kernels are in the unit modules)."""

from __future__ import annotations

import enum

__all__ = ["RsqrtAlgorithm", "MAX_FRAC", "MAX_DIGITS_FRAC"]

#: Widest mantissa datapath of a seed-ROM + Newton unit: (F + 2) x (F + 2)-bit products must stay
#: below 63 bits.
MAX_FRAC = 28

#: Widest ``frac`` of a DIGIT_RECURRENCE :class:`~.rsqrt.RsqrtConfig`: its dividend 2**(3 frac)
#: fits 63 bits.
MAX_DIGITS_FRAC = 20


class RsqrtAlgorithm(enum.Enum):
    """How the rsqrt unit (:mod:`.rsqrt`) forms 1/sqrt of the normalized mantissa."""

    NEWTON = "newton"  # seed ROM + Newton steps: fixed latency 2 + 4 s clocks, multipliers
    DIGIT_RECURRENCE = "digit_recurrence"  # divider + digit-recurrence square root: the exact floor
