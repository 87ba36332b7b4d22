"""The NCC blocks as vectors.testbench DUTs (imported by tests/test_cocotb_ncc.py and its benches).

``ncc`` (ncc_engine.v) is registered with vectors.testbench.register_dut, its Verilog parameters
from a manifest being vectors.rtl_replay.ncc_bench_params' (the $readmemh bench's mapping) without
the bench's own CASES and STALL; LUT_FILE (a string, the seed ROM written from the model) is
added by the runner. ``NCC_RSQRT`` is ncc_rsqrt.v, built from an rsqrt configuration.
"""

from __future__ import annotations

from pathlib import Path

from fixedpoint import Rounding
from vectors.rtl_replay import ncc_bench_params
from vectors.testbench import DutSpec, register_dut

#: the parameters a manifest determines (LUT_FILE aside: not an integer, and a path of the run)
ENGINE_PARAMS = ("T", "W", "RS_L", "RS_STEPS", "RS_F", "RS_ROUND", "NORM_ROUND", "SCORE_W", "SCORE_FRAC",
                 "SCORE_ROUND", "SCORE_OVF")


def engine_parameters_from_set(vs) -> dict:
    p = ncc_bench_params(vs.manifest, Path("unused.hex"))
    return {k: int(p[k]) for k in ENGINE_PARAMS}


NCC_ENGINE = DutSpec("ncc_engine", ("fp_requant.v", "ncc_rsqrt.v", "ncc_engine.v"), engine_parameters_from_set)
NCC_RSQRT = DutSpec("ncc_rsqrt", ("fp_requant.v", "ncc_rsqrt.v"), lambda vs: {})

register_dut("ncc", NCC_ENGINE)


def rsqrt_parameters(xw: int, rs: dict) -> dict:
    """ncc_rsqrt's integer parameters for an input width and an ncc.rsqrt section."""
    return {"XW": int(xw), "L": int(rs["lut_bits"]), "STEPS": int(rs["newton_steps"]), "F": int(rs["frac"]),
            "ROUND": int(Rounding[rs["rounding"]])}
