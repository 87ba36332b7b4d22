"""How often the coarse FFT alignment succeeds where a flight needs it (issue 14, item 5).

The coarse step (:class:`frontend.ml_matcher.CoarseAligner`) runs at the start of each ML phase,
while the filter's pose is too uncertain for the NCC windows. This harness measures it on exactly
those images, with exactly the prior the filter has there:

1. :func:`coarse_priors` flies the landing with the oracle front end and records the filter's
   camera-pose estimate (:class:`studies.descend.PoseEstimate`, as the pipeline gets it) for the
   first ``frames_per_phase`` ML images of each phase; those images get *no* measurement (as when
   the coarse step fails on them), so every one of them carries the wide prior of the phase's
   start, and the oracle's MLs afterwards give ML phase 2 the prior a converged ML phase 1 and
   the open-loop gap leave. The landing stops after the last recorded image.
2. :func:`probe_coarse` renders each of those images in a world (any sun, map product, camera
   effects: the priors do not depend on them) and runs the image front end's ML step on it
   (``float`` or ``fixed``, any pipeline configuration), each image on its own (no give-up
   counter), and judges the alignment against the truth.

An alignment is *correct* when the step accepted it (peak and ambiguity rules) and the map point
it then predicts at the image centre is within the NCC search that follows - the 3σ the step
states for itself (``coarse.aligned_sigma_px`` pixels of the map it aligned on), at least
``ml.min_search_px`` pixels of the ML map - of the truth *as the map shows it* (a map product is
shifted from the truth; aligning to it is what the step can do, and the filter carries that shift
as a consider block). The image centre, not the camera position, is judged: the step aligns what
the image shows, and the prior's attitude error (0.3° at 3800 m: 20 m) moves the camera position
it implies without moving the predictions; *confirmed* when in addition the ML step after it passed the
``coarse.min_confirmed`` rule (what the closed loop hands to the filter).

``python -m studies.coarse_probe --help`` runs the table of the issue.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass

import numpy as np

from sim import quaternion as Q

ML_PHASES = ("ml1", "ml2")


class _Done(Exception):
    """Raised by the recorder to stop the landing after the last image it needs."""


@dataclass(frozen=True)
class CoarseFrame:
    """One coarse-alignment image: its event and the filter's pose estimate there."""

    event: object
    estimate: object


class _Recorder:
    """An oracle front end that withholds (and records the estimate of) the first images of each
    ML phase."""

    needs_estimate = True

    def __init__(self, oracle, frames_per_phase: int, stride: int = 1):
        self.oracle = oracle
        self.n = int(frames_per_phase) * int(stride)
        self.stride = int(stride)
        self.noise = oracle.noise
        self.frames: list[CoarseFrame] = []
        self.count = {p: 0 for p in ML_PHASES}

    @staticmethod
    def _phase(ev) -> str:
        return "ml1" if ev.phase == "ml1" else "ml2"

    def ml(self, ev, est):
        ph = self._phase(ev)
        if self.count[ph] < self.n:
            if self.count[ph] % self.stride == 0:
                self.frames.append(CoarseFrame(ev, est))
            self.count[ph] += 1
            if all(c >= self.n for c in self.count.values()):
                raise _Done
            from frontend.oracle import MlMeasurement

            z2 = np.zeros((0, 2))
            return MlMeasurement(z2, np.zeros((0, 3)), z2, np.zeros(0, bool), 1.0)
        return self.oracle.ml(ev)

    def of(self, ev, cid, est):
        return self.oracle.of(ev, cid)

    def end_tracks_with(self, cid):
        return self.oracle.end_tracks_with(cid)


def coarse_priors(world, seed: int = 0, frames_per_phase: int = 8, stride: int = 1) -> list[CoarseFrame]:
    """``frames_per_phase`` ML images of each phase, every ``stride``-th from its first, with the
    filter's pose estimate there (see the module docstring, step 1; the images between them are
    withheld too, so the prior stays that of the phase's start)."""
    from frontend.oracle import OracleFrontend
    from studies.descend import DescendConfig, run_descent

    rec = _Recorder(OracleFrontend(world, DescendConfig().oracle, seed=int(seed)), frames_per_phase, stride)
    try:
        run_descent(world=world, frontend="float", seed=int(seed), image_frontend=rec)
    except _Done:
        pass
    return rec.frames


