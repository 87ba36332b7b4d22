"""Configuration of the FFT core (``[fft]``) and of the FFT map matcher (``[fft_match]``).

Every hardware option of the two blocks is one named field here, with a documented default; the
bit-accurate models (:mod:`hdl_models.fft`, :mod:`hdl_models.fft_match`), their float references
(:mod:`frontend.fft_ref`, :mod:`frontend.fft_match_ref`), the vector stages and the timing/resource
models all read the same objects. This module imports no numba, so that loading a design is cheap.

Static formats follow from the fields alone (APyTypes style): :func:`pass_output_word`,
:meth:`FFTConfig.output_format` and :meth:`FFTConfig.pass1_format` say what word and binary point
every register of the datapath has under a configuration; only the block exponent of block floating
point is data dependent, and it is reported beside the data.

Why the defaults are what they are (the 1024 x 1024 map-matching case)
-------------------------------------------------------------------
* ``scaling = BLOCK_FLOATING_POINT``. A fixed schedule of one right shift per radix-2 stage divides
  a 1024 x 1024 transform by 2**20; white data at -6 dBFS (3 sigma = half full scale) grows only by
  sqrt(2**20) = 1024 in rms, so it ends near 5 LSB rms (16-bit words), where the rounding noise of
  20 stages leaves about 20 dB SQNR. A lighter schedule buys SQNR but overflows on some inputs
  (images with a strong mean, a full-scale tone) - detected, but the match is then broken. Block
  floating point shifts only when the data needs it (its look-ahead rule can never overflow) and
  reports the shared exponent, so every stage keeps its signal near full scale.
* ``input = s18.17``, ``twiddle_width = 18``, ``transpose_width = 18``: the natural widths of the
  fabric - an 18-bit sample on the 27-bit port and an 18-bit twiddle on the 18-bit port of one
  DSP48E2 per real product, x18 block RAM, and two complex 18-bit words per 72-bit UltraRAM row
  for the 1024 x 1024 transpose memory (36 Mb: external to BRAM). The matcher needs more than 16
  bits where the cross power of two spectra enters the inverse FFT: its dynamic range is the
  square of a spectrum's, and rounding it to 16 bits zeroes most high-frequency bins, which
  lowers the correlation peak by about 0.7 % on lunar imagery (18 bits: 0.14 %, 20 bits: 0.04 %;
  measured against OpenCV, see ``tests/test_fft_match.py``). On -6 dBFS Gaussian data the default
  2-D transform measures about 75 dB SQNR (``tests/test_fft_accuracy.py``).
* ``rounding = HALF_EVEN`` (convergent) at the butterfly outputs: bias-free, as PG109 offers; with
  TRUNCATE the bias of 20 stages adds up in the DC bin.
* ``arch = PIPELINED_STREAMING``: one radix-2 butterfly per stage, a sample per clock, which is what
  a 5-20 Hz 1024 x 1024 matcher needs; the arithmetic (and so every bit) is the same for
  ``RADIX2_BURST``, which only changes the timing/resource models.
* ``vector_size = 64``: a 1024 x 1024 case is two 1M-line files per port; vector sets are emitted
  at 64 x 64 (the core is run-time configurable in point size, as the IP cores are) and the
  manifest records the configuration as used, i.e. with ``size = 64``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

from fixedpoint import Format, Overflow, Rounding
from fixedpoint.errors import ConfigError, WorkbenchError
from fixedpoint.settings import RECORD_IF_SET

from .contracts.common import check_bool
from .units.params import RsqrtAlgorithm

#: Point sizes of the core (the LogiCORE FFT offers 8 .. 65536; 4096 bounds the model's memory).
MIN_SIZE, MAX_SIZE = 8, 4096
#: Input and twiddle word lengths.
MIN_WORD, MAX_WORD_IO = 8, 32
#: Widest exact intermediate of the butterfly: a (w + t + 1)-bit sum must stay below 2**63.
MAX_PRODUCT_BITS = 62
#: Block floating point: bits a radix-2 DIT stage can grow, |a + W b| <= (1 + sqrt 2) max.
BFP_GUARD = 2
#: Largest per-stage shift of a scaling schedule (two bits per stage, as SCALE_SCH).
MAX_STAGE_SHIFT = 3
#: Widest template: n = T*T <= 2**22 keeps the exact box sums n*Q and S*S below 2**62.
MAX_TEMPLATE = 2048


class FFTError(WorkbenchError):
    """Input an FFT or FFT-match model cannot take (shape, dtype, range, flat template)."""


class FFTScaling(enum.IntEnum):
    """How the core handles the bit growth of the butterflies (LogiCORE FFT's three options).

    SCALED                every stage shifts right by the scaling schedule; overflow is possible
                          and counted (the IP's OVFLO flag)
    UNSCALED              full growth: stage s writes w + s + 2 bits; the output has w + log2 N + 1
                          bits and never overflows
    BLOCK_FLOATING_POINT  each stage shifts right by what the block's largest value requires
                          (never overflows); the shifts add up to the reported block exponent
    """

    SCALED = 0
    UNSCALED = 1
    BLOCK_FLOATING_POINT = 2


class FFTArch(enum.IntEnum):
    """Architecture of the core, for the timing/resource models; the arithmetic is identical.

    PIPELINED_STREAMING  log2 N radix-2 butterfly engines in a pipeline, one sample per clock,
                         continuous frames (PG109 "Pipelined Streaming I/O")
    RADIX2_BURST         one radix-2 butterfly engine reused for every stage, in place, frame
                         loaded, transformed, then unloaded (PG109 "Radix-2 Burst I/O")
    """

    PIPELINED_STREAMING = 0
    RADIX2_BURST = 1


def _log2(n: int) -> int:
    return n.bit_length() - 1


def _check_size(name: str, n) -> None:
    if isinstance(n, bool) or not isinstance(n, int):
        raise ConfigError(f"{name} must be an integer, got {n!r}")
    if n < MIN_SIZE or n > MAX_SIZE or n & (n - 1):
        raise ConfigError(f"{name} must be a power of two in {MIN_SIZE}..{MAX_SIZE}, got {n}")


def _coerce_enum(obj, name: str, enum_cls) -> None:
    """Accept an enum member or its name (any case) for a field; ConfigError otherwise."""
    v = getattr(obj, name)
    if isinstance(v, enum_cls):
        return
    if isinstance(v, str) and v.upper() in enum_cls.__members__:
        object.__setattr__(obj, name, enum_cls[v.upper()])
        return
    raise ConfigError(f"{name} must be one of {', '.join(enum_cls.__members__)}, got {v!r}")


def _coerce_format(obj, name: str) -> None:
    v = getattr(obj, name)
    if isinstance(v, str):
        try:
            object.__setattr__(obj, name, Format.parse(v))
        except WorkbenchError as exc:
            raise ConfigError(f"{name}: {exc}") from None


def pass_output_word(scaling: FFTScaling, in_word: int, stages: int) -> int:
    """Word of a 1-D pass's output: the input word, or input + stages + 1 bits when unscaled."""
    return in_word + stages + 1 if scaling == FFTScaling.UNSCALED else in_word


def stage_widths(scaling: FFTScaling, in_word: int, stages: int) -> list[int]:
    """Word of the register each radix-2 stage writes (stage 0 first).

    Scaled and block floating point keep the input word; unscaled stage s writes w + s + 2 bits:
    after s + 1 stages a value is a sum of 2**(s+1) inputs times unit twiddles, so its components
    stay below 2**(s+1) * sqrt(2) * 2**(w-1), sqrt(2) inside the register.
    """
    if scaling == FFTScaling.UNSCALED:
        return [in_word + s + 2 for s in range(stages)]
    return [in_word] * stages


@dataclass(frozen=True)
class FFTConfig:
    """The fixed-point FFT core: 1-D transforms of ``size`` points, 2-D of ``size`` x ``size``.

    Attributes
    ----------
    size : int
        Point size N, a power of two in 8..4096 (default 1024, the map window). 2-D transforms are
        N x N: rows, then columns, through the transpose memory.
    arch : FFTArch
        ``pipelined_streaming`` (default) or ``radix2_burst``; read by the timing/resource models,
        no effect on the bits (both are radix-2 DIT with the same butterfly).
    input : Format
        Format of the input samples (re and im), signed, word 8..32 (default s18.17). The core
        carries the raw integers; ``frac`` only places the binary point of the results.
    twiddle_width : int
        Word t of the twiddle ROM, 8..32 (default 18); the ROM's format is s{t}.{t-1}.
    twiddle_rounding : Rounding
        How cos/sin are rounded into the ROM (default HALF_EVEN); +1.0 saturates to 1 - 2**-(t-1).
    scaling : FFTScaling
        ``scaled``, ``unscaled`` or ``block_floating_point`` (default).
    schedule : tuple of int
        Scaled mode: right shift (0..3) of each radix-2 stage of the row pass and of 1-D transforms,
        stage 0 first; log2 N entries, or empty (default) for one shift per stage (a 1/N scaling).
    col_schedule : tuple of int
        Scaled mode: the column pass's schedule; empty (default) = the same as ``schedule``.
    rounding : Rounding
        Rounding at every butterfly output and every later shift of the core: ``TRUNCATE`` or
        ``HALF_EVEN`` (default, convergent), the two options of the IP cores.
    overflow : Overflow
        What a stage register does on overflow in scaled mode: SATURATE (default) or WRAP (what the
        LogiCORE does). Either way each overflow is counted. The other modes cannot overflow.
    transpose_width : int
        Word of the transpose memory between the row and the column pass, 8..48 (default 18); it
        is also the input word of the column pass. Pass-1 results are MSB-aligned into it.
    vector_size : int
        Point size at which ``visinav vectors emit fft2`` runs the core (default 64); the manifest
        records the configuration as used, with ``size = vector_size``.
    """

    size: int = 1024
    arch: FFTArch = FFTArch.PIPELINED_STREAMING
    input: Format = Format(18, 17)
    twiddle_width: int = 18
    twiddle_rounding: Rounding = Rounding.HALF_EVEN
    scaling: FFTScaling = FFTScaling.BLOCK_FLOATING_POINT
    schedule: tuple[int, ...] = ()
    col_schedule: tuple[int, ...] = ()
    rounding: Rounding = Rounding.HALF_EVEN
    overflow: Overflow = Overflow.SATURATE
    transpose_width: int = 18
    vector_size: int = 64

    def __post_init__(self):
        _check_size("size", self.size)
        _check_size("vector_size", self.vector_size)
        for name, enum_cls in (("arch", FFTArch), ("scaling", FFTScaling), ("rounding", Rounding),
                               ("twiddle_rounding", Rounding), ("overflow", Overflow)):
            _coerce_enum(self, name, enum_cls)
        _coerce_format(self, "input")
        if not isinstance(self.input, Format):
            raise ConfigError(f"input must be a Format such as s16.15, got {self.input!r}")
        if not self.input.signed:
            raise ConfigError(f"input must be signed (complex samples), got {self.input}")
        if not MIN_WORD <= self.input.word <= MAX_WORD_IO:
            raise ConfigError(f"input word must be in {MIN_WORD}..{MAX_WORD_IO} bits, got {self.input}")
        for name in ("twiddle_width", "transpose_width"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                raise ConfigError(f"{name} must be an integer, got {v!r}")
        if not MIN_WORD <= self.twiddle_width <= MAX_WORD_IO:
            raise ConfigError(f"twiddle_width must be in {MIN_WORD}..{MAX_WORD_IO}, got {self.twiddle_width}")
        if not MIN_WORD <= self.transpose_width <= 48:
            raise ConfigError(f"transpose_width must be in {MIN_WORD}..48, got {self.transpose_width}")
        if self.rounding not in (Rounding.TRUNCATE, Rounding.HALF_EVEN):
            raise ConfigError(f"rounding must be TRUNCATE or HALF_EVEN (the butterfly rounding of "
                              f"the FFT IP cores), got {self.rounding.name}")
        m = self.stages
        for name in ("schedule", "col_schedule"):
            sch = getattr(self, name)
            if not isinstance(sch, tuple):
                object.__setattr__(self, name, tuple(sch))
                sch = getattr(self, name)
            for i, k in enumerate(sch):
                if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= MAX_STAGE_SHIFT:
                    raise ConfigError(f"{name}[{i}] = {k!r}: a stage shifts right by 0..{MAX_STAGE_SHIFT} bits")
            if sch and len(sch) != m:
                raise ConfigError(f"{name} has {len(sch)} shifts but a {self.size}-point transform has "
                                  f"{m} radix-2 stages")
            if sch and self.scaling != FFTScaling.SCALED:
                raise ConfigError(f"{name} is set but scaling is {self.scaling.name}; a schedule "
                                  f"only applies to SCALED")
        # exactness of the butterfly in int64, and storage words of at most 48 bits
        t = self.twiddle_width
        for what, w in (("input word", self.input.word), ("transpose_width", self.transpose_width)):
            widest_in = max([w] + stage_widths(self.scaling, w, m)[:-1])
            if widest_in + t > MAX_PRODUCT_BITS:
                raise ConfigError(
                    f"{what} {w} (a {widest_in}-bit stage register) with twiddle_width {t} needs "
                    f"{widest_in + t + 1}-bit butterfly sums; at most {MAX_PRODUCT_BITS + 1} are exact - "
                    f"narrow one of them")
        w2 = pass_output_word(self.scaling, self.transpose_width, m)
        if w2 > 48:
            raise ConfigError(f"unscaled 2-D output word transpose_width + log2(size) + 1 = {w2} exceeds "
                              f"48 bits; narrow fft.transpose_width")

    # -- derived, static properties ----------------------------------------------------------
    @property
    def stages(self) -> int:
        """Radix-2 stages per 1-D transform, log2(size)."""
        return _log2(self.size)

    @property
    def twiddle_format(self) -> Format:
        return Format(self.twiddle_width, self.twiddle_width - 1)

    def row_schedule(self) -> tuple[int, ...]:
        """Per-stage right shifts of the row pass (and of 1-D transforms); zeros unless SCALED."""
        if self.scaling != FFTScaling.SCALED:
            return (0,) * self.stages
        return self.schedule or (1,) * self.stages

    def column_schedule(self) -> tuple[int, ...]:
        """Per-stage right shifts of the column pass; zeros unless SCALED."""
        if self.scaling != FFTScaling.SCALED:
            return (0,) * self.stages
        return self.col_schedule or self.row_schedule()

    def pass1_format(self) -> Format:
        """Format of a 1-D transform's output (and of the row pass of a 2-D one).

        Word: the input word (scaled, BFP) or input + log2 N + 1 (unscaled). Binary point: the
        input's, moved left by the schedule's total shift, so that raw * 2**-frac * 2**exponent
        is the DFT of the input values (exponent: the block exponent, 0 unless BFP).
        """
        w1 = pass_output_word(self.scaling, self.input.word, self.stages)
        return Format(w1, self.input.frac - sum(self.row_schedule()))

    def transpose_format(self) -> Format:
        """Format of the transpose memory: pass-1 results MSB-aligned into ``transpose_width``."""
        p1 = self.pass1_format()
        return Format(self.transpose_width, p1.frac + (self.transpose_width - p1.word))

    def output_format(self, ndim: int = 2) -> Format:
        """Format of the output of a 1-D (``ndim=1``) or 2-D (``ndim=2``) transform."""
        if ndim == 1:
            return self.pass1_format()
        if ndim != 2:
            raise ConfigError(f"ndim must be 1 or 2, got {ndim}")
        t = self.transpose_format()
        w2 = pass_output_word(self.scaling, t.word, self.stages)
        return Format(w2, t.frac - sum(self.column_schedule()))

    def for_vectors(self, section: str = "fft") -> "FFTConfig":
        """This core at the vector-emission size (``size = vector_size``), validated.

        ``section`` is the dotted path of this table in the design, for messages.
        """
        if self.vector_size == self.size:
            return self
        m = _log2(self.vector_size)
        for name in ("schedule", "col_schedule"):
            sch = getattr(self, name)
            if sch and len(sch) != m:
                raise ConfigError(
                    f"{section}.{name} has {len(sch)} shifts for size {self.size}, but vectors are emitted at "
                    f"{section}.vector_size = {self.vector_size} ({m} stages): set {section}.vector_size = "
                    f"{self.size} or give a {m}-stage schedule")
        return replace(self, size=self.vector_size)


@dataclass(frozen=True)
class FFTMatchConfig:
    """The FFT map matcher: zero-mean normalized cross-correlation of a template with a map window.

    Attributes
    ----------
    template_size : int
        Side T of the square template, 2..min(fft.size, 2048) (default 128, as the Mars 2020 LVS).
    fft : FFTConfig
        The matcher's 2-D FFT core; ``fft.size`` is the side M of the map window (default 1024) and
        ``fft.vector_size`` the map side of emitted vector sets (default 64).
    rsqrt_mantissa_bits : int
        Even width 2K of the normalized mantissa the reciprocal square root reads, 8..32
        (default 22): a positive integer A is normalized to m = A >> e with e even and
        2**(2K-2) <= m < 2**(2K) (LSBs truncated).
    rsqrt_bits : int
        R, bits of the reciprocal square root y = floor(2**P / sqrt(m)), P = K + R - 1, which lies in
        [2**(R-1), 2**R]; K + R <= 32 (default 20).
    rsqrt_algorithm : RsqrtAlgorithm
        The rsqrt unit (:mod:`hdl_models.units.rsqrt`): DIGIT_RECURRENCE (default: the exact floor
        above, mantissa 2K bits) or NEWTON (the seed ROM + Newton unit of the three fields below,
        with ``frac`` = R: the same y and e to within its measured error, 2**-18.9 at R = 20 with
        the defaults; R <= 28, the unit's widest frac, since K >= 4). Recorded in manifests
        only when NEWTON.
    rsqrt_lut_bits, rsqrt_newton_steps, rsqrt_newton_rounding : int, int, Rounding
        The NEWTON unit's seed-ROM address bits (default 10: 1024 words), Newton steps (default
        1) and rounding (default HALF_UP), with the unit's bounds (``RsqrtConfig``); set only
        with ``rsqrt_algorithm = NEWTON`` (a DIGIT_RECURRENCE design has no ROM) and recorded
        in manifests only when set.
    score : Format
        Format of the score surface and the peak (default s16.14; +1.0 must fit for an exact match).
    rounding : Rounding
        Rounding of the cross-power normalizer, of the correlation to integer units, and of the
        score datapath (default HALF_EVEN).
    exclusion_radius : int
        The second peak is the best score more than this many pixels (Chebyshev distance) from the
        peak (default 8, a main lobe of a textured 128 x 128 template at map resolution).
    vector_template_size : int
        Template side T at which ``visinav vectors emit fft_match`` runs (default 16, with the map
        side ``fft.vector_size``); the manifest records the configuration as used.
    real_fft : bool
        The real-signal FFT datapath (:mod:`hdl_models.fft_real`): the map and the template
        through two real rows per complex frame and the N/2 + 1 bins a real image's spectrum does
        not repeat, the cross power on that half plane, and its inverse packing two rows per
        frame, run for the M - T + 1 rows the score reads: 1539 instead of 3200 frames of the
        core per match at M = 1024, T = 128 (stored map spectrum). Its own bits (the split's and
        the pack's roundings, block exponents over other frames); default False, the full-plane
        complex design. Recorded in manifests only when set.
    """

    template_size: int = 128
    fft: FFTConfig = field(default_factory=FFTConfig)
    rsqrt_mantissa_bits: int = 22
    rsqrt_bits: int = 20
    rsqrt_algorithm: RsqrtAlgorithm = field(default=RsqrtAlgorithm.DIGIT_RECURRENCE, metadata=RECORD_IF_SET)
    rsqrt_lut_bits: int = field(default=10, metadata=RECORD_IF_SET)
    rsqrt_newton_steps: int = field(default=1, metadata=RECORD_IF_SET)
    rsqrt_newton_rounding: Rounding = field(default=Rounding.HALF_UP, metadata=RECORD_IF_SET)
    score: Format = Format(16, 14)
    rounding: Rounding = Rounding.HALF_EVEN
    exclusion_radius: int = 8
    vector_template_size: int = 16
    real_fft: bool = field(default=False, metadata=RECORD_IF_SET)

    def __post_init__(self):
        _coerce_enum(self, "rounding", Rounding)
        _coerce_enum(self, "rsqrt_algorithm", RsqrtAlgorithm)
        _coerce_enum(self, "rsqrt_newton_rounding", Rounding)
        _coerce_format(self, "score")
        if not isinstance(self.fft, FFTConfig):
            raise ConfigError(f"fft_match.fft must be an FFT configuration table, got {self.fft!r}")
        for name in ("template_size", "rsqrt_mantissa_bits", "rsqrt_bits", "exclusion_radius",
                     "vector_template_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                raise ConfigError(f"fft_match.{name} must be an integer, got {v!r}")
        M = self.fft.size
        if not 2 <= self.template_size <= min(M, MAX_TEMPLATE):
            raise ConfigError(f"fft_match.template_size must be in 2..{min(M, MAX_TEMPLATE)} (the map window "
                              f"fft_match.fft.size is {M}), got {self.template_size}")
        if not 2 <= self.vector_template_size <= min(self.fft.vector_size, MAX_TEMPLATE):
            raise ConfigError(f"fft_match.vector_template_size must be in 2..{self.fft.vector_size} "
                              f"(fft_match.fft.vector_size), got {self.vector_template_size}")
        k2 = self.rsqrt_mantissa_bits
        if k2 % 2 or not 8 <= k2 <= 32:
            raise ConfigError(f"fft_match.rsqrt_mantissa_bits must be even and in 8..32, got {k2}")
        if not 8 <= self.rsqrt_bits <= 30 or k2 // 2 + self.rsqrt_bits > 32:
            raise ConfigError(f"fft_match.rsqrt_bits must be in 8..30 with rsqrt_mantissa_bits/2 + rsqrt_bits "
                              f"<= 32 (2**(2P) must fit 63 bits), got {self.rsqrt_bits}")
        if not isinstance(self.score, Format) or not self.score.signed or self.score.word > 32:
            raise ConfigError(f"fft_match.score must be a signed format of at most 32 bits, got {self.score}")
        if not 1 <= self.score.frac <= k2 + self.rsqrt_bits - 2:
            raise ConfigError(f"fft_match.score frac must be in 1..{k2 + self.rsqrt_bits - 2} (the precision of "
                              f"the normalization), got {self.score.frac}")
        if not 0 <= self.exclusion_radius <= M:
            raise ConfigError(f"fft_match.exclusion_radius must be in 0..{M}, got {self.exclusion_radius}")
        self._check_newton_fields()
        check_bool("fft_match", "real_fft", self.real_fft)
        w2 = self.fft.output_format(2).word
        if 2 * w2 + 1 > 63:
            raise ConfigError(f"fft_match: the cross power of two {w2}-bit spectra needs {2 * w2 + 1} bits; at most 63 "
                              f"are exact - narrow fft_match.fft.transpose_width or use scaled/BFP")

    _NEWTON_FIELDS = {"rsqrt_lut_bits": "lut_bits", "rsqrt_newton_steps": "newton_steps",
                      "rsqrt_newton_rounding": "rounding"}

    def _check_newton_fields(self) -> None:
        """The NEWTON unit's fields: within the unit's bounds when NEWTON, at their defaults
        otherwise (a field that changes nothing is a mistake to report, not to ignore)."""
        if self.rsqrt_algorithm is not RsqrtAlgorithm.NEWTON:
            for name in self._NEWTON_FIELDS:
                v = getattr(self, name)
                if v != self.__dataclass_fields__[name].default:
                    shown = v.name if isinstance(v, enum.Enum) else repr(v)
                    raise ConfigError(f"fft_match.{name} = {shown} applies to rsqrt_algorithm = NEWTON only "
                                      f"(this design's is {self.rsqrt_algorithm.name})")
            return
        try:
            self.newton_unit()
        except ConfigError as exc:  # the unit names its own fields (rsqrt.lut_bits): name ours
            msg = str(exc)
            for ours, unit in self._NEWTON_FIELDS.items():
                msg = msg.replace(f"rsqrt.{unit} ", f"fft_match.{ours} ")
            raise ConfigError(msg.replace("rsqrt.frac ", "fft_match.rsqrt_bits ")) from None

    def newton_unit(self):
        """The ``RsqrtConfig`` of the NEWTON unit (``frac`` = ``rsqrt_bits``); numba is imported
        only here, by a NEWTON design."""
        from .units.rsqrt import RsqrtConfig

        return RsqrtConfig(lut_bits=self.rsqrt_lut_bits, newton_steps=self.rsqrt_newton_steps,
                           frac=self.rsqrt_bits, rounding=self.rsqrt_newton_rounding)

    @property
    def map_size(self) -> int:
        """Side M of the map window, the FFT size."""
        return self.fft.size

    @property
    def surface_size(self) -> int:
        """Side of the score surface, M - T + 1 (valid placements only, as TM_CCOEFF_NORMED)."""
        return self.fft.size - self.template_size + 1

    def for_vectors(self) -> "FFTMatchConfig":
        """This matcher at the vector-emission sizes (map ``fft.vector_size``, template
        ``vector_template_size``), validated."""
        if self.fft.vector_size == self.fft.size and self.vector_template_size == self.template_size:
            return self
        fft = self.fft.for_vectors("fft_match.fft")
        return replace(self, fft=fft, template_size=self.vector_template_size)
