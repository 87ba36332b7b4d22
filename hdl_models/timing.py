"""Frame-rate budget of a whole front-end design: cycles, latency, throughput, resources, verdict.

:func:`frontend_timing` reads one :class:`~hdl_models.config.FrontendConfig` - the same object
the stage models read: sections ``fft_match`` (and ``fft``), ``warp``, ``ncc`` and ``platform`` -
and returns a :class:`FrameReport`: per block the cycles of one operation at its clock, its
latency, its throughput, how many operations one image brings and how long they keep the block
busy; the frame time under ``platform.schedule``, the achievable image rate and its verdict
against ``platform.target_rates_hz``; and the DSP / block-RAM estimate of every engine with the
formula of every line, checked against ``platform.device``. ``visinav rate`` prints it.

The block models and their formulas are in :mod:`hdl_models.timing_fft` (FFT core, 2-D FFT,
FFT matcher) and :mod:`hdl_models.timing_image` (warp, NCC); the resource arithmetic in
:mod:`hdl_models.resources`.

Frame schedule (``platform.schedule``)
--------------------------------------
PIPELINED: the FFT engine runs the map spectra (if any), then the matches, each fed by the
warp of its template; the OF templates, which do not depend on the match, go through the warp
and correlator engines while the FFT engine works; the ML templates follow when both are done
(their search windows need the match). Two engines in series over n items (a template warped,
then correlated) take a_latency + (n - 1) max(a_interval, b_interval) + b_latency seconds.
SEQUENTIAL: every operation alone, one after the other. An engine unused by the workload is not
counted in the resources.

Published figures (``PUBLISHED``, :func:`compare_published`)
-----------------------------------------------------------
* PowerFFT ASIC data sheet (doubleBW Systems; a stand-alone floating-point FFT chip at 100 MSPS
  sustained): 1K x 1K 2-D FFT in 21 ms, 2-D correlation with a fixed filter 42 ms, with filter
  update 63 ms. The streaming model at 100 MHz gives 21.0 / 42.0 / 63.1 ms: **agrees** (within
  0.5 %), because both stream one sample per clock through two passes per 2-D transform; the
  pipeline latencies are below 0.2 % of a pass.
* MathWorks DSP HDL Toolbox ``dsphdl.FFT`` (``getLatency`` example): streaming radix-2^2, 512
  points, latency 599 cycles with bit-reversed output. Our streaming core without its input
  reorder buffer (the natural-order DIT form needs one) is (N - 1) + m L = 565 cycles: **agrees
  within 10 %**; the rest is their deeper pipeline (about 9.7 register stages per radix-2 stage
  against our L = 6).
* MathWorks answer 2026207 (DSP HDL Toolbox, radix-2 burst, 1024 points): 5811 cycles from one
  transform to the next. Our radix-2 burst latency N + m (N/2 + L) = 6204: **agrees within
  10 %**, ours higher by about one stage of N/2 cycles - consistent with an engine that runs its
  first stage while the second half of the frame loads, which our model does not assume.
* JPL FPGA correlator (D. S. Clouse, M. Morales, NASA Tech Briefs, techbriefs.com article 22397):
  up to 100 templates of 21 x 21 px in 100 x 100 px areas at 10 Hz "using only a fraction of the
  FPGA fabric". Our default correlator (a full 441-multiplier array, 150 MHz) does that
  workload at about 150 Hz: **consistent** (the published rate is reachable) but **15x
  faster**, because our default spends a full MAC array per position; the largest fold that
  still reaches 10 Hz (``platform.ncc_mac_fold = 9``, 49 multipliers) gives 16.7 Hz - a fraction
  of the fabric, as published.
* JPL homography remapping (NASA Tech Briefs article 22400): 1K x 1K images at 10 Hz on
  "relatively slow space-qualified hardware". Our warp datapath at one pixel per clock and
  150 MHz remaps 1K x 1K at about 143 Hz: **consistent** but 14x faster: the published figure is a
  demonstrated system rate (image transfer and external memory included) on older hardware,
  ours the datapath alone with the source in on-chip RAM; 10 Hz needs only 10.5 Mpixel/s, i.e.
  one pixel per clock at 10.5 MHz.
* PG109 itself publishes latencies per configuration through the IP's Latency tab and C model,
  not as closed forms; the forms here follow its architecture descriptions (quoted in
  :mod:`hdl_models.timing_fft`), and the test suite checks the streaming core's one sample per
  clock, N cycles per transform and N**2 / P cycles per 2-D pass against them exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import stages
from .platform import DesignError, Placement, Schedule
from .resources import Resources
from .timing_fft import CoreArch, core_timing, fft2_timing, fft_match_timing, map_spectrum_timing
from .timing_image import Clocked, ncc_timing, warp_timing


@dataclass
class BlockRow(Clocked):
    """One block of the frame budget (cycles at ``clock_mhz``, see
    :class:`~hdl_models.timing_image.Clocked`): ``ops_per_frame`` operations per image."""

    ops_per_frame: int
    parts: list = field(default_factory=list)

    @classmethod
    def of_op(cls, name: str, op, ops_per_frame: int, *, notes: bool = True) -> "BlockRow":
        """The row of ``ops_per_frame`` operations of an engine operation ``op``
        (:class:`~hdl_models.timing_image.OpTiming`): its engine, clock, interval, latency,
        formulas and (unless ``notes`` is False) notes."""
        return cls(name, op.engine, op.clock_mhz, op.clock_field, op.interval, op.latency, ops_per_frame,
                   formulas=dict(op.formulas), notes=list(op.notes) if notes else [])

    @property
    def busy_s(self) -> float:
        """Seconds per frame this block's operations keep it busy: (ops - 1) interval + latency."""
        return self.seconds(self.clocks(self.ops_per_frame))

    def as_dict(self) -> dict:
        return {"name": self.name, "engine": self.engine, "clock_mhz": self.clock_mhz, "clock_field": self.clock_field,
                "cycles_per_op": self.interval, "latency_cycles": self.latency, "latency_ms": 1e3 * self.latency_s,
                "ops_per_frame": self.ops_per_frame, "ms_per_frame": 1e3 * self.busy_s, "ops_per_s": self.ops_per_s,
                "parts": list(self.parts), "formulas": dict(self.formulas), "notes": list(self.notes)}


