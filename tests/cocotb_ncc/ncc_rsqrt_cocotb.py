"""cocotb bench of hdl_models/rtl/ncc_rsqrt.v alone with hdl_models.units.rsqrt.rsqrt as the live scoreboard.

The request (vectors.testbench.bench_request, from tests/test_cocotb_ncc.py) gives one run: the
input width XW, the rsqrt section (lut_bits, newton_steps, frac, rounding) the unit is built with,
the number of random inputs and the seed. Every input - the edges first (0, 1, 2, 3, every power
of two and its neighbours, the largest XW-bit word), then seeded random values, log-uniform over
the bit lengths and uniform over the range - is started in the unit and its y, k and latency
(start to done: 2 + 4 * newton_steps clocks, ncc_rsqrt.v's header) are compared with the model
called live on the same input (hdl_models.units.rsqrt.rsqrt, x_frac = 0: what ncc_engine asks of it).
"""

from __future__ import annotations

import time

import numpy as np

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import FallingEdge, ReadOnly, RisingEdge

from fixedpoint import Format, Rounding
from hdl_models.units.rsqrt import RsqrtConfig, rsqrt
from vectors.testbench import Scoreboard, bench_runs, read_parameters

RUNS = {r["name"]: r for r in bench_runs()}


def rsqrt_inputs(xw: int, count: int, seed: int) -> np.ndarray:
    """Edges then ``count`` seeded random inputs of an XW-bit unsigned port (int64)."""
    top = (1 << xw) - 1
    edges = sorted({0, 1, 2, 3, top, top - 1} | {v for p in range(xw) for v in ((1 << p) - 1, 1 << p, (1 << p) + 1)
                                                  if 0 <= v <= top})
    rng = np.random.default_rng(seed)
    half = count // 2
    logu = np.exp2(rng.uniform(0, xw, half)).astype(np.int64)
    uni = rng.integers(0, top, count - half, endpoint=True, dtype=np.int64)
    rand = np.clip(np.concatenate([logu, uni]), 0, top)
    rng.shuffle(rand)
    return np.concatenate([np.array(edges, np.int64), rand])


@cocotb.parametrize(run=[cocotb.Param(n, name=n) for n in RUNS] or ["none"])
@cocotb.test()
async def random_vs_model(dut, run):
    req = RUNS[run]
    rs = req["rsqrt"]
    xw = int(req["xw"])
    cfg = RsqrtConfig(int(rs["lut_bits"]), int(rs["newton_steps"]), int(rs["frac"]), Rounding[rs["rounding"]])
    want = {"XW": xw, "L": cfg.lut_bits, "STEPS": cfg.newton_steps, "F": cfg.frac, "ROUND": int(cfg.rounding)}
    built = read_parameters(dut, want)
    assert built == want, f"ncc_rsqrt built with {built}, the run needs {want}"
    assert len(dut.x) == xw and len(dut.y) == cfg.frac + 2 and len(dut.k) == 8
    x = rsqrt_inputs(xw, int(req["random"]), int(req["seed"]))
    rsqrt(x[:1], 0, cfg)  # compile the model first
    latency = 2 + 4 * cfg.newton_steps
    board = Scoreboard({"y": Format(cfg.frac + 2, cfg.frac, False), "k": Format(8, 0, False),
                        "latency": Format(8, 0, False)})
    t0 = time.process_time()
    cocotb.start_soon(Clock(dut.clk, 10, unit="ns").start())
    dut.rst.value = 1
    dut.start.value = 0
    dut.x.value = 0
    for _ in range(3):
        await RisingEdge(dut.clk)
    await FallingEdge(dut.clk)
    dut.rst.value = 0
    for i, xv in enumerate(x):
        await FallingEdge(dut.clk)
        dut.x.value = int(xv)
        dut.start.value = 1
        n = 0
        while True:
            await RisingEdge(dut.clk)
            await ReadOnly()
            n += 1
            if dut.done.value or n > 4 * latency:
                break
            if n == 1:
                await FallingEdge(dut.clk)
                dut.start.value = 0
        y, k = rsqrt(np.array([xv], np.int64), 0, cfg)  # the scoreboard: the model, live
        board.check("y", i, int(y[0]), dut.y.value.to_unsigned())
        board.check("k", i, int(k[0]), dut.k.value.to_unsigned())
        board.check("latency", i, latency, min(n - 1, 255))  # clocks after the edge that took start
    board.assert_ok(f"ncc_rsqrt XW={xw} {rs} vs hdl_models.units.rsqrt")
    dut._log.info("NCC_RSQRT %s: inputs=%d (edges %d) words=%d mismatches=0 cpu_s=%.1f", run, len(x),
                  len(x) - int(req["random"]), sum(board.words.values()), time.process_time() - t0)
