"""Replay NCC vector sets through the correlator RTL (hdl_models/rtl/ncc_engine.v) with Icarus.

Every output word of the engine is compared by tb_ncc_engine.v: per-position scores and exact
intermediates, per-case sums, flat count, integer peak, peak score and the 3x3 neighbourhood the
subpixel step reads. The three committed golden sets are replayed by tests/test_rtl.py (the same
bench, vectors.rtl_replay's, which also measures the cycle count against the documented one); here
real-image cases emitted from the model (photographs of scikit-image, shipped with the installed
package) are replayed; edited golden words must fail, handshake
stalls must not matter; the rsqrt unit alone is replayed under five more configurations. The
rsqrt seed ROM is written from hdl_models.units.rsqrt (the model's own table) beside the compiled bench.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests._tools import require_tool

from fixedpoint import Rounding
from fixedpoint.settings import from_dict
from hdl_models.config import FrontendConfig, design_to_dict
from hdl_models.ncc import exact_bits
from vectors.emit import emit_vector_set
from vectors.format import read_vector_set
from vectors.golden import GOLDEN_DIR, golden_specs
from vectors.rtl_replay import (RTL_DIR, have_iverilog, ncc_cycles_formula, ncc_expected_words, replay, replayable,
                                write_lut, write_tb_params)

require_tool(have_iverilog(), "iverilog", "apt-get install iverilog")

pytestmark = pytest.mark.rtl

RTL_FILES = ["fp_requant.v", "ncc_rsqrt.v", "ncc_engine.v", "tb/tb_ncc_engine.v"]
GOLDEN_NCC = ["ncc_small_parabola", "ncc_small_quadratic", "ncc_default"]


def run_bench(set_dir: Path, stall: bool = False, timeout: float = 300.0) -> dict:
    """One set through vectors.rtl_replay.replay (the library's ncc bench: widths, word count and,
    unstalled, the documented cycle count are checked there); errors, words, cycles, mismatches."""
    res = replay(set_dir, timeout, stall=stall)
    return {"errors": res.errors, "words": res.words, "cycles_per_case": res.cycles_per_case,
            "mismatches": res.mismatches, "log": res.log,
            "manifest": json.loads((Path(set_dir) / "manifest.json").read_text())}


def test_every_golden_ncc_set_is_replayed():
    """The golden ncc sets (ncc_default the heavy one, 6400 positions a case) are replayed once,
    by tests/test_rtl.py, which replays every golden set of a stage in rtl_replay.BENCHES through
    this same bench; rtl_replay checks there, besides every word, the engine's widths, that no
    word was skipped and the documented cycle count."""
    assert "ncc" in replayable()
    names = {s.name for s in golden_specs() if s.stage == "ncc"}
    assert names == set(GOLDEN_NCC), names


def test_documented_cycle_counts():
    assert ncc_cycles_formula(21, 100, 1) == 234461  # the header comment of ncc_engine.v
    assert ncc_cycles_formula(9, 24, 1) == 6565


def _rewrite(d: Path, m: dict, entry: dict, lines: list) -> None:
    """Write a port's hex lines back with its sha256 (the set stays self-consistent)."""
    import hashlib

    blob = ("\n".join(lines) + "\n").encode()
    (d / entry["file"]).write_bytes(blob)
    entry["sha256"] = hashlib.sha256(blob).hexdigest()
    (d / "manifest.json").write_text(json.dumps(m))


def _subset(tmp_path, name: str, cases: int) -> Path:
    """The first ``cases`` cases of golden set ``name`` as a set of its own (short replays)."""
    d = tmp_path / f"{name}_{cases}"
    shutil.copytree(GOLDEN_DIR / name, d)
    m = json.loads((d / "manifest.json").read_text())
    for entry in m["ports"]:
        per_case = int(np.prod(entry["shape"][1:]))
        lines = (d / entry["file"]).read_text().splitlines()[:cases * per_case]
        entry["shape"][0] = cases
        _rewrite(d, m, entry, lines)
    m["cases"] = cases
    (d / "manifest.json").write_text(json.dumps(m))
    return d


def test_replay_with_stalls(tmp_path):
    """in_valid gaps and pos_ready back-pressure (seeded) do not change a word."""
    res = run_bench(_subset(tmp_path, "ncc_small_parabola", 8), stall=True)
    assert res["errors"] == 0, res["mismatches"][:5]
    assert res["words"] == ncc_expected_words(res["manifest"])
    assert res["cycles_per_case"] > ncc_cycles_formula(9, 24, 1)  # the stalls did happen


