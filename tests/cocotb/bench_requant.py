"""cocotb bench of hdl_models/rtl/fp_requant.v (run by tests/test_cocotb.py, not by pytest itself).

The request (vectors.testbench.bench_request) names the vector sets of one parameter set, the
number of random words and the seed. ``golden_replay`` drives every word of every set and compares
``y`` on each step and the per-case overflow count; ``random_vs_model`` drives seeded random words
and compares ``y`` and ``ovf`` on each step against fixedpoint.requantize called live - the
function the requantize stage's vectors come from (vectors/stages/requantize.py).
"""

import numpy as np

import cocotb
from cocotb.triggers import Timer

import fixedpoint as fp
from fixedpoint import Format
from vectors.stages import get_stage
from vectors.testbench import Scoreboard, bench_runs, dut_handle, load_vectors, read_parameters

STAGE = get_stage("requantize")
U1 = Format(1, 0, False)


#: the parameter sets of this simulation by name (the request of tests/test_cocotb.py); each
#: cocotb test runs once per set, so that results.xml names the set that fails
RUNS = {r["name"]: r for r in bench_runs()}


def _sets(run):
    return [load_vectors(p, stage="requantize") for p in run["sets"]]


def _check_dut(dut, vs):
    """The simulated DUT is the one this set needs: parameters and port widths."""
    vs.check_parameters(read_parameters(dut, vs.dut_parameters()))
    vs.require("x", word=len(dut.x))
    vs.require("y", word=len(dut.y))


class Model:
    """fixedpoint.requantize on one word, with its overflow flag (the stage's own call)."""

    def __init__(self, cfg):
        self.cfg = cfg

    def __call__(self, x):
        c = self.cfg
        counter = fp.OverflowCounter()
        y = fp.requantize(np.asarray(x, dtype=np.int64).reshape(-1), c.src, c.dst, c.rounding, c.overflow,
                          counter=counter, name="y")
        return y, counter["y"]


@cocotb.parametrize(run=[cocotb.Param(n, name=n) for n in RUNS] or ["none"])
@cocotb.test()
async def golden_replay(dut, run):
    top, run = dut, RUNS[run]
    dut = dut_handle(top, run)
    for vs in _sets(run):
        _check_dut(dut, vs)
        board = vs.scoreboard()
        for case in vs:
            count = 0
            for k, bits in enumerate(case.bits("x")):
                dut.x.value = int(bits)
                await Timer(1, "ns")
                board.check("y", case.index, case["y"][k], dut.y.value.to_unsigned(), index=k)
                count += int(dut.ovf.value)
            board.check("overflow", case.index, case["overflow"], min(count, 0xFFFF))  # the u16 count saturates
        board.assert_ok(f"fp_requant on {vs.path.name}")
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
    # the live model must be the vectors' source: it reproduces the set's outputs first
    for case in vs:
        y, n = model(case["x"])
        assert np.array_equal(y, case["y"]) and min(n, 0xFFFF) == case["overflow"], f"model != {vs.path}"
    n = int(req["random"])
    rng = np.random.default_rng(int(req["seed"]))
    # the stage's generator: half in and just beyond the output range (where rounding and
    # overflow decide), exact ties, the range edges; the rest uniform over the input range
    x = STAGE.random_inputs(cfg, -(-n // cfg.length), rng)["x"].reshape(-1)[:n]
    rng.shuffle(x)
    board = Scoreboard({"y": cfg.dst, "ovf": U1})
    mask = (1 << cfg.src.word) - 1
    for i, xv in enumerate(x):
        dut.x.value = int(xv) & mask
        await Timer(1, "ns")
        y, o = model(xv)
        board.check("y", i, int(y[0]), dut.y.value.to_unsigned())
        board.check("ovf", i, o, int(dut.ovf.value))
    board.assert_ok(f"fp_requant {cfg.src}->{cfg.dst} {cfg.rounding.name}/{cfg.overflow.name} vs the model")
    top._log.info(f"{run} random: %d words (seed %d), 0 mismatches", n, int(req["seed"]))
