"""The FFT map matcher's contract: configuration, result types, input checks and peak rule.

Shared by the bit-accurate model (:mod:`hdl_models.fft_match`) and the float reference
(:mod:`frontend.fft_match_ref`): both check the template and the map window the same way
(:func:`match_inputs`), return an :class:`FFTMatchResult` (and store a :class:`MapSpectrum` per map
window), and pick the peak by the same rule (:func:`peaks`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fixedpoint import Format

from ..fft_config import FFTError, FFTMatchConfig
from .common import check_section, real_value
from .images import check_grey_levels

__all__ = ["FFTMatchConfig", "FFTError", "MapSpectrum", "FFTMatchResult", "check_cfg", "check_map",
           "check_template", "check_images", "window_copy", "check_spectrum", "match_inputs", "peaks"]


# -- results -------------------------------------------------------------------------------------
@dataclass(eq=False)
class MapSpectrum:
    """What the matcher stores per map window: its spectrum and its normalization.

    Attributes
    ----------
    re, im : ndarray [M, M] ([M/2 + 1, M], bin-major, with ``fft_match.real_fft``)
        Spectrum of the mean-removed map (raw in ``fmt``: int32 words when ``fmt`` fits them,
        else int64; float64 for the float reference).
    fmt : Format or None
    exponent : int
        Block exponent of the spectrum (0 for float).
    mean : int
        mu_I, the removed mean.
    box_sum : ndarray [K, K] int32 (int64 where 255 n needs more bits)
        S = sum of I - mu_I over the T x T window at each valid placement.
    box_var : ndarray [K, K]
        A_I = n Q - S**2 (int64, exact), n**2 times the window variance.
    rsqrt_y, rsqrt_e : ndarray [K, K] int32 or int64 (the digit recurrence's in int32 words
        when R + 1 <= 32), or None
        Reciprocal square root of A_I (fixed only): 1/sqrt(A_I) ~= y 2**-(P + e/2); y = 0 flat.
    config : FFTMatchConfig
        The configuration it was computed under (a match refuses a spectrum of another one).
    map_u8 : ndarray [M, M] uint8, read-only
        The map window it was computed from (:func:`window_copy`): a match given both the map
        and the spectrum refuses a spectrum of another map by comparing the two (1 byte a pixel,
        a fraction of a millisecond - a hash of the map cost more than the rest of the check).
    status : dict
        Overflow counts and exponent of the map FFT.
    """

    re: np.ndarray
    im: np.ndarray
    fmt: Format | None
    exponent: int
    mean: int
    box_sum: np.ndarray
    box_var: np.ndarray
    rsqrt_y: np.ndarray | None
    rsqrt_e: np.ndarray | None
    config: FFTMatchConfig
    map_u8: np.ndarray
    status: dict = field(default_factory=dict)


@dataclass(eq=False)
class FFTMatchResult:
    """Outcome of a match (fixed or float), read the same way either way.

    Attributes
    ----------
    offset : tuple (row, col)
        Top-left corner of the template in the map at the correlation peak, pixels.
    peak, second : int or float
        Peak score and best score outside the exclusion zone: raw in ``score_format`` (fixed) or
        float (float reference). :attr:`peak_value`, :attr:`second_value` are floats either way.
    score : ndarray [M-T+1, M-T+1]
        The score surface (raw int64, or float64).
    score_format : Format or None
    status : dict
        Overflow counts per block, exponents, shifts (AMD C-model style).
    trace : dict
        With ``trace=True``: intermediate arrays (spectra, cross power, correlation, sums).
    """

    offset: tuple
    peak: int | float
    second: int | float
    score: np.ndarray
    score_format: Format | None
    status: dict = field(default_factory=dict)
    trace: dict = field(default_factory=dict)

    @property
    def is_fixed(self) -> bool:
        return self.score_format is not None

    def _val(self, v) -> float:
        return float(v) * self.score_format.lsb if self.score_format is not None else float(v)

    @property
    def peak_value(self) -> float:
        return self._val(self.peak)

    @property
    def second_value(self) -> float:
        return self._val(self.second)

    @property
    def ambiguity(self) -> float:
        """second / peak, clipped to [0, 1]; 1.0 when the peak is not positive (no match)."""
        p, s = self.peak_value, self.second_value
        if p <= 0:
            return 1.0
        return float(min(max(s / p, 0.0), 1.0))

    @property
    def score_float(self) -> np.ndarray:
        """The surface as float64 values."""
        return np.asarray(real_value(self.score, self.score_format), dtype=np.float64)


# -- input checks --------------------------------------------------------------------------------
def check_cfg(cfg) -> FFTMatchConfig:
    """``cfg`` if it is an FFTMatchConfig; FFTError otherwise."""
    return check_section(cfg, FFTMatchConfig, FFTError, "an FFTMatchConfig", default=False)


def check_map(map_u8, cfg: FFTMatchConfig, as_int64: bool = True) -> np.ndarray:
    """The map window as int64 [M, M] (``as_int64=False``: checked, as given); FFTError naming the
    problem otherwise."""
    I = check_grey_levels(map_u8, "map", FFTError, as_int64)
    M = cfg.map_size
    if I.shape != (M, M):
        raise FFTError(f"map window is {I.shape[0]} x {I.shape[1]}, the configuration's is {M} x {M} "
                       f"(fft_match.fft.size)")
    return I


def check_template(template_u8, cfg: FFTMatchConfig, map_shape=None) -> np.ndarray:
    """The template as int64 [T, T]; FFTError for a wrong size, a template larger than the map
    window, or a flat template (its zero-mean normalization does not exist)."""
    T = check_grey_levels(template_u8, "template", FFTError)
    M = cfg.map_size
    mh, mw = map_shape if map_shape is not None else (M, M)
    if T.shape[0] > mh or T.shape[1] > mw:
        raise FFTError(f"template {T.shape[0]} x {T.shape[1]} is larger than the map window {mh} x {mw}")
    t = cfg.template_size
    if T.shape != (t, t):
        raise FFTError(f"template is {T.shape[0]} x {T.shape[1]}, the configuration's is {t} x {t} "
                       f"(fft_match.template_size)")
    if int(T.max()) == int(T.min()):
        raise FFTError(f"template is flat (every pixel {int(T.max())}): zero variance, no normalized "
                       f"correlation exists")
    return T


def check_images(template_u8, map_u8, cfg: FFTMatchConfig, as_int64: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Both images checked (template against the map's actual shape first); the map as in
    :func:`check_map`."""
    m = np.asarray(map_u8) if map_u8 is not None else None
    T = check_template(template_u8, cfg, m.shape if m is not None and m.ndim == 2 else None)
    return T, check_map(map_u8, cfg, as_int64)


