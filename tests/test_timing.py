"""Timing and resource models: closed forms, the frame budget, published figures, bad designs.

The FFT core's numbers are checked against the closed forms of its architecture (a streaming core
takes one sample per clock: N cycles per transform, N**2 / P per 2-D pass); the frame budget
against its own parts; the published figures of :data:`hdl_models.timing.PUBLISHED` against the
model; every unbuildable design must raise a WorkbenchError that names the field.
"""

import json
import math
from dataclasses import replace

import pytest

from fixedpoint.errors import WorkbenchError
from fixedpoint.settings import from_dict
from hdl_models.config import FrontendConfig, design_to_dict, load_design
from hdl_models.fft_config import FFTArch, FFTConfig, FFTMatchConfig, FFTScaling
from hdl_models.platform import DEVICES, DesignError, PlatformConfig
from hdl_models.resources import bram18_for, dsp_per_product
from hdl_models.timing import PUBLISHED, compare_published, frontend_timing
from hdl_models.timing_fft import CoreArch, core_timing, fft2_timing, fft_match_timing
from hdl_models.timing_image import ncc_timing, warp_timing
from studies.cli import main

PLAT = PlatformConfig()


def design(**sections) -> FrontendConfig:
    """The default design with some fields of some sections overridden: design(platform={...})."""
    d = design_to_dict(FrontendConfig())
    for sec, values in sections.items():
        d[sec] = {**d[sec], **values}
    return from_dict(FrontendConfig, d)


# -- FFT core closed forms ------------------------------------------------------------------------
@pytest.mark.parametrize("n", [8, 64, 256, 1024, 4096])
@pytest.mark.parametrize("scaling", list(FFTScaling))
def test_streaming_core_takes_one_sample_per_clock(n, scaling):
    cfg = FFTConfig(size=n, scaling=scaling)
    m, L = n.bit_length() - 1, PLAT.fft_stage_pipeline
    c = core_timing(cfg, PLAT, CoreArch.PIPELINED_STREAMING)
    assert c.frame_cycles == n  # continuous frames: N samples in, N out, per N clocks
    delays = m * n if scaling == FFTScaling.BLOCK_FLOATING_POINT else n - 1
    assert c.latency == n + delays + m * L
    assert c.transform_cycles == c.latency + n
    assert c.frames(5) == 4 * n + c.transform_cycles
    assert c.bit_exact


