"""The study across world conditions: under which descent sun and map errors does each front-end
design depart from float?

A condition is a descent sun elevation and a map-error scale (``map_product.scale``: 0 the
pristine map, 1 the published DOQ/SRTM specifications), at the paper's image schedule. The map's
sun is the scenario's (``terrain.sun_*``); the descent sun's azimuth is the map's plus
``sun_azimuth_offset_deg`` (60° by default) in every condition, so that shading always differs
between map and image. A condition sets all three fields explicitly
(:func:`condition_overrides`), so it means the same world whatever the scenario preset's own map
and sun are.

Why not closed-loop landings per design and condition: one landing with rendered images costs 1-2.5
min here, and 7 designs x 6 conditions of them do not fit the study's 15-min budget. The pass is
built instead from the pieces of a landing that a design can change, each measured on the *same*
inputs for every design (common random numbers):

1. **Reference landing** (one per map scale; the oracle front end, which does not render, so the
   sun cannot change it): the filter's covariance of the camera pose at every ML image.
2. **Frames** (per condition, then per design): a fixed, seeded set of ML frames over both ML
   phases - ``condition_coarse_frames`` at the start of each phase, each with the *phase's first*
   prior (the wide one: the coarse FFT alignment runs on them, as it does in a landing whose
   earlier alignments failed), and ``condition_frames`` drawn over the rest of the phase, each with
   the reference landing's prior at that image. Each frame's prior pose error is drawn from its
   covariance with one seeded standard-normal vector per frame - the same vector for every design
   and condition (the covariance differs between map scales). Every design's front end
   (:mod:`frontend.pipeline`, float or bit-accurate stages) renders the same seeded image (the
   render seed is a function of the study seed and the frame only) and matches it from the same
   erroneous pose; its MLs are measured against the simulator's truth. Per frame: ML acceptance
   (accepted / Harris corners; a frame whose alignment failed accepts 0), outlier rate (the
   pipeline's outlier flags among the accepted), σ of the inlier errors and the frame's common
   error (|mean inlier error|, px); per coarse trial: success (the alignment held and at least
   ``coarse.min_confirmed`` MLs confirmed it).
3. **Landings** (per design and condition): ``condition_seeds`` oracle landings in the condition's
   world drawing the noise model measured from that design's frames in that condition
   (:mod:`frontend.characterize`; the OF table from the design's closed-loop landings, which the
   map does not enter), with the same seeds for every design and condition: touchdown error and
   NEES. A design whose coarse alignment failed on every trial of a phase is **lost** in that
   condition (its landing would never acquire the map in that phase): no landing is drawn for it,
   and its touchdown is reported as lost (with n trials a phase whose alignment holds with
   probability p per image is called lost with probability (1 - p)^n, while a closed loop tries
   up to ``coarse.max_failed_images`` images: "lost" reads "none of the n alignments held"). A design that the study's closed loop already lost
   flies the easiest condition's frames only (lost there, that is its first departure; the
   harder conditions are reported as not run).

What this does not measure: errors that grow *through* the loop (a design's worse matches make a
worse prior for its next frame); the frames use the reference landing's prior for every design.
The closed-loop landings of the study (one condition) measure that; the conditions pass says
where the front ends' matching departs.

Departure (:func:`departures`): for each design and each statistic, the paired difference design
- float over the common units (frames, coarse trials or seeds) with its seeded bootstrap CI
(:mod:`studies.stats`); the design *departs* in a condition when that CI lies entirely on the
worse side of zero and its median is beyond the study's tolerance (relative for σ, errors and
NEES; absolute, in fraction points, for rates). Conditions are ordered from easy to hard: map
scale ascending, then sun elevation descending; the report names the first condition at which
each design departs, and by which statistic.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

#: the statistics of a design in a condition: (key, unit, per-what, higher is worse, relative)
STATISTICS = (
    ("ml_accept", "fraction", "frame", False, False),
    ("ml_outlier_rate", "fraction", "frame", True, False),
    ("coarse_success", "fraction", "coarse trial", False, False),
    ("ml_sigma_px", "px", "frame", True, True),
    ("ml_common_px", "px", "frame", True, True),
    ("touchdown_pos_m", "m", "seed", True, True),
    ("touchdown_vel_mps", "m/s", "seed", True, True),
    ("nees_position", "", "seed", True, True),
    ("nees_velocity", "", "seed", True, True),
    ("nees_attitude", "", "seed", True, True),
)
#: statistics of rates: their CI is of the mean over units; the others of the median
RATES = ("ml_accept", "ml_outlier_rate", "coarse_success")
#: a frame needs this many inliers for its σ and common error
MIN_INLIERS = 3
#: an accepted ML is an outlier when its matching error exceeds this many told σ, and 2 px (the
#: pipeline's rule, frontend.pipeline.NoiseConfig.outlier_sigma, on the matching error)
OUTLIER_SIGMA = 5.0
OUTLIER_MIN_PX = 2.0


# -- conditions ----------------------------------------------------------------------------------
def condition_overrides(base_cfg, cond, azimuth_offset_deg: float = 60.0) -> dict:
    """``sim.load_world`` overrides of condition ``cond`` = (sun elevation deg, map scale).

    Sets the descent sun (``camera.sun_elevation_deg``; ``camera.sun_azimuth_deg`` = the map's
    ``terrain.sun_azimuth_deg`` + ``azimuth_offset_deg``, mod 360) and ``map_product.scale``,
    explicitly, so that the condition does not depend on what the scenario preset sets.
    """
    elev, scale = float(cond[0]), float(cond[1])
    az = (float(base_cfg.terrain.sun_azimuth_deg) + float(azimuth_offset_deg)) % 360.0
    return {"camera__sun_elevation_deg": elev, "camera__sun_azimuth_deg": az, "map_product__scale": scale}


def condition_name(cond) -> str:
    """A file-safe name: ``sun55-map0``."""
    return f"sun{cond[0]:g}-map{cond[1]:g}"


def condition_label(cond) -> str:
    return f"sun {cond[0]:g}°, map ×{cond[1]:g}"


def difficulty_order(conds) -> list:
    """Conditions from easy to hard: map-error scale ascending, then sun elevation descending
    (a low sun casts long shadows and changes shading most against the map's)."""
    return sorted((tuple(c) for c in conds), key=lambda c: (c[1], -c[0]))


def world_overrides(scenario: str, cond, azimuth_offset_deg: float) -> dict:
    """The condition's overrides at the paper schedule on the study's 60 Hz camera clock."""
    from sim.config import scenario_config

    from .study_config import rate_overrides

    ov = rate_overrides(None)
    ov.update(condition_overrides(scenario_config(scenario), cond, azimuth_offset_deg))
    return ov


# -- the frame plan ------------------------------------------------------------------------------
def _phase_of(ev) -> str | None:
    if not ev.ml:
        return None
    return "ml1" if ev.phase == "ml1" else "ml2"


def frame_plan(world, n_frames: int, n_coarse: int, seed: int) -> list[dict]:
    """The ML frames of the conditions pass (the same for every condition and design).

    Per ML phase (ml1; ml2 with its OF images): the first ``n_coarse`` ML images, each with the
    prior of the phase's first image (``prior_t``; kind ``coarse``), and ``n_frames`` of the other
    ML images drawn without replacement (seeded), each with its own prior (kind ``track``).

    Returns
    -------
    list of dicts ``i`` (index: the unit of every per-frame statistic), ``t``, ``alt``, ``phase``,
    ``kind``, ``prior_t`` (s), time-ordered within each kind.
    """
    by = {}
    for ev in sorted(world.image_schedule, key=lambda e: e.t):
        ph = _phase_of(ev)
        if ph:
            by.setdefault(ph, []).append(ev)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xF4A3E]))
    plan = []
    for ph in ("ml1", "ml2"):
        evs = by.get(ph, [])
        if not evs:
            continue
        for ev in evs[:n_coarse]:
            plan.append({"t": float(ev.t), "alt": float(ev.alt), "phase": ph, "kind": "coarse", "prior_t": float(evs[0].t)})
        rest = evs[n_coarse:]
        k = min(n_frames, len(rest))
        pick = sorted(rng.choice(len(rest), size=k, replace=False).tolist()) if k else []
        for j in pick:
            ev = rest[j]
            plan.append({"t": float(ev.t), "alt": float(ev.alt), "phase": ph, "kind": "track", "prior_t": float(ev.t)})
    for i, f in enumerate(plan):
        f["i"] = i
    return plan