@pytest.mark.parametrize("port,case,index", [("score", 1, 17), ("den_t", 2, 0), ("num", 0, 255)])
def test_one_changed_word_fails_the_replay(tmp_path, port, case, index):
    """A golden output edited consistently (sha256 fixed too) is caught by the RTL comparison."""
    d = _subset(tmp_path, "ncc_small_quadratic", 3)
    m = json.loads((d / "manifest.json").read_text())
    entry = next(p for p in m["ports"] if p["name"] == port)
    per_case = int(np.prod(entry["shape"][1:]))
    lines = (d / entry["file"]).read_text().splitlines()
    i = case * per_case + index
    lines[i] = format(int(lines[i], 16) ^ 1, f"0{(entry['word'] + 3) // 4}x")
    _rewrite(d, m, entry, lines)
    res = run_bench(d)
    assert res["errors"] >= 1
    assert any(f"port {port} case {case} index {index} " in ln for ln in res["mismatches"]), res["mismatches"]


# ---------------------------------------------------------------------------------------------
# real-image cases: scikit-image photographs (installed with the package), emitted from the model


REAL_T, REAL_W = 11, 32

#: ncc sections of the real-image sets. Only the default arithmetic: each other configuration
#: costs a numba compile of the model (about 13 s of CPU); other rsqrt units are replayed by
#: test_rsqrt_unit_matches_the_model below, other score formats by the cocotb test.
REAL_CONFIGS = {"real_default": {}}


def _gray(name: str) -> np.ndarray:
    import skimage.data

    img = getattr(skimage.data, name)()
    return img if img.ndim == 2 else img[..., 0]


def real_image_inputs() -> dict:
    """Templates [N, 11, 11] and windows [N, 32, 32] cut from real photographs.

    Exact cut-outs (peak score about 1.0, the rounding limit), a cut-out with sensor noise and a
    gain, a template at the window's corner (peak on the map's edge: no neighbours on either
    axis), a template from elsewhere (no match, negative scores), the flat white margin of a
    scanned page (flat windows) and a flat template (all scores 0).
    """
    rng = np.random.default_rng(1601)
    T, W = REAL_T, REAL_W
    cases = []  # (image, window row, col, template row, col in the window, or None: elsewhere)
    for name, r, c, tr, tc in [("coins", 40, 60, 9, 14), ("gravel", 200, 300, 5, 3), ("clock", 120, 150, 0, 0),
                               ("astronaut", 100, 220, 21, 21), ("moon", 300, 250, 13, 8),
                               ("camera", 60, 200, 17, 2)]:
        img = _gray(name)
        w = img[r:r + W, c:c + W]
        cases.append((w, w[tr:tr + T, tc:tc + T].copy()))
    # noise and gain on a cut-out of the coins
    w, t = cases[0]
    noisy = np.clip(np.round(t * 1.1 - 12 + rng.normal(0, 3, t.shape)), 0, 255).astype(np.uint8)
    cases.append((w, noisy))
    # a template from another part of the image: no match
    cam = _gray("camera")
    cases.append((cam[300:300 + W, 100:100 + W], cam[20:20 + T, 400:400 + T].copy()))
    # the white margin of a scanned page: its rows 16..31 at columns 328..359 are one grey level,
    # so the 11 x 11 patches inside them are flat windows (they score 0)
    page = _gray("page")
    cases.append((page[10:10 + W, 328:328 + W], page[60:60 + T, 100:100 + T].copy()))
    # a flat template
    cases.append((_gray("brick")[0:W, 0:W], np.full((T, T), 117, np.uint8)))
    windows = np.stack([c[0] for c in cases]).astype(np.int64)
    templates = np.stack([c[1] for c in cases]).astype(np.int64)
    return {"template": templates, "window": windows}


def _design(ncc_overrides: dict) -> FrontendConfig:
    d = design_to_dict(FrontendConfig())
    sec = {**d["ncc"], "template_size": REAL_T, "window_size": REAL_W}
    for k, v in ncc_overrides.items():
        sec[k] = {**sec[k], **v} if isinstance(v, dict) else v
    d["ncc"] = sec
    return from_dict(FrontendConfig, d)


@pytest.fixture(scope="module")
def real_sets(tmp_path_factory):
    base = tmp_path_factory.mktemp("ncc_real")
    inputs = real_image_inputs()
    out = {}
    for name, ov in REAL_CONFIGS.items():
        path, status = emit_vector_set("ncc", base / name, design=_design(ov), inputs=inputs)
        out[name] = (Path(path), status)
    return out


def test_real_image_cases_cover_the_corners(real_sets):
    """The cases do what real_image_inputs says (so the replays below test those paths)."""
    status = real_sets["real_default"][1]
    assert status["flat_windows"] > 0 and status["flat_templates"] == 1
    vs = read_vector_set(real_sets["real_default"][0])
    peak, ps, score = vs.data["peak"], vs.data["peak_score"], vs.data["score"]
    cut = [(9, 14), (5, 3), (0, 0), (21, 21), (13, 8), (17, 2)]  # the exact cut-outs' positions
    assert [tuple(p) for p in peak[:6]] == cut
    assert (ps[:6] >= (1 << 14) - 4).all()  # exact matches score 1.0 to the rsqrt's accuracy
    assert tuple(peak[2]) == (0, 0) and tuple(peak[3]) == (21, 21)  # peaks on both corners of the map
    assert score.min() < -(1 << 12)  # and clearly negative scores
    assert (score[-1] == 0).all()  # the flat template


