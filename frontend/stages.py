"""The FPGA stages of the image pipeline, each either its float reference or its bit-accurate model.

The pipeline never imports a stage directly: it calls :class:`Stages`, which holds for every
stage (``fft_match``, ``warp``, ``ncc``) the implementation chosen by a :class:`StageSelection`
and the stage's configuration from the hardware design (:class:`hdl_models.config.FrontendConfig`).
Both implementations of a stage take identical arguments and return the same result class, so a
study can swap one stage at a time (e.g. a fixed NCC behind float warps) and see what that one
block costs in accuracy::

    st = Stages(StageSelection(all="float", ncc="fixed"), load_design("design.toml"))
    res = st.ncc(templates_u8, windows_u8)      # hdl_models.ncc.ncc(..., design.ncc)

Each call is timed per stage (``Stages.timing``), which the pipeline benchmark reports.
"""

from __future__ import annotations

import dataclasses
import importlib
import time

from fixedpoint.errors import ConfigError
from hdl_models import stages as stage_registry

#: the stages the pipeline switches, from the stage registry (``StageSpec.pipeline``)
STAGES = stage_registry.pipeline_stages()
KINDS = ("float", "fixed")
#: the pipeline's extension points: a registered stage with ``StageSpec.role`` in here computes that
#: step (through :meth:`Stages.step`); without one the pipeline runs its own float code.
#: ``corner_response``: ``f(image) -> result with .response`` (H, W), what the corner selection ranks.
#: ``template_prefilter``: ``f(template, *, inner_sigma_px, outer_sigma_px, clip_sigma, log) ->
#: result with .image`` (uint8), the coarse step's template as it is correlated (the map side is
#: prepared with the map, on the ground: :func:`frontend.ml_matcher.coarse_prefilter`).
ROLES = ("corner_response", "template_prefilter")


class _SelectionRules:
    """The rules of :class:`StageSelection` (its fields come from the registry)."""

    def __post_init__(self):
        for name in ("all",) + STAGES:
            v = getattr(self, name)
            if v is None and name != "all":
                continue
            if v not in KINDS:
                raise ConfigError(f"stages.{name} must be one of {', '.join(KINDS)}, got {v!r}")

    def kind(self, stage: str) -> str:
        """``"float"`` or ``"fixed"`` for ``stage``."""
        if stage not in STAGES:
            raise ConfigError(f"unknown stage {stage!r} (known: {', '.join(STAGES)})")
        v = getattr(self, stage)
        if v is not None:
            return v
        # a stage that does not follow ``all`` stays float until selected by name
        return self.all if stage_registry.get(stage).follows_all else "float"

    def describe(self) -> dict:
        """{stage: kind} as used."""
        return {s: self.kind(s) for s in STAGES}


StageSelection = dataclasses.make_dataclass(
    "StageSelection", [("all", str, "fixed")] + [(s, "str | None", None) for s in STAGES],
    bases=(_SelectionRules,), frozen=True)
StageSelection.__module__ = __name__
StageSelection.__doc__ = """Which implementation each FPGA stage runs: ``"float"`` (the reference in :mod:`frontend`)
    or ``"fixed"`` (the bit-accurate model in :mod:`hdl_models`).

    Attributes
    ----------
    all : str
        The choice of every stage that does not name its own (default ``"fixed"``); a stage whose
        registry entry has ``follows_all = False`` stays float unless named.
    <stage> : str or None
        One field per pipeline stage of the registry (:data:`STAGES`); None (default) takes ``all``.
    """


def _fft_match_config(design):
    """The design's ``fft_match`` section, or the default matcher when the design has none."""
    from hdl_models.fft_config import FFTMatchConfig

    cfg = getattr(design, "fft_match", None)
    return cfg if cfg is not None else FFTMatchConfig()


