"""The Harris corner-response engine's contract: configuration, result type, input checks, word
lengths.

Shared by the bit-accurate model (:mod:`.model`) and the float reference (:mod:`.reference`). The
response is Harris & Stephens (1988), as OpenCV's ``cornerHarris`` computes it (``corner.cpp``,
``cornerEigenValsVecs``): 3 x 3 Sobel derivatives ``gx, gy`` of the image (border: reflect-101,
OpenCV's default); the structure tensor's entries ``A = Σ gx²``, ``B = Σ gx gy``, ``C = Σ gy²`` as
unnormalized ``block_size`` x ``block_size`` box sums of the products (same border, applied to
the product images); ``R = A C − B² − k (A + C)²``. The value of a response is in units of the
integer Sobel derivatives (grey levels per pixel, times 8): ``R`` of the integer ``gx, gy``.
OpenCV scales its derivatives of a float image by ``1 / (4 block_size)``, so its response is this
value times ``(4 block_size)**-4``.

The engine's data path (the model computes it in raw integers; every width below follows from
the configuration, nothing is quantized but at the three named casts):

======================  ======================================  ==============================
step                    value                                   word (default design)
======================  ======================================  ==============================
derivatives             ``gx, gy`` exact (|g| <= 1020)          s11
gradient cast           drop ``11 − grad_bits`` LSBs, saturate  s``grad_bits`` (s11: exact)
products                ``gx², gx gy, gy²`` exact               s(2 ``grad_bits`` − 1)
box sums                ``A, B, C`` exact                       + ceil(log2 block²) bits
sum cast                drop :func:`sum_shift` LSBs, saturate   s``sum_bits`` (s26: exact)
response                ``A C − B² − k_q (A + C)²``, ``k_q =    exact in int64 (checked)
                        round(k 2**k_frac) / 2**k_frac``
output cast             drop ``response_shift`` LSBs, overflow  s``response_bits``
======================  ======================================  ==============================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fixedpoint import Overflow, Rounding
from fixedpoint.errors import ConfigError, WorkbenchError

from ...contracts.common import check_bool, check_int
from ...contracts.images import check_u8

__all__ = ["HarrisError", "HarrisConfig", "HarrisResult", "GRAD_EXACT_BITS", "check_image", "sum_shift",
           "sum_exact_bits", "k_raw", "response_lsb_exp", "value_scale"]

#: Bits of an exact 3 x 3 Sobel derivative of 8-bit pixels: |gx| <= 4 * 255 = 1020, signed.
GRAD_EXACT_BITS = 11


class HarrisError(WorkbenchError):
    """Input the Harris engine cannot take (not a 2-D uint8 image, an image smaller than its windows)."""


@dataclass(frozen=True)
class HarrisConfig:
    """The Harris corner-response engine (design section ``[harris]``).

    Attributes
    ----------
    block_size : int
        Side of the structure-tensor window, odd, 3..9 (default 5: the pipeline's corner
        selection, :func:`frontend.harris.select_corners`).
    k : float
        Harris' trace weight (default 0.04, the pipeline's); the model uses it as ``k_frac``
        fractional bits, the reference as it is.
    k_frac : int
        Fractional bits of the constant ``k`` in the engine, 4..20 (default 12: k = 164 / 4096 =
        0.0400390625).
    grad_bits : int
        Word of the derivatives after the gradient cast, 4..11 (default 11 = exact).
    sum_bits : int
        Word of ``A, B, C`` after the sum cast, 8..32 (default 26: exact for block 5 at 11-bit
        derivatives); the cast drops the LSBs :func:`sum_shift` gives.
    response_bits : int
        Word of the output response, 8..48 (default 32).
    response_shift : int
        LSBs the output cast drops, 0..62 (default 19: for the exact default words no response
        can overflow s32, since ``A C − B² <= A C <= (25 · 1020²)² < 2**50``).
    rounding : Rounding
        How every cast rounds (default HALF_EVEN).
    overflow : Overflow
        What an output beyond ``response_bits`` does (default SATURATE); the inner words are wide
        enough by construction.
    on_fpga : bool
        The design has this engine on the FPGA (its timing and resources are in the frame,
        ``visinav rate``); False (default): corners are computed on the host, and the frame
        model leaves it out. The pipeline's choice of model or reference is ``[stages] harris``.
    pixels_per_clock : int
        Pixels the engine takes per clock, 1..8 (default 1).
    images_per_frame : int
        Images the engine scans per camera frame (default 2: the OF image and the ML pyramid
        level, counted at full size).
    vector_size : int
        Side of the square images of generated vector cases, 8..256 (default 32).
    """

    block_size: int = 5
    k: float = 0.04
    k_frac: int = 12
    grad_bits: int = GRAD_EXACT_BITS
    sum_bits: int = 26
    response_bits: int = 32
    response_shift: int = 19
    rounding: Rounding = Rounding.HALF_EVEN
    overflow: Overflow = Overflow.SATURATE
    on_fpga: bool = False
    pixels_per_clock: int = 1
    images_per_frame: int = 2
    vector_size: int = 32

    def __post_init__(self):
        def need(name, lo, hi, odd=False):
            check_int("harris", name, getattr(self, name), lo, hi)
            if odd and getattr(self, name) % 2 == 0:
                raise ConfigError(f"harris.{name} must be an odd integer in {lo}..{hi}, got {getattr(self, name)!r}")

        check_bool("harris", "on_fpga", self.on_fpga)
        need("block_size", 3, 9, odd=True)
        need("k_frac", 4, 20)
        need("grad_bits", 4, GRAD_EXACT_BITS)
        need("sum_bits", 8, 32)
        need("response_bits", 8, 48)
        need("response_shift", 0, 62)
        need("pixels_per_clock", 1, 8)
        need("images_per_frame", 0, 16)
        need("vector_size", 8, 256)
        if not (isinstance(self.k, (int, float)) and math.isfinite(self.k) and 0 < self.k < 0.25):
            raise ConfigError(f"harris.k must be in (0, 0.25), got {self.k!r}")
        if k_raw(self) == 0:
            raise ConfigError(f"harris.k = {self.k} is 0 with harris.k_frac = {self.k_frac} fractional bits")
        if self.vector_size < self.block_size + 2:
            raise ConfigError(f"harris.vector_size = {self.vector_size} is smaller than the "
                              f"{self.block_size + 2}-pixel window of harris.block_size = {self.block_size}")
        # the response in int64: |A C|, |B²| <= M² (M = 2**(sum_bits - 1)), and the k product is
        # formed before its shift: k_raw (2M)² < 2**63, then R = A C − B² − that >> k_frac
        m = 1 << (self.sum_bits - 1)
        if k_raw(self) * (2 * m) ** 2 >= 1 << 63 or 2 * m * m + k_raw(self) * (2 * m) ** 2 // (1 << self.k_frac) >= 1 << 63:
            raise ConfigError(f"harris.sum_bits = {self.sum_bits} with harris.k_frac = {self.k_frac}: the response "
                              f"k (A + C)² does not fit 63 bits; use fewer sum bits or k fractional bits")


@dataclass(frozen=True)
class HarrisResult:
    """One image's corner response, from either side.

    Attributes
    ----------
    response : (H, W) array
        Raw integers (int64) of the model, or OpenCV's float32 response of the reference, as they
        come out: the corner selection ranks them as they are (:func:`frontend.harris.select_corners`).
    scale : float
        Response units (the contract's, see the module docstring) per unit of ``response``: the
        model's output LSB ``2**lsb_exp``, the reference's ``(4 block_size)**4``.
    status : dict
        The model's ``{"overflow": {"gradient": n, "sum": n, "response": n}, "sum_shift": s,
        "lsb_exp": e}``; empty for the reference.
    """

    response: np.ndarray
    scale: float
    status: dict = field(default_factory=dict)

    @property
    def response_value(self) -> np.ndarray:
        """The response in contract units, float64 (exact for the model's raw integers below 2**53)."""
        return np.asarray(self.response, dtype=np.float64) * self.scale


def check_image(image, cfg: HarrisConfig) -> np.ndarray:
    """``image`` as a C-contiguous 2-D uint8 array at least ``block_size + 2`` on a side."""
    img = check_u8(image, "image", HarrisError, require_array=True)
    if min(img.shape) < cfg.block_size + 2:
        raise HarrisError(f"image {img.shape[0]}x{img.shape[1]} is smaller than the {cfg.block_size + 2}-pixel "
                          f"window of harris.block_size = {cfg.block_size}")
    return img


def k_raw(cfg: HarrisConfig) -> int:
    """The engine's constant ``k`` in ``k_frac`` fractional bits (round half away from zero)."""
    return int(math.floor(cfg.k * (1 << cfg.k_frac) + 0.5))


def sum_exact_bits(cfg: HarrisConfig) -> int:
    """Signed bits of the exact box sums of the ``grad_bits`` products."""
    g = 1 << (cfg.grad_bits - 1)          # |g| <= 2**(grad_bits - 1) after the cast (saturation-free)
    return (cfg.block_size ** 2 * g * g).bit_length() + 1


def sum_shift(cfg: HarrisConfig) -> int:
    """LSBs the sum cast drops: what the exact sums have beyond ``sum_bits``."""
    return max(0, sum_exact_bits(cfg) - cfg.sum_bits)


def response_lsb_exp(cfg: HarrisConfig) -> int:
    """The output LSB in response units: ``2**(4 g + 2 s + response_shift)``, ``g`` the gradient
    cast's dropped bits, ``s`` the sum cast's."""
    return 4 * (GRAD_EXACT_BITS - cfg.grad_bits) + 2 * sum_shift(cfg) + cfg.response_shift


def value_scale(block_size: int) -> float:
    """OpenCV's response of a float image times this is the contract's value: ``(4 block_size)**4``."""
    return float((4 * block_size) ** 4)