@dataclass
class FrameReport:
    """The frame budget of a design; :meth:`as_dict` is what ``visinav rate --json`` prints."""

    rows: list
    frame_s: float
    schedule: Schedule
    path: str
    resources: Resources
    engine_resources: dict
    device: object
    max_utilization: float
    targets: tuple
    memory: str
    ext_bits: int
    core_options: list
    notes: list

    @property
    def frame_hz(self) -> float:
        return 1.0 / self.frame_s if self.frame_s > 0 else math.inf

    def verdicts(self) -> list:
        """[(target Hz, meets, margin = achievable / target)] for every target rate."""
        return [(t, self.frame_hz >= t, self.frame_hz / t) for t in self.targets]

    def row(self, name: str) -> BlockRow:
        return next(r for r in self.rows if r.name == name)

    def as_dict(self) -> dict:
        dev = self.device
        dsp, bram = self.resources.dsp, self.resources.bram18
        return {
            "device": {"name": dev.name, "family": dev.family, "dsp": dev.dsp, "bram18": dev.bram18,
                       "space": dev.space, "source": dev.source},
            "schedule": self.schedule.value,
            "critical_path": self.path,
            "blocks": [r.as_dict() for r in self.rows],
            "frame": {"ms": 1e3 * self.frame_s, "hz": self.frame_hz},
            "targets": [{"hz": t, "meets": ok, "margin": m} for t, ok, m in self.verdicts()],
            "resources": {"dsp": dsp, "bram18": bram, "lutram_bits": self.resources.lutram_bits,
                          "external_bits": self.ext_bits, "dsp_utilization": dsp / dev.dsp,
                          "bram18_utilization": bram / dev.bram18, "max_utilization": self.max_utilization,
                          "by_engine": self.engine_resources,
                          "items": [i.as_dict() for i in self.resources.items]},
            "memory": self.memory,
            "fft_core_options": self.core_options,
            "notes": list(self.notes),
        }


