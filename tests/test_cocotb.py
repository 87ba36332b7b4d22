"""The three RTL primitives under cocotb 2 (Icarus Verilog), started by cocotb's Python runner.

For every parameter set of ``hdl_models/rtl/fp_requant.v``, ``fp_butterfly.v`` and
``fp_bilinear.v`` - each golden set's, plus emitted sets for the rounding/overflow modes no golden
set has - one build and one simulation (tests/cocotb/bench_*.py) replays the set word for word and
then drives ``RANDOM`` seeded random inputs, comparing every step against the bit-accurate model
called live. A corrupted golden word and a DUT built for another set must fail, naming the case.
``verilator --lint-only -Wall`` must be clean on every RTL file.

Skipped (one reason) where Icarus Verilog or cocotb is missing; under CI that is a failure, as in
tests/test_rtl.py (.ci/run installs iverilog and verilator, the test extras cocotb).
"""

import hashlib
import json
import os
import resource
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from vectors.emit import emit_vector_set
from vectors.golden import GOLDEN_DIR, GoldenSpec, golden_specs
from vectors.testbench import RTL_DIR, DutSpec, cocotb_missing, dut_for, load_vectors, run_cocotb

BENCH_DIR = Path(__file__).resolve().parent / "cocotb"
BENCH = {"requantize": "bench_requant", "fft_butterfly": "bench_butterfly", "bilinear": "bench_bilinear"}
RANDOM = 1024  # seeded random inputs per parameter set, each compared with the model live
MISSING = cocotb_missing()

#: parameter sets that no golden set has, so that every rounding and overflow mode the RTL takes
#: is simulated: the butterfly's TRUNCATE/SATURATE and HALF_EVEN/WRAP (SCALED: the mode that
#: overflows), the bilinear's weight roundings HALF_EVEN and HALF_AWAY (coef_bits < 2 coord_frac:
#: the only case the weights are rounded) and output rounding HALF_AWAY
EXTRA = [
    GoldenSpec("fft_butterfly_scaled_saturate_truncate", "fft_butterfly", 256, 711,
               {"fft": {"scaling": "SCALED", "rounding": "TRUNCATE", "overflow": "SATURATE"}}),
    GoldenSpec("fft_butterfly_scaled_wrap_half_even", "fft_butterfly", 256, 712,
               {"fft": {"scaling": "SCALED", "rounding": "HALF_EVEN", "overflow": "WRAP"}}),
    GoldenSpec("bilinear_weights_half_even_out_half_away", "bilinear", 256, 721,
               {"warp": {"coef_bits": 12, "weight_rounding": "HALF_EVEN", "out_rounding": "HALF_AWAY"}}),
    GoldenSpec("bilinear_weights_half_away_out_half_up", "bilinear", 256, 722,
               {"warp": {"coord_frac": 6, "coef_bits": 10, "weight_rounding": "HALF_AWAY", "out_rounding": "HALF_UP"}}),
]
SPECS = [s for s in golden_specs() if s.stage in BENCH] + EXTRA

if MISSING and os.environ.get("CI"):
    pytest.fail(f"cocotb bench cannot run on this CI machine: {MISSING}", pytrace=False)
needs_cocotb = pytest.mark.skipif(MISSING is not None, reason=MISSING or "")
pytestmark = pytest.mark.rtl


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    """name -> vector-set path: the golden sets as committed, the extra ones emitted now."""
    root = tmp_path_factory.mktemp("cocotb_sets")
    out = {}
    for s in SPECS:
        if s in EXTRA:
            out[s.name], _ = emit_vector_set(s.stage, root / s.name, cases=s.cases, seed=s.seed, design=s.design())
        else:
            out[s.name] = GOLDEN_DIR / s.name
    return out


