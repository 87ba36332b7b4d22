"""The co-design study (``visinav study``): which front-end design lands as well as float, at what
FPGA cost and at what matching rate.

For every design of a :class:`~studies.study_config.StudyConfig`, in three steps:

1. **Stage statistics and the closed loop** (independent runs, in parallel): the stage
   statistics of the design's bit-accurate blocks against their float references (2-D FFT SQNR
   of the matcher's core, ``fft_match`` peak agreement, warp error in grey levels, NCC peak
   agreement and score error, subpixel σ), and ``closed_loop_seeds`` landings with rendered
   images and the design's front end in the loop (:mod:`frontend.pipeline`).
2. **Noise characterization**: the closed-loop match errors against the simulator's truth become
   the design's noise model (:mod:`frontend.characterize`: σ, bias, outlier rate and the
   per-image common error vs altitude).
3. **Monte Carlo over rates and latencies**: ``seeds`` landings per (rate, latency) cell with the
   oracle front end drawing the design's *measured* noise (the same seeds for every design:
   common random numbers, so design differences are not seed noise). The hardware models give
   the design's frame rate, latency and DSP/BRAM cost (:func:`hdl_models.timing.frontend_timing`).

Every run goes through :func:`studies.runner.run_tasks` (local processes or Dask, each result
written as it finishes, resume by re-running the same command). :func:`run_study` returns the
``results.json`` content; :mod:`studies.report` writes ``report.md`` and the figures.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from fixedpoint.settings import to_dict

from .io import write_json_atomic
from .runner import keep_workers, run_tasks
from .study_config import DesignSpec, StudyConfig, design_spec, rate_overrides

SCHEMA = "visinav-study/1"
#: the paper's own schedule (ML phase 1 at 3 Hz, phase 2 at 1 Hz) as a rate "cell"
PAPER_RATE = "paper"


# -- cells ---------------------------------------------------------------------------------------
def cells(cfg: StudyConfig) -> list[tuple]:
    """(rate, latency_s) cells of the sweep; rate ``"paper"`` is the scenario's own schedule.

    ``axes``: the paper schedule and every rate at the first latency, and every other latency at
    the paper schedule. ``grid``: every rate (paper included) at every latency.
    """
    rates = [PAPER_RATE, *cfg.rates_hz]
    lat = list(cfg.latencies_s)
    if cfg.sweep == "grid":
        return [(r, l) for l in lat for r in rates]
    return [(r, lat[0]) for r in rates] + [(PAPER_RATE, l) for l in lat[1:]]


def cell_key(design: str, rate, latency: float, seed: int) -> str:
    r = rate if rate == PAPER_RATE else f"{rate:g}Hz"
    return f"mc-{design}-{r}-{latency * 1e3:.0f}ms-s{seed:04d}"


# -- task functions (module level: picklable for the process pool and Dask) ----------------------
def stage_task(task: dict) -> dict:
    """Stage statistics of one fixed design against the float references (seeded): every stage of
    the registry that declares ``stats`` (:mod:`hdl_models.stages`), merged by result key."""
    from hdl_models import stages

    design = design_spec(task["spec"]).build()
    seed, n = int(task["seed"]), int(task["cases"])
    t0 = time.perf_counter()
    out = {}
    for spec in stages.specs():
        if spec.stats:
            out.update(_plain(stages.resolve(spec.stats)(design, seed, n)))
    out["seconds"] = time.perf_counter() - t0
    return out


def loop_task(task: dict) -> dict:
    """One landing with rendered images and the design's front end in the loop
    (:func:`studies.landing.landing_task`); the record names its front-end error rows."""
    from .landing import landing_task

    rec = landing_task(task)
    # relative to the study's directory: a resume from another working directory finds it
    return {"results": _slim(rec["results"]), "errors": str(Path(rec["trajectory"]).with_name("frontend_errors.npz"))}


def oracle_task(task: dict) -> dict:
    """One Monte Carlo landing: the oracle drawing the design's measured noise, at a rate and latency."""
    import dataclasses

    from .descend import DescendConfig, run_descent

    base = DescendConfig()
    from .montecarlo import result_path

    nm = task.get("noise_model") or ""
    nm = str(result_path(task.get("root"), nm)) if nm else ""
    cfg = dataclasses.replace(base, delay_steps=int(task["delay_steps"]), record_every=25,
                              oracle=dataclasses.replace(base.oracle, noise_model=nm))
    rate = task["rate"]
    ov = rate_overrides(None if rate == PAPER_RATE else float(rate))
    ov.update(task.get("overrides") or {})  # a condition's sun and map (studies.conditions)
    run = run_descent(task["scenario"], "oracle", int(task["seed"]), cfg, scenario_overrides=ov)
    from .descend import TRAJECTORY_COLUMNS

    col = {c: i for i, c in enumerate(TRAJECTORY_COLUMNS)}
    tr = run["trajectory"]
    keep = slice(None, None, max(1, len(tr) // 400))  # NEES over time, ~400 samples
    return {"results": _slim(run["results"]),
            "nees_t": {"t": tr[keep, col["t"]].tolist(), "alt": tr[keep, col["alt"]].tolist(),
                       "p": tr[keep, col["nees_p"]].tolist(), "v": tr[keep, col["nees_v"]].tolist(),
                       "att": tr[keep, col["nees_att"]].tolist()}}


def _slim(res: dict) -> dict:
    keep = ("scenario", "frontend", "seed", "phases", "nees", "counts", "wall_time_s", "flight_time_s")
    out = {k: res[k] for k in keep if k in res}
    fs = res.get("frontend_stats")
    if fs:
        out["frontend_stats"] = {k: fs[k] for k in ("ml_corners", "ml_accepted", "ml_errors", "of_observations",
                                                    "of_errors", "frame_seconds", "ml_rejected") if k in fs}
    return out


def _plain(d):
    if isinstance(d, dict):
        return {k: _plain(v) for k, v in d.items()}
    if isinstance(d, (list, tuple)):
        return [_plain(v) for v in d]
    if isinstance(d, (np.floating, np.integer)):
        return d.item()
    if isinstance(d, np.ndarray):
        return d.tolist()
    return d


# -- the hardware side ------------------------------------------------------------------------------
def hardware(spec: DesignSpec) -> dict:
    """Frame rate, latency and resources of a design from the hardware models (the float design is
    costed as the default hardware: it is what a float front end would be built as)."""
    from hdl_models.config import FrontendConfig
    from hdl_models.presets import describe_datapath
    from hdl_models.timing import frontend_timing

    design = spec.build() if spec.frontend == "fixed" else FrontendConfig()
    rep = frontend_timing(design)
    return {"frame_hz": rep.frame_hz, "frame_ms": 1e3 * rep.frame_s, "dsp": rep.resources.dsp,
            "bram18": rep.resources.bram18, "device": rep.device.name,
            "dsp_utilization": rep.resources.dsp / rep.device.dsp,
            "bram18_utilization": rep.resources.bram18 / rep.device.bram18,
            "datapath": describe_datapath(design) if spec.frontend == "fixed" else {"float": "float64 stages"}}


# -- aggregation -------------------------------------------------------------------------------------
def _median(vals):
    a = np.asarray([v for v in vals if v is not None and math.isfinite(v)], float)
    return float(np.median(a)) if a.size else None


def phase_value(res, name, what):
    """Field ``what`` of the phase row ``name`` of one landing's results (None without that row)."""
    for p in res["phases"]:
        if p["name"] == name:
            return p[what]
    return None


def summarize_runs(results: list[dict]) -> dict:
    """Medians over the runs of one cell: touchdown error, Table II rows, NEES."""
    out = {"runs": len(results)}
    if not results:
        return out
    for name in ("touchdown", "end_ml1", "end_ml2", "begin_ml2", "begin_of"):
        out[f"{name}_pos_m"] = _median([phase_value(r, name, "pos_err") for r in results])
        out[f"{name}_vel_mps"] = _median([phase_value(r, name, "vel_err") for r in results])
    for k in ("position", "velocity", "attitude"):
        out[f"nees_{k}"] = float(np.mean([r["nees"][k] for r in results]))
    out["touchdown_pos_each"] = [phase_value(r, "touchdown", "pos_err") for r in results]
    # per seed, for the paired comparisons over common random numbers (studies.stats)
    out["seeds"] = [int(r["seed"]) for r in results]
    out["touchdown_vel_each"] = [phase_value(r, "touchdown", "vel_err") for r in results]
    out["ml_used"] = _median([r["counts"]["ml_used"] for r in results])
    return out


def _loop_summary(results: list[dict]) -> dict:
    out = summarize_runs(results)
    fs = [r.get("frontend_stats", {}) for r in results]
    if fs and fs[0]:
        out["ml_accept_rate"] = _median([f["ml_accepted"] / max(f["ml_corners"], 1) for f in fs])
        out["ml_err_std_px"] = _median([(f.get("ml_errors") or {}).get("std") for f in fs])
        out["of_err_std_px"] = _median([(f.get("of_errors") or {}).get("std") for f in fs])
        out["frame_ms_median"] = _median([1e3 * ((f.get("frame_seconds") or {}).get("median") or math.nan) for f in fs])
    return out


def pareto(points: list[tuple]) -> list:
    """Names of the points (name, cost, error) that no other point beats in both (lower is better)."""
    front = []
    for n, c, e in points:
        if c is None or e is None:
            continue
        if not any((c2 <= c and e2 <= e) and (c2 < c or e2 < e) for _, c2, e2 in points if c2 is not None and e2 is not None):
            front.append(n)
    return front


def verdict(designs: list[dict], reference: str, tolerance: float, cell: str) -> dict:
    """Which designs keep the median touchdown error within ``tolerance`` of the reference in
    ``cell``, and the cheapest of them (fewest DSP slices, then BRAM)."""
    by = {d["name"]: d for d in designs}
    ref = by[reference]["cells"].get(cell, {}).get("touchdown_pos_m")
    rows = []
    for d in designs:
        e = d["cells"].get(cell, {}).get("touchdown_pos_m")
        ok = ref is not None and e is not None and e <= ref * (1 + tolerance)
        rows.append({"name": d["name"], "touchdown_pos_m": e, "ratio": (e / ref) if (ref and e is not None) else None,
                     "within": bool(ok), "dsp": d["hardware"]["dsp"], "bram18": d["hardware"]["bram18"],
                     "frame_hz": d["hardware"]["frame_hz"], "fixed": d["frontend"] == "fixed"})
    ok = [r for r in rows if r["within"] and r["fixed"]]
    best = min(ok, key=lambda r: (r["dsp"], r["bram18"], r["touchdown_pos_m"])) if ok else None
    out = {"cell": cell, "reference": reference, "reference_touchdown_pos_m": ref, "tolerance": tolerance,
           "rows": rows, "cheapest_within": best["name"] if best else None}
    _verdict_uncertainty(out, by, reference, tolerance, cell)
    return out


def _by_seed(c: dict, key: str = "touchdown_pos_each") -> dict:
    return {s: v for s, v in zip(c.get("seeds") or [], c.get(key) or [])}


def _verdict_uncertainty(v: dict, by: dict, reference: str, tolerance: float, cell: str) -> None:
    """Each row's paired comparison with the reference over the cell's common seeds
    (:func:`studies.stats.compare`: the median paired difference as a fraction of the reference's
    median, its bootstrap CI, and within / beyond / cannot tell), the reference's own median with
    its CI, and the cheapest fixed design that the seeds *show* within the tolerance. Nothing is
    added when the cells hold no per-seed values."""
    from .stats import WITHIN, bootstrap_ci, compare, paired_ratio_ci

    refc = by[reference]["cells"].get(cell, {})
    rs = _by_seed(refc)
    if not rs:
        return
    v["reference_ci"] = bootstrap_ci(list(rs.values()))
    for r in v["rows"]:
        ds = _by_seed(by[r["name"]]["cells"].get(cell, {}))
        seeds = sorted(set(rs) & set(ds))
        if not seeds:
            continue
        a, b = [ds[s] for s in seeds], [rs[s] for s in seeds]
        a = [x if x is not None else math.nan for x in a]
        b = [x if x is not None else math.nan for x in b]
        r["paired"] = compare(a, b, tolerance)
        r["ratio_ci"] = paired_ratio_ci(a, b)
        r["touchdown_ci"] = bootstrap_ci(a)
    ok = [r for r in v["rows"] if r["fixed"] and (r.get("paired") or {}).get("verdict") == WITHIN]
    best = min(ok, key=lambda r: (r["dsp"], r["bram18"], r["touchdown_pos_m"])) if ok else None
    v["cheapest_within_resolved"] = best["name"] if best else None


def cell_name(rate, latency: float) -> str:
    r = "paper schedule" if rate == PAPER_RATE else f"{rate:g} Hz"
    return f"{r}, {latency * 1e3:.0f} ms"


# -- the whole study ----------------------------------------------------------------------------------
def run_study(cfg: StudyConfig, out, *, scheduler=None, workers=None, progress: bool = True, log=None) -> dict:
    """Run (or resume) the study into ``out``; returns the ``results.json`` content (also written)."""
    import sys

    import sim

    from .io import open_run_dir
    from .runner import claim_out

    log = log or (lambda m: print(m, file=sys.stderr))
    out = Path(out)
    t0 = time.perf_counter()
    specs = {d.name: d for d in cfg.designs}
    hw = {n: hardware(s) for n, s in specs.items()}  # impossible designs fail here, before any run
    imu_hz = sim.load_world(cfg.scenario, seed=cfg.base_seed).imu.rate_hz
    open_run_dir(out, "study")
    # one --out holds one study: another configuration is refused, naming what differs
    ident = study_identity(cfg)
    claim_out(out, "identity.json", ident, "study")
    write_json_atomic(out / "study.json", {"schema": SCHEMA, "config": _config_dict(cfg)})
    workers = workers or cfg.workers
    # the three phases' runs on the same warm workers (one process start-up, import and kernel
    # load per worker; the worlds stay in their caches), shut down when the study ends
    with keep_workers(warm_worker):
        return _run_phases(cfg, out, t0, specs, hw, imu_hz, workers, scheduler, progress, log)


def warm_worker() -> None:
    """Import, once per worker process, what every study run uses (the simulator, the filter,
    the front end's stages and their numba kernels' modules, matplotlib's file backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import estimator  # noqa: F401
    import frontend.pipeline  # noqa: F401
    import sim  # noqa: F401

    from . import conditions, landing  # noqa: F401


def _run_phases(cfg, out, t0, specs, hw, imu_hz, workers, scheduler, progress, log) -> dict:
    from .montecarlo import result_path
    from .runner import file_digest, run_key

    base_sha = {n: file_digest(s.base) for n, s in specs.items()}
    keys: dict[str, str] = {}  # readable label -> run key (label + hash of the task)

    def add(label, task):
        keys[label] = task["key"] = run_key(label, task)
        return task

    # 1. stage statistics + closed loop
    tasks = []
    for n, s in specs.items():
        if s.frontend == "fixed":
            tasks.append(add(f"stage-{n}", {"kind": "stage", "spec": to_dict(s), "base_sha256": base_sha[n],
                                            "seed": cfg.base_seed, "cases": cfg.stage_cases}))
        for k in range(cfg.closed_loop_seeds):
            seed = cfg.base_seed + k
            t = add(f"loop-{n}-s{seed:04d}", {"kind": "loop", "spec": to_dict(s), "base_sha256": base_sha[n],
                                             "seed": seed, "scenario": cfg.loop_scenario, "figures": k == 0})
            t["dir"] = f"loop/{n}/{t['key']}"  # the run's files under its key: never another run's
            tasks.append(t)
    # the conditions pass's reference landings (oracle, no images) need nothing of the above: they
    # run beside the closed loop (studies.conditions)
    from . import conditions as C

    tasks += C.reference_tasks(cfg, add)
    tasks.sort(key=cost_order)
    recs1 = run_tasks(_dispatch, tasks, out, workers=workers, scheduler=scheduler, desc="stages + closed loop",
                      progress=progress) if tasks else []
    label_of = {k: label for label, k in keys.items()}
    by_key = {label_of[r["key"]]: r for r in recs1}
    failed = [_failure(r) for r in recs1 if not r["ok"]]

    # 2. noise characterization per design
    from frontend.characterize import load_error_tables, noise_model_from_errors, write_noise_model
    from frontend.noise_model import NoiseModelError

    noise, noise_errors = {}, {}
    for n, s in specs.items():
        files = [result_path(out, by_key[f"loop-{n}-s{cfg.base_seed + k:04d}"]["result"]["errors"])
                 for k in range(cfg.closed_loop_seeds) if by_key.get(f"loop-{n}-s{cfg.base_seed + k:04d}", {}).get("ok")]
        if not files:
            noise[n] = None
            continue
        tab = load_error_tables(files)
        try:
            model = noise_model_from_errors(tab["ml"], tab["of"], source=f"study design {n} ({s.frontend}), "
                                            f"{cfg.loop_scenario}, {len(files)} closed-loop run(s)",
                                            meta={"design": n, "runs": len(files)})
        except NoiseModelError as exc:
            # the design's front end matched too little to measure (e.g. a lost coarse alignment):
            # that is its result, reported; no Monte Carlo can honestly stand in for it
            noise[n] = None
            noise_errors[n] = str(exc)
            log(f"design {n}: no noise model ({exc}); its closed-loop landings are its result")
            continue
        from .landing import calibrate_with_runs

        model = calibrate_with_runs(model, [Path(f).parent / "trajectory.csv" for f in files])
        write_noise_model(model, out / "noise" / f"{n}.json")
        noise[n] = f"noise/{n}.json"  # relative to the study's directory

    # 3. Monte Carlo over rates and latencies with the measured noise
    cl = cells(cfg)
    tasks = []
    # seed-major order: consecutive runs share their world (terrain, maps) in a worker's cache
    for k in range(max(cfg.seeds, cfg.sweep_seeds)):
        seed = cfg.base_seed + k
        for n in specs:
            if cfg.closed_loop_seeds and noise[n] is None:
                continue  # no measured noise: its closed loop failed (reported), nothing honest to draw from
            for i, (rate, lat) in enumerate(cl):
                if k >= (cfg.seeds if i == 0 else cfg.sweep_seeds):
                    continue
                # the noise model's content is part of the run: a changed model is another run
                tasks.append(add(cell_key(n, rate, lat, seed), {
                    "kind": "oracle", "design": n, "rate": rate, "latency_s": lat,
                    "delay_steps": int(round(lat * imu_hz)), "seed": seed, "scenario": cfg.scenario,
                    "noise_model": noise[n], "noise_sha256": file_digest(out / noise[n]) if noise[n] else None}))
    # the conditions pass's frames (every design's front end on the same frames) beside the Monte Carlo
    # a design the closed loop lost (no noise measured) flies the easiest condition only
    lost_in_loop = {n for n in specs if cfg.closed_loop_seeds and noise[n] is None}
    tasks.sort(key=cost_order)
    tasks += C.frame_tasks(cfg, specs, base_sha, by_key, add, easiest_only=lost_in_loop)  # condition-major: they share worlds
    recs2 = run_tasks(_dispatch, tasks, out, workers=workers, scheduler=scheduler, desc="Monte Carlo + condition frames",
                      progress=progress)
    failed += [_failure(r) for r in recs2 if not r["ok"]]
    label_of = {k: label for label, k in keys.items()}
    by2 = {label_of[r["key"]]: r for r in recs2}

    # the conditions pass's landings: each design's noise measured in each condition, oracle-drawn
    loop_files = {n: [result_path(out, by_key[f"loop-{n}-s{cfg.base_seed + k:04d}"]["result"]["errors"])
                      for k in range(cfg.closed_loop_seeds) if by_key.get(f"loop-{n}-s{cfg.base_seed + k:04d}", {}).get("ok")]
                  for n in specs}
    cnoise = C.condition_noise_models(cfg, specs, by2, loop_files, out, log, easiest_only=lost_in_loop)
    tasks3 = C.landing_tasks(cfg, specs, cnoise, out, imu_hz, add)
    recs3 = run_tasks(_dispatch, tasks3, out, workers=workers, scheduler=scheduler, desc="condition landings",
                      progress=progress) if tasks3 else []
    failed += [_failure(r) for r in recs3 if not r["ok"]]
    label_of = {k: label for label, k in keys.items()}
    by3 = {label_of[r["key"]]: r for r in recs3}

    designs = []
    for n, s in specs.items():
        stage = by_key.get(f"stage-{n}")
        loops = [by_key[f"loop-{n}-s{cfg.base_seed + k:04d}"]["result"]["results"] for k in range(cfg.closed_loop_seeds)
                 if by_key.get(f"loop-{n}-s{cfg.base_seed + k:04d}", {}).get("ok")]
        cells_out, nees_t = {}, {}
        for rate, lat in cl:
            rs = [by2[k] for k in (cell_key(n, rate, lat, cfg.base_seed + j) for j in range(max(cfg.seeds, cfg.sweep_seeds)))
                  if k in by2]
            ok = [r["result"] for r in rs if r["ok"]]
            c = summarize_runs([r["results"] for r in ok])
            c.update(rate_hz=rate, latency_s=lat, delay_steps=int(round(lat * imu_hz)),
                     achievable=rate == PAPER_RATE or hw[n]["frame_hz"] >= float(rate))
            cells_out[cell_name(rate, lat)] = c
            if rate == PAPER_RATE and lat == cl[0][1] and ok:
                nees_t = _avg_nees(ok)
        designs.append({"name": n, "frontend": s.frontend, "spec": to_dict(s), "hardware": hw[n],
                        "stage_stats": stage["result"] if stage and stage["ok"] else None,
                        "closed_loop": _loop_summary(loops), "noise_model": noise[n],
                        "noise_error": noise_errors.get(n),
                        "noise": _noise_digest(out / noise[n] if noise[n] else None), "cells": cells_out, "nees_t": nees_t})
    ref_cell = cell_name(PAPER_RATE, cl[0][1])
    result = {"schema": SCHEMA, "config": _config_dict(cfg), "designs": designs,
              "cells": [cell_name(r, l) for r, l in cl], "reference_cell": ref_cell,
              "verdict": verdict(designs, cfg.reference, cfg.tolerance, ref_cell),
              "verdict_closed_loop": _loop_verdict(designs, cfg),
              "pareto_dsp": pareto([(d["name"], d["hardware"]["dsp"], d["cells"][ref_cell].get("touchdown_pos_m"))
                                    for d in designs if d["frontend"] == "fixed"]),
              "pareto_bram": pareto([(d["name"], d["hardware"]["bram18"], d["cells"][ref_cell].get("touchdown_pos_m"))
                                     for d in designs if d["frontend"] == "fixed"]),
              "conditions": C.aggregate(cfg, specs, by_key, by2, by3, cnoise),
              "failed": failed, "wall_time_s": time.perf_counter() - t0}
    if cfg.closed_loop_seeds == 0:
        # without closed-loop landings no design's noise is measured: every design draws the same
        # stated noise, so accuracy cannot tell them apart and no design may be called "as good"
        result["verdict"]["cheapest_within"] = None
        result["verdict"]["cheapest_within_resolved"] = None
        result["verdict"]["note"] = ("closed_loop_seeds = 0: every design drew the oracle's stated noise, so the "
                                     "designs differ in cost and rate only; no accuracy verdict")
    write_json_atomic(out / "results.json", result)
    return result


def study_identity(cfg: StudyConfig) -> dict:
    """What defines a study's runs: its configuration (but the number of local workers) and the
    content of every design file it reads."""
    from .runner import file_digest

    d = _config_dict(cfg)
    d.pop("workers", None)
    d["design_files"] = {s.name: file_digest(s.base) for s in cfg.designs if s.base}
    return d


def cost_order(task: dict) -> float:
    """Sort key that runs the longest tasks first (the pool's last minutes then run short ones
    side by side instead of one long one alone): closed loops, then Monte Carlo landings by ML
    rate (a landing's cost grows with its ML updates; the paper's schedule ~2 Hz), then the rest.
    Stable: tasks of one cost keep their seed-major order."""
    if task["kind"] == "loop":
        return -1e9
    if task["kind"] == "oracle":
        return -(2.0 if task["rate"] == PAPER_RATE else float(task["rate"]))
    return 0.0


def _dispatch(task: dict) -> dict:
    from .conditions import frames_task, reference_task

    c0 = time.process_time()
    out = {"stage": stage_task, "loop": loop_task, "oracle": oracle_task, "cond_ref": reference_task,
           "cond_frames": frames_task}[task["kind"]](task)
    # the worker's own CPU time: what the run costs whatever else loads the machine
    out["cpu_s"] = time.process_time() - c0
    return out


def _failure(rec) -> dict:
    t = rec["task"]
    return {"key": rec["key"], "design": t.get("design") or (t.get("spec") or {}).get("name"), "seed": t.get("seed"),
            "kind": t.get("kind"), "error": rec["error"]}


def _avg_nees(ok: list[dict]) -> dict:
    n = min(len(r["nees_t"]["t"]) for r in ok)
    avg = {k: np.mean([r["nees_t"][k][:n] for r in ok], axis=0).tolist() for k in ("p", "v", "att")}
    return {"t": ok[0]["nees_t"]["t"][:n], "alt": ok[0]["nees_t"]["alt"][:n], "runs": len(ok), **avg}


def _noise_digest(path) -> dict | None:
    if not path:
        return None
    from frontend.noise_model import NoiseModel

    m = NoiseModel.load(path)
    return {"ml_edges": list(m.ml.edges), "ml_sigma_px": list(m.ml.sigma_px), "ml_outlier_rate": list(m.ml.outlier_rate),
            "ml_common_px": [m.common_at("ml", 0.5 * (lo + hi) if hi < 1e5 else lo + 1)[0]
                             for lo, hi in zip(m.ml.edges[:-1], m.ml.edges[1:])],
            "of_sigma_px": list(m.of.sigma_px)}


def _loop_verdict(designs, cfg) -> dict | None:
    if cfg.closed_loop_seeds == 0:
        return None
    ref = next(d for d in designs if d["name"] == cfg.reference)["closed_loop"].get("touchdown_pos_m")
    rows = [{"name": d["name"], "touchdown_pos_m": d["closed_loop"].get("touchdown_pos_m"),
             "ratio": (d["closed_loop"].get("touchdown_pos_m") / ref) if ref and d["closed_loop"].get("touchdown_pos_m")
             is not None else None} for d in designs]
    return {"reference_touchdown_pos_m": ref, "rows": rows}


def _config_dict(cfg: StudyConfig) -> dict:
    d = to_dict(cfg)
    d["designs"] = [to_dict(s) for s in cfg.designs]
    return d