def prior_draw(seed: int, i: int) -> np.ndarray:
    """The standard-normal vector (6,) of frame ``i``'s prior error: the same for every design and
    condition (common random numbers)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(i), 0xC0D1])).standard_normal(6)


def erroneous_pose(world, t: float, P6, z):
    """A :class:`studies.descend.PoseEstimate` of the camera at ``t`` whose error is ``L z``
    (``L`` the Cholesky factor of ``P6``, the covariance of [δθ_C (rad), p̃_C (m)] as the filter
    keeps it; the attitude error in the JPL convention ``q = δq ⊗ q̂``)."""
    from sim import quaternion as Q

    from .descend import PoseEstimate

    P6 = np.asarray(P6, float)
    P6 = 0.5 * (P6 + P6.T)
    w, V = np.linalg.eigh(P6)
    d = V @ (np.sqrt(np.clip(w, 0.0, None)) * np.asarray(z, float))  # a square root of P6 that never fails
    st = world.trajectory.state(float(t))
    q_true = world.camera.q_GtoC(st.q_GtoB)
    _, p_true = world.camera.pose(st.q_GtoB, st.p_BinG)
    q_est = Q.normalize(Q.product(Q.conjugate(Q.small_angle(d[:3])), q_true))
    return PoseEstimate(float(t), 0, q_est, Q.quat_to_rot_kernel(q_est), p_true + d[3:], P6)


# -- task functions ----------------------------------------------------------------------------------
class _PriorRecorder:
    """The oracle front end of a reference landing, recording the filter's camera-pose
    covariance at each ML image (an image front end's interface, so the descent hands it the
    estimate; the measurements are the oracle's own)."""

    needs_estimate = True

    def __init__(self, cfg):
        self.cfg = cfg
        self.P: dict = {}

    def start(self, world, seed=0):
        from frontend.oracle import OracleFrontend

        self.o = OracleFrontend(world, self.cfg, seed=seed)
        self.noise = self.o.noise

    def ml(self, ev, est):
        self.P[round(float(ev.t), 6)] = np.asarray(est.P, float).copy()
        return self.o.ml(ev)

    def of(self, ev, cid, est):
        return self.o.of(ev, cid)

    def end_tracks_with(self, cid):
        return self.o.end_tracks_with(cid)


def reference_task(task: dict) -> dict:
    """One oracle landing of a map scale's world: the prior covariance of every planned frame."""
    import sim
    from frontend.oracle import OracleConfig

    from .descend import DescendConfig, run_descent

    t0 = time.perf_counter()
    world = sim.load_world(task["scenario"], seed=int(task["seed"]), **task["overrides"])
    plan = frame_plan(world, int(task["frames"]), int(task["coarse_frames"]), int(task["seed"]))
    rec = _PriorRecorder(OracleConfig())
    run = run_descent(task["scenario"], "float", int(task["seed"]), DescendConfig(record_every=25), world=world,
                      image_frontend=rec)
    priors = {}
    for f in plan:
        P = rec.P.get(round(f["prior_t"], 6))
        priors[str(f["i"])] = P.tolist() if P is not None else None
    td = next(p for p in run["results"]["phases"] if p["name"] == "touchdown")
    return {"plan": plan, "priors": priors, "touchdown_pos_m": td["pos_err"], "seconds": time.perf_counter() - t0}


def frames_task(task: dict) -> dict:
    """One design's front end on the planned frames of one condition (see the module docstring)."""
    import sim
    from frontend.pipeline import make_frontend

    from .io import write_bytes_atomic
    from .montecarlo import task_dir
    from .study_config import design_spec

    t0 = time.perf_counter()
    spec = design_spec(task["spec"])
    design = spec.build() if spec.frontend == "fixed" else None
    # every frame is a trial of its own: the front end never gives a phase up here
    fe = make_frontend(spec.frontend, design=design,
                       config={"stages": dict(spec.stages), "coarse": {"max_failed_images": 0}})
    seed = int(task["seed"])
    world = sim.load_world(task["scenario"], seed=seed, **task["overrides"])
    fe.start(world, seed=seed)
    events = {round(float(e.t), 6): e for e in world.image_schedule}
    min_conf = fe.config.coarse.min_confirmed
    frames = []
    for f in task["plan"]:
        P = task["priors"].get(str(f["i"]))
        ev = events.get(round(f["t"], 6))
        row = {"i": f["i"], "kind": f["kind"], "phase": f["phase"], "alt": f["alt"]}
        if P is None or ev is None:
            row["missing"] = True  # no prior recorded (the reference landing saw no such image)
            frames.append(row)
            continue
        est = erroneous_pose(world, f["t"], P, prior_draw(seed, f["i"]))
        n_err, n_match = len(fe.ml_errors), len(fe.ml_match_errors)
        tf = time.perf_counter()
        meas = fe.ml(ev, est)
        r = fe.image_stats[-1]
        n = len(meas.uv)
        corners = int(r.get("ml_corners", 0))
        row.update(corners=corners, accepted=n, accept=(n / corners) if corners else 0.0,
                   coarse_used=int(r.get("coarse_used", 0)),
                   coarse_ok=int(r.get("coarse_ok", 0)), coarse_reason=r.get("coarse_reason", ""),
                   peak_median=r.get("ml_peak_median"), seconds=time.perf_counter() - tf)
        # a coarse trial succeeds when the alignment held and the MLs confirmed it (or, when the
        # prior was narrow enough for no alignment, when as many MLs were accepted)
        row["success"] = int(n >= max(min_conf, 1) and (row["coarse_ok"] or not row["coarse_used"]))
        # the matching's own error (against the true point the map's template shows) decides what
        # is an outlier: against the truth a map product's registration error (metres, the same for
        # every design) would make every ML of an image an "outlier" by the pipeline's rule
        em = np.asarray(fe.ml_match_errors[n_match:], float).reshape(-1, 5)[:, 1:3]
        e = np.asarray(fe.ml_errors[n_err:], float).reshape(-1, 5)[:, 1:3]
        row["outliers"] = 0
        row["outlier_rate"] = None
        if n and len(em) == n and len(e) == n:
            thr = max(OUTLIER_MIN_PX, OUTLIER_SIGMA * float(meas.sigma_px))
            out = ~(np.linalg.norm(em, axis=1) <= thr)
            row["outliers"] = int(out.sum())
            row["outlier_rate"] = row["outliers"] / n
            if int((~out).sum()) >= MIN_INLIERS:
                # σ of the matching (design-dependent), and the image's common error against the
                # truth (the map's error and what the matching shares within the image)
                row["sigma_px"] = float(np.std(em[~out], axis=0).mean())
                row["common_px"] = float(np.linalg.norm(e[~out].mean(axis=0)))
        frames.append(row)
    out, rel = task_dir(task)
    import io

    buf = io.BytesIO()
    tab = fe.error_table()
    np.savez(buf, ml=tab["ml"], of=np.zeros((0, 5)))
    write_bytes_atomic(out / "frontend_errors.npz", buf.getvalue())
    return {"frames": frames, "errors": str(Path(rel) / "frontend_errors.npz"),
            "seconds": time.perf_counter() - t0}


# -- noise models ------------------------------------------------------------------------------------
def lost_phases(frames: list[dict]) -> list[str]:
    """ML phases whose every coarse trial failed: a landing would never acquire the map there."""
    out = []
    for ph in ("ml1", "ml2"):
        tr = [f for f in frames if f["kind"] == "coarse" and f["phase"] == ph and not f.get("missing")]
        if tr and not any(f.get("success") for f in tr):
            out.append(ph)
    return out


def condition_noise_model(ml_rows, of_rows, *, source: str, meta: dict):
    """The noise model of a design in a condition: ML from its frames, OF from its closed loop
    (a stated OF table when the study has no closed-loop landings). Raises NoiseModelError when
    the frames hold too few MLs to characterize."""
    import dataclasses

    from frontend.characterize import noise_model_from_errors
    from frontend.noise_model import NoiseModel
    from frontend.pipeline import PipelineConfig

    of_rows = np.asarray(of_rows, float).reshape(-1, 5)
    stated_of = len(of_rows) < 5
    # without measured OF rows, the ML rows stand in for the call and the OF table is then replaced
    m = noise_model_from_errors(ml_rows, ml_rows if stated_of else of_rows, source=source, meta=meta)
    if stated_of:
        pc = PipelineConfig()
        of = NoiseModel.constant(pc.noise.ml_sigma_px, 0.0, 40.0, of_sigma_px=pc.noise.of_sigma_px * 2 ** pc.of.level).of
        meta2 = dict(m.meta)
        meta2.pop("of_bins", None)
        meta2["of_table"] = "stated (no closed-loop OF errors)"
        m = dataclasses.replace(m, of=of, meta=meta2)
    return m


# -- aggregation --------------------------------------------------------------------------------------
def frame_arrays(frames: list[dict], n_units: int) -> dict:
    """Per-unit arrays (NaN where a unit has no value) of the frame statistics, by plan index."""
    acc = np.full(n_units, np.nan)
    outl = np.full(n_units, np.nan)
    sig = np.full(n_units, np.nan)
    com = np.full(n_units, np.nan)
    coarse = np.full(n_units, np.nan)
    for f in frames:
        if f.get("missing"):
            continue
        i = f["i"]
        if f["kind"] == "coarse":
            coarse[i] = float(f.get("success", 0))
        else:
            acc[i] = float(f.get("accept", 0.0))
            if f.get("outlier_rate") is not None:
                outl[i] = f["outlier_rate"]
        if f.get("sigma_px") is not None:
            sig[i] = f["sigma_px"]
            com[i] = f["common_px"]
    return {"ml_accept": acc, "ml_outlier_rate": outl, "coarse_success": coarse, "ml_sigma_px": sig,
            "ml_common_px": com}


def landing_arrays(results_by_seed: dict, seeds: list[int]) -> dict:
    """Per-seed arrays of the landing statistics (NaN for a seed without a result)."""
    from .study import phase_value

    out = {k: np.full(len(seeds), np.nan) for k in ("touchdown_pos_m", "touchdown_vel_mps", "nees_position",
                                                     "nees_velocity", "nees_attitude")}
    for j, s in enumerate(seeds):
        r = results_by_seed.get(s)
        if r is None:
            continue
        out["touchdown_pos_m"][j] = phase_value(r, "touchdown", "pos_err")
        out["touchdown_vel_mps"][j] = phase_value(r, "touchdown", "vel_err")
        for k in ("position", "velocity", "attitude"):
            out[f"nees_{k}"][j] = r["nees"][k]
    return out


def summarize_condition(arrays: dict, seed: int) -> dict:
    """Per statistic: its point estimate and bootstrap CI (mean for rates, median otherwise)."""
    from .stats import bootstrap_ci

    return {k: bootstrap_ci(v, "mean" if k in RATES else "median", seed=seed) for k, v in arrays.items()}


def departures(per_design: dict, reference: str, conds: list, tolerance: float, seed: int) -> dict:
    """Where each design departs from the reference, condition by condition.

    Parameters
    ----------
    per_design : {design: {condition name: {"arrays": {stat: (units,) array}, "lost": bool}}}
    reference : the reference design's name
    conds : conditions in easy-to-hard order (:func:`difficulty_order`)
    tolerance : the study's tolerance (relative for px, m and NEES; fraction points for rates)

    Returns
    -------
    {design: {"by_condition": {cond name: {stat: compare dict + "departs"}, "lost", "departs": [stats]},
    "first": {"condition", "label", "statistics"} or None}}; the reference itself is omitted.
    """
    from .stats import compare

    ref = per_design[reference]
    out = {}
    for name, dd in per_design.items():
        if name == reference:
            continue
        byc = {}
        first = None
        for c in conds:
            cn = condition_name(c)
            mine, theirs = dd.get(cn), ref.get(cn)
            if mine is None or theirs is None:
                continue
            row = {}
            dep = []
            for key, _unit, _per, worse_high, relative in STATISTICS:
                a = mine["arrays"].get(key)
                b = theirs["arrays"].get(key)
                if a is None or b is None:
                    continue
                cmp = compare(a, b, tolerance, higher_is_worse=worse_high, relative=relative,
                              stat="mean" if key in RATES else "median", seed=seed)
                d = cmp["diff"]
                cmp["departs"] = bool(cmp["significant"] and d["est"] is not None and d["est"] > tolerance)
                row[key] = cmp
                if cmp["departs"]:
                    dep.append(key)
            if mine.get("lost") and not theirs.get("lost"):
                dep.insert(0, "lost")
            byc[cn] = {"stats": row, "lost": bool(mine.get("lost")), "reference_lost": bool(theirs.get("lost")),
                       "departs": dep}
            if dep and first is None:
                first = {"condition": cn, "label": condition_label(c), "statistics": dep}
        out[name] = {"by_condition": byc, "first": first}
    return out



# -- the pass inside run_study --------------------------------------------------------------------------
def _ref_label(cfg, scale: float) -> str:
    return f"cref-map{scale:g}-s{cfg.base_seed:04d}"


def _ref_condition(cfg, scale: float):
    # the reference landing of a map scale flies the world of its first condition (the oracle
    # does not render: the sun does not change it)
    return next(c for c in cfg.conditions if c[1] == scale)


def reference_tasks(cfg, add) -> list[dict]:
    """One reference landing per map scale of the conditions (``add(label, task)`` keys it)."""
    tasks = []
    for scale in sorted({c[1] for c in cfg.conditions}):
        tasks.append(add(_ref_label(cfg, scale), {
            "kind": "cond_ref", "scenario": cfg.scenario, "seed": cfg.base_seed,
            "overrides": world_overrides(cfg.scenario, _ref_condition(cfg, scale), cfg.sun_azimuth_offset_deg),
            "frames": cfg.condition_frames, "coarse_frames": cfg.condition_coarse_frames}))
    return tasks


def _frames_label(cn: str, design: str) -> str:
    return f"cframes-{cn}-{design}"


def frame_tasks(cfg, specs: dict, base_sha: dict, by_key: dict, add, easiest_only=()) -> list[dict]:
    """Every design on every condition's frames (condition-major: a worker's consecutive tasks
    share the condition's world in its cache). Designs in ``easiest_only`` (those the study's
    closed loop already lost) get the easiest condition's frames only: where a design is lost in
    the easiest condition, that is its first departure, and the harder ones cannot change it."""
    from fixedpoint.settings import to_dict

    tasks = []
    for k, c in enumerate(difficulty_order(cfg.conditions)):
        ref = by_key.get(_ref_label(cfg, c[1]))
        if not ref or not ref.get("ok"):
            continue  # its failure is reported; the condition has no frames
        cn = condition_name(c)
        for n, s in specs.items():
            if k > 0 and n in easiest_only:
                continue
            t = add(_frames_label(cn, n), {
                "kind": "cond_frames", "spec": to_dict(s), "base_sha256": base_sha[n], "seed": cfg.base_seed,
                "scenario": cfg.scenario, "condition": cn,
                "overrides": world_overrides(cfg.scenario, c, cfg.sun_azimuth_offset_deg),
                "plan": ref["result"]["plan"], "priors": ref["result"]["priors"]})
            t["dir"] = f"cond/{cn}/{n}/{t['key']}"
            tasks.append(t)
    return tasks


def condition_noise_models(cfg, specs: dict, by2: dict, loop_files: dict, out, log, easiest_only=()) -> dict:
    """Per design and condition: the measured noise model (``noise/cond/<condition>/<design>.json``)
    or why there is none (lost: a phase's coarse alignment never held; too few MLs; a failed run).

    Returns {design: {condition name: {"noise_model": path relative to ``out`` or None, "lost": bool,
    "lost_phases": [...], "error": str or None, "frames": [...] or None}}}.
    """
    from frontend.characterize import load_error_tables, write_noise_model
    from frontend.noise_model import NoiseModelError

    from .montecarlo import result_path

    out = Path(out)
    res = {}
    for n, s in specs.items():
        of_rows = load_error_tables(loop_files[n])["of"] if loop_files.get(n) else np.zeros((0, 5))
        res[n] = {}
        for k, c in enumerate(difficulty_order(cfg.conditions)):
            cn = condition_name(c)
            rec = by2.get(_frames_label(cn, n))
            e = {"noise_model": None, "lost": False, "lost_phases": [], "error": None, "frames": None,
                 "not_run": False}
            res[n][cn] = e
            if k > 0 and n in easiest_only:
                e["not_run"] = True
                e["error"] = "not run: the study's closed loop lost this design, so it flies the easiest condition only"
                continue
            if rec is None:
                e["error"] = "no frames (its reference landing failed)"
                continue
            if not rec["ok"]:
                e["error"] = "its frames run failed"
                continue
            frames = rec["result"]["frames"]
            e["frames"] = frames
            e["lost_phases"] = lost_phases(frames)
            if e["lost_phases"]:
                # a landing never gets past a phase whose alignment never holds: lost, not drawn
                e["lost"] = True
                e["error"] = f"coarse alignment failed on every trial of {', '.join(e['lost_phases'])}"
                continue
            with np.load(result_path(out, rec["result"]["errors"])) as z:
                ml_rows = np.asarray(z["ml"], float).reshape(-1, 5)
            try:
                m = condition_noise_model(ml_rows, of_rows, source=f"study design {n} ({s.frontend}), condition {cn}, "
                                          f"{len(frames)} frames", meta={"design": n, "condition": cn,
                                                                         "frames": len(frames)})
            except NoiseModelError as exc:
                e["lost"] = True
                e["error"] = f"too few MLs to measure its noise ({exc})"
                log(f"design {n}, condition {cn}: no noise model ({exc}); lost")
                continue
            rel = f"noise/cond/{cn}/{n}.json"
            write_noise_model(m, out / rel)
            e["noise_model"] = rel
    return res


def _landing_label(design: str, cn: str, seed: int) -> str:
    return f"cmc-{design}-{cn}-s{seed:04d}"


def landing_tasks(cfg, specs: dict, cnoise: dict, out, imu_hz: float, add) -> list[dict]:
    """``condition_seeds`` oracle landings per design and condition with a noise model (seed-major:
    the same seeds for every design and condition)."""
    from sim.config import scenario_config

    from .runner import file_digest
    from .study import PAPER_RATE

    base = scenario_config(cfg.scenario)
    lat = float(cfg.latencies_s[0])
    tasks = []
    for k in range(cfg.condition_seeds):
        seed = cfg.base_seed + k
        for c in difficulty_order(cfg.conditions):
            cn = condition_name(c)
            for n in specs:
                nm = cnoise[n][cn]["noise_model"]
                if not nm:
                    continue
                tasks.append(add(_landing_label(n, cn, seed), {
                    "kind": "oracle", "design": n, "rate": PAPER_RATE, "latency_s": lat,
                    "delay_steps": int(round(lat * imu_hz)), "seed": seed, "scenario": cfg.scenario,
                    "noise_model": nm, "noise_sha256": file_digest(Path(out) / nm), "condition": cn,
                    "overrides": condition_overrides(base, c, cfg.sun_azimuth_offset_deg)}))
    return tasks


def aggregate(cfg, specs: dict, by_key: dict, by2: dict, by3: dict, cnoise: dict) -> dict:
    """The ``results.json`` part of the conditions pass: per design and condition the statistics
    with their CIs, and the departures from the reference (see the module docstring)."""
    order = difficulty_order(cfg.conditions)
    seeds = [cfg.base_seed + k for k in range(cfg.condition_seeds)]
    plan = None
    per, table = {}, {}
    for n in specs:
        per[n], table[n] = {}, {}
        for c in order:
            cn = condition_name(c)
            ref = by_key.get(_ref_label(cfg, c[1]))
            if not ref or not ref.get("ok"):
                continue
            plan = plan or ref["result"]["plan"]
            e = cnoise[n][cn]
            if e.get("not_run"):
                table[n][cn] = {"stats": None, "lost": False, "not_run": True, "lost_phases": [], "error": e["error"],
                                "noise_model": None, "landings": 0, "frames": 0, "coarse_reasons": []}
                continue
            frames = e["frames"] or []
            arrays = frame_arrays(frames, len(ref["result"]["plan"]))
            lr = {}
            for s in seeds:
                r = by3.get(_landing_label(n, cn, s))
                if r and r["ok"]:
                    lr[s] = r["result"]["results"]
            arrays.update(landing_arrays(lr, seeds))
            per[n][cn] = {"arrays": arrays, "lost": e["lost"]}
            summ = summarize_condition(arrays, cfg.base_seed)
            table[n][cn] = {"stats": summ, "lost": e["lost"], "lost_phases": e["lost_phases"], "error": e["error"],
                            "noise_model": e["noise_model"], "landings": len(lr),
                            "frames": sum(1 for f in frames if not f.get("missing")),
                            "coarse_reasons": sorted({f.get("coarse_reason") or "" for f in frames
                                                      if f["kind"] == "coarse" and not f.get("success")} - {""})}
    deps = departures(per, cfg.reference, order, cfg.tolerance, cfg.base_seed) if cfg.reference in per else {}
    kinds = {}
    for f in plan or []:
        kinds[f"{f['phase']} {f['kind']}"] = kinds.get(f"{f['phase']} {f['kind']}", 0) + 1
    return {"order": [condition_name(c) for c in order], "labels": {condition_name(c): condition_label(c) for c in order},
            "conditions": [list(c) for c in order], "sun_azimuth_offset_deg": cfg.sun_azimuth_offset_deg,
            "plan": kinds, "seeds": seeds, "reference": cfg.reference, "tolerance": cfg.tolerance,
            "designs": table, "departures": deps}
