"""The stages that vector sets can be emitted for and checked against.

Each stage's adapter is a module defining a :class:`vectors.stages.base.Stage` subclass instance
named ``STAGE`` (and its golden sets, ``GOLDEN``); the stage registry (:mod:`hdl_models.stages`,
``StageSpec.vectors``) names it, here or in the stage's own folder. :data:`STAGE_MODULES` maps
stage names to modules; they are imported on first use so that one stage's import cost (numba
compilation) is not paid by another's command.
"""

from __future__ import annotations

import importlib

from hdl_models import stages

from ..format import VectorError

#: {stage name: adapter module}, from the stage registry (:mod:`hdl_models.stages`)
STAGE_MODULES = {spec.name: spec.vectors for spec in stages.specs() if spec.vectors}


def available() -> list[str]:
    """Names of the stages whose modules exist in this installation."""
    import importlib.util

    return [n for n, m in STAGE_MODULES.items() if importlib.util.find_spec(m) is not None]


def get_stage(name: str):
    """The stage object named ``name``; an unknown name raises :class:`VectorError`."""
    if name not in available():
        raise VectorError(f"unknown stage {name!r} (known: {', '.join(available())})")
    return importlib.import_module(STAGE_MODULES[name]).STAGE
