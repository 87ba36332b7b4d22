"""Stage ``prefilter``: the coarse step's template pre-filter (log, difference of Gaussians,
normalization), one folder.

======================  ===========================================================
file                    holds (layer)
======================  ===========================================================
``contract.py``         configuration ``[prefilter]``, the filter's shape, result type, checks
``model.py``            the bit-accurate engine (``hdl_models``)
``reference.py``        the pipeline's float pre-filter (float reference)
``vectors.py``          the vector adapter and golden sets (``vectors``); sets in ``golden/``
``timing.py``           cycles and resources (``hdl_models``)
``stats.py``            float against fixed (``frontend``)
======================  ===========================================================

It serves the pipeline's ``template_prefilter`` step (:meth:`frontend.stages.Stages.step`): on the
FPGA it sits between the pre-alignment warp and ``fft_match``. The map side is pre-filtered with
the map, on the ground (:func:`frontend.ml_matcher.coarse_prefilter`). The filter's shape comes
from the pipeline (``[coarse] prefilter_*``, loaded into the engine's coefficient registers); the
design section holds the word lengths. It does not follow the front end's ``all`` kind: a front
end runs the float pre-filter, as before, until ``[stages] prefilter = "fixed"``.
"""

from __future__ import annotations

import dataclasses

from .. import StageSpec, folder_roles
from .contract import PrefilterConfig


def _datapath(cfg: PrefilterConfig, bits: int, fft_scaling) -> PrefilterConfig:
    """The ``bits``-wide data path, the default design at 16: the log ROM ``min(8, B - 3)``
    fractional bits (ln 256 < 8 then fits ``B`` bits), taps ``min(14, B - 2)``, guard bits
    ``min(4, B - 12)`` (none below 12), gain ``min(16, B)`` fractional bits; the rsqrt unit as the
    correlator's (``B + 4`` bits)."""
    return dataclasses.replace(cfg, log_frac=max(2, min(8, bits - 3)), coef_frac=max(6, min(14, bits - 2)),
                               guard_bits=max(0, min(4, bits - 12)), gain_frac=max(8, min(16, bits)),
                               rsqrt=dataclasses.replace(cfg.rsqrt, frac=bits + 4, lut_bits=min(cfg.rsqrt.lut_bits, bits)))


def _describe(cfg: PrefilterConfig) -> dict:
    return {"prefilter.log_frac": cfg.log_frac, "prefilter.coef_frac": cfg.coef_frac}


STAGE = StageSpec(
    name="prefilter", description="coarse template pre-filter: ln ROM, difference of Gaussians, normalization to u8",
    section="prefilter", config=PrefilterConfig, pipeline=("prefilter",), role="template_prefilter", follows_all=False,
    datapath=_datapath, describe=_describe, check=f"{__name__}.contract:check_pipeline", **folder_roles(__name__))
