"""``visinav descend``: one simulated landing (or a Monte Carlo of them) with a chosen front end."""

from __future__ import annotations

import sys

NAME = "descend"
HELP = "fly one simulated landing (or --runs R of them) with the EKF in the loop"
DESCRIPTION = ("Runs the paper's EKF over the simulated descent with measurements from the chosen front "
               "end and writes results.json (Table II rows, NEES, counts), trajectory.csv and PNG figures "
               "in the style of the paper's Figs. 4-8.")


def add_arguments(p):
    p.add_argument("--scenario", default="paper", help="scenario name (paper, short, mars) or TOML file")
    p.add_argument("--frontend", default="oracle", choices=["none", "oracle", "float", "fixed"],
                   help="none: IMU only; oracle: true projections + noise; float/fixed: the image pipeline")
    p.add_argument("--seed", type=int, default=0, help="seed of everything random (default 0)")
    p.add_argument("--runs", type=int, default=1, help="Monte Carlo: R runs with seeds seed..seed+R-1")
    p.add_argument("--config", metavar="FILE.toml", help="descend settings ([descend] table)")
    p.add_argument("--design", metavar="FILE.toml", help="hardware design for --frontend fixed")
    p.add_argument("--pipeline", metavar="FILE.toml",
                   help="image pipeline settings for --frontend float/fixed ([ml], [coarse], [of], [noise], [stages])")
    p.add_argument("--noise-model", metavar="FILE.json",
                   help="measured noise model (visinav-noise/1): the oracle draws from it; float/fixed tell the filter its σ")
    p.add_argument("--characterize", metavar="FILE.json",
                   help="float/fixed: measure the front end's ML/OF noise (all runs) and write it as a noise model")
    p.add_argument("--workers", type=int, default=None, help="parallel runs (default: all cores)")
    p.add_argument("--out", required=True, metavar="DIR")


def run(args):
    from fixedpoint.errors import WorkbenchError

    from studies.descend_cli import load_descend_config

    if args.runs < 1:
        raise WorkbenchError(f"--runs must be >= 1, got {args.runs}")
    if args.runs > 100_000:
        raise WorkbenchError(f"--runs must be at most 100000, got {args.runs}")
    if args.workers is not None and args.workers < 1:
        raise WorkbenchError(f"--workers must be >= 1, got {args.workers}")
    if args.seed < 0:
        raise WorkbenchError(f"--seed must be >= 0, got {args.seed}")
    import sim

    if not str(args.scenario).endswith(".toml") and args.scenario not in sim.SCENARIOS:
        raise WorkbenchError(f"unknown scenario {args.scenario!r} (known: {', '.join(sim.SCENARIOS)})")
    cfg = load_descend_config(args.config)  # validated before any work starts
    image = args.frontend in ("float", "fixed")
    for opt, val in (("--design", args.design), ("--pipeline", args.pipeline), ("--characterize", args.characterize)):
        if val and not image:
            raise WorkbenchError(f"{opt} needs an image front end (--frontend float or fixed), not {args.frontend!r}")
    from pathlib import Path

    if args.noise_model:
        if args.frontend == "none":
            raise WorkbenchError("--noise-model needs a front end that measures (oracle, float or fixed)")
        from frontend.noise_model import NoiseModel

        NoiseModel.load(args.noise_model)  # a bad file fails now, with its name
        if args.frontend == "oracle":
            import dataclasses

            cfg = dataclasses.replace(cfg, oracle=dataclasses.replace(cfg.oracle, noise_model=str(Path(args.noise_model).resolve())))
    image_frontend = _image_frontend(args) if image else None
    if args.runs == 1:
        return _single(args, cfg, image_frontend)
    return _monte_carlo(args, cfg)


def _pipeline_config(args):
    """The pipeline settings of ``--pipeline`` with ``--noise-model`` applied."""
    import dataclasses

    from frontend.pipeline import load_pipeline_config

    pc = load_pipeline_config(args.pipeline)
    if args.noise_model:
        from pathlib import Path

        pc = dataclasses.replace(pc, noise=dataclasses.replace(pc.noise, noise_model=str(Path(args.noise_model).resolve())))
    return pc


