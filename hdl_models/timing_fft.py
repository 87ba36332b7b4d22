"""Timing and resource models of the FFT core, the 2-D FFT and the FFT map matcher.

Cycle counts are closed forms in the sizes of the configuration (no simulation); each comes with
its formula as text, which ``visinav rate --detail`` prints. Notation: N = 2**m points,
L = ``platform.fft_stage_pipeline`` (register stages of one radix-2 stage), P =
``platform.fft_cores``, w the core's input word, t = ``twiddle_width``, w_s the word stage s
writes (:func:`hdl_models.fft_config.stage_widths`).

FFT core, one N-point transform (:func:`core_timing`)
-----------------------------------------------------
Three architectures of AMD's LogiCORE FFT (PG109, "Architecture Options"). ``frame_cycles`` is the
spacing of frame starts in continuous operation (the throughput is N / frame_cycles samples per
clock), ``latency`` runs from the first input sample to the first output sample (PG109's
definition, "Information Tabs: Latency"), ``transform_cycles`` = latency + N is one frame alone,
first sample in to last sample out.

* **Pipelined streaming** ("several Radix-2 butterfly processing engines ... continuous data
  processing"): frame_cycles = N, one sample per clock in and out. The model's arithmetic is
  radix-2 decimation in time on bit-reversed input, so a streaming core that gives its bits has a
  ping-pong reorder buffer at the input (N) and per stage a delay of h = 2**s samples (the
  partner of a butterfly arrives h samples later): latency = N + (N - 1) + m L. With block
  floating point the shift of stage s depends on the OR of the *whole* previous stage's output,
  so each stage waits for a complete frame (a ping-pong frame buffer per stage instead of the
  delay line): latency = N + m N + m L. (PG109 notes that its streaming BFP mode costs
  significantly more resources; it keeps extra bits instead, which gives other bits.)
* **Radix-2 burst** ("one Radix-2 butterfly processing engine ... after a frame of data is
  loaded, the input data stream must halt until the transform calculation is completed"): load
  N, compute m stages of N/2 butterflies at one per clock, each stage draining its pipeline
  before the next reads its results, unload N (natural order: load and unload do not overlap):
  frame_cycles = N + m (N/2 + L) + N, latency = N + m (N/2 + L).
* **Radix-4 burst** (one radix-4 engine, four samples per clock; an odd m adds a radix-2 stage
  the same engine runs at four samples per clock): frame_cycles = N + ceil(m/2) (N/4 + L) + N.
  A radix-4 stage rounds once per two radix-2 stages, so it cannot give the bits of
  :mod:`hdl_models.fft`; it is listed as a timing alternative only (``bit_exact = False``).

Resources: four real products b x W per radix-2 butterfly (4 DSP at 25 x 18 and below; even
stage 0 multiplies, because the ROM's cos 0 saturates to 1 - 2**-(t-1)), twelve per radix-4
engine. Memory: the streaming core's reorder buffer (2N x 2w bits), delay lines (2**s x 2w_s) or
BFP frame buffers (2N x 2w_s per stage) and per-stage twiddle ROMs (2**s x 2t); the burst cores'
in-place data memory (N x 2 max w_s, in two or four banks for two or four accesses per clock) and
twiddle ROM (N/2 x 2t). Every butterfly output is one exact sum C + A*B of w_{s-1} + t + 1 bits in
a DSP post-adder: a design whose sum exceeds the device's 48 bits is refused.

2-D FFT, N x N (:func:`fft2_timing`)
------------------------------------
Rows, then columns, through the transpose memory; the column pass cannot start before the last
row is written (and, with BFP, before the row exponents' maximum is known). With P cores each
taking N/P rows (columns), k frames back to back on a core last (k - 1) frame_cycles +
transform_cycles, so

    cycles_2d = 2 ((N/P - 1) frame_cycles + transform_cycles)      (streaming: ~ 2 N**2 / P)

Transpose memory N**2 x 2 w_T bits, in P skewed banks (bank (r + c) mod P, conflict-free for the
row writes and the column reads), in block RAM or external memory (``platform.memory``). In
external memory a pass that moves more bits per clock than the memory sustains
(``ext_mem_gbyte_s * ext_mem_efficiency``) is stretched to the memory's rate.

FFT map matcher, one match (:func:`fft_match_timing`)
-----------------------------------------------------
With M = ``fft_match.fft.size``, T = ``template_size``, K = M - T + 1:

With ``real_fft`` (:mod:`hdl_models.fft_real`) the passes run on packed row pairs (T/2 of the
template, M/2 of the map; the split buffers one frame: + M clocks), the M/2 + 1 bins of the half
plane, and the pairs of the K rows the score reads (the pack buffers one frame: + M), and the
spectra hold M (M/2 + 1) words.

1. template forward 2-D FFT: a row pass over its T non-zero rows (``fft_skip_zero_rows``) or
   all M, then M columns; the cross power's OR-reduction (the block normalizer s_P) is computed
   on the column pass's output with F_I read beside it, and F_T stored;
2. inverse 2-D FFT, its row pass fed by conj(F_T) F_I recomputed (same multiplier) and
   normalized by s_P; the column pass writes the correlation over the transpose memory;
3. score pass: one valid placement per clock per lane, ceil(K**2 / P) (+ its pipeline), with
   the running maximum (the peak);
4. second-peak pass over the stored scores (the exclusion radius needs the peak first):
   ceil(K**2 / P).

The map side (spectrum, box sums, reciprocal square roots, :func:`map_spectrum_timing`) is
stored with the map; ``platform.map_spectra_per_frame`` counts it into the frame when it is not.

Published figures (see :mod:`hdl_models.timing`, ``PUBLISHED``): the PowerFFT ASIC's 1K x 1K
2-D FFT in 21 ms and 2-D correlation in 42 / 63 ms at a 100 MHz sample rate are 2, 4 and 6
streaming passes of 2**20 samples, which these forms reproduce within 0.2 %; MathWorks' streaming
radix-2^2 FFT (512 points, latency 599 cycles) and radix-2 burst (1024 points, 5811 cycles) are
within 7 % of them.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from .fft_config import FFTArch, FFTConfig, FFTMatchConfig, FFTScaling, stage_widths
from .platform import DesignError, PlatformConfig
from .resources import Resources, butterfly_resources
from .units.params import RsqrtAlgorithm


class CoreArch(enum.Enum):
    """FFT core architectures of the timing model (PG109's, but radix-2 Lite)."""

    PIPELINED_STREAMING = "pipelined_streaming"
    RADIX2_BURST = "radix2_burst"
    RADIX4_BURST = "radix4_burst"


#: The architecture the bit-accurate model's ``arch`` field names.
ARCH_OF = {FFTArch.PIPELINED_STREAMING: CoreArch.PIPELINED_STREAMING, FFTArch.RADIX2_BURST: CoreArch.RADIX2_BURST}


@dataclass
class CoreTiming:
    """Timing and resources of one FFT core instance (cycles at the core's clock).

    Attributes
    ----------
    arch : CoreArch
    size : int
    frame_cycles : int
        Clocks between frame starts in continuous operation.
    latency : int
        First input sample to first output sample.
    transform_cycles : int
        One frame alone: first input to last output, latency + size.
    bit_exact : bool
        Whether this architecture can give the bits of :mod:`hdl_models.fft`.
    resources : Resources
    formulas : dict of str
    """

    arch: CoreArch
    size: int
    frame_cycles: int
    latency: int
    transform_cycles: int
    bit_exact: bool
    resources: Resources
    formulas: dict = field(default_factory=dict)

    def frames(self, k: int) -> int:
        """Clocks for k frames back to back: (k - 1) frame_cycles + transform_cycles (0 for k = 0)."""
        return 0 if k <= 0 else (k - 1) * self.frame_cycles + self.transform_cycles

    def as_dict(self) -> dict:
        return {"arch": self.arch.value, "size": self.size, "frame_cycles": self.frame_cycles,
                "latency": self.latency, "transform_cycles": self.transform_cycles,
                "bit_exact": self.bit_exact, "dsp": self.resources.dsp, "bram18": self.resources.bram18,
                "formulas": dict(self.formulas)}


def _log2(n: int) -> int:
    return n.bit_length() - 1


def stage_words(cfg: FFTConfig, in_word: int) -> tuple[list[int], list[int]]:
    """(input word, output word) of every radix-2 stage for a pass whose input is ``in_word`` bits."""
    outs = stage_widths(cfg.scaling, in_word, cfg.stages)
    ins = [in_word] + outs[:-1]
    return ins, outs


def check_butterfly_width(cfg: FFTConfig, plat: PlatformConfig, section: str) -> None:
    """Refuse a core whose exact butterfly sum a + W b exceeds the DSP post-adder."""
    acc = plat.spec.acc_bits
    t = cfg.twiddle_width
    for what, field_name, w in (("input", "input", cfg.input.word),
                                ("transpose", "transpose_width", cfg.transpose_width)):
        ins, _ = stage_words(cfg, w)
        widest = max(ins)
        need = widest + t + 1
        if need > acc:
            raise DesignError(
                f"{section}.{field_name}: a {widest}-bit stage register times a {t}-bit twiddle, plus the "
                f"aligned a, is a {need}-bit butterfly sum; the DSP post-adder of {plat.device} holds "
                f"{acc} bits - narrow {section}.{field_name} or {section}.twiddle_width")


def core_timing(cfg: FFTConfig, plat: PlatformConfig, arch: CoreArch | None = None, *, in_word: int | None = None,
                block: str = "fft") -> CoreTiming:
    """Timing and resources of one N-point core of ``cfg`` (see the module docstring).

    Parameters
    ----------
    cfg : FFTConfig
        ``size``, words, scaling; ``arch`` unless ``arch`` is given.
    plat : PlatformConfig
        ``fft_stage_pipeline`` (L), the device's DSP port widths, ``lutram_max_depth``.
    arch : CoreArch, optional
        Override ``cfg.arch`` (e.g. to compare with radix-4 burst).
    in_word : int, optional
        Input word of the pass (default ``cfg.input.word``; the column pass of a 2-D transform
        takes ``transpose_width``). The core is sized for the wider of the two passes.
    block : str
        Block name for the resource lines.
    """
    arch = arch or ARCH_OF[cfg.arch]
    n, m, L = cfg.size, cfg.stages, plat.fft_stage_pipeline
    t = cfg.twiddle_width
    dev = plat.spec
    lut = plat.lutram_max_depth
    words = [cfg.input.word, cfg.transpose_width] if in_word is None else [in_word]
    # the core serves both passes of a 2-D transform: size every stage for the wider input
    ins = [max(v) for v in zip(*[stage_words(cfg, w)[0] for w in words])]
    outs = [max(v) for v in zip(*[stage_words(cfg, w)[1] for w in words])]
    w0 = max(words)
    bfp = cfg.scaling == FFTScaling.BLOCK_FLOATING_POINT
    res = Resources()
    f = {}
    if arch is CoreArch.PIPELINED_STREAMING:
        delays = [n] * m if bfp else [1 << s for s in range(m)]
        latency = n + sum(delays) + m * L
        frame = n
        f["frame_cycles"] = "N"
        f["latency"] = ("N + m N + m L (reorder buffer, a frame buffer per BFP stage)" if bfp
                        else "N + (N - 1) + m L (reorder buffer, delay lines 2**s)")
        res.memory(block, "input reorder buffer (ping-pong)", 2 * n, 2 * w0, lutram_max_depth=lut)
        for s in range(m):
            _butterfly(res, block, f"stage {s} complex multiplier", cfg, ins[s], outs[s], dev)
            if bfp:
                res.memory(block, f"stage {s} BFP frame buffer (ping-pong)", 2 * n, 2 * ins[s], lutram_max_depth=lut)
            else:
                res.memory(block, f"stage {s} delay line", 1 << s, 2 * ins[s], lutram_max_depth=lut)
            res.memory(block, f"stage {s} twiddle ROM", 1 << s, 2 * t, lutram_max_depth=lut)
        exact = True
    elif arch in (CoreArch.RADIX2_BURST, CoreArch.RADIX4_BURST):
        # a burst core: load, in-place passes of N/radix butterflies (L more to drain each), unload
        r2 = arch is CoreArch.RADIX2_BURST
        radix, passes, p = (2, m, "m") if r2 else (4, (m + 1) // 2, "ceil(m/2)")
        latency = n + passes * (n // radix + L)
        frame = latency + n
        f["frame_cycles"] = f"N + {p} (N/{radix} + L) + N" + (" (load, compute, unload)" if r2 else "")
        f["latency"] = f"N + {p} (N/{radix} + L)"
        if r2:
            _butterfly(res, block, "butterfly complex multiplier", cfg, max(ins), max(outs), dev)
        else:
            res.products(block, "radix-4 engine, 3 complex multipliers", 12, max(ins), t, dev.dsp_a, dev.dsp_b)
        res.memory(block, f"in-place data memory ({radix} banks)", n // radix, 2 * max(outs + [w0]), copies=radix,
                   lutram_max_depth=lut)
        if r2:
            res.memory(block, "twiddle ROM", n // 2, 2 * t, lutram_max_depth=lut)
        else:
            res.memory(block, "twiddle ROM W^k, W^2k, W^3k (2 copies, 3 reads)", 3 * n // 4, 2 * t, copies=2,
                       lutram_max_depth=lut)
        exact = r2  # the radix-4 core is a timing alternative, not bit-exact
    else:  # pragma: no cover - enum is closed
        raise DesignError(f"unknown FFT architecture {arch}")
    return CoreTiming(arch, n, frame, latency, latency + n, exact, res, f)


def _butterfly(res: Resources, block: str, what: str, cfg: FFTConfig, w_in: int, w_out: int, dev) -> None:
    """The DSP products of one radix-2 butterfly: the RTL block's formula (resources.butterfly_resources).

    The core takes conj(W) for the inverse transform by subtracting b W_im in the DSP post-adder
    (conj_full_width False: four w x t products), as fp_butterfly.v does; ``visinav rate --synth``
    holds the count against Yosys.
    """
    butterfly_resources(res, block, w_in, cfg.twiddle_width, w_out, int(cfg.rounding), int(cfg.overflow),
                        dev.dsp_a, dev.dsp_b, conj_full_width=False, fabric=False, what=what)


@dataclass
class Pass:
    """One pass of an FFT engine over a buffer: cycles, and what it moves through memory."""

    name: str
    cycles: int
    formula: str
    stream_bits: int = 0  # bits per clock per lane to/from the M x M buffers
    memory_bound: float = 1.0  # stretch factor applied (1: compute bound)

    def as_dict(self) -> dict:
        return {"name": self.name, "cycles": self.cycles, "formula": self.formula,
                "stream_bits_per_clock": self.stream_bits, "memory_stretch": round(self.memory_bound, 4)}


def check_cores(size: int, plat: PlatformConfig, section: str) -> None:
    if plat.fft_cores > size:
        raise DesignError(f"platform.fft_cores = {plat.fft_cores} does not divide the {size} rows of "
                          f"{section} (a power of two at most {section}.size = {size})")


def _stretch(p: Pass, lanes: int, clock_hz: float, plat: PlatformConfig, external: bool) -> Pass:
    """Stretch a pass whose external-memory traffic exceeds the sustained bandwidth."""
    if not external or p.stream_bits == 0:
        return p
    need = p.stream_bits * lanes * clock_hz  # bit/s
    have = plat.ext_mem_gbyte_s * 8e9 * plat.ext_mem_efficiency
    if need > have:
        k = need / have
        return Pass(p.name, math.ceil(p.cycles * k), p.formula + f" x {k:.2f} (memory bound)", p.stream_bits, k)
    return p


@dataclass
class EngineTiming:
    """What an FFT-engine operation costs: its passes, total cycles, resources, memory traffic."""

    name: str
    cycles: int
    passes: list
    core: CoreTiming
    resources: Resources
    external: bool
    ext_bits: int = 0

    def as_dict(self) -> dict:
        return {"name": self.name, "cycles": self.cycles, "passes": [p.as_dict() for p in self.passes],
                "core": self.core.as_dict(), "external_memory": self.external}


def fft2_timing(cfg: FFTConfig, plat: PlatformConfig, *, external: bool, section: str = "fft",
                clock_hz: float | None = None) -> EngineTiming:
    """One N x N 2-D transform on ``platform.fft_cores`` cores (see the module docstring)."""
    check_butterfly_width(cfg, plat, section)
    check_cores(cfg.size, plat, section)
    clock_hz = clock_hz or plat.clock_hz
    P, n = plat.fft_cores, cfg.size
    core = core_timing(cfg, plat, block=section)
    per = n // P
    wt = cfg.transpose_width
    wo = cfg.output_format(2).word
    rows = Pass("row pass", core.frames(per), f"(N/P - 1) frame + transform = ({per} - 1) x {core.frame_cycles} "
                f"+ {core.transform_cycles}", 2 * wt)
    cols = Pass("column pass", core.frames(per), rows.formula, 2 * wt + 2 * wo)
    passes = [_stretch(p, P, clock_hz, plat, external) for p in (rows, cols)]
    res = Resources()
    for _ in range(P):
        res.extend(core.resources)
    res.memory(section, f"transpose memory ({P} skewed bank{'s' if P > 1 else ''})", n * n // P, 2 * wt, copies=P,
               lutram_max_depth=plat.lutram_max_depth, external=external)
    return EngineTiming("fft2", sum(p.cycles for p in passes), passes, core, res, external)


def _bits(x: int) -> int:
    return max(1, int(x).bit_length())


def check_match_rsqrt(cfg: FFTMatchConfig) -> None:
    """The matcher's timing and resources model its digit-recurrence rsqrt (a pipelined divider
    and square root); another algorithm is refused rather than costed as that one."""
    if cfg.rsqrt_algorithm is not RsqrtAlgorithm.DIGIT_RECURRENCE:
        raise DesignError(f"fft_match.rsqrt_algorithm = {cfg.rsqrt_algorithm.value}: the matcher's timing and "
                          f"resources are modelled for the digit_recurrence unit only; time a digit_recurrence design")


def fft_match_words(cfg: FFTMatchConfig) -> dict:
    """Words of the matcher's datapath registers under ``cfg`` (bits; signed where it matters)."""
    from .fft_match import corr_format  # imports the numba kernels: only when timing a matcher

    n = cfg.template_size ** 2
    K = cfg.rsqrt_mantissa_bits // 2
    R = cfg.rsqrt_bits
    return {
        "n": n,
        "spectrum": cfg.fft.output_format(2).word,  # w2
        "transpose": cfg.fft.transpose_width,
        "corr": corr_format(cfg).word,
        "r": _bits(n // 2) + 1,  # sum T - n mu_T, |r| <= n/2
        "box_sum": _bits(n * 255) + 1,  # S = sum of I - mu_I over a window
        "box_sq": _bits(n * 255 * 255),  # Q = sum (I - mu_I)**2
        "rsqrt_y": R + 1,  # 2**(R-1) < y <= 2**R, unsigned
        "rsqrt_e": _bits(2 * _bits(n * n * 255 * 255)) + 1,
        "bprime": 2 * K + 4,
        "score": cfg.score.word,
    }


def fft_match_timing(cfg: FFTMatchConfig, plat: PlatformConfig, *, external: bool,
                     clock_hz: float | None = None, arch: CoreArch | None = None) -> EngineTiming:
    """One template matched against a stored map window (see the module docstring).

    ``arch`` overrides ``cfg.fft.arch`` (to compare core architectures; radix-4 burst gives the
    timing of a core with other bits).
    """
    check_match_rsqrt(cfg)
    sec = "fft_match.fft"
    fc = cfg.fft
    check_butterfly_width(fc, plat, sec)
    check_cores(fc.size, plat, sec)
    clock_hz = clock_hz or plat.clock_hz
    P, M, T = plat.fft_cores, fc.size, cfg.template_size
    Kp = M - T + 1
    w = fft_match_words(cfg)
    dev = plat.spec
    core = core_timing(fc, plat, arch, block="fft_match")
    per = M // P
    wt, w2 = w["transpose"], w["spectrum"]
    d, br = plat.dsp_pipeline, plat.bram_read_latency
    cmul_lat = d + 2  # product, post-add, normalizer shift
    score_lat = br + 2 * d + 5  # read; n C and b' p' products; subtract, requant, round, rule, compare
    lanes = Kp * Kp
    # frames per core of each pass: the full-plane design's M rows and M columns, or (real_fft)
    # packed row pairs, the M/2 + 1 bins, and the pairs of the K rows the score reads
    real = cfg.real_fft
    t_rows = math.ceil(T / 2) if real else T
    trows = math.ceil(t_rows / P) if plat.fft_skip_zero_rows else (math.ceil(per / 2) if real else per)
    bins = math.ceil((M // 2 + 1) / P) if real else per
    out_rows = math.ceil(math.ceil(Kp / 2) / P) if real else per
    split = M if real else 0  # the split / the pack reads bins k and M - k: one frame buffered
    kind = " (row pairs)" if real else ""
    passes = [
        Pass("template FFT, row pass" + kind, core.frames(trows) + split,
             f"({trows} - 1) x {core.frame_cycles} + {core.transform_cycles}" + (f" + {split}" if real else "")
             + (f" ({t_rows} non-zero {'row pairs' if real else 'rows'})" if plat.fft_skip_zero_rows else ""),
             2 * wt),
        Pass("template FFT, column pass + cross-power max" + (" (M/2 + 1 bins)" if real else ""),
             core.frames(bins) + cmul_lat,
             f"({bins} - 1) x {core.frame_cycles} + {core.transform_cycles} + {cmul_lat}", 2 * wt + 4 * w2),
        Pass("inverse FFT, row pass (cross power in)", core.frames(bins) + cmul_lat,
             f"({bins} - 1) x {core.frame_cycles} + {core.transform_cycles} + {cmul_lat}", 4 * w2 + 2 * wt),
        Pass("inverse FFT, column pass" + (" (pairs of the K rows read, packed)" if real else ""),
             core.frames(out_rows) + split,
             f"({out_rows} - 1) x {core.frame_cycles} + {core.transform_cycles}" + (f" + {split}" if real else ""),
             2 * wt + w2),
        Pass("score + peak", math.ceil(lanes / P) + score_lat, f"ceil(K^2 / P) + {score_lat}, K = M - T + 1 = {Kp}",
             w2 + w["box_sum"] + w["rsqrt_y"] + w["rsqrt_e"] + w["score"]),
        Pass("second peak (exclusion radius)", math.ceil(lanes / P) + br, f"ceil(K^2 / P) + {br}", w["score"]),
    ]
    passes = [_stretch(p, P, clock_hz, plat, external) for p in passes]
    res = Resources()
    for _ in range(P):
        res.extend(core.resources)
    b = "fft_match"
    lut = plat.lutram_max_depth
    res.products(b, "cross power conj(F_T) F_I", 4 * P, w2, w2, dev.dsp_a, dev.dsp_b)
    res.products(b, "score: n C", P, _bits(w["n"]) + 1, w["corr"], dev.dsp_a, dev.dsp_b)
    res.products(b, "score: r S", P, w["r"], w["box_sum"], dev.dsp_a, dev.dsp_b)
    res.products(b, "score: y_T y_I", P, w["rsqrt_y"] + 1, w["rsqrt_y"] + 1, dev.dsp_a, dev.dsp_b)
    res.products(b, "score: b' p'", P, w["bprime"], w["rsqrt_y"] + 1, dev.dsp_a, dev.dsp_b)
    mem = dict(lutram_max_depth=lut, external=external)
    plane = M * (M // 2 + 1) if real else M * M  # words of a spectrum: the half plane with real_fft
    res.memory(b, f"transpose memory, reused for the correlation ({P} bank{'s' if P > 1 else ''})", M * M // P,
               2 * wt, copies=P, **mem)
    res.memory(b, "template spectrum F_T", plane // P, 2 * w2, copies=P, **mem)
    res.memory(b, "stored map spectrum F_I", plane // P, 2 * w2, copies=P, **mem)
    res.memory(b, "stored map box sums S", lanes, w["box_sum"], **mem)
    res.memory(b, "stored map rsqrt (y, e)", lanes, w["rsqrt_y"] + w["rsqrt_e"], **mem)
    res.memory(b, "score surface (second-peak pass)", lanes, w["score"], **mem)
    cycles = sum(p.cycles for p in passes)
    return EngineTiming("fft_match", cycles, passes, core, res, external, res.ext_bits)


def map_spectrum_timing(cfg: FFTMatchConfig, plat: PlatformConfig, *, external: bool,
                        clock_hz: float | None = None) -> EngineTiming:
    """The map side of one window (when not stored): its 2-D FFT, box sums and rsqrt per placement.

    The box sums (integral images) are formed while the map streams into the row pass; the
    reciprocal square root of every window energy A_I = n Q - S**2 runs in a pipelined divider and
    digit-recurrence square root (fabric, one result per clock per lane) in a pass over the K**2
    placements; S**2 and n Q take DSP products.
    """
    check_match_rsqrt(cfg)
    fc = cfg.fft
    clock_hz = clock_hz or plat.clock_hz
    P, M, T = plat.fft_cores, fc.size, cfg.template_size
    Kp = M - T + 1
    w = fft_match_words(cfg)
    core = core_timing(fc, plat, block="fft_match map")
    per = M // P
    Pbits = cfg.rsqrt_mantissa_bits // 2 + cfg.rsqrt_bits - 1
    rs_lat = 3 * Pbits + plat.dsp_pipeline  # divider (2P bits) and square root (P bits), one bit per stage
    real = cfg.real_fft  # row pairs and the split (one frame buffered), then the M/2 + 1 bins
    rows, split = (math.ceil(per / 2), M) if real else (per, 0)
    bins = math.ceil((M // 2 + 1) / P) if real else per
    passes = [
        Pass("map FFT, row pass (+ integral images)" + (" (row pairs)" if real else ""), core.frames(rows) + split,
             f"({rows} - 1) x {core.frame_cycles} + {core.transform_cycles}" + (f" + {split}" if real else ""),
             8 + 2 * fc.transpose_width),
        Pass("map FFT, column pass" + (" (M/2 + 1 bins)" if real else ""), core.frames(bins),
             f"({bins} - 1) x {core.frame_cycles} + {core.transform_cycles}",
             2 * fc.transpose_width + 2 * w["spectrum"]),
        Pass("box energy + rsqrt", math.ceil(Kp * Kp / P) + rs_lat, f"ceil(K^2 / P) + {rs_lat}",
             w["box_sum"] + w["box_sq"] + w["box_sum"] + w["rsqrt_y"] + w["rsqrt_e"]),
    ]
    passes = [_stretch(p, P, clock_hz, plat, external) for p in passes]
    res = Resources()
    dev = plat.spec
    res.products("fft_match map", "window energy: S^2", P, w["box_sum"], w["box_sum"], dev.dsp_a, dev.dsp_b)
    res.products("fft_match map", "window energy: n Q", P, _bits(w["n"]) + 1, w["box_sq"] + 1, dev.dsp_a, dev.dsp_b)
    return EngineTiming("map_spectrum", sum(p.cycles for p in passes), passes, core, res, external)
