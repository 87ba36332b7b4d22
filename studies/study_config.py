"""What a co-design study sweeps (``visinav study --config study.toml``).

A study file has one ``[study]`` table and one ``[[design]]`` table per front-end design::

    [study]
    scenario = "paper"            # the landing every run flies
    seeds = 10                    # Monte Carlo seeds of the reference cell (paper schedule, first latency)
    sweep_seeds = 1               # ... and of every other (rate, latency) cell (--full: 3)
    closed_loop_seeds = 1         # image-in-the-loop landings per design (they measure its noise)
    rates_hz = [1, 5, 20]         # ML matching rates (both ML phases; --full: 1, 3, 5, 10, 20)
    latencies_s = [0.0, 0.2]      # image-to-update latency (footnote 1 of the paper)
    sweep = "axes"                # "axes": rates at the first latency + latencies at the paper rate;
                                  # "grid": every rate x every latency
    reference = "float"           # the design the others are compared with
    tolerance = 0.05              # "as accurate": median touchdown error within 5 % of the reference
    # the conditions axis (studies.conditions): descent sun elevation (deg) x map-error scale
    # (map_product.scale: 0 pristine, 1 the published specs); default: 55/30/15 x 0/1
    conditions = [{ sun_elevation_deg = 55, map_scale = 0 }, { sun_elevation_deg = 15, map_scale = 1 }]
    sun_azimuth_offset_deg = 60   # descent sun azimuth = the map's sun azimuth + this
    condition_frames = 6          # ML frames per ML phase with the prior of a reference landing
    condition_coarse_frames = 2   # frames per ML phase with the phase's first (wide) prior: coarse trials
    condition_seeds = 1           # oracle landings per design x condition (its measured noise; --full: 2)

    [[design]]
    name = "fixed-12-scaled"
    frontend = "fixed"            # float | fixed
    datapath_bits = 12            # hdl_models.presets.with_datapath
    fft_scaling = "SCALED"        # SCALED | UNSCALED | BLOCK_FLOATING_POINT
    base = "my_design.toml"       # optional base design file (default: the default design)
    stages = { ncc = "float" }    # optional per-stage switch (the registry's: fft_match, warp, ncc, harris, prefilter)
    set = { "ncc.positions_per_clock" = 2, "platform.clock_mhz" = 200.0 }   # optional fields

Everything is validated when the file is loaded, before any run starts: unknown keys, an
unknown stage, an empty sweep, duplicate names, a condition whose sun is not in (0, 90] deg or
whose map scale is negative, NaN or makes no world, an empty or repeated condition, and every design is built and judged by the
hardware models (:func:`hdl_models.timing.frontend_timing` refuses a design that does not fit
its device).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from fixedpoint.errors import ConfigError

SWEEPS = ("axes", "grid")
FRONTENDS = ("float", "fixed")


class StudyConfigError(ConfigError):
    """A study file that cannot be run; the message names the field."""


@dataclass(frozen=True)
class DesignSpec:
    """One front-end design of a study (see the module docstring)."""

    name: str
    frontend: str = "fixed"
    datapath_bits: int | None = None
    fft_scaling: str | None = None
    base: str | None = None
    stages: dict = field(default_factory=dict)
    set: dict = field(default_factory=dict)

    def build(self, where: str = "design"):
        """The :class:`~hdl_models.config.FrontendConfig` this spec names (validated)."""
        from fixedpoint.settings import replace_path
        from hdl_models.config import load_design
        from hdl_models.presets import with_datapath, with_scaling

        try:
            d = load_design(self.base)
            if self.datapath_bits is not None:
                d = with_datapath(d, self.datapath_bits, self.fft_scaling)
            elif self.fft_scaling is not None:  # the base design's words, another FFT scaling
                d = with_scaling(d, self.fft_scaling)
            for k, v in self.set.items():
                d = replace_path(d, k, v)
        except ConfigError as exc:
            raise StudyConfigError(f"{where} {self.name!r}: {exc}") from None
        return d


#: The default conditions axis: descent sun elevation (deg) x map-error scale
#: (``map_product.scale``: 0 the pristine map, 1 the published DOQ/SRTM specifications).
DEFAULT_CONDITIONS = tuple((float(e), float(s)) for s in (0.0, 1.0) for e in (55.0, 30.0, 15.0))


def design_spec(d: dict) -> DesignSpec:
    """The :class:`DesignSpec` of a task's ``spec`` dict (tasks carry plain dicts: picklable)."""
    return DesignSpec(**d)


