"""Monte Carlo over seeds: per-run table, average NEES over time with its 95 % band, summary.

Runs go through :func:`studies.runner.run_tasks` (parallel over the cores, resumable). The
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


def descend_task(task: dict) -> dict:
    """One run of a Monte Carlo (module level: picklable for the process pool and Dask)."""
    from .descend_cli import write_descent

    out, rel = task_dir(task)
    r = write_descent(out, task["scenario"], task["frontend"], task["seed"], task.get("config"),
                      figures=task.get("figures", False))
    return {"results": r, "trajectory": str(Path(rel) / "trajectory.csv")}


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


__all__ = ["descend_task", "summarize", "nees_figure", "TRAJECTORY_COLUMNS"]
