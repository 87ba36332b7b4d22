"""cocotb bench of hdl_models/rtl/fp_bilinear.v (run by tests/test_cocotb.py, not by pytest itself).

``golden_replay`` drives every case of the requested vector sets (taps [N, 4] onto p00..p11) and
compares the four weights and the pixel on each step; ``random_vs_model`` drives seeded random
fractions and taps (the bilinear stage's generator: corners, the half, uniform; flat, black,
white and checkerboard taps) and compares each step against the model called live:

* the weights: the row ay * 2**F + ax of hdl_models.warp.weight_table, the model's weight ROM
  (built once per parameter set: it is a ROM), as vectors/stages/bilinear.py takes them;
* the pixel: step 6 of hdl_models/warp.py's "Bilinear interpolation of one pixel",
  fixedpoint.requantize of the exact accumulator p00 w00 + ... + p11 w11 from u.C to u8.0 by
  out_rounding, SATURATE - the primitive the model's interpolation kernel applies. Not
  hdl_models.warp.interpolate itself: its kernels are specialised per configuration, and
  loading them costs seconds per parameter set in every simulation. Before the random run the
  scoreboard must reproduce every case of the run's vector set, whose pixels come from
  interpolate (vectors/stages/bilinear.py): the two are the same function on those cases.
"""

import numpy as np

import cocotb
from cocotb.triggers import Timer

import fixedpoint as fp
from fixedpoint import Format
from hdl_models.warp import weight_table
from vectors.stages import get_stage
from vectors.testbench import Scoreboard, bench_runs, dut_handle, load_vectors, read_parameters

STAGE = get_stage("bilinear")
TAPS = ("p00", "p01", "p10", "p11")
WEIGHTS = ("w00", "w01", "w10", "w11")


#: the parameter sets of this simulation by name (the request of tests/test_cocotb.py); each
#: cocotb test runs once per set, so that results.xml names the set that fails
RUNS = {r["name"]: r for r in bench_runs()}


def _sets(run):
    return [load_vectors(p, stage="bilinear") for p in run["sets"]]


def _check_dut(dut, vs):
    vs.check_parameters(read_parameters(dut, vs.dut_parameters()))
    vs.require("ax", word=len(dut.ax), shape=())
    vs.require("ay", word=len(dut.ay), shape=())
    vs.require("taps", word=len(dut.p00), shape=(len(TAPS),))
    vs.require("weights", word=len(dut.w00), shape=(len(WEIGHTS),))
    vs.require("dst", word=len(dut.dst), shape=())


class Model:
    """Weights from the model's ROM, the pixel by the model's final requantization."""

    def __init__(self, cfg):
        self.cfg = cfg
        self.F, C = cfg.coord_frac, cfg.coef_bits
        self.table = weight_table(cfg)
        self.acc = Format.wide(C + 10, C, False)  # 4 x 255 x 2**C < 2**(C+10): exact
        self.dst = Format(8, 0, False)

    def __call__(self, ax, ay, taps):
        w = self.table[(int(ay) << self.F) | int(ax)]
        acc = int(np.dot(np.asarray(taps, dtype=np.int64), w))
        dst = fp.requantize(np.array([acc], dtype=np.int64), self.acc, self.dst, self.cfg.out_rounding, "SATURATE")
        return w, int(dst[0])


async def _step(dut, ax, ay, taps):
    dut.ax.value = int(ax)
    dut.ay.value = int(ay)
    for sig, t in zip(TAPS, taps):
        getattr(dut, sig).value = int(t)
    await Timer(1, "ns")
    w = np.array([getattr(dut, s).value.to_unsigned() for s in WEIGHTS], dtype=np.int64)
    return w, dut.dst.value.to_unsigned()


@cocotb.parametrize(run=[cocotb.Param(n, name=n) for n in RUNS] or ["none"])
@cocotb.test()
async def golden_replay(dut, run):
    top, run = dut, RUNS[run]
    dut = dut_handle(top, run)
    for vs in _sets(run):
        _check_dut(dut, vs)
        board = vs.scoreboard()
        for case in vs:
            w, d = await _step(dut, case.bits("ax"), case.bits("ay"), case.bits("taps"))
            board.check("weights", case.index, case["weights"], w)
            board.check("dst", case.index, case["dst"], d)
        board.assert_ok(f"fp_bilinear on {vs.path.name}")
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
    for case in vs:  # the scoreboard reproduces the set first, whose pixels come from interpolate
        w, d = model(case["ax"], case["ay"], case["taps"])
        assert np.array_equal(w, case["weights"]) and d == int(case["dst"]), f"model != {vs.path} case {case.index}"
    n = int(req["random"])
    rng = np.random.default_rng(int(req["seed"]))
    inputs = STAGE.validate_inputs(cfg, STAGE.random_inputs(cfg, n, rng))
    board = Scoreboard({"weights": vs.port("weights").fmt, "dst": vs.port("dst").fmt})
    for i in range(n):
        ax, ay, taps = inputs["ax"][i], inputs["ay"][i], inputs["taps"][i]
        w, d = await _step(dut, ax, ay, taps)
        ew, ed = model(ax, ay, taps)
        board.check("weights", i, ew, w)
        board.check("dst", i, ed, d)
    board.assert_ok(f"fp_bilinear WROUND {cfg.weight_rounding.name} OROUND {cfg.out_rounding.name} vs the model")
    top._log.info(f"{run} random: %d pixels (seed %d), 0 mismatches", n, int(req["seed"]))
