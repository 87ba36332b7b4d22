"""Stage ``harris``: the Harris corner-response engine, one folder.

======================  ===========================================================
file                    holds (layer)
======================  ===========================================================
``contract.py``         configuration ``[harris]``, result type, input checks, word lengths
``model.py``            the bit-accurate data path (``hdl_models``)
``reference.py``        OpenCV's ``cornerHarris`` in the contract's units (float reference)
``vectors.py``          the vector adapter and golden sets (``vectors``); sets in ``golden/``
``timing.py``           cycles and resources of the streaming engine (``hdl_models``)
``stats.py``            float against fixed: response error, corner agreement (``frontend``)
======================  ===========================================================

It serves the pipeline's ``corner_response`` step (:meth:`frontend.stages.Stages.step`): the
corner selection of the ML and OF templates ranks its response. It does not follow the front
end's ``all`` kind (``follows_all = False``): a front end runs OpenCV's response, as it always
did, until ``[stages] harris = "fixed"`` selects the model.
"""

from __future__ import annotations

import dataclasses

from .. import StageSpec, folder_roles
from .contract import GRAD_EXACT_BITS, HarrisConfig


def _datapath(cfg: HarrisConfig, bits: int, fft_scaling) -> HarrisConfig:
    """The ``bits``-wide data path: derivatives ``min(11, B)`` bits (exact from 11), structure sums
    ``min(26, 2B - 2)`` bits (exact at 26 for block 5), response ``2B`` bits with the shift that
    keeps the largest ``A C`` in range (``2 sum_bits - 1 - response_bits``)."""
    g = min(GRAD_EXACT_BITS, bits)
    s = min(26, 2 * bits - 2)
    r = 2 * bits
    return dataclasses.replace(cfg, grad_bits=g, sum_bits=s, response_bits=r, response_shift=max(0, 2 * s - 1 - r))


def _describe(cfg: HarrisConfig) -> dict:
    return {"harris.grad_bits": cfg.grad_bits, "harris.sum_bits": cfg.sum_bits,
            "harris.response_bits": cfg.response_bits}


STAGE = StageSpec(
    name="harris", description="Harris corner response: Sobel derivatives, structure-tensor box sums, det - k trace²",
    section="harris", config=HarrisConfig, pipeline=("harris_response",), role="corner_response", follows_all=False,
    datapath=_datapath, describe=_describe, **folder_roles(__name__))