@dataclass(frozen=True)
class StudyConfig:
    """A whole study: the sweep and its designs."""

    designs: tuple
    scenario: str = "paper"
    seeds: int = 10
    sweep_seeds: int = 1
    base_seed: int = 0
    closed_loop_seeds: int = 1
    closed_loop_scenario: str = ""
    rates_hz: tuple = (1.0, 5.0, 20.0)
    latencies_s: tuple = (0.0, 0.2)
    sweep: str = "axes"
    reference: str = "float"
    tolerance: float = 0.05
    stage_cases: int = 24
    workers: int | None = None
    conditions: tuple = DEFAULT_CONDITIONS
    sun_azimuth_offset_deg: float = 60.0
    condition_frames: int = 6
    condition_coarse_frames: int = 2
    condition_seeds: int = 1

    @property
    def loop_scenario(self) -> str:
        return self.closed_loop_scenario or self.scenario


#: The default study of the issue: float, and fixed 16/12/10-bit data paths with two FFT scalings.
DEFAULT_DESIGNS = (
    DesignSpec("float", "float"),
    *(DesignSpec(f"fixed-{b}-{s.lower()}", "fixed", b, {"bfp": "BLOCK_FLOATING_POINT", "scaled": "SCALED"}[s])
      for b in (16, 12, 10) for s in ("bfp", "scaled")),
)

#: ``--full``: the rate axis at every rate of the paper's range and three seeds per cell, two
#: landings per condition. The default study fits the 15-min budget of a 2-core machine with
#: one seed per rate/latency cell (a trend over rates, on common seeds; the verdict rests on the
#: ten-seed reference cell) and one landing per condition (the conditions' departures rest on
#: their frames; MIN_PAIRS landings would be needed to compare touchdowns there). Why: a 20 Hz
#: landing makes 12x the ML updates of the paper's schedule, ~6x its CPU time; measured in the
#: README's *Cost*.
FULL = dict(sweep_seeds=3, rates_hz=(1.0, 3.0, 5.0, 10.0, 20.0), condition_seeds=2)

#: ``--quick``: three designs, three rates, one latency, the 120-s ``short`` landing.
QUICK = dict(scenario="short", seeds=4, sweep_seeds=2, closed_loop_seeds=1, rates_hz=(1.0, 5.0, 20.0), latencies_s=(0.0,),
             stage_cases=8, conditions=[{"sun_elevation_deg": 55.0, "map_scale": 0.0},
                                        {"sun_elevation_deg": 15.0, "map_scale": 1.0}],
             condition_frames=4, condition_coarse_frames=2, condition_seeds=1)
QUICK_DESIGNS = ("float", "fixed-16-bfp", "fixed-12-bfp")


def _num_list(v, name, positive=True, allow_zero=False):
    if not isinstance(v, (list, tuple)):
        raise StudyConfigError(f"study.{name} must be a list of numbers, got {v!r}")
    if not v:
        raise StudyConfigError(f"study.{name} is empty: a sweep needs at least one value")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise StudyConfigError(f"study.{name} must hold finite numbers, got {x!r}")
        if (x < 0) or (x == 0 and not allow_zero):
            raise StudyConfigError(f"study.{name} values must be {'>= 0' if allow_zero else '> 0'}, got {x!r}")
        out.append(float(x))
    if len(set(out)) != len(out):
        raise StudyConfigError(f"study.{name} has repeated values: {v!r}")
    return tuple(out)


#: a design's name: it names a folder and a file of the study, so no separator and no "..";
#: at most 64 characters
_DESIGN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}\Z")
#: the most runs of one kind a study file may ask for (a mistyped 1e6 seeds is refused)
_MAX_COUNT = {"seeds": 10_000, "sweep_seeds": 10_000, "closed_loop_seeds": 1_000, "stage_cases": 4_096,
              "base_seed": 2 ** 31 - 1, "workers": 4_096, "condition_frames": 1_000, "condition_coarse_frames": 100,
              "condition_seeds": 1_000}


