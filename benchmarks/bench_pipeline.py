"""Per-frame time of the image front end: bit-accurate stages against the same pipeline with float
stages, in the same run; and the LVS-class frame of the three FPGA stages alone.

Front-end frames (the paper scenario's world, images rendered once beforehand and not timed; the
estimate is the true pose with a steady-state covariance, so every frame does the same work):

- ML frame: Harris corners, 80 templates warped to the map frame in one ``warp`` call and
  searched in covariance-sized map windows in one ``ncc`` call, consensus check;
- acquisition ML frame: the same after the FFT pre-alignment, for a horizontal uncertainty of
  80 m (1σ) on the 1 m/px map: a 128 x 128 template warped and correlated with the 512 x 512
  window of the 2x decimated map around the prediction (the map spectrum stored, as the hardware
  keeps it; ``CoarseConfig.preferred_map_px``), then 80 templates in windows sized from the
  alignment's error;
- OF frame: 40 live tracks, their templates warped in one call and searched in one call, new
  corners started;
- whole frame: ML + OF of one image (the 330-230 m overlap of the phases), with and without the
  FFT step. Target: <= 50 ms (20 Hz) fixed, within 1.5x of float.

LVS-class frame (stages alone, as a Mars 2020 LVS frame would load them): ``fft_match`` of a
128 x 128 template in a 1024 x 1024 map window (stored spectrum; and with the map spectrum
computed), ``ncc`` of 100 templates 21 x 21 in 100 x 100 windows, one 1024 x 1024 ``warp``; each
stage alone, and the frame (the three back to back, stored spectrum) timed as one.

Every figure is the best of several runs (the machine is shared; timings are noisy).
"""

from __future__ import annotations

import copy

import numpy as np

try:
    from benchmarks.common import best_time, markdown_table, row
except ImportError:  # run as a script from benchmarks/
    from common import best_time, markdown_table, row


def _estimate(world, ev, sig_h=0.05, sig_v=0.05, sig_th=2e-5):
    from studies.descend import PoseEstimate

    st = world.trajectory.state(ev.t)
    R, p = world.camera.pose(st.q_GtoB, st.p_BinG)
    Rn = world.local.R_GtoN.T
    Pp = Rn @ np.diag([sig_h ** 2, sig_h ** 2, sig_v ** 2]) @ Rn.T
    P = np.zeros((6, 6))
    P[:3, :3] = np.eye(3) * sig_th ** 2
    P[3:, 3:] = Pp
    return PoseEstimate(ev.t, 0, None, R, p, P)


