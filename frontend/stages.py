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
import time
from dataclasses import dataclass

from fixedpoint.errors import ConfigError

STAGES = ("fft_match", "warp", "ncc")
KINDS = ("float", "fixed")


@dataclass(frozen=True)
class StageSelection:
    """Which implementation each FPGA stage runs: ``"float"`` (the reference in :mod:`frontend`)
    or ``"fixed"`` (the bit-accurate model in :mod:`hdl_models`).

    Attributes
    ----------
    all : str
        The choice of every stage that does not name its own (default ``"fixed"``).
    fft_match, warp, ncc : str or None
        Per-stage override; None (default) takes ``all``.
    """

    all: str = "fixed"
    fft_match: str | None = None
    warp: str | None = None
    ncc: str | None = None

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
        return self.all if v is None else v

    def describe(self) -> dict:
        """{stage: kind} as used."""
        return {s: self.kind(s) for s in STAGES}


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
        self.warp_cfg = design.warp
        self.ncc_cfg = design.ncc
        self.fft_match_cfg = _fft_match_config(design)
        if selection.kind("warp") == "fixed":
            from hdl_models.warp import warp as warp_fn
        else:
            from frontend.warp_ref import warp as warp_fn
        if selection.kind("ncc") == "fixed":
            from hdl_models.ncc import ncc as ncc_fn
        else:
            from frontend.ncc_ref import ncc as ncc_fn
        if selection.kind("fft_match") == "fixed":
            from hdl_models import fft_match as fm
        else:
            from frontend import fft_match_ref as fm
        self._warp, self._ncc, self._fm = warp_fn, ncc_fn, fm
        self.timing = {s: 0.0 for s in STAGES}
        self.calls = {s: 0 for s in STAGES}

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
        return self._timed("warp", self._warp, src_u8, H, out_shape, self.warp_cfg, keep_coords=keep_coords)

    def ncc(self, templates_u8, windows_u8):
        """``ncc(templates, windows, design.ncc)`` of the selected implementation (an NCCResult)."""
        return self._timed("ncc", self._ncc, templates_u8, windows_u8, self.ncc_cfg)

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