def test_parameter_sets_cover_every_mode(sets):
    """Every value of every rounding/overflow parameter of the three RTL blocks is simulated."""
    params = {s.name: (s.stage, load_vectors(sets[s.name]).dut_parameters()) for s in SPECS}
    rq = {(p["ROUNDING"], p["OVERFLOW"]) for st, p in params.values() if st == "requantize"}
    assert rq == {(r, o) for r in range(4) for o in range(2)}
    bf = {(p["ROUNDING"], p["OVERFLOW"]) for st, p in params.values() if st == "fft_butterfly"}
    assert bf == {(r, o) for r in (0, 2) for o in (0, 1)}  # the FFT cores' TRUNCATE / HALF_EVEN
    bl = [p for st, p in params.values() if st == "bilinear"]
    assert {p["WROUND"] for p in bl if p["C"] < 2 * p["F"]} == set(range(4))  # weights rounded only there
    assert {p["OROUND"] for p in bl} == set(range(4)) and {p["TABLE"] for p in bl} == {0, 1}
    # one build per parameter set: no two sets of a block share one
    for stage in BENCH:
        keys = [tuple(sorted(p.items())) for st, p in params.values() if st == stage]
        assert len(keys) == len(set(keys))


def _child_cpu():
    """CPU seconds of this process's finished children (the simulators), user + system."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _instance(name):
    return f"u_{name}"


def _run_block(stage, specs, sets, tmp, *, random=RANDOM, test_filter=None, check=True):
    """One build and one simulation of ``stage``'s RTL holding one DUT per parameter set."""
    vs = {s.name: load_vectors(sets[s.name], stage=stage) for s in specs}
    dut = dut_for(stage)
    runs = []
    for s in specs:
        inputs = [n for n, d, _ in dut.ports(vs[s.name].dut_parameters()) if d == "in"]
        runs.append({"name": s.name, "instance": _instance(s.name), "inputs": inputs, "sets": [str(sets[s.name])],
                     "random": random, "seed": s.seed})
    return run_cocotb(test_module=BENCH[stage], module_dir=BENCH_DIR, build_dir=tmp / "build", dut=dut,
                      instances={_instance(s.name): vs[s.name].dut_parameters() for s in specs},
                      request={"runs": runs}, test_filter=test_filter, check=check)


@needs_cocotb
@pytest.mark.parametrize("stage", list(BENCH))
def test_rtl_block_under_cocotb(stage, sets, tmp_path):
    """Every parameter set of the block: its set replayed word for word, then RANDOM seeded
    random inputs against the live model, both compared on every step."""
    specs = [s for s in SPECS if s.stage == stage]
    t, cpu = time.perf_counter(), _child_cpu()
    res = _run_block(stage, specs, sets, tmp_path)
    assert res.ok and res.tests == 2 * len(specs), res.failures
    log = res.log.read_text()
    for s in specs:  # each run reached the end of both benches
        assert f"golden {s.name}: " in log and f"{s.name} random: {RANDOM} " in log, s.name
    print(f"{stage}: {len(specs)} parameter sets, {res.tests} cocotb tests, {time.perf_counter() - t:.1f} s, "
          f"simulator CPU {_child_cpu() - cpu:.1f} s")


def _corrupt(src, dst, port, line):
    """Copy a set, flip the LSB of one word of ``port`` and fix its sha256 (only the DUT can tell)."""
    shutil.copytree(src, dst)
    m = json.loads((dst / "manifest.json").read_text())
    entry = next(p for p in m["ports"] if p["name"] == port)
    lines = (dst / entry["file"]).read_text().splitlines()
    lines[line] = format(int(lines[line], 16) ^ 1, f"0{(entry['word'] + 3) // 4}x")
    blob = ("\n".join(lines) + "\n").encode()
    (dst / entry["file"]).write_bytes(blob)
    entry["sha256"] = hashlib.sha256(blob).hexdigest()
    (dst / "manifest.json").write_text(json.dumps(m))
    return dst


