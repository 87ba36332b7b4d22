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

    from studies.landing import load_descend_config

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


def _image_frontend(args):
    try:
        import frontend.pipeline  # noqa: F401
    except ImportError:
        from fixedpoint.errors import WorkbenchError

        raise WorkbenchError(f"--frontend {args.frontend}: the image pipeline is not part of this build") from None
    from studies.landing import make_image_frontend, pipeline_config

    return make_image_frontend(args.frontend, design=args.design, config=pipeline_config(args.pipeline, args.noise_model))


def _characterize(args, error_files, seeds):
    """Write the noise model of ``--characterize`` and print its ML σ by altitude."""
    from studies.landing import write_characterization

    c = write_characterization(args.characterize, error_files, args.frontend, args.scenario, seeds,
                               {"design": args.design, "pipeline": args.pipeline})
    model = c["model"]
    filt = [b.get("sigma_calibrated_px", b.get("sigma_filter_px", s))
            for b, s in zip(model.meta["ml_bins"], model.ml.sigma_px)]
    ml = ", ".join(f"{lo:.0f}-{hi:.0f} m: {s:.3f} ({f:.3f})" for lo, hi, s, f in
                   zip(model.ml.edges[:-1], model.ml.edges[1:], model.ml.sigma_px, filt))
    print(f"noise model ({c['ml_errors']} ML, {c['of_errors']} OF errors) -> {args.characterize}; ML σ px by altitude "
          f"(σ told to the filter) {ml}")
    return model


def _single(args, cfg, image_frontend):
    from tqdm import tqdm

    from studies.landing import write_descent_dir

    bar = tqdm(total=100, desc=f"descend {args.frontend} seed {args.seed}", unit="%", file=sys.stderr,
               disable=not sys.stderr.isatty(), bar_format="{l_bar}{bar}| {elapsed}<{remaining}")

    def progress(f):
        bar.n = int(100 * f)
        bar.refresh()

    try:
        res = write_descent_dir(args.out, args.scenario, args.frontend, args.seed, cfg,
                                image_frontend=image_frontend, progress=progress)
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
        _characterize(args, [Path(args.out) / "frontend_errors.npz"], [args.seed])
        if Path(args.characterize).resolve().parent == Path(args.out).resolve():
            from fixedpoint.outdir import write_marker

            write_marker(args.out, "descend")  # the model is the tool's file too: a re-run may replace it
    return 0


def _monte_carlo(args, cfg):
    from pathlib import Path

    from studies.landing import descend_identity
    from studies.montecarlo import run_monte_carlo

    out = Path(args.out)
    ident = descend_identity(args.scenario, args.frontend, cfg, noise_model=args.noise_model, design=args.design,
                             pipeline=args.pipeline)
    recs, s = run_monte_carlo(out, cfg, ident, range(args.seed, args.seed + args.runs), workers=args.workers)
    for f in s["failed"]:
        print(f"run {f['key']} failed: {f['error']}", file=sys.stderr)
    if args.frontend in ("float", "fixed") and args.characterize:
        ok = [r for r in recs if r["ok"]]
        if ok:
            _characterize(args, [out / r["task"]["dir"] / "frontend_errors.npz" for r in ok],
                          [r["task"]["seed"] for r in ok])
    if s["ok"]:
        print(f"{s['ok']} of {s['runs']} runs: median touchdown {s.get('median_touchdown_pos', float('nan')):.2f} m, "
              f"{s.get('median_touchdown_vel', float('nan')):.3f} m/s; average NEES p/v/att "
              f"{s['avg_nees_position']:.2f}/{s['avg_nees_velocity']:.2f}/{s['avg_nees_attitude']:.2f} "
              f"(95% band {s['nees_band'][0]:.2f}..{s['nees_band'][1]:.2f}) -> {out}")
    return 0 if not s["failed"] else 1