def drawn_priors(world, events, sigma_p_m: float, sigma_theta_deg: float = 0.02, seed: int = 0) -> list[CoarseFrame]:
    """Coarse frames without a landing: each event's true camera pose with a position error drawn
    from N(0, sigma_p_m² I) and an attitude error from N(0, sigma_theta² I) (rad), the
    estimate's covariance saying so (for tests and quick looks; :func:`coarse_priors` gives the
    filter's own)."""
    from studies.descend import PoseEstimate

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xC0A5]))
    th = math.radians(sigma_theta_deg)
    out = []
    for k, ev in enumerate(events):
        st = world.trajectory.state(ev.t)
        R, p = world.camera.pose(st.q_GtoB, st.p_BinG)
        dth = th * rng.standard_normal(3)
        dR = Q.to_rotation(Q.exp_rotvec(dth))  # exp(-[dth x]): the estimate turned by dth from the truth
        P = np.diag([th ** 2] * 3 + [sigma_p_m ** 2] * 3)
        out.append(CoarseFrame(ev, PoseEstimate(ev.t, k, None, dR @ R, p + sigma_p_m * rng.standard_normal(3), P)))
    return out


def _centre_truth_ne(m, world, t, pixel) -> np.ndarray:
    """North/east (m) at which map ``m`` shows the ground that the image pixel ``pixel`` (the
    image centre) sees under the true pose: the true point moved by the map's displacement there
    (for a pristine map, the true point)."""
    from frontend.pipeline import TruthView

    tv = TruthView(world, t)
    loc = world.local
    g_n = loc.to_ned(tv.backproject(np.asarray(pixel, float)[None, :]))[0]
    if getattr(m, "product", None) is None:
        return g_n[:2]
    # the claimed point c whose map content is the true point g: c <- c - (true(c) - g), iterated
    c_n = g_n.copy()
    for _ in range(20):
        d = loc.to_ned(m.true_G_of(loc.from_ned(c_n[None, :])))[0][:2] - g_n[:2]
        c_n[:2] -= d
        if float(np.hypot(*d)) < 1e-3:
            break
    return c_n[:2]


def _predicted_centre_ne(fe, world, m, R_GtoC, p_CinG) -> np.ndarray:
    """North/east (m) of the map point the front end predicts at the image centre for a pose."""
    from frontend.ml_matcher import predict

    pr = predict(m, world.terrain, fe.K, fe.shape, R_GtoC, p_CinG)
    c, r = pr.centre_map
    return np.asarray(m.pixel_to_ned(np.array([r]), np.array([c])), float).reshape(-1)[:2]