def _pipeline2(n: int, a: tuple, b: tuple) -> float:
    """Seconds for n items through engines a then b; a, b = (interval_s, latency_s)."""
    if n <= 0:
        return 0.0
    return a[1] + (n - 1) * max(a[0], b[0]) + b[1]


def _sec(op):
    """(interval, latency) of an engine operation in seconds, for :func:`_pipeline2`."""
    return op.seconds(op.interval), op.latency_s


def _frame_buffers(design) -> Resources:
    plat = design.platform
    res = Resources()
    n = plat.image_width * plat.image_height
    p = design.warp.pixels_per_clock
    lut = plat.lutram_max_depth
    # the current image, banked 2 x 2 so that the warp reads a tap neighbourhood per clock, in
    # ceil(p / 2) copies (two lanes per copy: a RAM has two read ports); older images one copy
    res.memory("frame buffers", f"current image {plat.image_width}x{plat.image_height} u8, 2x2 banks",
               math.ceil(n / 4), 8, copies=4 * math.ceil(p / 2), lutram_max_depth=lut)
    if plat.frame_buffers > 1:
        res.memory("frame buffers", f"{plat.frame_buffers - 1} older image(s) (OF search windows)", n, 8,
                   copies=plat.frame_buffers - 1, lutram_max_depth=lut)
    return res


