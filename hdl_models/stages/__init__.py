"""The stage registry: every FPGA stage of the workbench, declared once.

:data:`REGISTRY` is the one line a new stage adds. Each name in it is a module or package
``hdl_models.stages.<name>`` that defines ``STAGE``, a :class:`StageSpec`: the design section
the stage owns (its configuration class), its bit-accurate model, its float reference, its
vector adapter (with the golden sets), the functions the image pipeline switches between float
and fixed, its data-path preset hook, its statistics and its timing/resource rows. Every consumer
reads the registry instead of a list of its own:

==========================================  ================================================
consumer                                    reads
==========================================  ================================================
``hdl_models.config.FrontendConfig``        ``section`` / ``config``: one field per section
``hdl_models.presets.with_datapath``        ``datapath`` (and ``describe``)
``hdl_models.timing`` (``visinav rate``)    ``timing``: rows, resources, the lane it delays
``vectors.stages`` (``visinav vectors``)    ``vectors``: the adapter module and its ``GOLDEN``
``frontend.stages`` (the pipeline switch)   ``pipeline``, ``model``, ``reference``
``studies.study`` (stage statistics)        ``stats``
``benchmarks/bench_stages.py``              ``bench``: the model beside its float peer
==========================================  ================================================

Modules of higher layers (the float reference, the vector adapter, the statistics) are named by
dotted path and imported by the consumer in its own layer, so that importing the registry (from
``hdl_models``) never imports ``frontend`` or ``vectors``. A stage that lives in one folder
(``hdl_models/stages/<name>/``) keeps each role in its own file, and each file keeps its role's
layer rules (``docs/architecture.md``, *How to add a stage*; ``tests/test_structure.py``).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

from fixedpoint.errors import ConfigError

__all__ = ["REGISTRY", "StageSpec", "StageTiming", "specs", "get", "for_role", "sections", "pipeline_stages", "resolve",
           "folder_roles"]

#: Every stage, in the order of the design's sections (the one line a new stage adds).
REGISTRY = ("requantize", "warp", "ncc", "fft2", "fft_match", "fft_butterfly", "bilinear", "harris", "prefilter",
            "rsqrt")


@dataclass(frozen=True)
class StageTiming:
    """What one engine adds to a frame (:func:`hdl_models.timing.frontend_timing`).

    Attributes
    ----------
    rows : list of :class:`hdl_models.timing.BlockRow` (the ``visinav rate`` table).
    resources : :class:`hdl_models.resources.Resources` of the engine.
    seconds : float
        The engine's busy time per frame (s).
    before : str
        What waits for it: ``"of"`` (the OF template chain starts after it), ``"ml"`` (the ML
        template chain), ``"fft"`` (the FFT engine) or ``"none"`` (it runs beside everything and
        only bounds the frame).
    """

    rows: list
    resources: object
    seconds: float
    before: str = "none"

    def __post_init__(self):
        if self.before not in ("of", "ml", "fft", "none"):
            raise ConfigError(f"StageTiming.before must be of, ml, fft or none, got {self.before!r}")


@dataclass(frozen=True)
class StageSpec:
    """Everything about one stage, in one place.

    Attributes
    ----------
    name : str
        The stage's name (``visinav vectors --stage``, ``[stages]`` keys, result keys).
    description : str
        One line for listings.
    model : str
        Dotted path of the bit-accurate model module (``hdl_models`` layer).
    section : str or None
        The :class:`~hdl_models.config.FrontendConfig` field this stage owns (its TOML table);
        None when the stage reads another stage's section (``fft_butterfly`` reads ``fft``).
    config : type or None
        The section's configuration class (a frozen dataclass); required with ``section``.
    reads : str or None
        The section the stage's functions take (default: ``section``).
    reference : str or None
        Dotted path of the float reference (``frontend`` layer; imports only the contracts).
    vectors : str or None
        Dotted path of the vector adapter (``vectors`` layer): defines ``STAGE`` and ``GOLDEN``.
    pipeline : tuple of str
        Functions that the model and the reference both define with one signature (by default
        ``fn(*inputs, cfg, **options)``, ``cfg`` the section); non-empty = the image pipeline can
        switch this stage between float and fixed (``frontend.stages.Stages.run``).
    role : str or None
        The step of the image pipeline this stage computes, when the pipeline has an extension
        point for it (``frontend.stages.ROLES``, e.g. ``"corner_response"``: the response the
        corner selection ranks); its first ``pipeline`` function serves it.
    follows_all : bool
        Whether the pipeline's ``all`` kind applies to it (default True). A stage added to a
        pipeline that ran float before sets False: it stays float until selected by name, so
        adding it changes no existing front end.
    datapath : callable or None
        ``(section_cfg, bits, fft_scaling) -> section_cfg``: the section under the data-path
        preset of width ``bits`` (:func:`hdl_models.presets.with_datapath`).
    describe : callable or None
        ``section_cfg -> {"section.field": text}``: the words ``datapath`` sets (for reports).
    stats : str or None
        ``"module:function"`` (``frontend`` layer): ``fn(design, seed, cases) -> dict`` of plain
        numbers, float against fixed (the study's stage statistics).
    timing : str or None
        ``"module:function"`` (``hdl_models`` layer): ``fn(design) -> StageTiming`` or None when
        the design does not use the engine. The FFT, warp and NCC engines are scheduled together
        by the frame model itself (:mod:`hdl_models.timing`) and leave this None.
    check : str or None
        ``"module:function"``: ``fn(section_cfg, pipeline_config) -> str | None``, what of the
        image pipeline's configuration the engine cannot serve (one line naming the keys) or None.
        The pipeline asks it of every stage it runs fixed, before any image
        (``frontend.pipeline.ImageFrontend``).
    bench : str or None
        ``"module:function"``: ``fn(quick) -> list`` of benchmark cases, each a dict with
        ``name``, ``ours`` (a callable: the model on realistic input), ``peer`` (the float tool a
        user would use instead, by name), ``peer_fn`` (its callable on the same input), ``target``
        and ``note``; ``benchmarks/bench_stages.py`` times them side by side. The older stages'
        benchmarks are in ``benchmarks/bench_*.py``.
    """

    name: str
    description: str
    model: str
    section: str | None = None
    config: type | None = None
    reads: str | None = None
    reference: str | None = None
    vectors: str | None = None
    pipeline: tuple = ()
    role: str | None = None
    follows_all: bool = True
    datapath: Callable | None = None
    describe: Callable | None = None
    stats: str | None = None
    timing: str | None = None
    check: str | None = None
    bench: str | None = None

    def __post_init__(self):
        if (self.section is None) != (self.config is None):
            raise ConfigError(f"stage {self.name}: section and config go together")
        if self.pipeline and not self.reference:
            raise ConfigError(f"stage {self.name}: a pipeline stage needs a float reference")
        if self.role and not self.pipeline:
            raise ConfigError(f"stage {self.name}: a role needs a pipeline function to serve it")

    @property
    def cfg_section(self) -> str | None:
        """The section the stage's functions take."""
        return self.reads or self.section


def folder_roles(package: str) -> dict:
    """The :class:`StageSpec` paths of a stage that lives in one folder, ``package``: each role
    in the file the folder layout names (``docs/architecture.md``, *How to add a stage*)."""
    return {"model": f"{package}.model", "reference": f"{package}.reference", "vectors": f"{package}.vectors",
            "stats": f"{package}.stats:stats", "timing": f"{package}.timing:timing", "bench": f"{package}.bench:cases"}


def resolve(path: str):
    """The object at ``"package.module:attr"`` (or the module at ``"package.module"``)."""
    mod, _, attr = path.partition(":")
    m = importlib.import_module(mod)
    return getattr(m, attr) if attr else m


_SPECS: tuple | None = None


def specs() -> tuple:
    """Every :class:`StageSpec`, in :data:`REGISTRY` order (each declaration imported once)."""
    global _SPECS
    if _SPECS is None:
        out = []
        for name in REGISTRY:
            spec = importlib.import_module(f"{__name__}.{name}").STAGE
            if spec.name != name:
                raise ConfigError(f"hdl_models.stages.{name} declares stage {spec.name!r}")
            out.append(spec)
        owners = {}
        for s in out:
            if s.section is not None:
                if s.section in owners:
                    raise ConfigError(f"section {s.section!r} declared by stages {owners[s.section]} and {s.name}")
                owners[s.section] = s.name
        roles = {}
        for s in out:
            if s.role:
                if s.role in roles:
                    raise ConfigError(f"role {s.role!r} served by stages {roles[s.role]} and {s.name}")
                roles[s.role] = s.name
        for s in out:
            if s.cfg_section is not None and s.cfg_section not in owners:
                raise ConfigError(f"stage {s.name} reads section {s.cfg_section!r}, which no stage declares")
        _SPECS = tuple(out)
    return _SPECS


def get(name: str) -> StageSpec:
    """The stage ``name``; an unknown name raises :class:`ConfigError` listing the known ones."""
    for s in specs():
        if s.name == name:
            return s
    raise ConfigError(f"unknown stage {name!r} (known: {', '.join(REGISTRY)})")


def sections() -> list:
    """``(section, config class)`` of every stage that owns a section, in registry order."""
    return [(s.section, s.config) for s in specs() if s.section is not None]


def for_role(role: str) -> StageSpec | None:
    """The stage that serves pipeline step ``role``, or None."""
    for s in specs():
        if s.role == role:
            return s
    return None


def pipeline_stages() -> tuple:
    """Names of the stages the image pipeline switches between float and fixed."""
    return tuple(s.name for s in specs() if s.pipeline)
