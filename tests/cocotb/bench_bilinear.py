"""cocotb bench of hdl_models/rtl/fp_bilinear.v (run by tests/test_cocotb.py, not by pytest itself).

``golden_replay`` drives every case of the requested vector sets (taps [N, 4] onto p00..p11) and
compares the four weights and the pixel on each step; ``random_vs_model`` drives seeded random
fractions and taps (the bilinear stage's generator: corners, the half, uniform; flat, black,
white and checkerboard taps) against the model called live, as vectors/stages/bilinear.py calls
it: the weight ROM of hdl_models.warp.weight_table (built once: it is the ROM), and
hdl_models.warp.interpolate on the 2 x 2 source holding the taps.
"""

import numpy as np

import cocotb
from cocotb.triggers import Timer

from hdl_models.warp import interpolate, weight_table
from vectors.stages import get_stage
from vectors.testbench import Scoreboard, bench_request, load_vectors, read_parameters

STAGE = get_stage("bilinear")
TAPS = ("p00", "p01", "p10", "p11")
WEIGHTS = ("w00", "w01", "w10", "w11")


def _sets():
    return [load_vectors(p, stage="bilinear") for p in bench_request()["sets"]]


def _check_dut(dut, vs):
    vs.check_parameters(read_parameters(dut, vs.dut_parameters()))
    vs.require("ax", word=len(dut.ax), shape=())
    vs.require("ay", word=len(dut.ay), shape=())
    vs.require("taps", word=len(dut.p00), shape=(len(TAPS),))
    vs.require("weights", word=len(dut.w00), shape=(len(WEIGHTS),))
    vs.require("dst", word=len(dut.dst), shape=())


class Model:
    def __init__(self, cfg):
        self.cfg = cfg
        self.F = cfg.coord_frac
        self.table = weight_table(cfg)

    def __call__(self, ax, ay, taps):
        w = self.table[(int(ay) << self.F) | int(ax)]
        src = np.asarray(taps, dtype=np.uint8).reshape(1, 2, 2)
        coords = np.array([int(ax), int(ay)], dtype=np.int64).reshape(1, 1, 1, 2)
        dst, border = interpolate(src, coords, self.cfg)
        assert int(np.sum(border)) == 0
        return w, int(dst.reshape(-1)[0])


async def _step(dut, ax, ay, taps):
    dut.ax.value = int(ax)
    dut.ay.value = int(ay)
    for sig, t in zip(TAPS, taps):
        getattr(dut, sig).value = int(t)
    await Timer(1, "ns")
    w = np.array([getattr(dut, s).value.to_unsigned() for s in WEIGHTS], dtype=np.int64)
    return w, dut.dst.value.to_unsigned()


@cocotb.test()
async def golden_replay(dut):
    for vs in _sets():
        _check_dut(dut, vs)
        board = vs.scoreboard()
        for case in vs:
            w, d = await _step(dut, case.bits("ax"), case.bits("ay"), case.bits("taps"))
            board.check("weights", case.index, case["weights"], w)
            board.check("dst", case.index, case["dst"], d)
        board.assert_ok(f"fp_bilinear on {vs.path.name}")
        dut._log.info("golden %s: %d cases, %s words, 0 mismatches", vs.path.name, vs.cases, board.words)


@cocotb.test()
async def random_vs_model(dut):
    req = bench_request()
    vs = _sets()[0]
    cfg = STAGE.config_from_dict(vs.config)
    model = Model(cfg)
    for case in vs:  # the live model reproduces the set first: it is the vectors' source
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
    dut._log.info("random: %d pixels (seed %d), 0 mismatches", n, int(req["seed"]))
