"""Replay NCC vector sets through the correlator RTL (hdl_models/rtl/ncc_engine.v) with Icarus.

Every output word of the engine is compared by tb_ncc_engine.v: per-position scores and exact
intermediates, per-case sums, flat count, integer peak, peak score and the 3x3 neighbourhood the
subpixel step reads. The three committed golden sets are replayed, then real-image cases emitted
from the model here (textures of scikit-image, shipped with the installed package). The rsqrt
seed ROM is written from hdl_models.rsqrt (the model's own table) beside the compiled bench.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fixedpoint import Format, Overflow, Rounding
from hdl_models.rsqrt import rsqrt_lut
from vectors.golden import GOLDEN_DIR
from vectors.rtl_replay import RTL_DIR, have_iverilog

if not have_iverilog():
    if os.environ.get("CI"):
        pytest.fail("iverilog is not installed on this CI machine (.ci/run installs it)", pytrace=False)
    pytest.skip("iverilog not installed (apt-get install iverilog)", allow_module_level=True)

pytestmark = pytest.mark.rtl

RTL_FILES = ["fp_requant.v", "ncc_rsqrt.v", "ncc_engine.v", "tb/tb_ncc_engine.v"]
GOLDEN_NCC = ["ncc_small_parabola", "ncc_small_quadratic", "ncc_default"]


def write_lut(path: Path, lut_bits: int, frac: int) -> Path:
    """The seed ROM of hdl_models.rsqrt as a $readmemh file (one word of frac + 1 bits a line)."""
    lut = rsqrt_lut(lut_bits, frac)
    assert lut.min() >= 0 and int(lut.max()) < (1 << (frac + 1)), "seed ROM words exceed F + 1 bits"
    digits = (frac + 1 + 3) // 4
    path.write_text("".join(format(int(v), f"0{digits}x") + "\n" for v in lut))
    return path


def bench_params(manifest: dict, lut_file: Path, stall: bool = False) -> dict:
    """tb_ncc_engine parameters from a vector set's manifest (sizes from the port shapes)."""
    cfg = manifest["config"]
    ports = {p["name"]: p for p in manifest["ports"]}
    t = ports["template"]["shape"][1]
    w = ports["window"]["shape"][1]
    # the engine's exact widths are those of a template_size template: the set's must agree
    assert t == cfg["template_size"] and w == cfg["window_size"], "cases smaller than the design"
    rs = cfg["rsqrt"]
    sf = Format.parse(cfg["score_fmt"])
    return {"CASES": manifest["cases"], "T": t, "W": w, "RS_L": rs["lut_bits"], "RS_STEPS": rs["newton_steps"],
            "RS_F": rs["frac"], "RS_ROUND": int(Rounding[rs["rounding"]]),
            "NORM_ROUND": int(Rounding[cfg["norm_rounding"]]), "SCORE_W": sf.word, "SCORE_FRAC": sf.frac,
            "SCORE_ROUND": int(Rounding[cfg["score_rounding"]]),
            "SCORE_OVF": int(Overflow[cfg["score_overflow"]]), "LUT_FILE": f'"{lut_file}"', "STALL": int(stall)}


def run_bench(set_dir: Path, work: Path, stall: bool = False, timeout: float = 300.0) -> dict:
    """Compile and run the bench on one set; returns errors, words, cycles per case and the log."""
    manifest = json.loads((set_dir / "manifest.json").read_text())
    rs = manifest["config"]["rsqrt"]
    lut = write_lut(work / f"rsqrt_lut_{rs['lut_bits']}_{rs['frac']}.hex", rs["lut_bits"], rs["frac"])
    params = bench_params(manifest, lut, stall)
    exe = work / "tb_ncc_engine.vvp"
    cmd = ["iverilog", "-g2005", "-Wall", "-s", "tb_ncc_engine", "-o", str(exe)]
    cmd += [f"-Ptb_ncc_engine.{k}={v}" for k, v in params.items()]
    cmd += [str(RTL_DIR / f) for f in RTL_FILES]
    comp = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert comp.returncode == 0, comp.stderr
    run = subprocess.run(["vvp", "-n", str(exe), f"+dir={set_dir.resolve()}"], capture_output=True, text=True,
                         timeout=timeout)
    log = run.stdout + run.stderr
    m = re.search(r"RESULT errors=(\d+) words=(\d+)", log)
    assert m, f"no RESULT line: {log[-500:]}"
    cyc = re.search(r"CYCLES total=(\d+) per_case=(\d+)", log)
    return {"errors": int(m.group(1)), "words": int(m.group(2)), "timeout": "timeout" in log,
            "cycles_per_case": int(cyc.group(2)) if cyc else None,
            "mismatches": [ln for ln in log.splitlines() if ln.startswith("MISMATCH")], "log": log,
            "manifest": manifest}


def expected_words(manifest: dict) -> int:
    """Words the bench must compare: 8 per position, 19 per case (see tb_ncc_engine.v)."""
    ports = {p["name"]: p for p in manifest["ports"]}
    n, r = ports["score"]["shape"][0], ports["score"]["shape"][1]
    return n * (8 * r * r + 19)


def cycles_formula(t: int, w: int, steps: int) -> int:
    """Cycles per case of ncc_engine's header comment (in_valid and pos_ready held high)."""
    rs = 2 + 4 * steps
    r = w - t + 1
    return t * t + 1 + (rs + 2) + w * w + r * r * (t + 1 + 1 + (rs + 2) + 4) + 10 + 1


@pytest.mark.parametrize("name", GOLDEN_NCC)
def test_golden_ncc_set_replays_bit_exact(name, tmp_path):
    res = run_bench(GOLDEN_DIR / name, tmp_path)
    assert not res["timeout"]
    assert res["errors"] == 0, res["mismatches"][:5]
    assert res["words"] == expected_words(res["manifest"])  # nothing skipped
