"""cocotb bench of hdl_models/rtl/ncc_engine.v with hdl_models.ncc as the live scoreboard.

Seeded random cases are streamed into the engine through its in_valid/in_ready port (with random
gaps) and every position beat is taken with random pos_ready back-pressure; for each case the
bit-accurate model is run on the same template and window and every output word is compared:
per position score, sum_w, sum_ww, sum_tw, num, den_w and the beat order; per case sum_t,
sum_tt, den_t, flat, peak, peak_score and the 3x3 neighbourhood with its edge flags.

Configured by the runner (tests/test_cocotb_ncc.py) through the environment:
NCC_COCOTB_CONFIG (the ncc section as JSON, the same one the Verilog parameters come from),
NCC_COCOTB_CASES, NCC_COCOTB_SEED.

``golden_replay`` replays the vector sets that vectors.testbench.run_cocotb's request names
(``{"sets": [...]}``, one engine parameter set) with in_valid gaps and compares every word with
the sets' own (vectors.testbench scoreboard, the first difference named).
"""

from __future__ import annotations

import json
import os
import time

import numpy as np

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import FallingEdge, First, ReadOnly, RisingEdge

from fixedpoint.settings import from_dict
from hdl_models.ncc import NCCConfig, ncc


def case_inputs(rng: np.random.Generator, k: int, T: int, W: int, textures: np.ndarray):
    """Template [T, T] and window [W, W] (uint8) of case k: eight kinds in turn, so that every
    datapath corner comes up many times (exact matches, flat windows and templates, extremes)."""
    kind = k % 8
    if kind == 7:  # a crop of a real scikit-image texture, the template cut out with noise
        w = textures[k // 8].copy()
    elif kind == 3:  # low contrast: 4 grey levels
        v = int(rng.integers(0, 252))
        w = rng.integers(v, v + 4, (W, W)).astype(np.uint8)
    elif kind == 6:  # extremes only
        w = (rng.integers(0, 2, (W, W)) * 255).astype(np.uint8)
    else:
        w = rng.integers(0, 256, (W, W)).astype(np.uint8)
    r, c = (int(a) for a in rng.integers(0, W - T + 1, 2))
    if kind == 0:
        t = rng.integers(0, 256, (T, T)).astype(np.uint8)
    elif kind in (1, 3, 6):  # exact cut-out: a peak of 1.0
        t = w[r:r + T, c:c + T].copy()
    else:  # cut-out with gain, offset and noise
        t = w[r:r + T, c:c + T] * rng.uniform(0.7, 1.3) + rng.uniform(-30, 30) + rng.normal(0, 4, (T, T))
        t = np.clip(np.round(t), 0, 255).astype(np.uint8)
    if kind == 4:  # a flat band across the window: flat-window positions
        r0 = int(rng.integers(0, W - T + 1))
        w[r0:r0 + T + 1, :] = int(rng.integers(0, 256))
    if kind == 5:  # a flat template: every score 0
        t[:] = int(rng.integers(0, 256))
    return t, w


def _signed(v: int, bits: int) -> int:
    return v - (1 << bits) if v >> (bits - 1) else v


async def drive_case(dut, rng, t: np.ndarray, w: np.ndarray) -> None:
    """Stream the template then the window, one pixel per accepted clock, with random gaps.

    Works on falling edges, where everything is settled: the word put on the bus there is taken
    at the next rising edge exactly when in_ready (a function of the engine's state) is high.
    """
    px = [int(v) for v in np.concatenate([t.ravel(), w.ravel()])]
    gaps = set(np.flatnonzero(rng.random(2 * len(px)) < 0.05).tolist())  # clocks with in_valid low
    clk, valid, pixel, ready = dut.clk, dut.in_valid, dut.in_pixel, dut.in_ready
    fall = FallingEdge(clk)
    i = 0
    n = 0
    while i < len(px):
        await fall
        n += 1
        if n in gaps:
            valid.value = 0
            continue
        pixel.value = px[i]
        valid.value = 1
        if ready.value:
            i += 1
    await fall
    valid.value = 0


async def start(dut) -> None:
    """Clock, reset, input idle and output ready."""
    cocotb.start_soon(Clock(dut.clk, 10, unit="ns").start())
    dut.rst.value = 1
    dut.in_valid.value = 0
    dut.pos_ready.value = 1
    for _ in range(3):
        await RisingEdge(dut.clk)
    dut.rst.value = 0


class LiveBoard:
    """Every output word of a case against hdl_models.ncc run live on the same inputs; the first
    20 mismatches kept, the corners seen counted."""

    def __init__(self, cfg: NCCConfig):
        self.cfg = cfg
        self.words = self.mismatches = 0
        self.bad: list[str] = []
        self.seen = {"flat_windows": 0, "flat_templates": 0, "edge_peaks": 0, "peak_one": 0}

    def check(self, name, k, index, expected, got):
        self.words += 1
        if int(expected) != int(got):
            self.mismatches += 1
            if len(self.bad) < 20:
                self.bad.append(f"case {k} {name}[{index}]: expected {int(expected)} got {int(got)}")

    async def case(self, dut, rng, k: int, t: np.ndarray, w: np.ndarray):
        """Drive case k (random input gaps and pos_ready stalls) and compare every word."""
        cfg, check = self.cfg, self.check
        T, W = cfg.template_size, cfg.window_size
        R = W - T + 1
        sw = cfg.score_fmt.word
        await drive_case(dut, rng, t, w)
        res = ncc(t, w, cfg, keep_sums=True)  # the scoreboard: the bit-accurate model, live
        s = res.sums
        for b in range(R * R):
            # beats are at least T + 10 clocks apart: the next one has not risen yet
            await RisingEdge(dut.pos_valid)
            await ReadOnly()
            i, j = divmod(b, R)
            check("pos_row", k, b, i, dut.pos_row.value.to_unsigned())
            check("pos_col", k, b, j, dut.pos_col.value.to_unsigned())
            check("score", k, b, res.score[i, j], dut.score.value.to_signed())
            check("sum_w", k, b, s["sum_w"][i, j], dut.sum_w.value.to_unsigned())
            check("sum_ww", k, b, s["sum_ww"][i, j], dut.sum_ww.value.to_unsigned())
            check("sum_tw", k, b, s["sum_tw"][i, j], dut.sum_tw.value.to_unsigned())
            check("num", k, b, s["num"][i, j], dut.num.value.to_signed())
            check("den_w", k, b, s["den_w"][i, j], dut.den_w.value.to_unsigned())
            # pos_ready is high: the beat is taken at the next rising edge, unless a quarter of
            # the beats are held back 1..3 clocks (pos_ready low from the falling edge before)
            stall = int(rng.integers(-8, 4))
            if stall > 0:
                await FallingEdge(dut.clk)
                dut.pos_ready.value = 0
                for _ in range(stall):
                    await FallingEdge(dut.clk)
                dut.pos_ready.value = 1
        await RisingEdge(dut.done)
        await ReadOnly()
        check("sum_t", k, 0, s["sum_t"], dut.sum_t.value.to_unsigned())
        check("sum_tt", k, 0, s["sum_tt"], dut.sum_tt.value.to_unsigned())
        check("den_t", k, 0, s["den_t"], dut.den_t.value.to_unsigned())
        check("flat", k, 0, min(res.per_case["flat_windows"], 65535), dut.flat.value.to_unsigned())
        pr, pc = (int(v) for v in res.peak)
        check("peak_row", k, 0, pr, dut.peak_row.value.to_unsigned())
        check("peak_col", k, 0, pc, dut.peak_col.value.to_unsigned())
        check("peak_score", k, 0, res.peak_score, dut.peak_score.value.to_signed())
        check("nbr_row_ok", k, 0, 0 < pr < R - 1, int(dut.nbr_row_ok.value))
        check("nbr_col_ok", k, 0, 0 < pc < R - 1, int(dut.nbr_col_ok.value))
        nbr = dut.nbr.value.to_unsigned()
        for q in range(9):
            rr, cc = pr + q // 3 - 1, pc + q % 3 - 1
            e = res.score[rr, cc] if 0 <= rr < R and 0 <= cc < R else 0
            check("nbr", k, q, e, _signed((nbr >> (q * sw)) & ((1 << sw) - 1), sw))
        seen = self.seen
        seen["flat_windows"] += int(res.per_case["flat_windows"] > 0)
        seen["flat_templates"] += int(res.per_case["flat_templates"])
        seen["edge_peaks"] += int(not (0 < pr < R - 1 and 0 < pc < R - 1))
        seen["peak_one"] += int(res.peak_score >= (1 << cfg.score_fmt.frac) - 4)
        return res

    def assert_ok(self, cases: int):
        R = self.cfg.window_size - self.cfg.template_size + 1
        assert self.mismatches == 0, f"{self.mismatches} mismatches, the first:\n" + "\n".join(self.bad)
        assert self.words == cases * (8 * R * R + 18)  # 8 per beat, 18 per case


@cocotb.test()
async def random_cases_match_the_model(dut):
    cfg = from_dict(NCCConfig, json.loads(os.environ["NCC_COCOTB_CONFIG"]), "ncc")
    cases = int(os.environ.get("NCC_COCOTB_CASES", "1000"))
    seed = int(os.environ.get("NCC_COCOTB_SEED", "1"))
    T, W = cfg.template_size, cfg.window_size
    assert int(dut.T.value) == T and int(dut.W.value) == W, "the engine was built for another size"

    from vectors.stages.warp import textured_sources

    t0 = time.process_time()
    ncc(np.zeros((T, T), np.uint8), np.zeros((W, W), np.uint8), cfg)  # compile the model's kernel first
    t_model = time.process_time() - t0
    rng = np.random.default_rng(seed)
    textures = textured_sources(rng, (cases + 7) // 8, W)
    t0 = time.process_time()
    await start(dut)
    board = LiveBoard(cfg)
    for k in range(cases):
        t, w = case_inputs(rng, k, T, W, textures)
        await board.case(dut, rng, k, t, w)
    dut._log.info("NCC_COCOTB cases=%d words=%d mismatches=%d seen=%s cpu_s: model_compile=%.1f cases=%.1f",
                  cases, board.words, board.mismatches, json.dumps(board.seen), t_model, time.process_time() - t0)
    board.assert_ok(cases)
    # the corners were exercised, not just the easy middle
    assert min(board.seen.values()) >= cases // 16, board.seen


@cocotb.test()
async def listed_cases_match_the_model(dut):
    """The cases of the request's ``cases`` file (npz: ``template`` [n, T, T], ``window`` [n, W, W],
    uint8) under the request's ``config`` (the ncc section the engine was built from), every word
    against the live model (real-image cases, the seed-ROM cover)."""
    from vectors.testbench import bench_request

    req = bench_request()
    cfg = from_dict(NCCConfig, req["config"], "ncc")
    T, W = cfg.template_size, cfg.window_size
    assert int(dut.T.value) == T and int(dut.W.value) == W, "the engine was built for another size"
    data = np.load(req["cases"])
    ts, ws = data["template"], data["window"]
    assert ts.shape[1:] == (T, T) and ws.shape[1:] == (W, W) and len(ts) == len(ws) > 0, (ts.shape, ws.shape)
    rng = np.random.default_rng(int(req.get("seed", 1)))
    ncc(ts[0], ws[0], cfg)  # compile the model's kernel before the clock runs
    t0 = time.process_time()
    await start(dut)
    board = LiveBoard(cfg)
    peaks = []
    for k in range(len(ts)):
        res = await board.case(dut, rng, k, ts[k], ws[k])
        peaks.append(int(res.peak_score))
    dut._log.info("NCC_LISTED %s: cases=%d words=%d mismatches=%d peak_scores=%s cpu_s=%.1f", req.get("name", "?"),
                  len(ts), board.words, board.mismatches, peaks[:8], time.process_time() - t0)
    board.assert_ok(len(ts))


# ------------------------------------------------------------------------------------------------
# golden sets: the request of vectors.testbench.run_cocotb names the sets of one parameter set


def _golden_sets():
    from vectors.testbench import bench_request, load_vectors

    return [load_vectors(p, stage="ncc") for p in bench_request().get("sets", [])]


@cocotb.test()
async def golden_replay(dut):
    """Every word of the requested ncc golden sets, through the engine built from their manifest
    (vectors.testbench's scoreboard: port, case, index and the first difference)."""
    from fixedpoint import Format
    from vectors.rtl_replay import ncc_expected_words
    from vectors.testbench import read_parameters

    from tests.cocotb_ncc.ncc_duts import ENGINE_PARAMS

    sets = _golden_sets()
    assert sets, "no golden set requested"
    await start(dut)
    rng = np.random.default_rng(int(os.environ.get("NCC_COCOTB_SEED", "1")))
    per_pos = ("score", "sum_w", "sum_ww", "sum_tw", "num", "den_w")
    per_case = ("sum_t", "sum_tt", "den_t", "flat", "peak_score")
    t0 = time.process_time()
    for vs in sets:
        vs.check_parameters(read_parameters(dut, ENGINE_PARAMS))  # the DUT is built for this set
        for name in per_pos + per_case + ("peak",):
            vs.require(name, word=len(getattr(dut, name if name != "peak" else "peak_row")))
        T, W = int(vs.config["template_size"]), int(vs.config["window_size"])
        R = W - T + 1
        sfmt = vs.port("score").fmt
        pfmt = vs.port("peak").fmt
        u1 = Format(1, 0, False)
        board = vs.scoreboard([n for n in vs.outputs if n != "subpixel"])  # the engine stops at the peak
        board.formats.update({"pos_row": pfmt, "pos_col": pfmt, "beats": Format(16, 0, False), "nbr": sfmt,
                              "nbr_row_ok": u1, "nbr_col_ok": u1})
        out = {n: vs.port(n).raw for n in per_pos + per_case + ("peak",)}
        for case in vs:
            c = case.index
            await drive_case(dut, rng, case["template"].astype(np.uint8), case["window"].astype(np.uint8))
            for b in range(R * R):
                await RisingEdge(dut.pos_valid)
                await ReadOnly()
                i, j = divmod(b, R)
                board.check("pos_row", c, i, dut.pos_row.value.to_unsigned(), index=b)
                board.check("pos_col", c, j, dut.pos_col.value.to_unsigned(), index=b)
                for n in per_pos:
                    board.check(n, c, out[n][c, i, j], getattr(dut, n).value.to_unsigned(), index=(i, j))
            # done next, not another beat (pos_valid falls between beats: each rise is one beat)
            extra = 0
            while (await First(RisingEdge(dut.done), RisingEdge(dut.pos_valid))) is not None and not dut.done.value:
                extra += 1
            await ReadOnly()
            board.check("beats", c, R * R, R * R + extra)
            for n in per_case:
                board.check(n, c, out[n][c], getattr(dut, n).value.to_unsigned())
            pr, pc = (int(v) for v in out["peak"][c])
            board.check("peak", c, pr, dut.peak_row.value.to_unsigned(), index=0)
            board.check("peak", c, pc, dut.peak_col.value.to_unsigned(), index=1)
            board.check("nbr_row_ok", c, int(0 < pr < R - 1), int(dut.nbr_row_ok.value))
            board.check("nbr_col_ok", c, int(0 < pc < R - 1), int(dut.nbr_col_ok.value))
            nbr = dut.nbr.value.to_unsigned()
            for q in range(9):
                rr, cc = pr + q // 3 - 1, pc + q % 3 - 1
                e = case["score"][rr, cc] if 0 <= rr < R and 0 <= cc < R else 0
                board.check("nbr", c, e, (nbr >> (q * sfmt.word)) & ((1 << sfmt.word) - 1), index=q)
        board.assert_ok(f"ncc_engine on {vs.path.name}")
        words = sum(board.words.values())
        assert words == ncc_expected_words(vs.manifest), (words, ncc_expected_words(vs.manifest))
        dut._log.info("NCC_GOLDEN %s: cases=%d words=%d mismatches=0 cpu_s=%.1f", vs.path.name, vs.cases, words,
                      time.process_time() - t0)