def probe_coarse(world, frames: list[CoarseFrame], kind: str = "float", design=None, config=None,
                 seed: int = 0) -> list[dict]:
    """Run the ML step of the ``kind`` image front end on every coarse frame; one row per image
    (see the module docstring, step 2)."""
    import dataclasses

    from frontend.pipeline import load_pipeline_config, make_frontend

    cfg = load_pipeline_config(config)
    # each image on its own: the give-up counter of a phase would skip images after failures
    cfg = dataclasses.replace(cfg, coarse=dataclasses.replace(cfg.coarse, max_failed_images=0))
    fe = make_frontend(kind, design=design, config=cfg)
    fe.start(world, seed=int(seed))
    rows = []
    for fr in frames:
        ev, est = fr.event, fr.estimate
        fe._coarse_failures = {}  # noqa: SLF001 - independent images
        fe.last_coarse = None
        n_pk = len(fe.ml_peaks)
        meas = fe.ml(ev, est)
        peaks = [float(p) for _, p in fe.ml_peaks[n_pk:]]
        st = fe.image_stats[-1]
        c = fe.last_coarse
        m = world.terrain if ev.phase == "ml1" else world.fine_map
        centre = np.array([0.5 * (fe.shape[1] - 1), 0.5 * (fe.shape[0] - 1)])
        truth_ne = _centre_truth_ne(m, world, ev.t, centre)
        R = np.asarray(est.R_GtoC, float)
        try:
            prior_err = float(np.hypot(*(_predicted_centre_ne(fe, world, m, R, est.p_CinG) - truth_ne)))
        except Exception:  # noqa: BLE001 - an estimate under the terrain has no prediction
            prior_err = float("nan")
        row = {"t": float(ev.t), "alt": float(ev.alt), "phase": "ml1" if ev.phase == "ml1" else "ml2",
               "prior_err_m": prior_err, "coarse_used": c is not None,
               "rejected": {k[len("ml_rejected_"):]: v for k, v in st.items() if k.startswith("ml_rejected_") and v}}
        if c is not None:
            mpp = _map_mpp(fe, m, world, c.map_name)
            tol = max(3.0 * cfg.coarse.aligned_sigma_px * mpp, cfg.ml.min_search_px * m.m_per_px)
            err = float("nan")
            if c.ok:
                err = float(np.hypot(*(_predicted_centre_ne(fe, world, m, R, c.p_CinG) - truth_ne)))
            correct = bool(c.ok and err <= tol)
            row.update(ok=bool(c.ok), reason=c.reason, peak=float(c.peak), ambiguity=float(c.ambiguity),
                       map=c.map_name, map_px=int(c.map_px), template_px=int(c.template_px),
                       hypotheses=int(c.hypotheses), err_m=err, tol_m=tol, correct=correct,
                       confirmed=bool(correct and st.get("coarse_confirmed", 0) == 1), seconds=float(c.seconds))
        row.update(ml_accepted=int(len(meas.uv)), ml_peak_median=float(st.get("ml_peak_median", float("nan"))),
                   ml_peaks=peaks)
        rows.append(row)
    return rows


def _map_mpp(fe, m, world, name: str) -> float:
    """m/px of the map a coarse result names (``coarse``, ``fine``, ``fine/2``, ...)."""
    base, _, f = name.partition("/")
    mm = world.terrain if base == "coarse" else world.fine_map
    return mm.m_per_px * (int(f) if f else 1)


def summarize(rows: list[dict]) -> dict:
    """Counts and rates per phase and overall: images, coarse used, accepted, correct, confirmed."""
    out = {}
    for ph in ML_PHASES + ("all",):
        sel = [r for r in rows if (ph == "all" or r["phase"] == ph) and r.get("coarse_used")]
        n = len(sel)
        out[ph] = {"images": n, "ok": sum(r["ok"] for r in sel), "correct": sum(r["correct"] for r in sel),
                   "confirmed": sum(r["confirmed"] for r in sel),
                   "rate": (sum(r["correct"] for r in sel) / n) if n else float("nan"),
                   "median_peak": float(np.median([r["peak"] for r in sel])) if n else float("nan")}
    return out


# ----------------------------------------------------------------------------------------------
# the table


def scenario_dict(map_scale: float, sun_elevation_deg: float, sun_azimuth_deg: float, camera_effects: bool = True):
    """``load_world`` arguments of the realistic world: map product at ``map_scale``, the
    descent camera's effects (:data:`sim.config.REALISTIC_CAMERA`) and the descent sun."""
    from sim.config import REALISTIC_CAMERA

    cam = dict(REALISTIC_CAMERA) if camera_effects else {}
    cam.update(sun_elevation_deg=float(sun_elevation_deg), sun_azimuth_deg=float(sun_azimuth_deg) % 360.0)
    return {"map_product": {"scale": float(map_scale)}, "camera": cam}


def _designs(kinds, bits_text: str) -> list:
    """(kind, label, design) of each front end to probe: float once, fixed once per preset width."""
    from hdl_models.config import FrontendConfig
    from hdl_models.presets import with_datapath

    bits = [int(b) for b in bits_text.split(",") if b.strip()]
    out = []
    for kind in kinds:
        if kind == "fixed" and bits:
            out.extend(("fixed", f"fixed-{b}", with_datapath(FrontendConfig(), b, "BLOCK_FLOATING_POINT")) for b in bits)
        else:
            out.append((kind, kind, None))
    return out