def _image_frontend(args):
    try:
        from frontend.pipeline import make_frontend
    except ImportError:
        from fixedpoint.errors import WorkbenchError

        raise WorkbenchError(f"--frontend {args.frontend}: the image pipeline is not part of this build") from None
    return make_frontend(args.frontend, design=args.design, config=_pipeline_config(args))


#: Columns of ``frontend_images.csv`` first (any other per-image statistic follows, sorted).
FRONTEND_COLUMNS = ["t", "alt", "phase", "fe_seconds", "render_seconds", "ml_map", "ml_level", "ml_scale",
                    "ml_sigma3_px", "ml_search_px", "ml_window_px", "ml_corners", "ml_matched", "ml_accepted",
                    "ml_sigma_px", "ml_err_std", "ml_err_rms", "ml_err_max", "ml_outliers", "of_tracked",
                    "of_started", "of_ended", "of_live", "of_sigma_px", "of_err_std", "of_err_rms", "of_err_max"]


def write_frontend_files(out, fe) -> list:
    """``frontend_images.csv`` (one row per image: counts, rejections by reason, errors against the
    truth, times) and ``frontend_errors.npz`` (the raw error rows :mod:`frontend.characterize`
    reads) of an image front end after a run."""
    import csv
    import io
    import math
    from pathlib import Path

    import numpy as np

    from studies.io import write_bytes_atomic

    out = Path(out)
    rows = list(fe.image_stats)
    keys = [c for c in FRONTEND_COLUMNS if any(c in r for r in rows)]
    keys += sorted({k for r in rows for k in r} - set(keys))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for r in rows:
        vals = []
        for k in keys:
            v = r.get(k, "")
            if isinstance(v, float):
                v = "" if not math.isfinite(v) else f"{v:.9g}"
            vals.append(v)
        w.writerow(vals)
    paths = [write_bytes_atomic(out / "frontend_images.csv", buf.getvalue().encode())]
    tab = fe.error_table()
    b = io.BytesIO()
    np.savez_compressed(b, ml=tab["ml"], of=tab["of"])
    paths.append(write_bytes_atomic(out / "frontend_errors.npz", b.getvalue()))
    return paths


def calibrate_with_runs(model, trajectories):
    """The model with its filter σ calibrated by the NEES of the runs that measured it
    (:func:`frontend.characterize.calibrate_filter_sigma`; ``trajectory.csv`` files, with the
    ``frontend_images.csv`` beside them for the σ each run told its filter)."""
    from pathlib import Path

    import numpy as np

    from frontend.characterize import calibrate_filter_sigma
    from studies.io import read_csv

    rows, told = [], []
    for f in trajectories:
        t = read_csv(f)
        rows.append(np.column_stack([t["alt"], t["nees_p"], t["nees_v"], t["nees_att"]]))
        img = Path(f).parent / "frontend_images.csv"
        if img.exists():  # the σ the run told the filter, per image (alt estimated by the front end)
            told.extend(_told_rows(img))
    return calibrate_filter_sigma(model, np.vstack(rows), np.array(told).reshape(-1, 2)) if rows else model


def _told_rows(path):
    import csv

    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            try:
                out.append((float(r["alt"]), float(r["ml_sigma_px"])))
            except (KeyError, ValueError):
                continue
    return out


def _write_characterization(path, error_files, frontend, scenario, seeds, meta_extra=None):
    from pathlib import Path

    from frontend.characterize import load_error_tables, noise_model_from_errors, write_noise_model

    tab = load_error_tables(error_files)
    meta = {"frontend": frontend, "scenario": str(scenario), "seeds": list(seeds), **(meta_extra or {})}
    model = noise_model_from_errors(tab["ml"], tab["of"], meta=meta,
                                    source=f"{frontend} front end, {scenario}, {len(seeds)} run(s)")
    model = calibrate_with_runs(model, [Path(f).parent / "trajectory.csv" for f in error_files])
    write_noise_model(model, path)
    filt = [b.get("sigma_calibrated_px", b.get("sigma_filter_px", s))
            for b, s in zip(model.meta["ml_bins"], model.ml.sigma_px)]
    ml = ", ".join(f"{lo:.0f}-{hi:.0f} m: {s:.3f} ({f:.3f})" for lo, hi, s, f in
                   zip(model.ml.edges[:-1], model.ml.edges[1:], model.ml.sigma_px, filt))
    print(f"noise model ({len(tab['ml'])} ML, {len(tab['of'])} OF errors) -> {path}; ML σ px by altitude "
          f"(σ told to the filter) {ml}")
    return model


