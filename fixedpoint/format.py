"""Fixed-point formats and the names of rounding and overflow modes (contract 1 of docs/architecture.md)."""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass, field

from .errors import FormatError

#: Widest word a storage format (register, port, memory) may have: a DSP48 accumulator.
MAX_WORD = 48
#: Widest full-precision intermediate (products, sums) held exactly in an int64.
MAX_WIDE_WORD = 63


class Rounding(enum.IntEnum):
    """How discarded fractional bits are rounded (APyTypes names in brackets).

    TRUNCATE   floor, toward -inf                       [QuantizationMode.TRN]
    HALF_UP    round half toward +inf                   [QuantizationMode.RND]
    HALF_EVEN  round half to even ("convergent")        [QuantizationMode.RND_CONV]
    HALF_AWAY  round half away from zero                [QuantizationMode.RND_INF]
    """

    TRUNCATE = 0
    HALF_UP = 1
    HALF_EVEN = 2
    HALF_AWAY = 3


class Overflow(enum.IntEnum):
    """What happens to a value outside the target range.

    WRAP      keep the low ``word`` bits, two's complement      [OverflowMode.WRAP]
    SATURATE  clamp to the nearest representable value          [OverflowMode.SAT]
    """

    WRAP = 0
    SATURATE = 1


_TEXT = re.compile(r"^\s*([su])\s*(\d+)\s*\.\s*(-?\d+)\s*$")


def _check_int(name: str, v) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        # numpy integers are fine; floats, even 16.0, are not (a width is a count of wires)
        try:
            import numpy as np

            if isinstance(v, np.integer):
                return int(v)
        except ImportError:  # pragma: no cover
            pass
        raise FormatError(f"format {name} must be an integer, got {v!r}")
    return v


@dataclass(frozen=True)
class Format:
    """A fixed-point format: ``word`` bits in all (sign included), ``frac`` of them fractional.

    Value = raw * 2**-frac. ``frac`` may be negative (an LSB worth more than 1) or exceed
    ``word`` (all bits fractional, leading ones implied zero). Text form ``s16.15`` / ``u8.0``.

    Storage formats have 1 <= word <= 48. :meth:`wide` builds the full-precision formats of
    intermediate results (products and sums), exact in an int64 up to 63 bits.
    """

    word: int
    frac: int
    signed: bool = True
    intermediate: bool = field(default=False, compare=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "word", _check_int("word", self.word))
        object.__setattr__(self, "frac", _check_int("frac", self.frac))
        if not isinstance(self.signed, bool):
            raise FormatError(f"format signed must be true or false, got {self.signed!r}")
        limit = MAX_WIDE_WORD if self.intermediate else MAX_WORD
        if not 1 <= self.word <= limit:
            raise FormatError(
                f"format word length {self.word} is outside 1..{limit}"
                + ("" if self.intermediate else " (the widest storage word, a DSP48 accumulator)")
            )
        if abs(self.frac) > 4096:
            raise FormatError(f"format frac {self.frac} is outside -4096..4096")

    @classmethod
    def wide(cls, word: int, frac: int, signed: bool = True) -> "Format":
        """A full-precision intermediate format, 1 <= word <= 63 (products, accumulators)."""
        return cls(word, frac, signed, intermediate=True)

    @classmethod
    def parse(cls, text: str) -> "Format":
        """Parse ``"s16.15"`` (signed, 16 bits, 15 fractional) or ``"u8.0"``."""
        if isinstance(text, Format):
            return text
        if not isinstance(text, str):
            raise FormatError(f"format text must be a string like 's16.15', got {text!r}")
        m = _TEXT.match(text)
        if not m:
            raise FormatError(f"cannot parse format {text!r}: expected e.g. 's16.15' or 'u8.0'")
        return cls(int(m.group(2)), int(m.group(3)), m.group(1) == "s")

    def __str__(self) -> str:
        return f"{'s' if self.signed else 'u'}{self.word}.{self.frac}"

    @property
    def int_bits(self) -> int:
        """Bits left of the binary point, sign included (may be negative)."""
        return self.word - self.frac

    @property
    def min_raw(self) -> int:
        return -(1 << (self.word - 1)) if self.signed else 0

    @property
    def max_raw(self) -> int:
        return (1 << (self.word - 1)) - 1 if self.signed else (1 << self.word) - 1

    @property
    def lsb(self) -> float:
        """Value of one LSB, 2**-frac."""
        return 2.0 ** (-self.frac)

    @property
    def min_value(self) -> float:
        return self.min_raw * self.lsb

    @property
    def max_value(self) -> float:
        return self.max_raw * self.lsb

    @property
    def hex_digits(self) -> int:
        """Digits of one word in a ``.hex`` vector file, ceil(word/4)."""
        return (self.word + 3) // 4