def _int(v, name, lo):
    hi = _MAX_COUNT.get(name, 2 ** 31 - 1)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or v > hi:
        raise StudyConfigError(f"study.{name} must be an integer in {lo}..{hi}, got {v!r}")
    return v


def _design(d, i) -> DesignSpec:
    where = f"design[{i}]"
    if not isinstance(d, dict):
        raise StudyConfigError(f"{where} must be a table")
    known = {f.name for f in dataclasses.fields(DesignSpec)}
    extra = set(d) - known
    if extra:
        raise StudyConfigError(f"{where}: unknown key(s) {', '.join(sorted(extra))} (known: {', '.join(sorted(known))})")
    # the name becomes a folder (loop/<name>/) and a file (noise/<name>.json): it must stay inside
    if not isinstance(d.get("name"), str) or not _DESIGN_NAME.match(d["name"]):
        raise StudyConfigError(f"{where}.name must be a name of letters, digits, '.', '_' and '-' that starts with a "
                               f"letter or digit (it names a folder), got {d.get('name')!r}")
    fe = d.get("frontend", "fixed")
    if fe not in FRONTENDS:
        raise StudyConfigError(f"{where}.frontend must be one of {', '.join(FRONTENDS)}, got {fe!r}")
    from frontend.stages import KINDS, STAGES

    stages = d.get("stages", {})
    if not isinstance(stages, dict):
        raise StudyConfigError(f"{where}.stages must be a table of stage = \"float\"|\"fixed\"")
    for k, v in stages.items():
        if k not in STAGES:
            raise StudyConfigError(f"{where}.stages: unknown stage {k!r} (known: {', '.join(STAGES)})")
        if v not in KINDS:
            raise StudyConfigError(f"{where}.stages.{k} must be one of {', '.join(KINDS)}, got {v!r}")
    sets = d.get("set", {})
    if not isinstance(sets, dict):
        raise StudyConfigError(f"{where}.set must be a table of dotted design fields")
    base = d.get("base")
    if base is not None and not Path(base).is_file():
        raise StudyConfigError(f"{where}.base: design file not found: {base}")
    spec = DesignSpec(d["name"], fe, d.get("datapath_bits"), d.get("fft_scaling"), base, dict(stages), dict(sets))
    if fe == "float" and (spec.datapath_bits is not None or spec.fft_scaling is not None or stages):
        raise StudyConfigError(f"{where} {spec.name!r}: a float design has no word lengths or stage switches "
                               f"(set frontend = \"fixed\")")
    return spec