def _build(design, external: bool):
    plat = design.platform
    fm = design.fft_match
    f_mhz = plat.clock_mhz
    match = fft_match_timing(fm, plat, external=external)
    mapspec = map_spectrum_timing(fm, plat, external=external)
    shared_fft2 = design.fft == fm.fft
    fft2 = fft2_timing(design.fft, plat, external=external, section="fft")
    pre = warp_timing(design.warp, plat, fm.template_size, "warp pre-align")
    tpl = warp_timing(design.warp, plat, design.ncc.template_size, "warp template")
    corr = ncc_timing(design.ncc, plat)
    n_fm, n_ms, n_f2 = plat.fft_matches_per_frame, plat.map_spectra_per_frame, plat.fft2_per_frame
    n_ml, n_of = plat.ml_templates_per_frame, plat.of_templates_per_frame
    M, T = fm.fft.size, fm.template_size
    core = match.core
    rows_1d = (math.ceil(T / plat.fft_cores) * plat.fft_cores if plat.fft_skip_zero_rows else M) + 3 * M
    pc = "platform.clock_mhz"
    nt, nw = design.ncc.template_size, design.ncc.window_size
    rows = [
        BlockRow(f"fft core ({fm.fft.arch.name.lower()}, N={M})", "fft", f_mhz, pc, core.frame_cycles,
                 core.latency, n_fm * rows_1d + n_ms * 2 * M, formulas=dict(core.formulas),
                 notes=[f"{rows_1d} one-dimensional transforms per match (rows + columns, forward + inverse)"]),
        BlockRow(f"fft_match (M={M}, T={T})", "fft", f_mhz, pc, match.cycles, match.cycles, n_fm,
                 parts=[p.as_dict() for p in match.passes]),
        BlockRow(f"fft_match map spectrum (M={M})", "fft", f_mhz, pc, mapspec.cycles, mapspec.cycles, n_ms,
                 parts=[p.as_dict() for p in mapspec.passes],
                 notes=[] if n_ms else ["stored with the map (platform.map_spectra_per_frame = 0)"]),
        BlockRow(f"fft2 ([fft], {design.fft.size}x{design.fft.size})", "fft" if shared_fft2 else "fft2", f_mhz, pc,
                 fft2.cycles, fft2.cycles, n_f2, parts=[p.as_dict() for p in fft2.passes],
                 notes=["the matcher's core (same configuration)" if shared_fft2 else
                        "a separate core: [fft] differs from [fft_match.fft]"]),
        BlockRow.of_op(f"warp pre-align ({T}x{T})", pre, n_fm),
        BlockRow.of_op(f"warp template ({nt}x{nt})", tpl, n_ml + n_of),
        BlockRow.of_op(f"ncc ML ({nt} in {nw})", corr, n_ml),
        BlockRow.of_op(f"ncc OF ({nt} in {nw})", corr, n_of, notes=False),  # (the ML row carries them)
    ]
    # -- the registry's other engines (hdl_models.stages: StageSpec.timing) --------------------
    extra = [t for t in (stages.resolve(s.timing)(design) for s in stages.specs() if s.timing) if t is not None]
    wait = {lane: sum(t.seconds for t in extra if t.before == lane) for lane in ("of", "ml", "fft", "none")}
    for t in extra:
        rows.extend(t.rows)
    # -- resources: every engine the workload uses, once --------------------------------------
    res = Resources()
    for t in extra:
        res.extend(t.resources)
    uses_fft = n_fm + n_ms + (n_f2 if shared_fft2 else 0) > 0
    if uses_fft:
        res.extend(match.resources)
        if n_ms:
            res.extend(mapspec.resources)
    if n_f2 and not shared_fft2:
        res.extend(fft2.resources)
    if n_fm + n_ml + n_of:
        res.extend(pre.resources)  # one warp engine serves the pre-alignment and the templates
        res.extend(_frame_buffers(design))
    if n_ml + n_of:
        res.extend(corr.resources)
    # -- schedule -------------------------------------------------------------------------
    fs = 1e6 * f_mhz
    t_match = match.cycles / fs
    pre_s, tpl_s, ncc_s = _sec(pre), _sec(tpl), _sec(corr)
    t_maps = n_ms * mapspec.cycles / fs
    t_f2 = n_f2 * fft2.cycles / fs
    if plat.schedule is Schedule.PIPELINED:
        # an engine of the registry delays what waits for it (StageTiming.before)
        t_fft = wait["fft"] + t_maps + (t_f2 if shared_fft2 else 0.0) + _pipeline2(n_fm, pre_s, (t_match, t_match))
        t_pre = pre_s[1] + (n_fm - 1) * pre_s[0] if n_fm else 0.0  # the warp engine is free after this
        t_of = _pipeline2(n_of, tpl_s, ncc_s)
        t_ml = _pipeline2(n_ml, tpl_s, ncc_s)
        start_ml = max(t_fft, max(t_pre, wait["of"]) + t_of, wait["ml"])
        frame = max(start_ml + t_ml, t_f2 if not shared_fft2 else 0.0, wait["none"])
        path = (f"FFT engine {1e3 * t_fft:.2f} ms ({n_fm} match{'es' if n_fm != 1 else ''} after "
                f"{n_fm} pre-align warp{'s' if n_fm != 1 else ''}) || {n_of} OF templates {1e3 * t_of:.2f} ms "
                f"-> {n_ml} ML templates {1e3 * t_ml:.2f} ms")
    else:
        t_fft = t_maps + t_f2 + n_fm * (pre_s[1] + t_match)
        t_tpl = (n_of + n_ml) * (tpl_s[1] + ncc_s[1])
        frame = t_fft + t_tpl + sum(wait.values())
        path = (f"sequential: FFT work {1e3 * t_fft:.2f} ms + {n_of + n_ml} templates x "
                f"(warp + ncc) {1e3 * t_tpl:.2f} ms")
    for t in extra:
        path += f"; {t.rows[0].name if t.rows else 'engine'} {1e3 * t.seconds:.2f} ms" + (
            f" before the {t.before.upper()} work" if t.before != "none" else " beside it")
    engines = res.by_block()
    return rows, frame, path, res, engines, match, fft2