class Stages:
    """The three stage functions bound to their implementation and design section.

    Parameters
    ----------
    selection : StageSelection
    design : hdl_models.config.FrontendConfig
        ``design.warp`` and ``design.ncc`` configure those stages; ``design.fft_match`` (when the
        design has that section, else the default :class:`~hdl_models.fft_config.FFTMatchConfig`)
        is the matcher the pipeline resizes per call (template and window side: the FFT core is
        run-time configurable in point size; word lengths, rounding and scaling stay the design's).
    """

    def __init__(self, selection: StageSelection, design):
        if not isinstance(selection, StageSelection):
            raise ConfigError(f"selection must be a StageSelection, got {type(selection).__name__}")
        self.selection = selection
        self.design = design
        self.fft_match_cfg = _fft_match_config(design)
        # each stage's module: the bit-accurate model or the float reference (registry entry)
        self.modules = {}
        for name in STAGES:
            spec = stage_registry.get(name)
            self.modules[name] = importlib.import_module(spec.model if selection.kind(name) == "fixed"
                                                         else spec.reference)
        self._fm = self.modules["fft_match"]
        self.timing = {s: 0.0 for s in STAGES}
        self.calls = {s: 0 for s in STAGES}

    def config(self, stage: str):
        """The design section that ``stage``'s functions take."""
        return getattr(self.design, stage_registry.get(stage).cfg_section)

    def run(self, stage: str, fn: str, *args, **kw):
        """``fn(*args, <stage's section>, **kw)`` of the selected implementation of ``stage``, timed.
        ``fn`` must be one of the stage's ``StageSpec.pipeline`` functions."""
        spec = stage_registry.get(stage)
        if stage not in self.modules or fn not in spec.pipeline:
            raise ConfigError(f"stage {stage!r} has no pipeline function {fn!r}")
        return self._timed(stage, getattr(self.modules[stage], fn), *args, self.config(stage), **kw)

    def step(self, role: str):
        """The callable ``f(*inputs)`` that computes pipeline step ``role`` with the stage that serves
        it (its selected implementation and design section, timed), or None when no stage does."""
        if role not in ROLES:
            raise ConfigError(f"unknown pipeline step {role!r} (known: {', '.join(ROLES)})")
        spec = stage_registry.for_role(role)
        if spec is None:
            return None
        fn = spec.pipeline[0]
        return lambda *args, **kw: self.run(spec.name, fn, *args, **kw)

    def _timed(self, stage, fn, *args, **kw):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kw)
        finally:
            self.timing[stage] += time.perf_counter() - t0
            self.calls[stage] += 1

    def reset_timing(self) -> None:
        self.timing = {s: 0.0 for s in STAGES}
        self.calls = {s: 0 for s in STAGES}

    def warp(self, src_u8, H, out_shape, *, keep_coords: bool = True):
        """``warp(src, H, out_shape, design.warp, keep_coords=...)`` of the selected implementation
        (a WarpResult)."""
        return self.run("warp", "warp", src_u8, H, out_shape, keep_coords=keep_coords)

    def ncc(self, templates_u8, windows_u8):
        """``ncc(templates, windows, design.ncc)`` of the selected implementation (an NCCResult)."""
        return self.run("ncc", "ncc", templates_u8, windows_u8)

    def fft_config(self, template_size: int, map_size: int):
        """The design's matcher at another template side and map-window (FFT) side."""
        c = self.fft_match_cfg
        if c.template_size == template_size and c.fft.size == map_size:
            return c
        fft = dataclasses.replace(c.fft, size=int(map_size))
        return dataclasses.replace(c, template_size=int(template_size), fft=fft,
                                   vector_template_size=min(c.vector_template_size, fft.vector_size))

    def map_spectrum(self, map_u8, cfg):
        """The stored map-side data of a window (``map_spectrum(map, cfg)``)."""
        return self._timed("fft_match", self._fm.map_spectrum, map_u8, cfg)

    def fft_match(self, template_u8, cfg, map_spectrum):
        """``fft_match(template, None, cfg, map_spectrum)`` of the selected implementation."""
        return self._timed("fft_match", self._fm.fft_match, template_u8, None, cfg, map_spectrum)