def study_from_dict(data: dict, *, quick: bool = False, full: bool = False) -> StudyConfig:
    """A validated :class:`StudyConfig` from a dict as read from TOML (see the module docstring);
    ``quick`` / ``full``: the presets :data:`QUICK` / :data:`FULL` under the file's own keys."""
    if quick and full:
        raise StudyConfigError("--quick and --full exclude each other")
    if not isinstance(data, dict):
        raise StudyConfigError("a study file is a TOML document with a [study] table")
    extra = set(data) - {"study", "design"}
    if extra:
        raise StudyConfigError(f"unknown table(s) {', '.join(sorted(extra))} (a study file has [study] and [[design]])")
    s = dict(data.get("study", {}))
    known = {f.name for f in dataclasses.fields(StudyConfig)} - {"designs"}
    bad = set(s) - known
    if bad:
        raise StudyConfigError(f"study: unknown key(s) {', '.join(sorted(bad))} (known: {', '.join(sorted(known))})")
    raw_designs = data.get("design")
    if raw_designs is None:
        designs = DEFAULT_DESIGNS
    else:
        if not isinstance(raw_designs, list) or not raw_designs:
            raise StudyConfigError("[[design]]: the study has no designs (an empty sweep)")
        designs = tuple(_design(d, i) for i, d in enumerate(raw_designs))
    if full:
        for k, v in FULL.items():
            s.setdefault(k, v)
    if quick:
        for k, v in QUICK.items():
            s.setdefault(k, v)
        if raw_designs is None:
            designs = tuple(d for d in designs if d.name in QUICK_DESIGNS)
    names = [d.name for d in designs]
    if len(set(names)) != len(names):
        raise StudyConfigError(f"design names must be unique: {names}")
    import sim

    kw = {}
    for name in ("scenario", "closed_loop_scenario"):
        if name in s:
            v = s[name]
            if not isinstance(v, str) or (v and v not in sim.SCENARIOS):
                raise StudyConfigError(f"study.{name}: unknown scenario {v!r} (known: {', '.join(sim.SCENARIOS)})")
            kw[name] = v
    for name, lo in (("seeds", 1), ("sweep_seeds", 1), ("base_seed", 0), ("closed_loop_seeds", 0), ("stage_cases", 1),
                     ("condition_frames", 0), ("condition_coarse_frames", 0), ("condition_seeds", 0)):
        if name in s:
            kw[name] = _int(s[name], name, lo)
    if "workers" in s:
        kw["workers"] = _int(s["workers"], "workers", 1)
    if "rates_hz" in s:
        kw["rates_hz"] = _num_list(s["rates_hz"], "rates_hz")
    if "latencies_s" in s:
        kw["latencies_s"] = _num_list(s["latencies_s"], "latencies_s", allow_zero=True)
        for lat in kw["latencies_s"]:
            if lat > MAX_LATENCY_S:
                raise StudyConfigError(f"study.latencies_s: {lat:g} s is beyond {MAX_LATENCY_S:g} s: an update that late "
                                       f"comes after the phase its image belongs to (the paper's latency is 0.2 s)")
    if "sweep" in s:
        if s["sweep"] not in SWEEPS:
            raise StudyConfigError(f"study.sweep must be one of {', '.join(SWEEPS)}, got {s['sweep']!r}")
        kw["sweep"] = s["sweep"]
    if "tolerance" in s:
        t = s["tolerance"]
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 <= t < 10:
            raise StudyConfigError(f"study.tolerance must be a fraction in [0, 10), got {t!r}")
        kw["tolerance"] = float(t)
    if "conditions" in s:
        kw["conditions"] = _conditions(s["conditions"])
    if "sun_azimuth_offset_deg" in s:
        a = s["sun_azimuth_offset_deg"]
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) or not -360 <= a <= 360:
            raise StudyConfigError(f"study.sun_azimuth_offset_deg must be a finite angle in [-360, 360] deg, got {a!r}")
        kw["sun_azimuth_offset_deg"] = float(a)
    if kw.get("condition_frames", 1) + kw.get("condition_coarse_frames", 1) == 0:
        raise StudyConfigError("study.condition_frames and study.condition_coarse_frames are both 0: the conditions "
                               "pass would measure no frame")
    kw["reference"] = s.get("reference", "float")
    cfg = StudyConfig(designs=designs, **kw)
    _check_condition_worlds(cfg)
    for r in cfg.rates_hz:
        check_rate(r)
    from hdl_models.timing import frontend_timing

    for i, d in enumerate(designs):
        built = d.build(f"design[{i}]")
        if d.frontend == "fixed":
            try:
                frontend_timing(built)  # the hardware models judge it buildable on its device
            except ConfigError as exc:
                raise StudyConfigError(f"design[{i}] {d.name!r} cannot be built: {exc}") from None
    if cfg.reference not in names:
        raise StudyConfigError(f"study.reference {cfg.reference!r} is not one of the designs ({', '.join(names)})")
    return cfg


#: the keys of one condition table
CONDITION_KEYS = ("sun_elevation_deg", "map_scale")