def _fits(res: Resources, design) -> str | None:
    plat = design.platform
    dev = plat.spec
    lim_dsp = math.floor(dev.dsp * plat.max_utilization)
    lim_bram = math.floor(dev.bram18 * plat.max_utilization)
    if res.dsp > lim_dsp:
        return "dsp"
    if res.bram18 > lim_bram:
        return "bram"
    return None


_REMEDY = {
    "ncc": "lower ncc.positions_per_clock or raise platform.ncc_mac_fold",
    "warp": "lower warp.pixels_per_clock",
    "fft_match": "lower platform.fft_cores or fft_match.fft.size",
    "fft_match map": "set platform.map_spectra_per_frame = 0 (store the spectra with the map)",
    "fft": "lower platform.fft_cores or fft.size",
    "frame buffers": "lower platform.frame_buffers or warp.pixels_per_clock",
}


def _overfull(kind: str, res: Resources, design) -> DesignError:
    plat = design.platform
    dev = plat.spec
    by = res.by_block()
    key = "dsp" if kind == "dsp" else "bram18"
    total = res.dsp if kind == "dsp" else res.bram18
    have = dev.dsp if kind == "dsp" else dev.bram18
    unit = "DSP slices" if kind == "dsp" else "BRAM18"
    parts = sorted(((v[key], k) for k, v in by.items() if v[key]), reverse=True)
    top = parts[0][1] if parts else ""
    lim = math.floor(have * plat.max_utilization)
    return DesignError(
        f"platform.device {dev.name} has {have} {unit}"
        + (f" ({lim} at platform.max_utilization = {plat.max_utilization})" if plat.max_utilization < 1 else "")
        + f"; the design needs {total}: " + ", ".join(f"{k} {v}" for v, k in parts)
        + (f" - {_REMEDY[top]}, or choose a larger platform.device" if top in _REMEDY
           else " - choose a larger platform.device"))


def _core_options(design, external: bool) -> list:
    """The matcher's FFT core under each architecture: cycles, match time, resources, bit-exactness."""
    plat = design.platform
    fm = design.fft_match
    out = []
    for arch in CoreArch:
        if arch is CoreArch.RADIX4_BURST and fm.fft.size < 64:  # PG109: radix-4 burst from 64 points
            continue
        c = core_timing(fm.fft, plat, arch, block="fft_match")
        mt = fft_match_timing(fm, plat, external=external, arch=arch)
        out.append({"arch": arch.value, "frame_cycles": c.frame_cycles, "latency": c.latency,
                    "dsp": c.resources.dsp, "bram18": c.resources.bram18, "bit_exact": c.bit_exact,
                    "match_cycles": mt.cycles, "match_ms": 1e3 * mt.cycles / plat.clock_hz})
    return out


