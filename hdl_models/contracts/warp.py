"""The template warp's contract: configuration, result type and input checks.

Shared by the bit-accurate model (:mod:`hdl_models.warp`) and the float reference
(:mod:`frontend.warp_ref`): both take a uint8 source, float homographies (output pixel ->
source pixel) and an output shape, refuse the same input with the same :class:`WarpError`
(:func:`check_source`, :func:`check_out_shape`, :func:`broadcast_warps`,
:func:`normalize_homography`), and return a :class:`WarpResult`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from fixedpoint import Format, Rounding
from fixedpoint.errors import ConfigError, WorkbenchError

from ..units.recip import RecipConfig
from .common import check_section, check_signed_formats, real_value, value_property
from .images import check_u8

__all__ = ["WarpError", "Mapping", "WeightTable", "W_CENTRE", "WarpConfig", "WarpResult", "check_cfg",
           "check_source", "check_out_shape", "broadcast_warps", "output_corners", "normalize_homography",
           "check_flag"]


class WarpError(WorkbenchError):
    """Input the warp cannot take: bad image, bad or degenerate homography, bad shape."""


class Mapping(enum.Enum):
    """How source coordinates are generated from the homography."""

    PROJECTIVE = "projective"  # per-pixel reciprocal of w: exact projective mapping
    AFFINE = "affine"  # per-template affine (H's last row 0 0 1): adders only


class WeightTable(enum.Enum):
    """Which 2-D bilinear weights the interpolator uses."""

    OPENCV = "opencv"  # OpenCV's BilinearTab_i: u(coef_bits) weights, (2**C-1, 0, 0, 1) at integer coords
    PRODUCT = "product"  # exact products of the 1-D weights (2**C at integer coords)

#: The host scales each homography so that w takes this value at the output centre.
W_CENTRE = 1.5


@dataclass(frozen=True)
class WarpConfig:
    """The template-warping block (coordinate generator + bilinear interpolator).

    Attributes
    ----------
    mapping : Mapping
        PROJECTIVE (default: per-pixel LUT + Newton reciprocal of w, the exact homography up to
        rounding) or AFFINE (per-template affine, no divider; see the module docstring for the
        error each makes).
    h_fmt : Format
        Homography coefficients (default s40.28: +-2048 px of translation, and 2**-28 resolution
        so that a perspective coefficient of 1e-4 / px keeps 5 significant digits).
    h_rounding : Rounding
        How :func:`warp` quantizes a float homography into ``h_fmt`` on the host (HALF_EVEN).
    num_fmt : Format
        Register of the numerators U, V in front of the reciprocal multiplier (default s32.8:
        +-8M px in 1/256 px; the product with the reciprocal is 32 x 25 bits).
    num_rounding : Rounding
        Requantization of U, V into ``num_fmt`` (HALF_EVEN). Saturating.
    recip : RecipConfig
        The reciprocal unit (LUT 10 bits, one Newton step, 24 fractional bits).
    coord_frac : int
        Fractional bits F of the source coordinates (default 8: 1/256 px. OpenCV's 5 bits,
        1/32 px, move a sample by up to 1/64 px per axis, which on real texture with gradients
        of 100-200 grey levels/px costs 2-4 grey levels: 0.7 % of the interior pixels of
        ``camera()`` crops and 3 % of ``grass()`` crops end more than 1 grey level from the
        float warp. With 8 bits the error stays below 0.94 grey levels on all of them.)
    coord_word : int
        Word of the coordinates, sign included (default 21: +-4096 px in 1/256 px).
    coord_rounding : Rounding
        Rounding of the coordinates to 2**-F (HALF_EVEN, as OpenCV's cvRound). Saturating.
    coef_bits : int
        Fractional bits C of the bilinear weights (default 16 = 2F: the exact products of the
        9-bit 1-D weights, 17 bits at integer coordinates; OpenCV uses 15 with F = 5).
    weight_table : WeightTable
        PRODUCT (default: the exact products, four 9x9-bit multipliers per pixel) or OPENCV
        (OpenCV's BilinearTab_i, a ROM of 2**(2F) x 4 words at F = 5).
    weight_rounding : Rounding
        Rounding of the weight products when coef_bits < 2 coord_frac (PRODUCT only).
    out_rounding : Rounding
        Rounding of the accumulator to 8 bits (HALF_UP: OpenCV's (acc + 2**14) >> 15).
    border_value : int
        What a source tap outside the image reads (0..255, default 0: BORDER_CONSTANT 0).
    pixels_per_clock : int
        Architectural: output pixels per clock (parallel interpolators; each reads 4 taps).
        Read by the timing/resource models; the values do not depend on it.
    clock_mhz : float
        Architectural: clock of the block (default 150 MHz).
    src_size : int
        Source side S of generated vector cases (default 64: a 21-px template at scale 2 and
        any rotation needs 21 * 2 * sqrt(2) = 59 px).
    out_size : int
        Output side T of generated vector cases and of ``vectors check`` (default 21: the JPL
        correlator's 21x21 templates).
    """

    mapping: Mapping = Mapping.PROJECTIVE
    h_fmt: Format = Format(40, 28)
    h_rounding: Rounding = Rounding.HALF_EVEN
    num_fmt: Format = Format(32, 8)
    num_rounding: Rounding = Rounding.HALF_EVEN
    recip: RecipConfig = field(default_factory=RecipConfig)
    coord_frac: int = 8
    coord_word: int = 21
    coord_rounding: Rounding = Rounding.HALF_EVEN
    coef_bits: int = 16
    weight_table: WeightTable = WeightTable.PRODUCT
    weight_rounding: Rounding = Rounding.HALF_EVEN
    out_rounding: Rounding = Rounding.HALF_UP
    border_value: int = 0
    pixels_per_clock: int = 1
    clock_mhz: float = 150.0
    src_size: int = 64
    out_size: int = 21

    def __post_init__(self):
        def bad(name, msg):
            raise ConfigError(f"warp.{name}: {msg}")

        check_signed_formats(self, "warp", ("h_fmt", "num_fmt"), "s40.28",
                             " (coefficients and numerators take both signs)")
        if not 1 <= self.coord_frac <= 10:
            bad("coord_frac", f"must be in 1..10, got {self.coord_frac}")
        if not self.coord_frac + 2 <= self.coord_word <= 32:
            bad("coord_word", f"must be in coord_frac + 2 = {self.coord_frac + 2}..32, got {self.coord_word}")
        if not 1 <= self.coef_bits <= 24:
            bad("coef_bits", f"must be in 1..24, got {self.coef_bits}")
        if self.weight_table is WeightTable.OPENCV and self.coef_bits < 2 * self.coord_frac:
            bad("weight_table", f"OPENCV reproduces OpenCV's table only with coef_bits >= 2 * coord_frac "
                                f"(OpenCV: 15 >= 10), got coef_bits {self.coef_bits}, coord_frac "
                                f"{self.coord_frac}; use PRODUCT")
        if not 0 <= self.border_value <= 255:
            bad("border_value", f"must be a grey level 0..255, got {self.border_value}")
        if not 1 <= self.pixels_per_clock <= 64:
            bad("pixels_per_clock", f"must be in 1..64, got {self.pixels_per_clock}")
        if not 0 < self.clock_mhz <= 2000:
            bad("clock_mhz", f"must be in (0, 2000], got {self.clock_mhz}")
        if not 2 <= self.src_size <= 4096:
            bad("src_size", f"must be in 2..4096, got {self.src_size}")
        if not 1 <= self.out_size <= 4096:
            bad("out_size", f"must be in 1..4096, got {self.out_size}")
        if self.src_size > (1 << (self.coord_word - self.coord_frac - 1)) - 2:
            bad("src_size", f"{self.src_size} px does not fit the coordinate format {self.coord_fmt} "
                            f"(a saturated coordinate must still lie outside the source)")
        width = self.num_fmt.word + self.recip.frac + 2
        if self.mapping is Mapping.PROJECTIVE and width > 63:
            bad("num_fmt", f"the product num_fmt x reciprocal needs {width} bits, at most 63 are exact; "
                           f"narrow num_fmt or recip.frac")
        if self.h_fmt.frac < self.coord_frac:
            bad("h_fmt", f"needs at least coord_frac = {self.coord_frac} fractional bits, has {self.h_fmt.frac}")

    @classmethod
    def opencv_compatible(cls, **overrides) -> "WarpConfig":
        """The configuration whose interpolation equals ``cv2.remap`` (CV_16SC2 maps) bit for bit.

        coord_frac 5, coef_bits 15, weight_table OPENCV, out_rounding HALF_UP (OpenCV's
        INTER_BITS, INTER_REMAP_COEF_BITS, BilinearTab_i and FixedPtCast); coordinates rounded
        HALF_EVEN like cvRound, in s18.5. ``overrides`` set any other field.
        """
        base = dict(coord_frac=5, coord_word=18, coef_bits=15, weight_table=WeightTable.OPENCV,
                    out_rounding=Rounding.HALF_UP, coord_rounding=Rounding.HALF_EVEN)
        base.update(overrides)
        return cls(**base)

    @property
    def coord_fmt(self) -> Format:
        """Format of the source coordinates, s{coord_word}.{coord_frac}."""
        return Format(self.coord_word, self.coord_frac, True)

    @property
    def dst_fmt(self) -> Format:
        return Format(8, 0, False)

    @property
    def coord_dtype(self) -> np.dtype:
        """The word the raw coordinates are stored in: int32 when ``coord_fmt`` fits it (the
        coords port is most of a warp's output bytes), else int64."""
        return np.dtype(np.int32 if self.coord_word <= 32 else np.int64)


@dataclass(frozen=True)
class WarpResult:
    """What a warp returns; the same class for the bit-accurate model and the float reference.

    Attributes
    ----------
    dst : ndarray [N, Ty, Tx] (or [Ty, Tx] for one warp)
        Fixed: raw integers in ``dst_fmt`` (u8.0), stored as uint8. Float: float64 grey levels,
        unrounded.
    coords : ndarray [..., Ty, Tx, 2], or None (``keep_coords=False``)
        Source coordinates (x, y) of every output pixel. Fixed: raw integers in ``coord_fmt``,
        stored as ``WarpConfig.coord_dtype`` (int32 for coord_word <= 32). Float: float64
        pixels (the exact projective mapping).
        (The narrow words are storage only: widen them, ``astype(np.int64)``, before arithmetic
        that may leave their range.)
    border : ndarray [N] int64 (or a 0-d array)
        Output pixels whose coordinate lies outside the source (they take in ``border_value``).
    h : ndarray [..., 3, 3]
        The homography as used: fixed, raw int64 in ``h_fmt`` (normalized, quantized, and for
        AFFINE the affine approximation); float, float64.
    dst_fmt, coord_fmt, h_fmt : Format or None
        None for float results.
    status : dict
        Totals: ``overflow`` (per quantization point: ``coords``, ``num``, ``dst``),
        ``border_pixels``, ``w_nonpositive``, ``pixels``.
    per_case : dict
        The same counts per warp, int64 [N] arrays (scalars for one warp): ``border``,
        ``num``, ``coords``, ``dst``, ``w_nonpositive``.
    """

    dst: np.ndarray
    coords: np.ndarray
    border: np.ndarray
    h: np.ndarray
    dst_fmt: Format | None
    coord_fmt: Format | None
    h_fmt: Format | None
    status: dict
    per_case: dict = field(default_factory=dict)

    @property
    def is_fixed(self) -> bool:
        return self.dst_fmt is not None

    dst_value = value_property("dst", "dst_fmt", "dst in grey levels (float64).")

    @property
    def coords_value(self) -> np.ndarray:
        """coords in pixels (float64), (x, y) on the last axis."""
        if self.coords is None:
            raise WarpError("this warp did not keep its coordinates (keep_coords=False)")
        return real_value(self.coords, self.coord_fmt)

    def image_u8(self) -> np.ndarray:
        """dst as a uint8 image: the fixed result exactly, the float one rounded half up."""
        if self.dst_fmt is not None:
            return self.dst.astype(np.uint8, copy=False)
        return np.clip(np.floor(self.dst + 0.5), 0, 255).astype(np.uint8)


# -- input checks ----------------------------------------------------------------------------------
def check_cfg(cfg) -> WarpConfig:
    """``cfg``, or the default design's section for None; WarpError for anything else."""
    return check_section(cfg, WarpConfig, WarpError, "a WarpConfig (the design's warp section)")


def check_source(src) -> np.ndarray:
    """The source image(s) as a C-contiguous uint8 [rows, cols] or [N, rows, cols] of at least 2x2
    pixels; else WarpError."""
    return check_u8(src, "source image", WarpError, ndims=(2, 3), min_side=2)


def check_out_shape(out_shape) -> tuple[int, int]:
    """(rows, cols) of the output as two integers in 1..16384; else WarpError."""
    try:
        ty, tx = (int(v) for v in out_shape)
        ok = all(float(v) == int(v) for v in out_shape)
    except (TypeError, ValueError):
        raise WarpError(f"out_shape must be (rows, cols), got {out_shape!r}") from None
    if not ok or not (1 <= ty <= 1 << 14 and 1 <= tx <= 1 << 14):
        raise WarpError(f"out_shape must be two integers in 1..16384, got {out_shape!r}")
    return ty, tx


def broadcast_warps(src: np.ndarray, H: np.ndarray, what: str):
    """Pair sources and homographies: (src [Ns, r, c], H [N, 3, 3], source index per warp, single).

    One image with H [N, 3, 3] gives N warps of that image; a batch of N images needs N
    homographies; ``single`` says both were given without a batch axis.
    """
    if H.shape[-2:] != (3, 3) or H.ndim not in (2, 3):
        raise WarpError(f"{what} must be [3, 3] or [N, 3, 3], got shape {H.shape}")
    single = H.ndim == 2 and src.ndim == 2
    Hb = H[None] if H.ndim == 2 else H
    if src.ndim == 3:
        if H.ndim != 3 or H.shape[0] != src.shape[0]:
            raise WarpError(f"a batch of {src.shape[0]} source images needs {what} of shape "
                            f"[{src.shape[0]}, 3, 3], got {H.shape}")
        return src, Hb, np.arange(src.shape[0], dtype=np.int64), single
    return src[None], Hb, np.zeros(Hb.shape[0], dtype=np.int64), single


def output_corners(ty, tx):
    """(x, y) of the four corner pixels of a ty x tx output, float64 [4, 2]."""
    return np.array([[0, 0], [tx - 1, 0], [0, ty - 1], [tx - 1, ty - 1]], dtype=np.float64)


def normalize_homography(H, out_shape) -> np.ndarray:
    """Check float homographies and scale each so that w = W_CENTRE = 1.5 at the output centre.

    A homography is defined up to scale; the host fixes the scale (and sign) so that the
    denominator the hardware divides by sits in the middle of the binade [1, 2): w then keeps one
    exponent over the whole output unless it varies by more than -33/+33 %, so the reciprocal's
    exponent and the coordinate barrel shift are constant per template. Raises :class:`WarpError`
    for a non-finite or singular H and for one that maps an output corner to w <= 0 (behind the
    camera: w is affine in (x, y), so positive corners mean positive everywhere).

    Parameters
    ----------
    H : array [3, 3] or [N, 3, 3], float
        Output pixel (x, y, 1) -> source (u, v, w), source pixel (u/w, v/w).
    out_shape : (rows, cols)

    Returns
    -------
    float64 array of H's shape.
    """
    ty, tx = check_out_shape(out_shape)
    a = np.asarray(H)
    if a.dtype.kind not in "iuf":
        raise WarpError(f"homography must hold real numbers, got dtype {a.dtype}")
    a = np.array(a, dtype=np.float64)
    if a.shape[-2:] != (3, 3) or a.ndim not in (2, 3):
        raise WarpError(f"homography must be [3, 3] or [N, 3, 3], got shape {a.shape}")
    b = a.reshape(-1, 3, 3)
    if not np.isfinite(b).all():
        i = int(np.argwhere(~np.isfinite(b).all(axis=(1, 2)))[0, 0])
        raise WarpError(f"homography {i} is not finite (NaN or inf)")
    cx, cy = (tx - 1) / 2.0, (ty - 1) / 2.0
    rows = np.prod(np.linalg.norm(b, axis=2), axis=1)
    det = np.linalg.det(b)
    singular = ~(rows > 0) | (np.abs(det) <= 1e-12 * rows)
    if singular.any():
        i = int(np.argmax(singular))
        raise WarpError(f"homography {i} is singular (det {det[i]:.3g}): it does not map the plane onto the plane")
    wc = b[:, 2, 0] * cx + b[:, 2, 1] * cy + b[:, 2, 2]
    if np.any(wc == 0):
        raise WarpError(f"homography {int(np.argmax(wc == 0))} maps the output centre to infinity (w = 0)")
    out = b * (W_CENTRE / wc)[:, None, None]
    c = output_corners(ty, tx)
    w = out[:, 2, 0, None] * c[:, 0] + out[:, 2, 1, None] * c[:, 1] + out[:, 2, 2, None]
    if not (w > 0).all():
        i, j = (int(v) for v in np.argwhere(~(w > 0))[0])
        raise WarpError(f"homography {i} maps output pixel ({int(c[j, 0])}, {int(c[j, 1])}) to w = "
                        f"{w[i, j] / W_CENTRE:.3g} relative to the centre: the output crosses the horizon")
    return out.reshape(a.shape)


def check_flag(v, name: str) -> bool:
    """A keyword flag (``keep_coords``) as a bool; WarpError unless it is True or False."""
    if not isinstance(v, (bool, np.bool_)):
        raise WarpError(f"{name} must be True or False, got {v!r}")
    return bool(v)
