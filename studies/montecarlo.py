"""Monte Carlo over seeds: per-run table, average NEES over time with its 95 % band, summary.

:func:`run_monte_carlo` flies the runs of ``visinav descend --runs R`` through
:func:`studies.runner.run_tasks` (parallel over the cores, resumable; each run is a
:func:`studies.landing.landing_task`) and writes their table, summary and figure. The
average NEES of an n-dimensional block over R runs is compared with the two-sided 95 % band
``[χ²_{Rn}(0.025)/R, χ²_{Rn}(0.975)/R]`` (Bar-Shalom et al. 2001, 5.4.2).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from estimator import nees_band

from .descend import TRAJECTORY_COLUMNS
from .io import read_csv


def task_dir(task: dict) -> tuple[Path, str]:
    """(absolute directory of a run's files, the same relative to the output directory).

    A task names its directory relative to the output directory (``"dir"``; the runner hands
    the output directory as ``"root"``), so records hold paths that survive a resume from
    another working directory. ``"out"`` (an absolute or working-directory path) still works.
    """
    if "dir" in task:
        rel = str(task["dir"])
        return Path(task.get("root") or ".") / rel, rel
    return Path(task["out"]), str(task["out"])


def result_path(root, rel) -> Path:
    """A path a result recorded relative to the output directory ``root`` (absolute ones as is)."""
    p = Path(rel)
    return p if p.is_absolute() or root is None else Path(root) / p


def summarize(records: list[dict], root=None) -> dict:
    """Per-run rows, medians and the NEES-over-time statistics of the finished runs (their
    trajectories are read relative to the output directory ``root``)."""
    ok = [r for r in records if r["ok"]]
    rows = []
    for r in ok:
        res = r["result"]["results"]
        ph = {p["name"]: p for p in res["phases"]}
        rows.append({"seed": res["seed"], **{f"{n}_pos": ph[n]["pos_err"] for n in ph},
                     **{f"{n}_vel": ph[n]["vel_err"] for n in ph},
                     "nees_p": res["nees"]["position"], "nees_v": res["nees"]["velocity"],
                     "nees_att": res["nees"]["attitude"], "ml_rejected": res["counts"]["ml_rejected"],
                     "wall_s": res["wall_time_s"]})
    summary = {"runs": len(records), "ok": len(ok), "failed": [{"key": r["key"], "error": r["error"]}
                                                            for r in records if not r["ok"]]}
    if not ok:
        return {"summary": summary, "rows": rows}
    for k in rows[0]:
        if k != "seed":
            vals = np.array([row.get(k, np.nan) for row in rows], float)
            summary[f"median_{k}"] = float(np.nanmedian(vals))
    # NEES over time: runs share the scenario's sample times
    trs = [read_csv(result_path(root, r["result"]["trajectory"])) for r in ok]
    n = min(len(t["t"]) for t in trs)
    t = trs[0]["t"][:n]
    R = len(trs)
    lo, hi = nees_band(3, R)
    nees_t = {}
    for name, col in (("position", "nees_p"), ("velocity", "nees_v"), ("attitude", "nees_att")):
        avg = np.mean([tr[col][:n] for tr in trs], axis=0)
        nees_t[name] = avg
        summary[f"avg_nees_{name}"] = float(np.mean(avg))
        summary[f"frac_in_band_{name}"] = float(np.mean((avg >= lo) & (avg <= hi)))
    summary["nees_band"] = [lo, hi]
    return {"summary": summary, "rows": rows, "nees_t": {"t": t, **nees_t}, "band": (lo, hi)}


def monte_carlo_tasks(cfg, ident: dict, seeds) -> list[dict]:
    """The tasks of a Monte Carlo of ``visinav descend`` (:func:`studies.landing.landing_task`),
    one per seed, keyed by seed and content (:func:`studies.runner.run_key`): the run's files
    live under its key."""
    from fixedpoint.settings import to_dict

    from .runner import run_key

    scenario = ident["scenario"]["path"] if isinstance(ident["scenario"], dict) else ident["scenario"]
    tasks = []
    for s in seeds:
        # the configuration travels as a plain dict: command-line overrides (--noise-model) included
        t = {"scenario": scenario, "frontend": ident["frontend"], "seed": s, "config": to_dict(cfg),
             "figures": False, "identity": ident}
        if ident["frontend"] in ("float", "fixed"):
            t.update(design=ident["design"]["path"] if ident["design"] else None, pipeline=ident["pipeline"])
        key = run_key(f"seed{s:04d}", t)
        t.update(key=key, dir=key)  # the run's files live under its key: never another run's
        tasks.append(t)
    return tasks


def run_monte_carlo(out, cfg, ident: dict, seeds, *, workers=None) -> tuple[list[dict], dict]:
    """Fly (or resume) the landings of ``seeds`` into ``out`` (a directory of runs; one holds one
    configuration, ``ident``: :func:`studies.landing.descend_identity`) and write ``runs.csv``,
    ``nees.png`` and ``summary.json``. Returns (the run records, the summary)."""
    from .io import open_run_dir, savefig_atomic, write_csv_atomic, write_json_atomic
    from .landing import landing_task
    from .runner import claim_out, run_tasks

    out = Path(out)
    open_run_dir(out, "descend-runs")
    # one --out holds one configuration: another one is refused, naming what differs
    claim_out(out, "config.json", ident, "Monte Carlo")
    recs = run_tasks(landing_task, monte_carlo_tasks(cfg, ident, seeds), out, workers=workers, desc="descents")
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
    return recs, s


def nees_figure(nees_t: dict, band, runs: int):
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(3, 1, figsize=(7.5, 6.5), sharex=True)
    for ax, name in zip(axs, ("position", "velocity", "attitude")):
        ax.semilogy(nees_t["t"], nees_t[name], "b-", lw=0.8, label=f"average NEES ({runs} runs)")
        ax.axhline(band[0], color="r", ls="--", lw=0.8, label="95 % band")
        ax.axhline(band[1], color="r", ls="--", lw=0.8)
        ax.axhline(3.0, color="0.5", lw=0.5)
        ax.set_ylabel(f"{name} NEES")
        ax.grid(True, alpha=0.3, which="both")
    axs[0].legend(fontsize=8, loc="upper right")
    axs[-1].set_xlabel("time (s)")
    fig.suptitle(f"Average NEES over {runs} Monte Carlo runs (3 dof per block)", fontsize=10)
    fig.tight_layout()
    return fig


__all__ = ["run_monte_carlo", "monte_carlo_tasks", "summarize", "nees_figure", "task_dir", "TRAJECTORY_COLUMNS"]