def _conditions(v) -> tuple:
    """``[{sun_elevation_deg, map_scale}, ...]`` -> ((elevation, scale), ...), validated."""
    where = "study.conditions"
    if not isinstance(v, (list, tuple)):
        raise StudyConfigError(f"{where} must be a list of tables {{ sun_elevation_deg = ..., map_scale = ... }}, "
                               f"got {v!r}")
    if not v:
        raise StudyConfigError(f"{where} is empty: the conditions axis needs at least one condition")
    out = []
    for i, c in enumerate(v):
        w = f"{where}[{i}]"
        if not isinstance(c, dict):
            raise StudyConfigError(f"{w} must be a table {{ sun_elevation_deg = ..., map_scale = ... }}, got {c!r}")
        extra, missing = set(c) - set(CONDITION_KEYS), set(CONDITION_KEYS) - set(c)
        if extra or missing:
            raise StudyConfigError(f"{w}: " + "; ".join(
                ([f"unknown key(s) {', '.join(sorted(extra))}"] if extra else [])
                + ([f"missing {', '.join(sorted(missing))}"] if missing else [])) + f" (keys: {', '.join(CONDITION_KEYS)})")
        e, s = c["sun_elevation_deg"], c["map_scale"]
        for name, x in (("sun_elevation_deg", e), ("map_scale", s)):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise StudyConfigError(f"{w}.{name} must be a finite number, got {x!r}")
        if not 0.0 < e <= 90.0:
            raise StudyConfigError(f"{w}.sun_elevation_deg must be within (0, 90] deg (a sun at or below the horizon "
                                   f"lights nothing), got {e!r}")
        if s < 0:
            raise StudyConfigError(f"{w}.map_scale must be >= 0 (0: the pristine map, 1: the published map "
                                   f"specifications), got {s!r}")
        out.append((float(e), float(s)))
    if len(set(out)) != len(out):
        dup = next(c for c in out if out.count(c) > 1)
        raise StudyConfigError(f"{where} has a repeated condition: sun_elevation_deg = {dup[0]:g}, map_scale = {dup[1]:g}")
    return tuple(out)


def _check_condition_worlds(cfg) -> None:
    """Every condition makes a world of the study's scenario (a map scale that would move the map
    off the world is refused here, before any run, not in the middle of the study)."""
    from fixedpoint.errors import ConfigError as _CE
    from sim.config import apply_overrides, scenario_config

    from .conditions import condition_overrides

    base = scenario_config(cfg.scenario)
    for i, c in enumerate(cfg.conditions):
        try:
            apply_overrides(base, condition_overrides(base, c, cfg.sun_azimuth_offset_deg))
        except _CE as exc:
            raise StudyConfigError(f"study.conditions[{i}] (sun_elevation_deg = {c[0]:g}, map_scale = {c[1]:g}): "
                                   f"{exc}") from None


def check_rate(rate_hz: float) -> None:
    """A matching rate the camera can give (the camera clock is chosen as 60 Hz, see
    :func:`rate_overrides`)."""
    if not MIN_RATE_HZ <= rate_hz:
        raise StudyConfigError(f"study.rates_hz: {rate_hz:g} Hz is below {MIN_RATE_HZ:g} Hz: fewer than one image in "
                               f"an ML phase of the shortest scenario, so the cell would measure nothing")
    ratio = CAMERA_HZ / rate_hz
    if rate_hz > CAMERA_HZ or abs(ratio - round(ratio)) > 1e-9:
        divs = [CAMERA_HZ / k for k in (60, 30, 20, 15, 12, 10, 6, 5, 4, 3, 2, 1)]
        raise StudyConfigError(f"study.rates_hz: {rate_hz:g} Hz is not a whole fraction of the {CAMERA_HZ:g} Hz camera "
                               f"(e.g. {', '.join(f'{x:g}' for x in divs)})")


#: The slowest ML matching rate a cell may ask: one image per 20 s (the ``short`` landing's ML
#: phase lasts about a minute); slower cells would hold no ML update at all.
MIN_RATE_HZ = 0.05
#: The longest image-to-update latency of a cell (s): longer, and updates fall after their phase.
MAX_LATENCY_S = 10.0

#: The camera clock of the rate sweep: 60 Hz, so that 1, 3, 5, 10 and 20 Hz are all whole divisions
#: (the paper's camera ran at 30 Hz, which 20 Hz does not divide).
CAMERA_HZ = 60.0


def rate_overrides(rate_hz: float | None) -> dict:
    """``sim.load_world`` overrides for an ML matching rate (both ML phases); None: the paper's
    rates (3 Hz, 1 Hz). Every cell runs the camera at :data:`CAMERA_HZ`, so cells differ by their
    rates only."""
    if rate_hz is None:
        return {"schedule__frame_rate_hz": CAMERA_HZ}
    return {"schedule__frame_rate_hz": CAMERA_HZ, "schedule__ml1_rate_hz": float(rate_hz),
            "schedule__ml2_rate_hz": float(rate_hz)}


def load_study(path: str | Path | None, *, quick: bool = False, full: bool = False) -> StudyConfig:
    """The study in TOML file ``path`` (None: the default study), validated."""
    from fixedpoint.settings import load_toml

    data = {} if path is None else load_toml(path)
    return study_from_dict(data, quick=quick, full=full)
