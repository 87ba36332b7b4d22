"""Stage ``rsqrt``: the reciprocal-square-root unit alone (reads section ``[ncc]``: its ``rsqrt``
unit, either algorithm, at the input width of the correlator's denominators)."""

from __future__ import annotations

from . import StageSpec

STAGE = StageSpec(
    name="rsqrt",
    description="the reciprocal-square-root unit alone (ncc.rsqrt, NEWTON or DIGIT_RECURRENCE)",
    model="hdl_models.units.rsqrt", reads="ncc", vectors="vectors.stages.rsqrt")