@pytest.mark.parametrize("name", list(REAL_CONFIGS))
def test_real_image_cases_replay_bit_exact(real_sets, name, tmp_path):
    res = run_bench(real_sets[name][0])
    assert res["errors"] == 0, res["mismatches"][:5]
    assert res["words"] == ncc_expected_words(res["manifest"])
    steps = res["manifest"]["config"]["rsqrt"]["newton_steps"]
    assert res["cycles_per_case"] == ncc_cycles_formula(REAL_T, REAL_W, steps)


# ---------------------------------------------------------------------------------------------
# the rsqrt unit alone, under rsqrt configurations the golden sets do not use


RSQRT_CONFIGS = [(10, 1, 20, "HALF_UP"), (8, 2, 18, "HALF_EVEN"), (12, 0, 16, "TRUNCATE"), (6, 3, 24, "HALF_AWAY"),
                 (2, 4, 12, "HALF_UP")]


def rsqrt_inputs(xw: int, count: int, seed: int = 7) -> np.ndarray:
    """Denominator-like integers in [1, 2**xw): every power of two and its neighbours (the
    normalizer's and ROM's edges), then log-uniform random values."""
    rng = np.random.default_rng(seed)
    edges = sorted({v for p in range(xw) for v in ((1 << p) - 1, 1 << p, (1 << p) + 1) if 1 <= v < (1 << xw)})
    rand = np.exp2(rng.uniform(0, xw, count - len(edges))).astype(np.int64)
    return np.clip(np.concatenate([np.array(edges, np.int64), rand]), 1, (1 << xw) - 1)


@pytest.mark.parametrize("lut_bits,steps,frac,rounding", RSQRT_CONFIGS)
def test_rsqrt_unit_matches_the_model(tmp_path, lut_bits, steps, frac, rounding):
    from hdl_models.units.rsqrt import RsqrtConfig, rsqrt

    xw = exact_bits(21 * 21)["den"][1]  # the default design's denominators
    cfg = RsqrtConfig(lut_bits, steps, frac, Rounding[rounding])
    x = rsqrt_inputs(xw, 1500)
    y, k = rsqrt(x, 0, cfg)
    assert y.min() > 0 and int(y.max()) < (1 << (frac + 2)) and k.max() < 256
    for name, v, bits in (("x", x, xw), ("y", y, frac + 2), ("k", k, 8)):
        (tmp_path / f"{name}.hex").write_text("".join(format(int(a), f"0{(bits + 3) // 4}x") + "\n" for a in v))
    lut = write_lut(tmp_path / "lut.hex", lut_bits, frac)
    exe = tmp_path / "tb.vvp"
    params = {"COUNT": len(x), "XW": xw, "L": lut_bits, "STEPS": steps, "F": frac, "ROUND": int(Rounding[rounding]),
              "LUT_FILE": f'"{lut}"'}
    mems = [(name, f"{name}.hex", bits, len(x)) for name, bits in (("x", xw), ("y", frac + 2), ("k", 8))]
    cmd = ["iverilog", "-g2005", "-Wall", "-s", "tb_ncc_rsqrt", "-o", str(exe), *write_tb_params(tmp_path, params, mems)]
    cmd += [str(RTL_DIR / f) for f in ("fp_requant.v", "ncc_rsqrt.v", "tb/tb_ncc_rsqrt.v")]
    comp = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert comp.returncode == 0, comp.stderr
    run = subprocess.run(["vvp", "-n", str(exe), f"+dir={tmp_path}"], capture_output=True, text=True, timeout=120)
    m = re.search(r"RESULT errors=(\d+) words=(\d+)", run.stdout)
    assert m, run.stdout[-500:]
    assert int(m.group(1)) == 0, [ln for ln in run.stdout.splitlines() if ln.startswith("MISMATCH")][:5]
    assert int(m.group(2)) == 2 * len(x)


def test_the_rsqrt_unit_golden_sets_replay_through_ncc_rsqrt():
    """The registry's rsqrt unit sets (``visinav vectors replay``): the NEWTON ones through
    tb_ncc_rsqrt, every y and k; the DIGIT_RECURRENCE one is refused (no RTL)."""
    from vectors.golden import golden_specs
    from vectors.rtl_replay import RtlError, replay

    specs = {s.name: s for s in golden_specs() if s.stage == "rsqrt"}
    for name in ("rsqrt_newton", "rsqrt_newton_narrow"):
        res = replay(specs[name].directory)
        assert res.ok and res.words == 2 * 2 * 256, (name, res.mismatches[:3])
    with pytest.raises(RtlError, match="no RTL to replay"):
        replay(specs["rsqrt_digit_recurrence"].directory)