def frontend_timing(design, *, check_fit: bool = True) -> FrameReport:
    """The frame budget of ``design`` (a FrontendConfig); see the module docstring.

    Raises :class:`~hdl_models.platform.DesignError` (a WorkbenchError naming the field) for a
    design that cannot be built: parallelism that does not fit the sizes, a butterfly sum wider
    than the DSP post-adder, and - with ``check_fit`` - DSP slices, block RAM or external memory
    beyond the device.
    """
    plat = design.platform
    if plat.memory is Placement.AUTO:
        tries = (False, True)
    else:
        tries = (plat.memory is Placement.EXTERNAL,)
    built = None
    for external in tries:
        built = _build(design, external)
        if _fits(built[3], design) is None:
            break
    rows, frame, path, res, engines, match, fft2 = built
    notes = []
    if check_fit:
        kind = _fits(res, design)
        if kind is not None:
            err = _overfull(kind, res, design)
            if kind == "bram" and plat.memory is Placement.BRAM:
                err = DesignError(f"platform.memory = BRAM: {err} (set platform.memory = AUTO or EXTERNAL)")
            raise err
    ext_bits = res.ext_bits
    cap = plat.ext_mem_mbyte * 8 * 2 ** 20
    if check_fit and ext_bits > cap:
        raise DesignError(f"platform.ext_mem_mbyte = {plat.ext_mem_mbyte:g} MiB cannot hold the matcher's buffers, "
                          f"{ext_bits / 8 / 2 ** 20:.1f} MiB")
    external = match.external
    for r in rows:
        if r.clock_mhz != plat.clock_mhz:
            notes.append(f"{r.name} runs at {r.clock_field} = {r.clock_mhz:g} MHz, not platform.clock_mhz = "
                         f"{plat.clock_mhz:g} MHz (its own clock domain)")
    notes = sorted(set(notes))
    if external:
        notes.append("the matcher's M x M buffers are in external memory "
                     f"({ext_bits / 8 / 2 ** 20:.1f} MiB; platform.memory = {plat.memory.name})")
    stretched = [p for r in rows for p in r.parts if p.get("memory_stretch", 1) > 1]
    for p in stretched:
        notes.append(f"memory bound: {p['name']} stretched x{p['memory_stretch']:.2f} "
                     f"(platform.ext_mem_gbyte_s x ext_mem_efficiency)")
    return FrameReport(rows, frame, plat.schedule, path, res, engines, plat.spec, plat.max_utilization,
                       plat.target_rates_hz, "external" if external else "bram", ext_bits,
                       _core_options(design, external), notes)


# -- published figures -----------------------------------------------------------------------
@dataclass(frozen=True)
class Published:
    """A published figure and the model's number for the same case."""

    key: str
    source: str
    what: str
    value: float
    unit: str
    short: str = ""


PUBLISHED = (
    Published("powerfft_fft2", "PowerFFT ASIC preliminary data sheet, doubleBW Systems B.V. (100 MSPS sustained)",
              "1K x 1K 2-D FFT", 21e-3, "s", "PowerFFT ASIC"),
    Published("powerfft_corr_fixed", "PowerFFT ASIC preliminary data sheet", "1K x 1K 2-D correlation, fixed filter",
              42e-3, "s", "PowerFFT ASIC"),
    Published("powerfft_corr_update", "PowerFFT ASIC preliminary data sheet",
              "1K x 1K 2-D correlation, filter update", 63e-3, "s", "PowerFFT ASIC"),
    Published("mathworks_r22_512", "MathWorks DSP HDL Toolbox, dsphdl.FFT getLatency example",
              "streaming radix-2^2, 512 points, bit-reversed output: latency", 599, "cycles", "MathWorks dsphdl.FFT"),
    Published("mathworks_burst_1024", "MathWorks Answers 2026207, DSP HDL Toolbox FFT throughput",
              "radix-2 burst, 1024 points: cycles per transform", 5811, "cycles", "MathWorks dsphdl.FFT"),
    Published("jpl_ncc", "D. S. Clouse, M. Morales (JPL), NASA Tech Briefs, techbriefs.com article 22397",
              "NCC of 100 templates 21x21 in 100x100 areas", 10.0, "Hz", "JPL correlator"),
    Published("jpl_remap", "JPL homography remapping, NASA Tech Briefs, techbriefs.com article 22400",
              "remapping of 1K x 1K images", 10.0, "Hz", "JPL remapper"),
)


