"""Stage ``requantize``: the register requantizer between two data-path widths (its model is
:func:`fixedpoint.requantize`, the number system's own cast)."""

from __future__ import annotations

from dataclasses import dataclass

from fixedpoint import Format, Overflow, Rounding
from fixedpoint.errors import ConfigError

from . import StageSpec


@dataclass(frozen=True)
class RequantizerConfig:
    """The register requantizer: the rounding/saturating stage between two datapath widths.

    Attributes
    ----------
    src, dst : Format
        Input and output formats (default s24.12 -> s16.8: drop 4 LSBs, keep 4 fewer integer bits).
    rounding : Rounding
        How the dropped LSBs round (default HALF_EVEN, "convergent", bias-free).
    overflow : Overflow
        What a value beyond ``dst`` does (default SATURATE).
    length : int
        Elements per case in generated vector sets (default 256).
    """

    src: Format = Format(24, 12)
    dst: Format = Format(16, 8)
    rounding: Rounding = Rounding.HALF_EVEN
    overflow: Overflow = Overflow.SATURATE
    length: int = 256

    def __post_init__(self):
        if not 1 <= self.length <= 1 << 20:
            raise ConfigError(f"requantizer.length must be in 1..{1 << 20}, got {self.length}")


STAGE = StageSpec(
    name="requantize", description="rounding/saturating register requantizer (src -> dst format)",
    model="fixedpoint", section="requantizer", config=RequantizerConfig,
    vectors="vectors.stages.requantize")