def window_copy(I: np.ndarray) -> np.ndarray:
    """A read-only uint8 copy of a checked map window (what a stored spectrum keeps of its map)."""
    c = np.array(I, dtype=np.uint8, order="C")
    c.flags.writeable = False
    return c


def check_spectrum(spec, cfg: FFTMatchConfig, I: np.ndarray | None, fixed: bool) -> None:
    """FFTError unless ``spec`` is a MapSpectrum of this configuration, of the kind ``fixed``
    says (bit-accurate or float) and, when the map ``I`` is given, of that map."""
    if not isinstance(spec, MapSpectrum):
        raise FFTError(f"map_spectrum must be a MapSpectrum, got {type(spec).__name__}")
    if spec.config != cfg:
        raise FFTError("map_spectrum was computed under a different fft_match configuration")
    if (spec.fmt is not None) != fixed:
        raise FFTError("map_spectrum comes from the " + ("float reference" if spec.fmt is None else
                       "bit-accurate model") + "; compute it with the same implementation as the match")
    if I is not None and not np.array_equal(I, spec.map_u8):
        raise FFTError("map_spectrum was computed from a different map window than map_u8")


def match_inputs(template_u8, map_u8, cfg: FFTMatchConfig, map_spectrum, compute_spectrum, fixed: bool):
    """The checked template (int64) and map spectrum of a match (the bit-accurate model's or the
    float reference's: ``compute_spectrum(map, cfg)`` when none is given, ``fixed`` the kind a
    given one must be)."""
    if map_u8 is None and map_spectrum is None:
        raise FFTError("fft_match needs map_u8, or a map_spectrum computed from it")
    if map_u8 is not None:  # (beside a stored spectrum the map is only compared: not converted)
        Tm, I = check_images(template_u8, map_u8, cfg, as_int64=map_spectrum is None)
    else:
        Tm, I = check_template(template_u8, cfg), None
    if map_spectrum is None:
        return Tm, compute_spectrum(I, cfg)
    check_spectrum(map_spectrum, cfg, I, fixed=fixed)
    return Tm, map_spectrum


# -- the peak rule -------------------------------------------------------------------------------
def peaks(score, radius: int):
    """The peak rule of the matcher, on an integer or a float score surface [K0, K1].

    Returns (row, col, peak, second, found): the largest score, first in row-major order (as
    ``cv2.minMaxLoc``), and the largest score more than ``radius`` pixels (Chebyshev distance)
    from it; ``found`` is False when no pixel lies that far (the result then reports 0, and
    ``second`` is ``score[0, 0]``). The model's kernel (``fft_match_kernels.peaks_rows``) is
    tested against this function.
    """
    s = np.asarray(score)
    k0, k1 = s.shape
    row, col = divmod(int(np.argmax(s)), k1)
    lo, hi = max(row - radius, 0), row + radius + 1  # the rows within the radius
    left, right = max(col - radius, 0), col + radius + 1
    # outside the zone: the rows above and below it (whole), the columns left and right of it
    parts = [p for p in (s[:lo], s[hi:], s[lo:hi, :left], s[lo:hi, right:]) if p.size]
    found = bool(parts)
    second = max(p.max() for p in parts) if found else s[0, 0]
    return row, col, s[row, col], second, found