def image_descend_task(task: dict) -> dict:
    """One Monte Carlo run with an image front end (module level: picklable for the pool and Dask);
    the same result as :func:`studies.montecarlo.descend_task`, plus the front-end files."""
    from pathlib import Path

    from frontend.pipeline import make_frontend
    from studies.descend_cli import write_descent
    from studies.montecarlo import task_dir

    out, rel = task_dir(task)
    fe = make_frontend(task["frontend"], design=task.get("design"), config=task.get("pipeline"))
    r = write_descent(out, task["scenario"], task["frontend"], task["seed"], task.get("config"),
                      figures=task.get("figures", False), image_frontend=fe)
    write_frontend_files(out, fe)
    return {"results": r, "trajectory": str(Path(rel) / "trajectory.csv")}


def _single(args, cfg, image_frontend):
    from tqdm import tqdm

    from studies.descend_cli import write_descent

    bar = tqdm(total=100, desc=f"descend {args.frontend} seed {args.seed}", unit="%", file=sys.stderr,
               disable=not sys.stderr.isatty(), bar_format="{l_bar}{bar}| {elapsed}<{remaining}")

    def progress(f):
        bar.n = int(100 * f)
        bar.refresh()

    from studies.io import staged_dir

    # the whole directory is assembled aside and put in place at the end: a signal or an error
    # never leaves one seed's trajectory beside another's results, nor a hidden directory
    try:
        with staged_dir(args.out, "descend") as tmp:
            res = write_descent(tmp, args.scenario, args.frontend, args.seed, cfg, image_frontend=image_frontend,
                                progress=progress, figure_workers=True)
            if image_frontend is not None:
                write_frontend_files(tmp, image_frontend)
    finally:
        bar.close()
    td = next(p for p in res["phases"] if p["name"] == "touchdown")
    print(f"{args.frontend} seed {args.seed}: touchdown error {td['pos_err']:.2f} m, {td['vel_err']:.3f} m/s; "
          f"NEES p/v/att {res['nees']['position']:.2f}/{res['nees']['velocity']:.2f}/{res['nees']['attitude']:.2f}; "
          f"{res['wall_time_s']:.1f} s for {res['flight_time_s']:.0f} s of flight -> {args.out}")
    if image_frontend is not None:
        f = res.get("frontend_stats", {})
        mle, ofe, fs = f.get("ml_errors", {}), f.get("of_errors", {}), f.get("frame_seconds", {})
        print(f"front end: {f.get('ml_accepted', 0)} of {f.get('ml_corners', 0)} ML templates accepted, match error "
              f"σ {mle.get('std') or 0:.3f} px; {f.get('of_observations', 0)} OF observations, σ "
              f"{ofe.get('std') or 0:.3f} px; {1e3 * (fs.get('median') or 0):.1f} ms per frame (median)")
        bands = f.get("ml_peak_by_altitude", [])
        if bands:
            print("ML NCC peak (median of accepted) by altitude: " + ", ".join(
                f"{b['alt_lo']:.0f}-{b['alt_hi']:.0f} m {b['median']:.2f} (n {b['n']})" for b in reversed(bands)))
        coarse = f.get("coarse", [])
        if coarse:
            ok = sum(int(c.get("coarse_ok", 0)) for c in coarse)
            print(f"coarse FFT alignment: {ok} of {len(coarse)} images aligned")
    if image_frontend is not None and args.characterize:
        from pathlib import Path

        # from the files in place: the model may be asked for inside --out itself
        _write_characterization(args.characterize, [Path(args.out) / "frontend_errors.npz"], args.frontend,
                                args.scenario, [args.seed], {"design": args.design, "pipeline": args.pipeline})
        if Path(args.characterize).resolve().parent == Path(args.out).resolve():
            from fixedpoint.outdir import write_marker

            write_marker(args.out, "descend")  # the model is the tool's file too: a re-run may replace it
    return 0


