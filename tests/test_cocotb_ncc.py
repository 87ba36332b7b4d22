"""cocotb: ncc_engine.v against the live bit-accurate model, 1,000+ seeded random cases.

Builds the engine with cocotb_tools.runner (Icarus) under a non-default NCC configuration (the
golden sets and tests/test_rtl_ncc.py cover the default arithmetic): small template and window,
another rsqrt unit (8-bit ROM, 18 fractional bits, HALF_EVEN; one Newton step to keep the
simulation short: 0, 2, 3 and 4 steps are replayed by test_rtl_ncc.py's rsqrt-unit test),
truncating norm and a s12.10 score rounded half away from zero. Each case is about 560 clocks. The cocotb bench
(tests/cocotb_ncc/ncc_engine_cocotb.py) streams the cases with random input gaps and output
back-pressure and compares every word with hdl_models.ncc run on the same case.

Also here: the two small ncc golden sets (ncc_small_parabola, ncc_small_quadratic: one build, the
engine parameters from their manifests via vectors.testbench.register_dut) replayed through the
engine with vectors.testbench's scoreboard, 19 words per case and 8 per position as the $readmemh
bench compares (the `subpixel` port excepted: the engine stops at the peak); and ncc_rsqrt.v alone
(tests/cocotb_ncc/ncc_rsqrt_cocotb.py) against hdl_models.units.rsqrt.rsqrt called live on its edge
inputs and 1,024 seeded random ones, at two unit configurations, plus a broken seed ROM that must fail.

And, through the bench's listed_cases_match_the_model (every word against the live model): real-image
cases at the design's own engine (T = 21, W = 100: patches of scikit-image's lunar photograph in
their windows, tests/cocotb_ncc/ncc_cases.py), and a seed-ROM cover whose denominators read every
one of the 768 ROM words, at the design's arithmetic and where the ROM shows at the ports (no
Newton step, s24.22 scores), where a ROM word one LSB high must fail the engine test.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from tests._tools import require_tool

pytest.importorskip("cocotb", reason="cocotb is not installed (pip install cocotb)")
from cocotb_tools.check_results import get_results  # noqa: E402
from cocotb_tools.runner import get_runner  # noqa: E402

from fixedpoint import Format, Overflow, Rounding  # noqa: E402
from fixedpoint.settings import from_dict  # noqa: E402
from hdl_models.ncc import NCCConfig, ncc  # noqa: E402
from vectors.rtl_replay import RTL_DIR, have_iverilog, write_lut  # noqa: E402

require_tool(have_iverilog(), "iverilog", "apt-get install iverilog")

pytestmark = pytest.mark.rtl

#: the ncc section the engine is built with and the model runs (the same dict, so they agree)
NCC_SECTION = {"template_size": 4, "window_size": 8,
               "rsqrt": {"lut_bits": 8, "newton_steps": 1, "frac": 18, "rounding": "HALF_EVEN"},
               "norm_rounding": "TRUNCATE", "score_fmt": "s12.10", "score_rounding": "HALF_AWAY",
               "score_overflow": "SATURATE"}
CASES = int(os.environ.get("NCC_COCOTB_CASES", "1024"))
SEED = 1607


def engine_parameters(cfg: NCCConfig, lut: Path) -> dict:
    """ncc_engine's Verilog parameters for an ncc configuration."""
    rs = cfg.rsqrt
    return {"T": cfg.template_size, "W": cfg.window_size, "RS_L": rs.lut_bits, "RS_STEPS": rs.newton_steps,
            "RS_F": rs.frac, "RS_ROUND": int(rs.rounding), "NORM_ROUND": int(cfg.norm_rounding),
            "SCORE_W": cfg.score_fmt.word, "SCORE_FRAC": cfg.score_fmt.frac,
            "SCORE_ROUND": int(cfg.score_rounding), "SCORE_OVF": int(cfg.score_overflow), "LUT_FILE": f'"{lut}"'}