@pytest.mark.parametrize("n", [64, 1024, 4096])
def test_burst_cores_closed_forms(n):
    m, L = n.bit_length() - 1, PLAT.fft_stage_pipeline
    cfg = FFTConfig(size=n, arch=FFTArch.RADIX2_BURST)
    r2 = core_timing(cfg, PLAT)
    assert r2.arch is CoreArch.RADIX2_BURST
    assert r2.frame_cycles == n + m * (n // 2 + L) + n  # load, m stages of N/2 butterflies, unload
    assert r2.latency == n + m * (n // 2 + L)
    r4 = core_timing(cfg, PLAT, CoreArch.RADIX4_BURST)
    assert r4.frame_cycles == n + math.ceil(m / 2) * (n // 4 + L) + n
    assert not r4.bit_exact  # rounds once per two radix-2 stages: other bits
    # one butterfly engine: 4 products (1 DSP each at 18 x 18); radix-4: 3 complex multipliers
    assert r2.resources.dsp == 4 and r4.resources.dsp == 12


@pytest.mark.parametrize("cores", [1, 2, 4])
def test_2d_fft_is_two_passes_of_n_squared_over_p(cores):
    plat = replace(PLAT, fft_cores=cores)
    cfg = FFTConfig(size=1024)
    t = fft2_timing(cfg, plat, external=True)
    c = t.core
    per_pass = (1024 // cores - 1) * 1024 + c.transform_cycles
    assert [p.cycles for p in t.passes] == [per_pass, per_pass]
    assert t.cycles == 2 * per_pass
    # N**2 / P per pass, plus one core transform of pipeline fill
    assert abs(t.cycles - 2 * 1024 ** 2 / cores) <= 2 * c.transform_cycles


def test_fft_match_passes_follow_the_closed_forms():
    fm = FFTMatchConfig()
    t = fft_match_timing(fm, PLAT, external=True)
    N, T = 1024, 128
    c = core_timing(fm.fft, PLAT)
    K = N - T + 1
    cyc = [p.cycles for p in t.passes]
    lat = PLAT.dsp_pipeline + 2
    assert cyc[0] == (T - 1) * N + c.transform_cycles  # the template's 128 non-zero rows only
    assert cyc[1] == (N - 1) * N + c.transform_cycles + lat
    assert cyc[2] == (N - 1) * N + c.transform_cycles + lat
    assert cyc[3] == (N - 1) * N + c.transform_cycles
    assert cyc[4] > K * K and cyc[4] - K * K < 50 and cyc[5] - K * K < 10
    full = fft_match_timing(fm, replace(PLAT, fft_skip_zero_rows=False), external=True)
    assert full.passes[0].cycles == (N - 1) * N + c.transform_cycles


def test_real_fft_match_runs_half_the_frames():
    """fft_match.real_fft: T/2 row pairs (+ the split's frame buffer), N/2 + 1 bins forward and
    inverse, the pairs of the K rows read (+ the pack's frame buffer); the spectra memories hold
    the half plane; the score passes do not change."""
    fm = FFTMatchConfig(real_fft=True)
    t = fft_match_timing(fm, PLAT, external=True)
    full = fft_match_timing(FFTMatchConfig(), PLAT, external=True)
    N, T = 1024, 128
    c = core_timing(fm.fft, PLAT)
    K = N - T + 1
    lat = PLAT.dsp_pipeline + 2
    cyc = [p.cycles for p in t.passes]
    assert cyc[0] == (T // 2 - 1) * N + c.transform_cycles + N
    assert cyc[1] == cyc[2] == (N // 2 + 1 - 1) * N + c.transform_cycles + lat
    assert cyc[3] == (math.ceil(K / 2) - 1) * N + c.transform_cycles + N
    assert cyc[4:] == [p.cycles for p in full.passes[4:]]
    assert 0.6 < t.cycles / full.cycles < 0.7

    def spectrum_bits(e):  # (external memory: the bits of the stored spectra)
        return sum(i.ext_bits for i in e.resources.items if "spectrum" in i.what)
    assert spectrum_bits(t) * 1024 == spectrum_bits(full) * 513 > 0


# -- the frame budget ------------------------------------------------------------------------
def test_default_design_frame_budget_is_the_sum_of_its_parts():
    d = FrontendConfig()
    rep = frontend_timing(d)
    plat = d.platform
    core = rep.row("fft core (pipelined_streaming, N=1024)")
    assert core.interval == 1024 and core.ops_per_s == pytest.approx(150e6 / 1024)
    match = rep.row("fft_match (M=1024, T=128)")
    assert match.interval == sum(p["cycles"] for p in match.parts)
    warp = rep.row("warp template (21x21)")
    ncc = rep.row("ncc ML (21 in 100)")
    assert warp.interval == 21 * 21 and ncc.interval == 100 * 100
    pre = rep.row("warp pre-align (128x128)")
    f = 150e6
    t_fft = pre.latency / f + match.interval / f
    t_of = warp.latency / f + 49 * ncc.interval / f + ncc.latency / f
    t_ml = warp.latency / f + 79 * ncc.interval / f + ncc.latency / f
    assert rep.frame_s == pytest.approx(max(t_fft, pre.latency / f + t_of) + t_ml, rel=1e-12)
    assert rep.frame_hz == pytest.approx(1 / rep.frame_s)
    assert [v[0] for v in rep.verdicts()] == [5.0, 20.0]
    assert all(ok for _, ok, _ in rep.verdicts())  # 26 Hz: the paper's 5-20 Hz is reachable
    assert rep.memory == "external"  # four 1024 x 1024 x 36-bit buffers do not fit 890 BRAM18
    assert rep.resources.dsp <= DEVICES[plat.device].dsp


def test_sequential_schedule_is_slower_and_is_the_plain_sum():
    d = design(platform={"schedule": "SEQUENTIAL"})
    rep = frontend_timing(d)
    rows = {r.name: r for r in rep.rows}
    f = 150e6
    pre, match = rows["warp pre-align (128x128)"], rows["fft_match (M=1024, T=128)"]
    w, n = rows["warp template (21x21)"], rows["ncc ML (21 in 100)"]
    expect = (pre.latency + match.interval) / f + 130 * (w.latency + n.latency) / f
    assert rep.frame_s == pytest.approx(expect, rel=1e-12)
    assert rep.frame_s > frontend_timing(FrontendConfig()).frame_s


def test_clock_scales_the_frame_time_and_block_clocks_are_their_own():
    base = frontend_timing(FrontendConfig())
    fast = frontend_timing(design(platform={"clock_mhz": 300.0}, warp={"clock_mhz": 300.0},
                                  ncc={"clock_mhz": 300.0}))
    assert fast.frame_s == pytest.approx(base.frame_s / 2, rel=1e-12)
    # only the FFT engine faster: the warp and the correlator keep their own clock domains
    split = frontend_timing(design(platform={"clock_mhz": 300.0}))
    assert split.row("ncc ML (21 in 100)").clock_mhz == 150.0
    assert any("ncc.clock_mhz = 150 MHz, not platform.clock_mhz = 300 MHz" in n for n in split.notes)
    assert fast.frame_s < split.frame_s < base.frame_s


def test_burst_core_lands_near_the_papers_5_hz():
    rep = frontend_timing(design(fft_match={"fft": {**design_to_dict(FrontendConfig())["fft_match"]["fft"],
                                                     "arch": "RADIX2_BURST"}}))
    # 3.5 two-dimensional transforms of 1024 x 1024 at N + m (N/2 + L) + N per row
    assert 4.0 < rep.frame_hz < 6.0
    verdict = dict((t, ok) for t, ok, _ in rep.verdicts())
    assert verdict == {5.0: True, 20.0: False}


def test_external_memory_bandwidth_stretches_passes():
    slow = frontend_timing(design(platform={"ext_mem_gbyte_s": 0.5}))
    base = frontend_timing(FrontendConfig())
    assert slow.frame_s > 2 * base.frame_s
    assert any("memory bound" in n for n in slow.notes)


def test_small_matcher_buffers_go_to_block_ram():
    fm = design_to_dict(FrontendConfig())["fft_match"]
    fm = {**fm, "template_size": 32, "fft": {**fm["fft"], "size": 128}}
    rep = frontend_timing(design(fft_match=fm))
    assert rep.memory == "bram" and rep.ext_bits == 0
    forced = frontend_timing(design(fft_match=fm, platform={"memory": "EXTERNAL"}))
    assert forced.memory == "external" and forced.resources.bram18 < rep.resources.bram18


def test_warp_and_ncc_parallelism():
    w = warp_timing(FrontendConfig().warp, PLAT, 21)
    w3 = warp_timing(replace(FrontendConfig().warp, pixels_per_clock=3), PLAT, 21)
    w4 = warp_timing(replace(FrontendConfig().warp, pixels_per_clock=4), PLAT, 21)
    assert (w.interval, w3.interval, w4.interval) == (441, 147, 21 * 6)  # ceil(21/4) = 6 beats a row
    assert w3.resources.dsp == 3 * w.resources.dsp
    assert any("last beat" in n for n in w4.notes)
    nc = FrontendConfig().ncc
    a = ncc_timing(nc, PLAT)
    b = ncc_timing(replace(nc, positions_per_clock=4), PLAT)
    f9 = ncc_timing(nc, replace(PLAT, ncc_mac_fold=9))
    assert b.interval == 100 * 25 and f9.interval == 9 * 100 * 100
    mac = lambda op: next(i.dsp for i in op.resources.items if i.what.startswith("MAC"))  # noqa: E731
    assert (mac(a), mac(b), mac(f9)) == (441, 4 * 441, 49)


def test_affine_warp_needs_no_divider_products():
    p = warp_timing(FrontendConfig().warp, PLAT, 21)
    a = warp_timing(replace(FrontendConfig().warp, mapping=type(FrontendConfig().warp.mapping).AFFINE), PLAT, 21)
    assert a.resources.dsp == 8 < p.resources.dsp  # four weight products and four tap products per lane
    assert a.latency < p.latency


# -- resources ---------------------------------------------------------------------------------
@pytest.mark.parametrize("wa, wb, a, b, k", [
    (25, 18, 25, 18, 1), (18, 25, 25, 18, 1), (9, 9, 25, 18, 1), (35, 18, 25, 18, 2), (35, 35, 25, 18, 4),
    (27, 18, 25, 18, 2), (27, 18, 27, 18, 1), (32, 26, 25, 18, 4), (26, 26, 25, 18, 4), (18, 18, 18, 18, 1),
])
def test_dsp_per_product(wa, wb, a, b, k):
    assert dsp_per_product(wa, wb, a, b) == k


@pytest.mark.parametrize("depth, width, n", [
    (1024, 18, 1), (1024, 36, 2), (512, 36, 1), (2048, 9, 1), (2048, 8, 1), (16384, 1, 1), (4096, 4, 1),
    (92928, 8, 46), (1024 * 1024, 36, 2048), (0, 8, 0), (1000, 37, 3),
])
def test_bram18_for(depth, width, n):
    assert bram18_for(depth, width) == n


def test_resource_lines_carry_their_formulas():
    rep = frontend_timing(FrontendConfig())
    assert rep.resources.dsp == sum(i.dsp for i in rep.resources.items)
    assert all(i.formula for i in rep.resources.items)
    ncc = rep.engine_resources["ncc"]
    assert ncc["dsp"] >= 441  # the 21 x 21 MAC array


# -- published figures -------------------------------------------------------------------------
def test_published_figures_agree_or_are_consistent():
    got = {c["key"]: c for c in compare_published()}
    assert set(got) == {p.key for p in PUBLISHED}
    for key in ("powerfft_fft2", "powerfft_corr_fixed", "powerfft_corr_update"):
        assert got[key]["ratio"] == pytest.approx(1.0, abs=0.005), got[key]  # same streaming dataflow
    assert 0.9 <= got["mathworks_r22_512"]["ratio"] <= 1.0  # ours a little shallower
    assert 1.0 <= got["mathworks_burst_1024"]["ratio"] <= 1.1  # ours one stage more
    # the JPL system rates are reachable: 10 Hz needs a ninth of our default MAC array
    assert got["jpl_ncc"]["ours"] >= 10 and got["jpl_remap"]["ours"] >= 10
    assert "ncc_mac_fold = 9" in got["jpl_ncc"]["why"]
    nc = replace(FrontendConfig().ncc, template_size=21, window_size=100)
    hz = lambda f: 150e6 / ncc_timing(nc, replace(PLAT, ncc_mac_fold=f)).clocks(100)  # noqa: E731
    assert hz(9) >= 10 > hz(21)
    assert all(c["agree"] for c in got.values())


# -- designs that cannot be built --------------------------------------------------------------
@pytest.mark.parametrize("sections, field", [
    ({"platform": {"clock_mhz": 0.0}}, "platform.clock_mhz"),
    ({"platform": {"clock_mhz": -5.0}}, "platform.clock_mhz"),
    ({"platform": {"device": "XC9999"}}, "platform.device"),
    ({"platform": {"fft_cores": 3}}, "platform.fft_cores"),
    ({"platform": {"target_rates_hz": [5.0, 0.0]}}, "platform.target_rates_hz[1]"),
    ({"platform": {"max_utilization": 1.5}}, "platform.max_utilization"),
    ({"platform": {"frame_buffers": 0}}, "platform.frame_buffers"),
])
def test_invalid_platform_values_name_the_field(sections, field):
    with pytest.raises(WorkbenchError, match=field.replace("[", r"\[").replace("]", r"\]")):
        design(**sections)


@pytest.mark.parametrize("sections, field", [
    ({"platform": {"ncc_mac_fold": 4}}, "platform.ncc_mac_fold"),  # 4 does not divide 441
    ({"ncc": {"positions_per_clock": 81}}, "ncc.positions_per_clock"),  # a score row has 80 positions
    ({"ncc": {"positions_per_clock": 2}}, "platform.device XC7K325T has 840 DSP"),  # 2 x 441 MACs
    ({"platform": {"max_utilization": 0.5}}, "max_utilization = 0.5"),
    ({"platform": {"memory": "BRAM"}}, "platform.memory = BRAM"),
    ({"platform": {"device": "XQR5VFX130"}}, "XQR5VFX130 has 320 DSP"),
    ({"warp": {"pixels_per_clock": 64}}, "warp.pixels_per_clock = 64 exceeds"),
    ({"platform": {"ext_mem_mbyte": 8.0}}, "platform.ext_mem_mbyte"),
])
def test_unbuildable_designs_raise_naming_the_field(sections, field):
    with pytest.raises(WorkbenchError, match=field):
        frontend_timing(design(**sections))


def test_more_fft_cores_than_rows_is_refused():
    d = design(platform={"fft_cores": 16, "fft2_per_frame": 1}, fft={"size": 8, "vector_size": 8})
    with pytest.raises(DesignError, match="platform.fft_cores = 16 does not divide the 8 rows of fft"):
        frontend_timing(d)


def test_butterfly_sum_wider_than_the_dsp_post_adder_is_refused():
    fm = design_to_dict(FrontendConfig())["fft_match"]
    fm = {**fm, "fft": {**fm["fft"], "input": "s30.29", "twiddle_width": 24}}
    with pytest.raises(DesignError, match=r"fft_match\.fft\.input: .* 55-bit butterfly sum; the DSP post-adder"):
        frontend_timing(design(fft_match=fm))


def test_over_budget_message_names_the_biggest_block():
    with pytest.raises(DesignError) as exc:
        frontend_timing(design(ncc={"positions_per_clock": 2}))
    msg = str(exc.value)
    assert "ncc 9" in msg and "positions_per_clock" in msg  # ncc ~958 DSP, the remedy names its field


# -- the command ---------------------------------------------------------------------------------
def test_rate_prints_table_and_verdict(capsys):
    assert main(["rate"]) == 0
    out = capsys.readouterr().out
    assert "fft core (pipelined_streaming, N=1024)" in out and "1,024" in out
    assert "target 5 Hz: MEETS" in out and "target 20 Hz: MEETS" in out
    assert "achievable image rate: 26." in out
    assert "radix2_burst" in out and "radix4_burst" in out


def test_rate_json_matches_the_model(capsys):
    assert main(["rate", "--json", "--published"]) == 0
    d = json.loads(capsys.readouterr().out)
    rep = frontend_timing(FrontendConfig())
    assert d["frame"]["hz"] == pytest.approx(rep.frame_hz)
    assert d["blocks"][0]["cycles_per_op"] == 1024
    assert [t["meets"] for t in d["targets"]] == [True, True]
    assert d["resources"]["dsp"] == rep.resources.dsp and d["device"]["name"] == "XC7K325T"
    assert len(d["published"]) == len(PUBLISHED)


def test_rate_reads_the_design_file(tmp_path, capsys):
    f = tmp_path / "d.toml"
    f.write_text('[platform]\nclock_mhz = 75.0\ntarget_rates_hz = [5.0, 20.0, 30.0]\n'
                 '[warp]\nclock_mhz = 75.0\n[ncc]\nclock_mhz = 75.0\n')
    assert main(["rate", "--config", str(f), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    base = frontend_timing(FrontendConfig())
    assert d["frame"]["hz"] == pytest.approx(base.frame_hz / 2)
    assert [t["meets"] for t in d["targets"]] == [True, False, False]
    assert load_design(f).platform.clock_mhz == 75.0


@pytest.mark.parametrize("toml, fragment", [
    ("[platform]\nclock_mhz = 0\n", "platform.clock_mhz"),
    ("[platform]\nncc_mac_fold = 5\n", "platform.ncc_mac_fold"),
    ("[platform]\nbogus = 1\n", "platform.bogus"),
])
def test_rate_bad_design_is_one_line_and_exit_2(tmp_path, capsys, toml, fragment):
    f = tmp_path / "bad.toml"
    f.write_text(toml)
    assert main(["rate", "--config", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err and "Traceback" not in err


def test_timing_refuses_an_rsqrt_algorithm_it_does_not_model():
    """The correlator is costed as its newton unit, the matcher as its digit recurrence: a design
    with the other algorithm is refused, naming the field, not costed as the wrong unit."""
    from hdl_models.contracts.ncc import NCCConfig
    from hdl_models.fft_config import FFTMatchConfig
    from hdl_models.platform import DesignError, PlatformConfig
    from hdl_models.timing_fft import fft_match_timing, map_spectrum_timing
    from hdl_models.timing_image import ncc_timing
    from hdl_models.units.params import RsqrtAlgorithm
    from hdl_models.units.rsqrt import RsqrtConfig

    plat = PlatformConfig()
    ncc_timing(NCCConfig(), plat)
    with pytest.raises(DesignError, match=r"ncc\.rsqrt\.algorithm = digit_recurrence"):
        ncc_timing(NCCConfig(rsqrt=RsqrtConfig(algorithm=RsqrtAlgorithm.DIGIT_RECURRENCE)), plat)
    fft_match_timing(FFTMatchConfig(), plat, external=False)
    bad = FFTMatchConfig(rsqrt_algorithm=RsqrtAlgorithm.NEWTON)
    for f in (fft_match_timing, map_spectrum_timing):
        with pytest.raises(DesignError, match=r"fft_match\.rsqrt_algorithm = newton"):
            f(bad, plat, external=False)
