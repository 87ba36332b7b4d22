"""The coarse template pre-filter's contract: configuration, result type, input checks, the
filter's exact definition.

What the coarse step correlates is not the grey levels but (``[coarse] prefilter``, the default
``"log_dog"``, :func:`frontend.ml_matcher.coarse_prefilter`): ``x = ln(1 + g)`` per pixel (``"dog"``:
``x = g``), the difference of two Gaussian blurs of it (σ ``inner_sigma_px`` minus σ
``outer_sigma_px``, borders reflect-101, the kernels OpenCV's ``getGaussianKernel`` of
``2 round(4 σ) + 1`` taps — ``cv2.GaussianBlur`` of a float image), mapped to
``128 + 127 d / (clip_sigma sd(d))`` (sd over the template) and saturated to 0..255. The shape of
the filter (the σ, the clip, log or not) is the pipeline's choice and reaches both sides as
options; the design section holds only how the engine computes it.

The engine's data path (the model, raw integers; the casts named):

======================  ===================================================  ===========
step                    value                                                word
======================  ===================================================  ===========
log ROM                 ``round(ln(1 + g) 2**log_frac)``, 256 words           u(3 + log_frac)
row pass                taps of ``coef_frac`` bits (each kernel sums to       exact, then
                        exactly ``2**coef_frac``), reflect-101; drop          ``log_frac +
                        ``coef_frac - guard_bits`` LSBs (``rounding``)        guard_bits`` frac
column pass             the same taps; drop ``coef_frac`` LSBs               same
                        (``"dog"``: ``x = g`` with no fraction, the blurs
                        keep ``guard_bits``)
difference             ``d = inner - outer``                                exact, signed
statistics              ``S = Σ d``, ``Q = Σ d²``, ``D = n Q - S²``              exact (int64)
gain                    ``G = c n / sqrt(D)``, ``c = round(127 / clip 2**16)``,  ``gain_frac`` frac
                        ``1 / sqrt(D)`` by the shared rsqrt unit
output                  ``128 + round(d G)``, saturated                       u8
======================  ===================================================  ===========
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fixedpoint import Rounding
from fixedpoint.errors import ConfigError, WorkbenchError

from ...contracts.common import check_bool, check_int, check_number
from ...contracts.images import check_u8
from ...units.rsqrt import RsqrtConfig

__all__ = ["PrefilterError", "PrefilterConfig", "PrefilterResult", "FilterShape", "check_template", "radius",
           "kernel_taps", "gaussian_kernel", "log_rom", "x_bits", "check_pipeline", "C_FRAC"]

#: fractional bits of the constant 127 / clip_sigma
C_FRAC = 16


class PrefilterError(WorkbenchError):
    """Input the pre-filter cannot take (not a 2-D uint8 template, a filter larger than it)."""


@dataclass(frozen=True)
class FilterShape:
    """What the pipeline asks for (``[coarse] prefilter_*``): validated once, read by both sides."""

    inner_sigma_px: float = 1.0
    outer_sigma_px: float = 4.0
    clip_sigma: float = 3.0
    log: bool = True

    def __post_init__(self):
        for n in ("inner_sigma_px", "outer_sigma_px", "clip_sigma"):
            check_number("prefilter", n, getattr(self, n), 0.0, math.inf, error=PrefilterError)
        if not self.outer_sigma_px > self.inner_sigma_px:
            raise PrefilterError(f"prefilter outer_sigma_px {self.outer_sigma_px} must exceed inner_sigma_px "
                                 f"{self.inner_sigma_px}")
        check_bool("prefilter", "log", self.log, PrefilterError)


@dataclass(frozen=True)
class PrefilterConfig:
    """The template pre-filter engine (design section ``[prefilter]``).

    Attributes
    ----------
    log_frac : int
        Fractional bits of the ``ln(1 + g)`` ROM, 2..12 (default 8: 256 words of 11 bits).
    coef_frac : int
        Fractional bits of the Gaussian taps, 6..18 (default 14); each kernel is rounded to sum
        to exactly ``2**coef_frac`` (its centre tap takes the rounding's remainder), so a flat
        region stays flat.
    guard_bits : int
        Fractional bits the blurs keep beyond ``log_frac``, 0..8 (default 4).
    gain_frac : int
        Fractional bits of the normalization gain, 8..24 (default 16).
    rsqrt : RsqrtConfig
        The reciprocal-square-root unit of the gain (:mod:`hdl_models.units.rsqrt`, default ROM of 10
        address bits, one Newton step, 20 fractional bits).
    rounding : Rounding
        How every cast rounds (default HALF_EVEN).
    max_radius_px : int
        Kernel radius the engine's line buffers hold, 1..32 (default 16: σ up to 4 px, the
        pipeline's default outer blur); a wider filter is refused.
    max_template_px : int
        Largest template side, 8..256 (default 128: the coarse step's largest template);
        the exact statistics stay in int64 up to it.
    on_fpga : bool
        The design has this engine on the FPGA (timing and resources in ``visinav rate``'s
        frame); False (default): the template is pre-filtered on the host.
    pixels_per_clock : int
        Pixels per clock, 1..8 (default 1).
    vector_size : int
        Side of the templates of generated vector cases, 8..256 (default 48).
    """

    log_frac: int = 8
    coef_frac: int = 14
    guard_bits: int = 4
    gain_frac: int = 16
    rsqrt: RsqrtConfig = field(default_factory=RsqrtConfig)
    rounding: Rounding = Rounding.HALF_EVEN
    max_radius_px: int = 16
    max_template_px: int = 128
    on_fpga: bool = False
    pixels_per_clock: int = 1
    vector_size: int = 48

    def __post_init__(self):
        for name, lo, hi in (("log_frac", 2, 12), ("coef_frac", 6, 18), ("guard_bits", 0, 8), ("gain_frac", 8, 24),
                             ("max_radius_px", 1, 32), ("max_template_px", 8, 256), ("pixels_per_clock", 1, 8),
                             ("vector_size", 8, 256)):
            check_int("prefilter", name, getattr(self, name), lo, hi)
        check_bool("prefilter", "on_fpga", self.on_fpga)
        if self.gain_frac > self.rsqrt.frac + C_FRAC:
            raise ConfigError(f"prefilter.gain_frac = {self.gain_frac} exceeds prefilter.rsqrt.frac + {C_FRAC}")
        # the exact statistics: x < 2**x_bits (ln 256 < 8: 3 + log_frac bits; grey levels: 8), the
        # blurs keep guard_bits more, |d| < 2**(x_bits + guard_bits + 1), n Q < n² |d|² < 2**62
        n = self.max_template_px ** 2
        if n * n * (1 << (2 * (x_bits(self) + self.guard_bits + 1))) >= 1 << 62:
            raise ConfigError(f"prefilter.max_template_px = {self.max_template_px} with log_frac + guard_bits = "
                              f"{self.log_frac + self.guard_bits}: the template's exact statistics exceed 62 bits")


@dataclass(frozen=True)
class PrefilterResult:
    """One template, pre-filtered: ``image`` (T, T) uint8; the model's ``status``
    (``{"overflow": {"output": n}, "flat": bool, "gain_raw": G}``), empty for the reference."""

    image: np.ndarray
    status: dict = field(default_factory=dict)


def check_template(tpl, r: int, max_side: int | None = None) -> np.ndarray:
    """``tpl`` as a C-contiguous 2-D uint8 array whose sides exceed the blur's radius ``r`` px
    (reflect-101 needs that) and, for the engine, are at most ``max_side``."""
    t = check_u8(tpl, "template", PrefilterError, require_array=True)
    if min(t.shape) <= r:
        raise PrefilterError(f"template {t.shape[0]}x{t.shape[1]} does not hold the blur's radius of {r} px")
    if max_side is not None and max(t.shape) > max_side:
        raise PrefilterError(f"template {t.shape[0]}x{t.shape[1]} exceeds prefilter.max_template_px = {max_side}")
    return t


def x_bits(cfg: PrefilterConfig) -> int:
    """Bits of the filtered quantity ``x`` before the blurs, for either filter: ``ln(1 + g)`` in
    ``log_frac`` fractional bits (< 8 · 2**log_frac) or the grey level itself (< 2**8)."""
    return max(3 + cfg.log_frac, 8)


def radius(sigma: float) -> int:
    """Kernel radius of ``cv2.GaussianBlur`` for a float image and ``ksize = (0, 0)``: its size is
    ``round(8 σ + 1) | 1``."""
    return (int(math.floor(sigma * 8 + 1 + 0.5)) | 1) // 2


def gaussian_kernel(sigma: float) -> np.ndarray:
    """The float taps (2 r + 1,) of ``cv2.getGaussianKernel`` for σ (normalized to sum 1)."""
    r = radius(sigma)
    x = np.arange(-r, r + 1, dtype=np.float64)
    k = np.exp(-x * x / (2.0 * sigma * sigma))
    return k / k.sum()


def kernel_taps(sigma: float, coef_frac: int) -> np.ndarray:
    """The engine's integer taps (2 r + 1,) int64: the Gaussian rounded to ``coef_frac`` bits, the
    centre tap taking the remainder so that they sum to exactly ``2**coef_frac``. (A coefficient
    ROM: computed once from floats, as at synthesis.)"""
    q = np.floor(gaussian_kernel(sigma) * (1 << coef_frac) + 0.5).astype(np.int64)
    q[len(q) // 2] += (1 << coef_frac) - int(q.sum())
    return q


def log_rom(log_frac: int) -> np.ndarray:
    """The 256-word ROM ``round(ln(1 + g) 2**log_frac)`` (int64; built once from floats)."""
    return np.floor(np.log1p(np.arange(256, dtype=np.float64)) * (1 << log_frac) + 0.5).astype(np.int64)


def check_pipeline(cfg: PrefilterConfig, pipeline) -> str | None:
    """What of the image pipeline's ``[coarse]`` table this engine cannot serve: a template beyond
    ``max_template_px``, an outer blur wider than its line buffers (``StageSpec.check``)."""
    c = pipeline.coarse
    if c.prefilter == "none":
        return None
    if c.template_px > cfg.max_template_px:
        return (f"coarse.template_px = {c.template_px} exceeds the engine's prefilter.max_template_px = "
                f"{cfg.max_template_px}")
    r = radius(c.prefilter_outer_sigma_px)
    if r > cfg.max_radius_px:
        return (f"coarse.prefilter_outer_sigma_px = {c.prefilter_outer_sigma_px} needs a kernel radius of {r} px, "
                f"beyond the engine's prefilter.max_radius_px = {cfg.max_radius_px}")
    if c.min_template_px <= r:
        return (f"coarse.min_template_px = {c.min_template_px} does not hold the outer blur's radius of {r} px")
    return None
