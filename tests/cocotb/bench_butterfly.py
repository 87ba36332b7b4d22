"""cocotb bench of hdl_models/rtl/fp_butterfly.v (run by tests/test_cocotb.py, not by pytest itself).

``golden_replay`` drives every case of the requested vector sets and compares all six output
ports on each step; ``random_vs_model`` drives seeded random butterflies (the fft_butterfly
stage's generator: full-range, small and extreme operands, twiddles from the whole ROM, every
shift of the scaling mode) and compares each step against the model called live: the stage loop
of the bit-accurate FFT, hdl_models.fft_kernels.stage_checked on a two-point block with the
multiplier operands from hdl_models.fft.twiddle_tables - the call vectors/stages/fft_butterfly.py makes.
"""

import numpy as np

import cocotb
from cocotb.triggers import Timer

from hdl_models import fft_kernels as K
from hdl_models.fft import twiddle_rom, twiddle_tables
from vectors.stages import get_stage
from vectors.stages.fft_butterfly import widths
from vectors.testbench import Scoreboard, bench_runs, dut_handle, load_vectors, read_parameters

STAGE = get_stage("fft_butterfly")
INS = ("a_re", "a_im", "b_re", "b_im", "w_re", "w_im", "inverse", "shift")
#: vector port -> DUT output signal
OUTS = {"x_re": "x_re", "x_im": "x_im", "y_re": "y_re", "y_im": "y_im", "overflow": "ovf_count", "mag_or": "mag_or"}


#: the parameter sets of this simulation by name (the request of tests/test_cocotb.py); each
#: cocotb test runs once per set, so that results.xml names the set that fails
RUNS = {r["name"]: r for r in bench_runs()}


def _sets(run):
    return [load_vectors(p, stage="fft_butterfly") for p in run["sets"]]


def _check_dut(dut, vs):
    vs.check_parameters(read_parameters(dut, vs.dut_parameters()))
    for name in INS:
        vs.require(name, word=len(getattr(dut, name)), shape=())
    for name, sig in OUTS.items():
        vs.require(name, word=len(getattr(dut, sig)), shape=())


class Model:
    """One butterfly of the model, exactly as the fft_butterfly stage runs it."""

    def __init__(self, cfg):
        self.F = cfg.twiddle_width - 1
        self.m = cfg.stages
        self.w_out = widths(cfg)[1]
        self.rnd, self.ovf = int(cfg.rounding), int(cfg.overflow)
        c, s = twiddle_rom(cfg)
        self.index = {(int(x), int(y)): i for i, (x, y) in enumerate(zip(c, s))}
        self.tables = {inv: twiddle_tables(cfg.size, cfg.twiddle_width, cfg.twiddle_rounding, bool(inv))
                       for inv in (0, 1)}
        self.xr, self.xi = np.empty(2, np.int64), np.empty(2, np.int64)
        self.tr, self.ti = np.empty(1, np.int64), np.empty(1, np.int64)

    def __call__(self, v):
        kk = self.index[(int(v["w_re"]), int(v["w_im"]))]
        twr, twi, _ = self.tables[int(v["inverse"])]
        self.tr[0], self.ti[0] = twr[self.m - 1][kk], twi[self.m - 1][kk]
        self.xr[0], self.xr[1] = v["a_re"], v["b_re"]
        self.xi[0], self.xi[1] = v["a_im"], v["b_im"]
        cnt, orm = K.stage_checked(self.xr, self.xi, 1, 1, self.tr, self.ti, self.F, self.F + int(v["shift"]),
                                    self.w_out, self.rnd, self.ovf)
        return {"x_re": int(self.xr[0]), "y_re": int(self.xr[1]), "x_im": int(self.xi[0]), "y_im": int(self.xi[1]),
                "overflow": int(cnt), "mag_or": int(orm)}


def _drive(dut, bits):
    for name in INS:
        getattr(dut, name).value = int(bits[name])


@cocotb.parametrize(run=[cocotb.Param(n, name=n) for n in RUNS] or ["none"])
@cocotb.test()
async def golden_replay(dut, run):
    top, run = dut, RUNS[run]
    dut = dut_handle(top, run)
    for vs in _sets(run):
        _check_dut(dut, vs)
        board = vs.scoreboard()
        for case in vs:
            _drive(dut, {n: case.bits(n) for n in INS})
            await Timer(1, "ns")
            for name, sig in OUTS.items():
                board.check(name, case.index, case[name], getattr(dut, sig).value.to_unsigned())
        board.assert_ok(f"fp_butterfly on {vs.path.name}")
        top._log.info("golden %s: %d cases, %s words, 0 mismatches", vs.path.name, vs.cases, board.words)


@cocotb.parametrize(run=[cocotb.Param(n, name=n) for n in RUNS] or ["none"])
@cocotb.test()
async def random_vs_model(dut, run):
    top, req = dut, RUNS[run]
    dut = dut_handle(top, req)
    vs = _sets(req)[0]
    _check_dut(dut, vs)
    cfg = STAGE.config_from_dict(vs.config)
    model = Model(cfg)
    for case in vs:  # the live model reproduces the set first: it is the vectors' source
        got = model(case.inputs())
        assert all(got[n] == int(case[n]) for n in OUTS), f"model != {vs.path} case {case.index}"
    n = int(req["random"])
    rng = np.random.default_rng(int(req["seed"]))
    inputs = STAGE.validate_inputs(cfg, STAGE.random_inputs(cfg, n, rng))
    masks = {name: vs.port(name).mask for name in INS}
    board = Scoreboard({name: vs.port(name).fmt for name in OUTS})
    overflowing = 0
    for i in range(n):
        v = {name: inputs[name][i] for name in INS}
        _drive(dut, {name: int(v[name]) & masks[name] for name in INS})
        await Timer(1, "ns")
        expect = model(v)
        overflowing += expect["overflow"] > 0
        for name, sig in OUTS.items():
            board.check(name, i, expect[name], getattr(dut, sig).value.to_unsigned())
    board.assert_ok(f"fp_butterfly {cfg.rounding.name}/{cfg.overflow.name} vs the model")
    top._log.info(f"{run} random: %d butterflies (seed %d), %d overflowing, 0 mismatches", n, int(req["seed"]), overflowing)
