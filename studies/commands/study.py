"""``visinav study``: the co-design study (designs x matching rates x latencies -> accuracy vs cost)."""

from __future__ import annotations

import sys

NAME = "study"
HELP = "the co-design study: front-end designs x matching rates -> landing accuracy vs FPGA cost"
DESCRIPTION = ("Sweeps front-end designs (default: float, and fixed 16/12/10-bit data paths with block-floating-point "
               "and scaled FFTs), ML matching rates and latencies. Per design: stage statistics against the float "
               "references, closed-loop landings with rendered images (which measure the design's noise model), a "
               "Monte Carlo per rate and latency with that noise, and the hardware models' frame rate and DSP/BRAM. "
               "Writes report.md, results.json and PNG figures; re-running the same command resumes.")


def add_arguments(p):
    p.add_argument("--config", metavar="FILE.toml", help="study file ([study] and [[design]] tables; default study)")
    p.add_argument("--quick", action="store_true",
                   help="3 designs, 3 rates, the 120-s short landing, 2 seeds (a few minutes)")
    p.add_argument("--full", action="store_true",
                   help="every rate of 1-20 Hz with 3 seeds per cell and 2 landings per condition (~2x the default)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster (tcp://host:8786) instead of local cores")
    p.add_argument("--workers", type=int, default=None, help="local processes (default: all cores)")
    p.add_argument("--out", required=True, metavar="DIR")


def run(args):
    from fixedpoint.errors import WorkbenchError

    from studies.report import write_report
    from studies.study import run_study
    from studies.study_config import load_study

    if args.workers is not None and args.workers < 1:
        raise WorkbenchError(f"--workers must be >= 1, got {args.workers}")
    cfg = load_study(args.config, quick=args.quick, full=args.full)  # every design is built and judged before any run
    n_d = len(cfg.designs)
    print(f"study: {n_d} designs, {cfg.closed_loop_seeds} closed-loop landing(s) each on '{cfg.loop_scenario}', "
          f"{cfg.seeds} Monte Carlo seed(s) in the reference cell and {cfg.sweep_seeds} in each other on "
          f"'{cfg.scenario}' -> {args.out}", file=sys.stderr)
    res = run_study(cfg, args.out, scheduler=args.scheduler, workers=args.workers)
    paths = write_report(res, args.out)
    v = res["verdict"]
    best = v["cheapest_within"]
    ref = v["reference_touchdown_pos_m"]
    if v.get("note"):
        msg = f"no accuracy verdict ({v['note']})"
    elif best and ref is not None:
        msg = f"cheapest design within {100 * v['tolerance']:.0f} % of {v['reference']} ({ref:.3f} m median touchdown): {best}"
    else:
        msg = f"no fixed design within {100 * v['tolerance']:.0f} % of {v['reference']}"
    print(f"{msg}; report {paths[0]} ({len(paths) - 1} figures), {res['wall_time_s'] / 60:.1f} min")
    for f in res["failed"]:
        print(f"run {f['key']} (design {f['design']}, seed {f['seed']}) failed: {f['error']}", file=sys.stderr)
    return 0 if not res["failed"] else 1
