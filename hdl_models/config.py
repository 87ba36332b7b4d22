"""One configuration object describes one hardware design.

:class:`FrontendConfig` holds one section per FPGA block; the stage models, the timing/resource
models, the vector emitter and the studies all read the same object. Every field has a documented
default; :func:`load_design` reads a TOML file whose tables are the sections, e.g.::

    [requantizer]
    src = "s24.12"
    dst = "s16.8"
    rounding = "HALF_EVEN"
    overflow = "SATURATE"

Unknown keys and invalid values are refused with the dotted name of the field.
"""

from __future__ import annotations

from dataclasses import field, make_dataclass
from pathlib import Path

from fixedpoint.settings import from_dict, load_toml, to_dict

from . import stages
from .platform import PlatformConfig
from .stages.requantize import RequantizerConfig  # noqa: F401  (re-exported: its home is the stage's declaration)

#: A whole front-end hardware design: one section per stage that owns one (in the order of
#: :data:`hdl_models.stages.REGISTRY`), then the platform. Built from the registry, so a new
#: stage's section appears here (and in TOML, manifests and reports) without an edit.
FrontendConfig = make_dataclass(
    "FrontendConfig",
    [(name, cls, field(default_factory=cls)) for name, cls in stages.sections()]
    + [("platform", PlatformConfig, field(default_factory=PlatformConfig))],
    frozen=True)
FrontendConfig.__module__ = __name__  # pickled by name (study workers)
FrontendConfig.__doc__ = ("A whole front-end hardware design: one section per stage of the registry "
                          "(" + ", ".join(n for n, _ in stages.sections()) + ") and ``platform``.")


def load_design(path: str | Path | None = None) -> FrontendConfig:
    """The design in TOML file ``path``, or the default design when ``path`` is None."""
    if path is None:
        return FrontendConfig()
    return from_dict(FrontendConfig, load_toml(path))


def design_to_dict(cfg: FrontendConfig) -> dict:
    """Plain dict of a design (formats as text, modes by name), as written to manifests."""
    return to_dict(cfg)