def main(argv=None) -> int:
    import sim

    ap = argparse.ArgumentParser(prog="python -m studies.coarse_probe", description=__doc__.split("\n\n")[0])
    ap.add_argument("--elevations", default="15,25,30,55", help="descent sun elevations (deg)")
    ap.add_argument("--azimuth-offset", type=float, default=60.0, help="descent sun azimuth minus the map's (deg)")
    ap.add_argument("--map-scales", default="0,1")
    ap.add_argument("--kinds", default="float,fixed")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--frames", type=int, default=8, help="coarse images per ML phase")
    ap.add_argument("--stride", type=int, default=2, help="every this many-th ML image of a phase")
    ap.add_argument("--priors-cache", default=None, help="directory to keep the priors in (pickle)")
    ap.add_argument("--pipeline", default=None, help="pipeline TOML")
    ap.add_argument("--phases", default="ml1,ml2", help="ML phases whose coarse images are probed")
    ap.add_argument("--datapath-bits", default="",
                    help="fixed kinds at these data-path presets (e.g. 16,12,10; block-floating-point FFT); "
                         "default: the default design")
    ap.add_argument("--no-camera-effects", action="store_true")
    ap.add_argument("--out", default=None, help="write the rows as JSON here")
    a = ap.parse_args(argv)
    elevs = [float(x) for x in a.elevations.split(",")]
    scales = [float(x) for x in a.map_scales.split(",")]
    kinds = a.kinds.split(",")
    seeds = [int(x) for x in a.seeds.split(",")]
    designs = _designs(kinds, a.datapath_bits)
    base = sim.scenario_config("realistic")
    az = base.terrain.sun_azimuth_deg + a.azimuth_offset
    results = []
    for seed in seeds:
        # the priors: one landing of the realistic world (map scale 1) per seed, for every map
        # scale and sun (the filter's prior does not depend on the sun; at map scale 0 the
        # oracle-driven landing with the camera's calibration error diverges in ML phase 1, so
        # its ML phase 2 prior would not be the one a working flight has there)
        t0 = time.perf_counter()
        frames = None
        cache = None
        if a.priors_cache:
            import os
            import pickle

            os.makedirs(a.priors_cache, exist_ok=True)
            cache = os.path.join(a.priors_cache, f"priors_s{seed}_n{a.frames}_k{a.stride}"
                                                 f"{'_nocam' if a.no_camera_effects else ''}.pkl")
            if os.path.exists(cache):
                with open(cache, "rb") as f:
                    frames = [CoarseFrame(e, p) for e, p in pickle.load(f)]
        if frames is None:
            w0 = sim.load_world("realistic", seed=seed, **scenario_dict(1.0, 55.0, az, not a.no_camera_effects))
            frames = coarse_priors(w0, seed, a.frames, a.stride)
            if cache:
                with open(cache, "wb") as f:
                    pickle.dump([(fr.event, fr.estimate) for fr in frames], f)
        phases = a.phases.split(",")
        frames = [fr for fr in frames if ("ml1" if fr.event.phase == "ml1" else "ml2") in phases]
        print(f"# seed {seed}: {len(frames)} coarse frames, priors in {time.perf_counter() - t0:.0f} s", flush=True)
        for scale in scales:
            for el in elevs:
                w = sim.load_world("realistic", seed=seed, **scenario_dict(scale, el, az, not a.no_camera_effects))
                for kind, label, design in designs:
                    t0 = time.perf_counter()
                    rows = probe_coarse(w, frames, kind, design=design, config=a.pipeline, seed=seed)
                    s = summarize(rows)
                    pk = [p for r in rows for p in r["ml_peaks"]]
                    results.append({"seed": seed, "map_scale": scale, "sun_elevation_deg": el, "sun_azimuth_deg": az,
                                    "kind": label, "summary": s, "rows": rows})
                    print(f"seed {seed} scale {scale:g} el {el:4.0f} {label:8s}: "
                          + "  ".join(f"{ph} {s[ph]['correct']}/{s[ph]['images']} (ok {s[ph]['ok']}, conf "
                                      f"{s[ph]['confirmed']}, peak {s[ph]['median_peak']:.2f})" for ph in ML_PHASES)
                          + f"  ML NCC median {np.median(pk) if pk else math.nan:.2f}"
                          + f"  [{time.perf_counter() - t0:.0f} s]", flush=True)
                    if a.out:
                        with open(a.out, "w") as f:
                            json.dump(results, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