def compare_published(design=None) -> list:
    """The model's number beside each :data:`PUBLISHED` figure, with whether they agree and why.

    Each entry: key, source, what, published, ours, unit, ratio (ours / published), agree,
    relation and why. Like-for-like cycle counts ``agree`` within 10 %; for the JPL system rates
    ``agree`` means ``consistent``: the model reaches the published rate.
    """
    from dataclasses import replace

    from .config import FrontendConfig
    from .fft_config import FFTArch, FFTConfig, FFTScaling

    design = design or FrontendConfig()
    plat = design.platform
    out = []

    def add(p, ours, agree, why, relation="agrees"):
        out.append({"key": p.key, "source": p.source, "short": p.short, "what": p.what, "published": p.value, "ours": ours,
                    "unit": p.unit, "ratio": ours / p.value, "agree": bool(agree), "relation": relation,
                    "why": why})

    pub = {p.key: p for p in PUBLISHED}
    # PowerFFT: streaming passes of 1K x 1K at its 100 MHz sample rate, one core
    p100 = replace(plat, clock_mhz=100.0, fft_cores=1)
    f1k = FFTConfig(size=1024, scaling=FFTScaling.SCALED)
    t2 = fft2_timing(f1k, p100, external=True, clock_hz=100e6).cycles / 100e6
    for key, k in (("powerfft_fft2", 1), ("powerfft_corr_fixed", 2), ("powerfft_corr_update", 3)):
        add(pub[key], k * t2, abs(k * t2 / pub[key].value - 1) <= 0.10,
            f"{k} streaming 2-D transform(s) of 2 x 2**20 samples at one sample per clock, 100 MHz: the same "
            f"dataflow; pipeline latencies add < 0.2 %")
    # MathWorks streaming latency: our DIT core minus its input reorder buffer = bit-reversed output
    f512 = FFTConfig(size=512, scaling=FFTScaling.SCALED)
    c = core_timing(f512, plat, CoreArch.PIPELINED_STREAMING)
    ours = c.latency - 512
    add(pub["mathworks_r22_512"], ours, abs(ours / 599 - 1) <= 0.10,
        f"(N - 1) delay + m L pipeline = 511 + 9 x {plat.fft_stage_pipeline}; their deeper pipeline "
        f"(~9.7 stages per radix-2 stage) makes up the rest")
    cb = core_timing(FFTConfig(size=1024, arch=FFTArch.RADIX2_BURST), plat, CoreArch.RADIX2_BURST)
    add(pub["mathworks_burst_1024"], cb.latency, abs(cb.latency / 5811 - 1) <= 0.10,
        "load N + m (N/2 + L); theirs is about one stage (N/2) lower, as if stage 0 ran during the load")
    # JPL NCC: 100 templates of 21 in 100 on our correlator engine, default and smallest fold
    from .ncc import NCCConfig

    nc = NCCConfig(template_size=21, window_size=100)
    op = ncc_timing(nc, plat)
    hz = nc.clock_mhz * 1e6 / op.clocks(100)
    fold = None
    for f in sorted(k for k in range(1, 442) if 441 % k == 0):
        o = ncc_timing(nc, replace(plat, ncc_mac_fold=f))
        if nc.clock_mhz * 1e6 / o.clocks(100) >= 10.0:
            fold = (f, nc.clock_mhz * 1e6 / o.clocks(100))
    add(pub["jpl_ncc"], hz, hz >= 10.0,
        f"our full 441-multiplier array at {nc.clock_mhz:g} MHz is {hz / 10:.0f}x the published rate; the "
        f"largest fold still reaching 10 Hz, platform.ncc_mac_fold = {fold[0]} ({441 // fold[0]} multipliers), "
        f"gives {fold[1]:.1f} Hz - 'a fraction of the fabric', as published", "consistent")
    from .warp import WarpConfig

    wc = WarpConfig()
    w = warp_timing(wc, plat, 1024, "remap 1K x 1K")
    hz = wc.clock_mhz * 1e6 / w.latency
    add(pub["jpl_remap"], hz, hz >= 10.0,
        f"one pixel per clock at {wc.clock_mhz:g} MHz, source in on-chip RAM (datapath only); the published "
        f"rate is a system demonstration on slower space-qualified hardware and needs 10.5 Mpixel/s", "consistent")
    return out
