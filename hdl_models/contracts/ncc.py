"""The NCC correlator's contract: configuration, result type, input checks and peak rule.

Shared by the bit-accurate model (:mod:`hdl_models.ncc`) and the float reference
(:mod:`frontend.ncc_ref`): both take uint8 templates and windows checked by
:func:`check_inputs`, fill the same arrays (score maps, peaks, subpixel offsets, the per-case
counts of :data:`CASE_COUNTS`) that :func:`assemble_result` turns into an :class:`NCCResult`, and
take the integer peak by the rule of :func:`first_max`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from fixedpoint import Format, Overflow, Rounding
from fixedpoint.errors import ConfigError, WorkbenchError

from ..units.rsqrt import RsqrtConfig
from .common import check_section, check_signed_formats, value_property
from .images import stack_u8

__all__ = ["MAX_SUM", "NCCError", "Subpixel", "exact_bits", "need_word", "NCCConfig", "NCCResult", "CASE_COUNTS",
           "check_cfg", "check_inputs", "assemble_result", "first_max"]

MAX_SUM = 255 * 255  # largest product of two 8-bit pixels


class NCCError(WorkbenchError):
    """Input the correlator cannot take: bad images, sizes, batches."""


class Subpixel(enum.Enum):
    """How the peak is refined to subpixel precision."""

    PARABOLA = "parabola"  # per axis, through the peak and its two neighbours
    QUADRATIC = "quadratic"  # least-squares quadratic surface on the 3x3 neighbourhood


def exact_bits(n: int, win: int | None = None) -> dict:
    """Bits of every exact intermediate for templates of ``n`` pixels (and windows of ``win``).

    Returns a dict name -> (signed, bits): the sum formats of the datapath and ports.
    """
    b = {
        "sum": (False, (255 * n).bit_length()),
        "sum_sq": (False, (MAX_SUM * n).bit_length()),
        "den": (False, (MAX_SUM * n * n).bit_length()),
        "num": (True, (MAX_SUM * n * n).bit_length() + 1),
    }
    if win is not None:
        b["integral_sq"] = (False, (MAX_SUM * win).bit_length())
    return b


def need_word(n: int, win: int) -> tuple[int, str]:
    """The accumulator word the exact sums need, and why."""
    b = exact_bits(n, win)
    need = max(b["num"][1], b["integral_sq"][1])
    if need == b["num"][1]:
        why = (f"n * sum(t*w) reaches {n}**2 * 255**2 = {MAX_SUM * n * n:.4g} ({b['den'][1]} bits) and the "
               f"numerator n*sum(t*w) - sum(t)*sum(w) needs a sign bit more")
    else:
        why = f"the window's sum of squares reaches 255**2 * {win} = {MAX_SUM * win:.4g}"
    return need, why


@dataclass(frozen=True)
class NCCConfig:
    """The NCC correlator.

    Attributes
    ----------
    template_size : int
        Largest template side the design holds (default 21: the JPL correlator's 21x21); also
        the template side of generated vector cases.
    window_size : int
        Largest search-window side (default 100, the JPL 100x100 search areas); also the window
        side of generated vector cases.
    acc_word : int
        Word of the exact sums, numerator and denominators (default 48: a DSP48 accumulator; a
        21x21 template needs 35, checked).
    rsqrt : RsqrtConfig
        The reciprocal-square-root unit (LUT 10 bits, one Newton step, F = 20: relative error
        2**-18.9, which keeps scores within about 2**-17 of the exact NCC).
    norm_rounding : Rounding
        Rounding of the product of the two reciprocal square roots into F fractional bits
        (HALF_EVEN).
    score_fmt : Format
        Format of the scores (default s16.14: 1.0 is representable, and the LSB 2**-14 is
        16x finer than the 2**-10 accuracy target).
    score_rounding : Rounding
        Rounding of the score (HALF_EVEN).
    score_overflow : Overflow
        What a score beyond ``score_fmt`` does (SATURATE; it cannot happen with s16.14, as
        |score| <= 1 up to the rsqrt error).
    subpixel : Subpixel
        QUADRATIC (default) or PARABOLA. On smooth textures shifted by known subpixel amounts
        (``frontend.warp_ncc_stats.subpixel_cases``) the quadratic surface's location error has
        a std of 0.027 px, the per-axis parabolas' 0.11 px: a correlation peak is generally an
        oblique ellipse, whose cross term xy the per-axis fit ignores.
    subpixel_fmt : Format
        Format of the subpixel offsets (default s16.12: +-8 px in 1/4096 px).
    subpixel_rounding : Rounding
        Rounding of the subpixel division (HALF_EVEN).
    positions_per_clock : int
        Architectural: score positions produced per clock (default 1: a full Th x Tw MAC array,
        441 multipliers, per position per clock). Read by the timing/resource models.
    clock_mhz : float
        Architectural: clock of the block (default 150 MHz).
    """

    template_size: int = 21
    window_size: int = 100
    acc_word: int = 48
    rsqrt: RsqrtConfig = field(default_factory=RsqrtConfig)
    norm_rounding: Rounding = Rounding.HALF_EVEN
    score_fmt: Format = Format(16, 14)
    score_rounding: Rounding = Rounding.HALF_EVEN
    score_overflow: Overflow = Overflow.SATURATE
    subpixel: Subpixel = Subpixel.QUADRATIC
    subpixel_fmt: Format = Format(16, 12)
    subpixel_rounding: Rounding = Rounding.HALF_EVEN
    positions_per_clock: int = 1
    clock_mhz: float = 150.0

    def __post_init__(self):
        def bad(name, msg):
            raise ConfigError(f"ncc.{name}: {msg}")

        if not 1 <= self.template_size <= 256:
            bad("template_size", f"must be in 1..256, got {self.template_size}")
        if not self.template_size <= self.window_size <= 4096:
            bad("window_size", f"must be in template_size ({self.template_size})..4096, got {self.window_size}")
        if not 8 <= self.acc_word <= 63:
            bad("acc_word", f"must be in 8..63, got {self.acc_word}")
        check_signed_formats(self, "ncc", ("score_fmt", "subpixel_fmt"), "s16.14")
        if self.score_fmt.int_bits < 2:
            bad("score_fmt", f"needs at least 2 integer bits (sign and 1.0), got {self.score_fmt}")
        if self.subpixel_fmt.int_bits < 2:
            bad("subpixel_fmt", f"needs at least 2 integer bits (offsets reach +-1 px), got {self.subpixel_fmt}")
        if self.subpixel_fmt.frac > 24:
            bad("subpixel_fmt", f"at most 24 fractional bits, got {self.subpixel_fmt}")
        if not 1 <= self.positions_per_clock <= 4096:
            bad("positions_per_clock", f"must be in 1..4096, got {self.positions_per_clock}")
        if not 0 < self.clock_mhz <= 2000:
            bad("clock_mhz", f"must be in (0, 2000], got {self.clock_mhz}")
        msg = self.word_problem(self.template_size ** 2, self.window_size ** 2)
        if msg:
            bad("acc_word", msg)

    def word_problem(self, n: int, win: int) -> str | None:
        """Why the words cannot hold templates of n pixels in windows of win pixels, or None."""
        need, why = need_word(n, win)
        if self.acc_word < need:
            return (f"acc_word {self.acc_word} cannot hold the exact sums of {n}-pixel templates in "
                    f"{win}-pixel windows: {why}, so acc_word must be at least {need}")
        num_bits = exact_bits(n)["num"][1]
        width = num_bits + self.rsqrt.frac + 2
        if width > 63:
            return (f"the normalization product num x 1/sqrt needs {num_bits} + {self.rsqrt.frac + 2} = {width} "
                    f"bits, at most 63 are exact: lower rsqrt.frac to {61 - num_bits} or use smaller templates")
        return None

    @property
    def peak_fmt(self) -> Format:
        return Format(max(1, (self.window_size - 1).bit_length()), 0, False)


@dataclass(frozen=True)
class NCCResult:
    """What a correlation returns; the same class for the bit-accurate model and the float one.

    Attributes
    ----------
    score : ndarray [N, R1, R2] (R = W - T + 1; [R1, R2] for one case)
        Fixed: raw int64 in ``score_fmt``. Float: float64.
    peak : ndarray [N, 2] int64
        (row, col) of the integer peak in the score map (top-left corner of the template).
    subpixel : ndarray [N, 2]
        (d_row, d_col) offset of the true peak from ``peak`` in pixels. Fixed: raw int64 in
        ``subpixel_fmt``. Float: float64.
    peak_score : ndarray [N]
        Score at the peak (raw or float).
    score_fmt, subpixel_fmt : Format or None
        None for float results.
    status : dict
        Totals: ``overflow`` per quantization point, ``flat_windows``, ``flat_templates``,
        ``subpixel_edge``, ``subpixel_degenerate``, ``subpixel_clamped``, ``positions``.
    per_case : dict
        The same counts per case (int64 [N] arrays).
    sums : dict or None
        Exact intermediates when asked for (``keep_sums``): ``sum_t``, ``sum_tt``, ``den_t``
        [N]; ``sum_w``, ``sum_ww``, ``sum_tw``, ``num``, ``den_w`` [N, R1, R2] (int64).
    """

    score: np.ndarray
    peak: np.ndarray
    subpixel: np.ndarray
    peak_score: np.ndarray
    score_fmt: Format | None
    subpixel_fmt: Format | None
    status: dict
    per_case: dict
    sums: dict | None = None

    @property
    def is_fixed(self) -> bool:
        return self.score_fmt is not None

    score_value = value_property("score", "score_fmt", "Scores as float64.")
    subpixel_value = value_property("subpixel", "subpixel_fmt", "Subpixel offsets (d_row, d_col) in pixels, float64.")
    peak_score_value = value_property("peak_score", "score_fmt", "Peak scores as float64.")

    @property
    def location(self) -> np.ndarray:
        """peak + subpixel: the (row, col) of the template's top-left corner, float64 px."""
        return self.peak.astype(np.float64) + self.subpixel_value


#: Per-case counters of a correlation (``NCCResult.per_case``), in kernel column order.
CASE_COUNTS = ("flat_windows", "flat_templates", "score_overflow", "norm_overflow", "subpixel_edge",
               "subpixel_degenerate", "subpixel_clamped", "subpixel_overflow")


# ---------------------------------------------------------------------------------------------
# input checking


def check_cfg(cfg) -> NCCConfig:
    """``cfg``, or the default design's section for None; NCCError for anything else."""
    return check_section(cfg, NCCConfig, NCCError, "an NCCConfig (the design's ncc section)")


def check_inputs(templates_u8, windows_u8, cfg: NCCConfig | None = None):
    """Validate a correlation call; returns (templates [N,Th,Tw], windows [N,Wh,Ww], single).

    Shared by the bit-accurate model and the float reference, so both refuse the same input:
    non-uint8 images, templates larger than their windows, batches of different sizes, case
    counts that disagree, and sizes beyond the design (``template_size``, ``window_size``).
    """
    cfg = check_cfg(cfg)
    t, s1 = stack_u8(templates_u8, "templates", NCCError)
    w, s2 = stack_u8(windows_u8, "windows", NCCError)
    if t.shape[0] != w.shape[0]:
        raise NCCError(f"{t.shape[0]} templates but {w.shape[0]} windows: one window per template")
    th, tw = t.shape[1:]
    wh, ww = w.shape[1:]
    if th > wh or tw > ww:
        raise NCCError(f"template {th}x{tw} is larger than its window {wh}x{ww}")
    if max(th, tw) > cfg.template_size:
        raise NCCError(f"template {th}x{tw} exceeds the design's ncc.template_size {cfg.template_size}")
    if max(wh, ww) > cfg.window_size:
        raise NCCError(f"window {wh}x{ww} exceeds the design's ncc.window_size {cfg.window_size}")
    msg = cfg.word_problem(th * tw, wh * ww)
    if msg:
        raise NCCError(msg)
    return t, w, s1 and s2


def assemble_result(score, peak, sub, pscore, counts, sums_case, sums_pos, keep, single, score_fmt, sub_fmt):
    """An :class:`NCCResult` from the arrays a correlation fills (the model's and the float
    reference's kernels fill the same ones: per-case counts in :data:`CASE_COUNTS` order)."""
    tot = counts.sum(axis=0)
    status = {
        "overflow": {"score": int(tot[2]), "norm": int(tot[3]), "subpixel": int(tot[7])},
        "flat_windows": int(tot[0]), "flat_templates": int(tot[1]), "subpixel_edge": int(tot[4]),
        "subpixel_degenerate": int(tot[5]), "subpixel_clamped": int(tot[6]), "positions": int(score.size),
    }
    per_case = {name: counts[:, i].copy() for i, name in enumerate(CASE_COUNTS)}
    sums = None
    if keep:
        sums = {"sum_t": sums_case[:, 0], "sum_tt": sums_case[:, 1], "den_t": sums_case[:, 2],
                "sum_w": sums_pos[:, 0], "sum_ww": sums_pos[:, 1], "sum_tw": sums_pos[:, 2],
                "num": sums_pos[:, 3], "den_w": sums_pos[:, 4]}
    if single:
        score, peak, sub, pscore = score[0], peak[0], sub[0], pscore[0]
        per_case = {k: v[0] for k, v in per_case.items()}
        if sums is not None:
            sums = {k: v[0] for k, v in sums.items()}
    return NCCResult(score, peak, sub, np.asarray(pscore), score_fmt, sub_fmt, status, per_case, sums)


# ---------------------------------------------------------------------------------------------
# the peak rule


def first_max(scores):
    """The integer peak of score maps [..., R1, R2]: (value, row, col) of the first maximum of each
    map in row-major order (as ``cv2.minMaxLoc``), arrays of the batch shape.

    The rule of both the model and the float reference; the model's kernel (its numba
    ``first_max``) is tested against this function.
    """
    s = np.asarray(scores)
    flat = s.reshape(s.shape[:-2] + (-1,))
    k = np.argmax(flat, axis=-1)
    value = np.take_along_axis(flat, k[..., None], axis=-1)[..., 0]
    row, col = np.divmod(k, s.shape[-1])
    return value, row.astype(np.int64), col.astype(np.int64)