def run_identity(args, cfg) -> dict:
    """Everything but the seed that defines one run of ``descend``: scenario, front end, the
    descend settings as used, and for every file a run reads its absolute path and sha256 (the
    content, not the name, is what the run depends on)."""
    from pathlib import Path

    from fixedpoint.settings import to_dict
    from studies.runner import file_digest

    def f(path):
        return None if not path else {"path": str(Path(path).resolve()), "sha256": file_digest(path)}

    scen = args.scenario
    ident = {"scenario": f(scen) if str(scen).endswith(".toml") else scen, "frontend": args.frontend,
             "config": to_dict(cfg), "noise_model": f(args.noise_model),
             "oracle_noise_model": f(cfg.oracle.noise_model) if args.frontend == "oracle" else None}
    if args.frontend in ("float", "fixed"):
        pc = _pipeline_config(args)
        ident.update(design=f(args.design), pipeline=to_dict(pc), pipeline_file=f(args.pipeline),
                     pipeline_noise_model=f(pc.noise.noise_model))
    return ident


def _monte_carlo(args, cfg):
    from pathlib import Path

    from fixedpoint.settings import to_dict
    from studies.io import savefig_atomic, write_csv_atomic, write_json_atomic
    from studies.montecarlo import descend_task, nees_figure, summarize
    from studies.runner import claim_out, run_key, run_tasks

    out = Path(args.out)
    image = args.frontend in ("float", "fixed")
    ident = run_identity(args, cfg)
    from studies.io import open_run_dir

    open_run_dir(out, "descend-runs")
    # one --out holds one configuration: another one is refused, naming what differs
    claim_out(out, "config.json", ident, "Monte Carlo")
    scenario = ident["scenario"]["path"] if isinstance(ident["scenario"], dict) else args.scenario
    tasks = []
    for s in range(args.seed, args.seed + args.runs):
        # the configuration travels as a plain dict: command-line overrides (--noise-model) included
        t = {"scenario": scenario, "frontend": args.frontend, "seed": s, "config": to_dict(cfg),
             "figures": False, "identity": ident}
        if image:
            t.update(design=ident["design"]["path"] if ident["design"] else None, pipeline=ident["pipeline"])
        key = run_key(f"seed{s:04d}", t)
        t.update(key=key, dir=key)  # the run's files live under its key: never another run's
        tasks.append(t)
    recs = run_tasks(image_descend_task if image else descend_task, tasks, out, workers=args.workers,
                     desc="descents")
    mc = summarize(recs, out)
    s = mc["summary"]
    if mc["rows"]:
        keys = list(mc["rows"][0])
        write_csv_atomic(out / "runs.csv", keys, [[row.get(k, float("nan")) for k in keys] for row in mc["rows"]])
    if "nees_t" in mc:
        import matplotlib.pyplot as plt

        fig = nees_figure(mc["nees_t"], mc["band"], s["ok"])
        savefig_atomic(fig, out / "nees.png")
        plt.close(fig)
    write_json_atomic(out / "summary.json", s)
    for f in s["failed"]:
        print(f"run {f['key']} failed: {f['error']}", file=sys.stderr)
    if image and args.characterize:
        ok = [r for r in recs if r["ok"]]
        if ok:
            _write_characterization(args.characterize, [out / r["task"]["dir"] / "frontend_errors.npz" for r in ok],
                                    args.frontend, args.scenario, [r["task"]["seed"] for r in ok],
                                    {"design": args.design, "pipeline": args.pipeline})
    if s["ok"]:
        print(f"{s['ok']} of {s['runs']} runs: median touchdown {s.get('median_touchdown_pos', float('nan')):.2f} m, "
              f"{s.get('median_touchdown_vel', float('nan')):.3f} m/s; average NEES p/v/att "
              f"{s['avg_nees_position']:.2f}/{s['avg_nees_velocity']:.2f}/{s['avg_nees_attitude']:.2f} "
              f"(95% band {s['nees_band'][0]:.2f}..{s['nees_band'][1]:.2f}) -> {out}")
    return 0 if not s["failed"] else 1