def test_engine_matches_the_live_model_on_random_cases(tmp_path):
    cfg = from_dict(NCCConfig, NCC_SECTION, "ncc")
    assert cfg.score_fmt == Format(12, 10) and cfg.rsqrt.rounding is Rounding.HALF_EVEN
    assert cfg.score_overflow is Overflow.SATURATE
    lut = write_lut(tmp_path / "rsqrt_lut.hex", cfg.rsqrt.lut_bits, cfg.rsqrt.frac)
    runner = get_runner("icarus")
    build = tmp_path / "build"
    runner.build(sources=[RTL_DIR / f for f in ("fp_requant.v", "ncc_rsqrt.v", "ncc_engine.v")],
                 hdl_toplevel="ncc_engine", parameters=engine_parameters(cfg, lut), build_dir=build,
                 always=True, timescale=("1ns", "1ps"))
    root = str(Path(__file__).resolve().parent.parent)
    env = {"NCC_COCOTB_CONFIG": json.dumps(NCC_SECTION), "NCC_COCOTB_CASES": str(CASES),
           "NCC_COCOTB_SEED": str(SEED),
           "PYTHONPATH": os.pathsep.join([root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    results = runner.test(hdl_toplevel="ncc_engine", test_module="tests.cocotb_ncc.ncc_engine_cocotb",
                          testcase="random_cases_match_the_model",
                          build_dir=build, test_dir=tmp_path, extra_env=env, seed=SEED)
    tests, failed = get_results(Path(results))
    log = ""
    for f in tmp_path.glob("**/*.log"):
        log += f.read_text(errors="replace")
    assert tests == 1 and failed == 0, f"{failed} of {tests} cocotb tests failed"
    shutil.rmtree(build, ignore_errors=True)


# ------------------------------------------------------------------------------------------------
# the small ncc golden sets through the engine, one build: both have the same engine parameters
# (they differ in the subpixel step only, after the engine); ncc_default (T=21, W=100) is left to
# the $readmemh bench of tests/test_rtl.py, whose simulation of it is the fast one

from vectors.golden import GOLDEN_DIR  # noqa: E402
from vectors.testbench import load_vectors, run_cocotb  # noqa: E402

from tests.cocotb_ncc.ncc_duts import NCC_ENGINE, NCC_RSQRT, rsqrt_parameters  # noqa: E402

BENCH_DIR = Path(__file__).resolve().parent / "cocotb_ncc"
GOLDEN_SETS = ["ncc_small_parabola", "ncc_small_quadratic"]


def golden_groups() -> dict:
    """Engine parameters -> the golden sets that need them (the build of each group is shared)."""
    groups: dict = {}
    for name in GOLDEN_SETS:
        vs = load_vectors(GOLDEN_DIR / name, stage="ncc")
        key = tuple(sorted(vs.dut_parameters().items()))
        groups.setdefault(key, []).append(name)
    return groups


@pytest.mark.parametrize("group", list(golden_groups().values()), ids=lambda g: "+".join(g))
def test_engine_replays_the_small_golden_sets(tmp_path, group):
    vs = load_vectors(GOLDEN_DIR / group[0], stage="ncc")
    rs = vs.config["rsqrt"]
    lut = write_lut(tmp_path / "rsqrt_lut.hex", rs["lut_bits"], rs["frac"])
    res = run_cocotb(test_module="ncc_engine_cocotb", module_dir=BENCH_DIR, build_dir=tmp_path / "build",
                     dut=NCC_ENGINE, parameters={**vs.dut_parameters(), "LUT_FILE": f'"{lut}"'},
                     testcase="golden_replay", seed=SEED, extra_env={"NCC_COCOTB_SEED": str(SEED)},
                     request={"sets": [str(GOLDEN_DIR / n) for n in group]})
    assert res.tests == 1 and res.ok
    log = res.log.read_text(errors="replace")
    for name in group:
        assert f"NCC_GOLDEN {name}: cases=" in log, log[-2000:]
    shutil.rmtree(tmp_path / "build", ignore_errors=True)


# ------------------------------------------------------------------------------------------------
# ncc_rsqrt alone against hdl_models.units.rsqrt.rsqrt, live: the default unit (XW = 34: the default
# design's den words) and another (6-bit ROM, 2 Newton steps, 24 fractional bits, HALF_EVEN, XW =
# 29: the small golden sets' den words)

RSQRT_RUNS = {
    "default": (34, {"lut_bits": 10, "newton_steps": 1, "frac": 20, "rounding": "HALF_UP"}),
    "l6_s2_f24_half_even": (29, {"lut_bits": 6, "newton_steps": 2, "frac": 24, "rounding": "HALF_EVEN"}),
}
RSQRT_RANDOM = 1024


@pytest.mark.parametrize("name", list(RSQRT_RUNS))
def test_rsqrt_unit_matches_the_live_model(tmp_path, name):
    xw, rs = RSQRT_RUNS[name]
    lut = write_lut(tmp_path / "rsqrt_lut.hex", rs["lut_bits"], rs["frac"])
    res = run_cocotb(test_module="ncc_rsqrt_cocotb", module_dir=BENCH_DIR, build_dir=tmp_path / "build",
                     dut=NCC_RSQRT, parameters={**rsqrt_parameters(xw, rs), "LUT_FILE": f'"{lut}"'}, seed=SEED,
                     request={"runs": [{"name": name, "xw": xw, "rsqrt": rs, "random": RSQRT_RANDOM, "seed": SEED}]})
    assert res.tests == 1 and res.ok
    assert f"NCC_RSQRT {name}: inputs=" in res.log.read_text(errors="replace")
    shutil.rmtree(tmp_path / "build", ignore_errors=True)


def test_rsqrt_bench_catches_a_wrong_unit(tmp_path):
    """The default unit with one seed ROM word one LSB high (address 300 of 768): the bench
    names the y word that differs; the parameters the run checks are unchanged."""
    from hdl_models.units.rsqrt import rsqrt_lut_text

    xw, rs = RSQRT_RUNS["default"]
    words = rsqrt_lut_text(rs["lut_bits"], rs["frac"]).splitlines()
    words[300] = format(int(words[300], 16) + 1, f"0{len(words[300])}x")
    lut = tmp_path / "bad_lut.hex"
    lut.write_text("\n".join(words) + "\n")
    res = run_cocotb(test_module="ncc_rsqrt_cocotb", module_dir=BENCH_DIR, build_dir=tmp_path / "build",
                     dut=NCC_RSQRT, parameters={**rsqrt_parameters(xw, rs), "LUT_FILE": f'"{lut}"'}, seed=SEED,
                     check=False, request={"runs": [{"name": "bad_rom", "xw": xw, "rsqrt": rs,
                                                     "random": RSQRT_RANDOM, "seed": SEED}]})
    msg = res.failures.get("random_vs_model/run=bad_rom", "")
    assert "FAIL y" in msg and "first difference: port y case " in msg, res.failures


# ------------------------------------------------------------------------------------------------
# real-image cases and the seed-ROM cover, through the bench's listed_cases_match_the_model (every
# word against the live model, as the random cases)

import functools  # noqa: E402

import numpy as np  # noqa: E402

from tests.cocotb_ncc.ncc_cases import moon_cases, rom_cover_cases, rom_index  # noqa: E402


def run_listed(tmp_path, section: dict, ts, ws, name: str, lut: Path | None = None, check: bool = True):
    """Build ncc_engine from the ncc ``section`` (seed ROM ``lut``, else the model's) and run the
    cases ``ts``/``ws`` through it against the live model."""
    cfg = from_dict(NCCConfig, section, "ncc")
    if lut is None:
        lut = write_lut(tmp_path / "rsqrt_lut.hex", cfg.rsqrt.lut_bits, cfg.rsqrt.frac)
    cases = tmp_path / "cases.npz"
    np.savez(cases, template=np.asarray(ts, np.uint8), window=np.asarray(ws, np.uint8))
    res = run_cocotb(test_module="ncc_engine_cocotb", module_dir=BENCH_DIR, build_dir=tmp_path / "build",
                     dut=NCC_ENGINE, parameters=engine_parameters(cfg, lut), testcase="listed_cases_match_the_model",
                     seed=SEED, check=check, request={"config": section, "cases": str(cases), "name": name,
                                                      "seed": SEED})
    if check:
        assert res.tests == 1 and res.ok
        assert f"NCC_LISTED {name}: cases={len(ts)} " in res.log.read_text(errors="replace")
        shutil.rmtree(tmp_path / "build", ignore_errors=True)
    return res


#: real-image cases at the design's own engine: the default ncc section (T = 21, W = 100, the
#: default rsqrt unit and score format), 234,461 clocks and ~15 s of simulation a case: two (a
#: subpixel-shifted, noisy patch and an exact one) keep the test under a minute; the random cases
#: have real texture crops too (every 8th) at T = 4, W = 8
MOON_CASES = int(os.environ.get("NCC_COCOTB_MOON_CASES", "2"))


def test_engine_matches_the_model_on_real_image_cases(tmp_path):
    section = {}  # the default design's ncc section
    cfg = from_dict(NCCConfig, section, "ncc")
    ts, ws = moon_cases(SEED, MOON_CASES, cfg.template_size, cfg.window_size)
    # real texture, not flat: every window and template has contrast, and the exact cut-out peaks at 1.0
    assert ts.std(axis=(1, 2)).min() > 5 and ws.std(axis=(1, 2)).min() > 5, (ts.std(axis=(1, 2)), ws.std(axis=(1, 2)))
    res = ncc(ts, ws, cfg)
    assert int(res.peak_score[1]) == 1 << cfg.score_fmt.frac  # the exact patch
    assert 0.5 < float(res.peak_score[0]) * 2.0 ** -cfg.score_fmt.frac < 1  # the shifted, noisy one
    run_listed(tmp_path, section, ts, ws, "moon")


#: the seed ROM seen at the engine's ports: the default design's ROM (L = 10, F = 20, HALF_UP:
#: the same 768 words) with no Newton step, so that y is the ROM word itself, and a score format
#: with 22 fractional bits, finer than y's 2**-20: a ROM word one LSB off moves c = yt yw by one
#: LSB and so the scores of |score| >= 0.25 by an LSB or more. (After a Newton step a one-LSB
#: seed error is squared away in all but a few inputs: the design's arithmetic below reads every
#: word too, but only the rsqrt-alone test and this configuration see such an error.)
ROM_VISIBLE = {"template_size": 4, "window_size": 8,
               "rsqrt": {"lut_bits": 10, "newton_steps": 0, "frac": 20, "rounding": "HALF_UP"},
               "score_fmt": "s24.22"}
#: the default design's arithmetic (one Newton step, s16.14) at T = 4, W = 8
ROM_DESIGN = {"template_size": 4, "window_size": 8}
ROM_SEED = 5
#: the ROM word the negative test corrupts (as test_rsqrt_bench_catches_a_wrong_unit)
BAD_WORD = 300


@functools.lru_cache(maxsize=None)
def _rom_cover_of(name: str):
    """The cover cases of ROM_VISIBLE / ROM_DESIGN (~15 s to pick: made once per process)."""
    return _rom_cover({"visible": ROM_VISIBLE, "design": ROM_DESIGN}[name])


def _rom_cover(section):
    from hdl_models.units.rsqrt import rsqrt_lut

    cfg = from_dict(NCCConfig, section, "ncc")
    ts, ws, covered = rom_cover_cases(cfg, ROM_SEED)
    rs = cfg.rsqrt
    assert covered.size == 3 * (1 << (rs.lut_bits - 2)) and covered.all()
    # rom_index is the unit's own addressing: with no Newton step y is the word it names
    from hdl_models.units.rsqrt import RsqrtConfig, rsqrt

    den = ncc(ts, ws, cfg, keep_sums=True).sums["den_w"].ravel()
    y0, _ = rsqrt(np.maximum(den, 1), 0, RsqrtConfig(rs.lut_bits, 0, rs.frac, rs.rounding))
    assert np.array_equal(rsqrt_lut(rs.lut_bits, rs.frac)[rom_index(den, rs.lut_bits, rs.frac)], y0)
    return ts, ws


@pytest.mark.parametrize("name", ["visible", "design"])
def test_engine_reads_every_seed_rom_word(tmp_path, name):
    """Directed cases whose den_w (>= 2 positions of |score| >= 0.25 each) or den_t read every one
    of the 768 seed ROM words, through the engine against the live model."""
    section = ROM_VISIBLE if name == "visible" else ROM_DESIGN
    ts, ws = _rom_cover_of(name)
    run_listed(tmp_path, section, ts, ws, f"rom_cover_{name}")


def test_rom_cover_catches_a_wrong_rom_word(tmp_path):
    """The engine built with seed ROM word BAD_WORD one LSB high, the model with the right ROM:
    the ROM cover must fail on a score (the small golden sets do not: only the rsqrt-alone test
    did before)."""
    from hdl_models.units.rsqrt import rsqrt_lut_text

    rs = ROM_VISIBLE["rsqrt"]
    words = rsqrt_lut_text(rs["lut_bits"], rs["frac"]).splitlines()
    words[BAD_WORD] = format(int(words[BAD_WORD], 16) + 1, f"0{len(words[BAD_WORD])}x")
    lut = tmp_path / "bad_lut.hex"
    lut.write_text("\n".join(words) + "\n")
    ts, ws = _rom_cover_of("visible")
    res = run_listed(tmp_path, ROM_VISIBLE, ts, ws, "rom_cover_bad", lut=lut, check=False)
    msg = res.failures.get("listed_cases_match_the_model", "")
    assert "mismatches, the first" in msg and " score[" in msg, res.failures