def _frontend_rows(quick: bool, repeat: int) -> list[dict]:
    import sim
    from frontend.pipeline import PipelineConfig, make_frontend

    world = sim.load_world("paper", seed=0)
    evs = world.image_schedule
    ml_ev = min((e for e in evs if e.ml and e.phase != "ml1"), key=lambda e: abs(e.alt - 900.0))
    of_evs = [e for e in evs if e.of][:10]
    times = {}
    for kind in ("fixed", "float"):
        # (truth statistics off: they are the simulator's bookkeeping, not front-end work)
        fe = make_frontend(kind, config=PipelineConfig(truth_stats=False))
        fe.start(world, 0)
        est = _estimate(world, ml_ev)
        # a position uncertainty the NCC windows cannot hold: the FFT step runs (one height)
        acq = _estimate(world, ml_ev, sig_h=80.0, sig_v=1.0)
        fe.ml(ml_ev, est)                      # render, build the pyramid, compile
        fe.ml(ml_ev, acq)                      # compile the FFT path, store the map spectrum
        t_ml = best_time(lambda: fe.ml(ml_ev, est), repeat)
        t_acq = best_time(lambda: fe.ml(ml_ev, acq), max(2, repeat // 2))
        n_ml = fe.image_stats[-1]["ml_corners"]
        last = fe.image_stats[-1]
        coarse = last.get("coarse_map_px"), last.get("coarse_template_px"), last.get("coarse_map"), \
            last.get("ml_window_px")
        for k, e in enumerate(of_evs[:-1]):    # build 40 live tracks
            fe.of(e, k, _estimate(world, e))
        last = of_evs[-1]
        of_est = _estimate(world, last)
        fe._image(last)
        saved = copy.deepcopy(fe.tracker.tracks)

        def of_frame():
            fe.tracker.tracks = copy.deepcopy(saved)
            fe.of(last, len(of_evs), of_est)

        t_copy = best_time(lambda: copy.deepcopy(saved), repeat)
        t_of = max(best_time(of_frame, repeat) - t_copy, 0.0)
        n_of = len(saved)
        times[kind] = {"ml": t_ml, "acq": t_acq, "of": t_of, "n_ml": n_ml, "n_of": n_of, "coarse": coarse}
    fx, fl = times["fixed"], times["float"]
    rows = []
    for key, label in (("ml", f"ML frame, {fx['n_ml']} templates (warp + ncc + Harris + consensus)"),
                       ("acq", f"acquisition ML frame: FFT {fx['coarse'][0]}x{fx['coarse'][0]} / T={fx['coarse'][1]} "
                               f"on map {fx['coarse'][2]} + {fx['n_ml']} templates in "
                               f"{fx['coarse'][3]}x{fx['coarse'][3]}"),
                       ("of", f"OF frame, {fx['n_of']} tracks")):
        rows.append(row(f"{label}, fixed", fx[key], "s", "same pipeline, float stages", fl[key],
                        target="<= 1.5x float", note=f"{1 / fx[key]:.0f} frames/s fixed, {1 / fl[key]:.0f} float"))
    whole_fx, whole_fl = fx["ml"] + fx["of"], fl["ml"] + fl["of"]
    rows.append(row("whole frame ML + OF, fixed", whole_fx, "s", "same pipeline, float stages", whole_fl,
                    target="<= 50 ms (20 Hz), <= 1.5x float",
                    note=f"{1 / whole_fx:.1f} frames/s fixed, {1 / whole_fl:.1f} float"))
    acq_fx, acq_fl = fx["acq"] + fx["of"], fl["acq"] + fl["of"]
    rows.append(row("whole frame FFT + ML + OF, fixed", acq_fx, "s", "same pipeline, float stages", acq_fl,
                    target="<= 50 ms (20 Hz), <= 1.5x float",
                    note=f"{1 / acq_fx:.1f} frames/s fixed, {1 / acq_fl:.1f} float; the FFT step runs only while "
                         f"the pose is very uncertain (first images)"))
    return rows


def _lvs_rows(quick: bool, repeat: int) -> list[dict]:
    from frontend.stages import StageSelection, Stages
    from frontend.warp_ncc_stats import ncc_cases
    from hdl_models.config import FrontendConfig
    from vectors.stages.warp import textured_sources

    rng = np.random.default_rng(0)
    M, T = (256, 64) if quick else (1024, 128)
    src = textured_sources(rng, 1, M)[0]
    tpl = np.ascontiguousarray(src[200 % (M - T):200 % (M - T) + T, 100:100 + T])
    n = 20 if quick else 100
    t, w, _ = ncc_cases(n, seed=0, template=21, window=100)
    H = np.array([[0.92, 0.12, 30.0], [-0.1, 0.95, 20.0], [2e-5, 3e-5, 1.0]])
    out = {}
    for kind in ("fixed", "float"):
        st = Stages(StageSelection(kind), FrontendConfig())
        cfg = st.fft_config(T, M)
        spec = st.map_spectrum(src, cfg)
        st.fft_match(tpl, cfg, spec)
        st.ncc(t, w)
        st.warp(src, H, (M, M), keep_coords=False)
        out[kind] = {
            "fft": best_time(lambda: st.fft_match(tpl, cfg, spec), repeat),
            "fft_cold": best_time(lambda: st.fft_match(tpl, cfg, st.map_spectrum(src, cfg)), max(2, repeat // 2)),
            "ncc": best_time(lambda: st.ncc(t, w), repeat),
            "warp": best_time(lambda: st.warp(src, H, (M, M), keep_coords=False), max(2, repeat // 2)),
        }
        # the frame as the front end runs it: the three stages back to back, timed as one
        out[kind]["frame"] = best_time(lambda: (st.fft_match(tpl, cfg, spec), st.ncc(t, w), st.warp(src, H, (M, M), keep_coords=False)),
                                       2 * repeat)
    fx, fl = out["fixed"], out["float"]
    rows = [
        row(f"LVS fft_match {T}x{T} in {M}x{M} (stored map spectrum), fixed", fx["fft"], "s",
            "frontend.fft_match_ref (numpy FFT)", fl["fft"]),
        row(f"LVS fft_match {T}x{T} in {M}x{M} (map spectrum computed), fixed", fx["fft_cold"], "s",
            "frontend.fft_match_ref (numpy FFT)", fl["fft_cold"]),
        row(f"LVS ncc {n} templates 21x21 in 100x100, fixed", fx["ncc"], "s", "frontend.ncc_ref (float64)", fl["ncc"]),
        row(f"LVS warp {M}x{M}, fixed", fx["warp"], "s", "frontend.warp_ref (float64, numpy)", fl["warp"]),
    ]
    tot_fx, tot_fl = fx["frame"], fl["frame"]
    rows.append(row("LVS-class frame (fft_match + ncc + warp), fixed", tot_fx, "s", "float stages", tot_fl,
                    target="<= 50 ms (20 Hz), <= 1.5x float", note=f"{1 / tot_fx:.1f} frames/s fixed, {1 / tot_fl:.1f} float (stored map spectrum)"))
    return rows


def run(quick: bool = False) -> list[dict]:
    repeat = 3 if quick else 7
    return _frontend_rows(quick, repeat) + _lvs_rows(quick, repeat)


if __name__ == "__main__":
    import sys

    print(markdown_table(run(quick="--quick" in sys.argv)))