@needs_cocotb
def test_corrupted_golden_word_fails_naming_port_case_index(tmp_path):
    # bilinear weights [N, 4]: line 4*9 + 2 is case 9, index 2
    spec = next(s for s in SPECS if s.name == "bilinear_rounded_weights")
    d = _corrupt(GOLDEN_DIR / spec.name, tmp_path / spec.name, "weights", 4 * 9 + 2)
    res = _run_block("bilinear", [spec], {spec.name: d}, tmp_path, test_filter="golden_replay", check=False)
    assert not res.ok and list(res.failures) == [f"golden_replay/run={spec.name}"], res.failures
    msg = next(iter(res.failures.values()))
    assert "port weights case 9 index (2,): expected 0x" in msg and "1 differ" in msg, msg


@needs_cocotb
def test_dut_built_for_another_set_is_refused(tmp_path):
    """The DUT as top, built with another mode's parameters: the bench names the parameter."""
    path = GOLDEN_DIR / "requantize_half_even_wrap"
    params = {**load_vectors(path).dut_parameters(), "ROUNDING": 0}
    res = run_cocotb(test_module=BENCH["requantize"], module_dir=BENCH_DIR, build_dir=tmp_path / "build",
                     dut=dut_for("requantize"), parameters=params, test_filter="golden_replay", check=False,
                     request={"runs": [{"name": "wrong", "sets": [str(path)], "random": 0, "seed": 0}]})
    msg = res.failures.get("golden_replay/run=wrong", "")
    assert "parameter ROUNDING=2" in msg and "built with ROUNDING=0" in msg, res.failures


@needs_cocotb
def test_rtl_bug_is_caught_by_the_live_model(tmp_path):
    """fp_requant with HALF_EVEN's tie rule broken (ties always down): the random run against the
    model fails and names the first word, with the set and the DUT's parameters unchanged."""
    rtl = tmp_path / "rtl"
    rtl.mkdir()
    src = (RTL_DIR / "fp_requant.v").read_text()
    assert src.count("(half & (sticky | fl[0]))") == 1
    (rtl / "fp_requant.v").write_text(src.replace("(half & (sticky | fl[0]))", "(half & sticky)"))
    path = GOLDEN_DIR / "requantize_half_even_wrap"
    dut = DutSpec("fp_requant", ("fp_requant.v",), dut_for("requantize").parameters, rtl_dir=rtl)
    res = run_cocotb(test_module=BENCH["requantize"], module_dir=BENCH_DIR, build_dir=tmp_path / "build", dut=dut,
                     parameters=load_vectors(path).dut_parameters(), test_filter="random_vs_model", check=False,
                     request={"runs": [{"name": "tie_bug", "sets": [str(path)], "random": RANDOM, "seed": 5}]})
    msg = res.failures.get("random_vs_model/run=tie_bug", "")
    assert "vs the model" in msg and "port y case " in msg and " differ" in msg, res.failures


RTL_FILES = sorted(RTL_DIR.glob("*.v"))
#: block file -> stage whose parameter sets it is linted with (besides its defaults)
LINT_STAGE = {"fp_requant.v": "requantize", "fp_butterfly.v": "fft_butterfly", "fp_bilinear.v": "bilinear"}


def _lint(path, params):
    # submodules (fp_requant, ncc_rsqrt, ...) are found in the RTL directory by module name
    cmd = ["verilator", "--lint-only", "-Wall", "-y", str(RTL_DIR), "--top-module", path.stem,
           *[f"-G{k}={v}" for k, v in params.items()], str(path)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(shutil.which("verilator") is None and not os.environ.get("CI"),
                    reason="verilator not installed (apt-get install verilator)")
@pytest.mark.parametrize("path", RTL_FILES, ids=lambda p: p.name)
def test_verilator_lint_clean(path, sets):
    """-Wall clean at the defaults and at every parameter set simulated here (other generate
    branches: left shifts, rounded bilinear weights, the OpenCV table)."""
    assert shutil.which("verilator"), "verilator is not installed on this CI machine (.ci/run installs it)"
    stage = LINT_STAGE.get(path.name)
    variants = [{}] + ([load_vectors(sets[s.name]).dut_parameters() for s in SPECS if s.stage == stage] if stage else [])
    for params in variants:
        run = _lint(path, params)
        assert run.returncode == 0 and "%Warning" not in run.stderr, (params, run.stderr[-3000:])
