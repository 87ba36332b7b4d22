"""``report.md`` and the figures of a co-design study (from the ``results.json`` content).

Figures (PNG, beside the report):

* ``landing_error_vs_wordlength.png``: median touchdown position and velocity error vs data-path
  width, one line per FFT scaling, the float design as a band of ±tolerance;
* ``error_vs_rate.png``: median touchdown error vs ML matching rate, per design, with the rates a
  design's hardware cannot reach drawn hollow;
* ``pareto.png``: accuracy against DSP slices and against BRAM18, Pareto front joined;
* ``stage_stats.png``: FFT SQNR, warp error and subpixel σ per design;
* ``nees.png``: average NEES over the descent of the reference design with its 95 % band.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .io import savefig_atomic, write_bytes_atomic  # noqa: E402

FIGURES = ("landing_error_vs_wordlength.png", "error_vs_rate.png", "pareto.png", "stage_stats.png", "nees.png")


def _f(v, fmt="{:.2f}", none="–"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return fmt.format(v)


def _bits(d):
    b = d["spec"].get("datapath_bits")
    return b if b is not None else (None if d["frontend"] == "float" else "base")


def _scaling(d):
    if d["frontend"] == "float":
        return "float"
    return (d["hardware"]["datapath"].get("fft.scaling") or "").replace("BLOCK_FLOATING_POINT", "BFP")


def write_report(res: dict, out) -> list[Path]:
    """Write ``report.md`` and every figure into ``out``; returns the paths."""
    out = Path(out)
    paths = [_fig_wordlength(res, out), _fig_rate(res, out), _fig_pareto(res, out), _fig_stages(res, out),
             _fig_nees(res, out)]
    paths = [p for p in paths if p is not None]
    md = render_markdown(res, [p.name for p in paths])
    paths.insert(0, write_bytes_atomic(out / "report.md", md.encode()))
    return paths


def render_markdown(res: dict, figures: list[str]) -> str:
    cfg = res["config"]
    v = res["verdict"]
    ref_cell = res["reference_cell"]
    designs = res["designs"]
    L = []
    L.append("# Co-design study: front-end designs, matching rate and landing accuracy\n")
    L.append(f"Scenario `{cfg['scenario']}`; {cfg['seeds']} Monte Carlo seed(s) in the reference cell *{ref_cell}* "
             f"and {cfg['sweep_seeds']} in every other cell (seeds from {cfg['base_seed']}, the same for every design: "
             f"common random numbers), {cfg['closed_loop_seeds']} closed-loop "
             f"landing(s) per design with rendered images (`{cfg['closed_loop_scenario'] or cfg['scenario']}`) whose match "
             f"errors are the design's measured noise model. Reference design `{v['reference']}`, tolerance "
             f"{100 * v['tolerance']:.0f} %. Wall time {res['wall_time_s'] / 60:.1f} min.\n")
    L.append("## Answer\n")
    ref = v["reference_touchdown_pos_m"]
    if v.get("note"):
        L.append(f"**No accuracy verdict**: {v['note']}.\n")
    elif v["cheapest_within"]:
        best = next(r for r in v["rows"] if r["name"] == v["cheapest_within"])
        L.append(f"**The cheapest design whose median touchdown error stays within {100 * v['tolerance']:.0f} % of "
                 f"`{v['reference']}` ({_f(ref, '{:.3f}')} m) is `{best['name']}`**: {_f(best['touchdown_pos_m'], '{:.3f}')} m "
                 f"(×{_f(best['ratio'], '{:.3f}')}), {best['dsp']} DSP slices, {best['bram18']} BRAM18, "
                 f"{best['frame_hz']:.1f} Hz frame rate ({ref_cell}).\n")
    else:
        L.append(f"No fixed design keeps the median touchdown error within {100 * v['tolerance']:.0f} % of "
                 f"`{v['reference']}` ({_f(ref, '{:.3f}')} m) in the cell {ref_cell}.\n")
    L.append(f"Pareto front of the fixed designs (touchdown error vs DSP): {', '.join(f'`{n}`' for n in res['pareto_dsp'])}; "
             f"vs BRAM18: {', '.join(f'`{n}`' for n in res['pareto_bram'])}.\n")
    if res.get("failed"):
        L.append(f"**{len(res['failed'])} run(s) failed** (the other results are kept; re-run the same command to retry):\n")
        for f in res["failed"]:
            L.append(f"- `{f['key']}` (design `{f['design']}`, seed {f['seed']}): {f['error']}")
        L.append("")

    L.append("## Designs\n")
    L.append("| design | data path | FFT scaling | DSP | BRAM18 | frame rate (Hz) | touchdown (m) | ×ref | "
             f"within {100 * v['tolerance']:.0f} % | touchdown vel (m/s) | NEES p / v / att |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    vrow = {r["name"]: r for r in v["rows"]}
    for d in designs:
        c = d["cells"].get(ref_cell, {})
        r = vrow[d["name"]]
        td = _f(c.get('touchdown_pos_m'), '{:.3f}')
        if c.get("touchdown_pos_m") is None and d["closed_loop"].get("touchdown_pos_m") is not None:
            td = f"lost ({d['closed_loop']['touchdown_pos_m']:.0f} m in the closed loop)"
        L.append(f"| `{d['name']}` | {_bits(d) or 'float64'} | {_scaling(d)} | {d['hardware']['dsp']} | "
                 f"{d['hardware']['bram18']} | {d['hardware']['frame_hz']:.1f} | {td} | "
                 f"{_f(r['ratio'], '{:.3f}')} | {'yes' if r['within'] else 'no'} | {_f(c.get('touchdown_vel_mps'), '{:.4f}')} | "
                 f"{_f(c.get('nees_position'))} / {_f(c.get('nees_velocity'))} / {_f(c.get('nees_attitude'))} |")
    L.append(f"\nTouchdown errors are medians over the Monte Carlo seeds in the cell *{ref_cell}*, with the oracle "
             "drawing each design's measured noise; DSP/BRAM and frame rate from `hdl_models.timing` "
             "(`visinav rate`). The float design is costed as the default hardware.\n")
    for d in designs:
        if d.get("noise_error"):
            L.append(f"- `{d['name']}`: no noise model could be measured from its closed loop ({d['noise_error']}); "
                     "it has no Monte Carlo cells and does not qualify. See its closed-loop rows below.")
    if any(d.get("noise_error") for d in designs):
        L.append("")

    L.append("## Stage statistics (bit-accurate vs float reference)\n")
    L.append("| design | FFT 1024² SQNR (dB) | FFT overflows | fft_match peak = float | warp ≤ 1 grey level | "
             "warp max err | NCC score max err | NCC peak = float | subpixel σ fixed / float (px) |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for d in designs:
        s = d["stage_stats"]
        if not s:
            L.append(f"| `{d['name']}` | reference | | | | | | | |")
            continue
        L.append(f"| `{d['name']}` | {s['fft_sqnr_db']:.1f} | {s['fft_overflows']} | "
                 f"{100 * s['fft_match_agree_rate']:.0f} % of {s['fft_match_cases']} | "
                 f"{100 * (s['warp']['within_1'] or 0):.2f} % | {s['warp']['error']['max_abs']:.2f} | "
                 f"{s['ncc_score']['error']['max_abs']:.2e} | {_f(100 * (s['ncc_peak']['rate'] or 0), '{:.0f}')} % | "
                 f"{s['subpixel_fixed']['error']['std']:.4f} / {s['subpixel_float']['error']['std']:.4f} |")
    L.append("")

    L.append("## Closed loop with rendered images\n")
    L.append("| design | runs | touchdown (m) | touchdown vel (m/s) | ML accepted | ML error σ (px) | OF error σ (px) | "
             "front end per frame (ms, this CPU) | NEES p / v / att (stated σ) |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for d in designs:
        c = d["closed_loop"]
        if not c.get("runs"):
            L.append(f"| `{d['name']}` | 0 | | | | | | | |")
            continue
        L.append(f"| `{d['name']}` | {c['runs']} | {_f(c.get('touchdown_pos_m'), '{:.3f}')} | "
                 f"{_f(c.get('touchdown_vel_mps'), '{:.4f}')} | {_f(100 * c['ml_accept_rate'] if c.get('ml_accept_rate') is not None else None, '{:.0f}')} % | "
                 f"{_f(c.get('ml_err_std_px'), '{:.3f}')} | {_f(c.get('of_err_std_px'), '{:.3f}')} | "
                 f"{_f(c.get('frame_ms_median'), '{:.1f}')} | {_f(c.get('nees_position'))} / {_f(c.get('nees_velocity'))} / "
                 f"{_f(c.get('nees_attitude'))} |")
    L.append("\nThese landings measure the noise: their filter is told the pipeline's stated σ, which does not "
             "cover the per-image common error (hence NEES above 3); the Monte Carlo above tells it the measured "
             "model's σ. To fly the closed loop with a measured model: `visinav descend --frontend fixed "
             "--noise-model noise/<design>.json`.\n")

    rate_cells = [c for c in res["cells"] if c.endswith(f", {res['config']['latencies_s'][0] * 1e3:.0f} ms")]
    L.append("## Touchdown error vs matching rate (median, m)\n")
    L.append("| design | " + " | ".join(c.split(",")[0] for c in rate_cells) + " |")
    L.append("|---|" + "---|" * len(rate_cells))
    for d in designs:
        vals = []
        for c in rate_cells:
            x = d["cells"].get(c, {})
            mark = "" if x.get("achievable", True) else " ✗"
            vals.append(_f(x.get("touchdown_pos_m"), "{:.3f}") + mark)
        L.append(f"| `{d['name']}` | " + " | ".join(vals) + " |")
    L.append("\n✗: faster than the design's hardware frame rate. *paper schedule*: ML phase 1 at 3 Hz, phase 2 at "
             "1 Hz (Table I); the rates replace both.\n")
    lat_cells = [c for c in res["cells"] if c.startswith("paper schedule")]
    if len(lat_cells) > 1:
        L.append("## Touchdown error vs latency (paper schedule, median, m)\n")
        L.append("| design | " + " | ".join(c.split(", ")[1] for c in lat_cells) + " |")
        L.append("|---|" + "---|" * len(lat_cells))
        for d in designs:
            L.append(f"| `{d['name']}` | " + " | ".join(_f(d["cells"].get(c, {}).get("touchdown_pos_m"), "{:.3f}")
                                                      for c in lat_cells) + " |")
        L.append("\nLatency: the update uses the clone of the image's own time, `delay_steps` IMU samples later "
                 "(footnote 1 of the paper).\n")

    L.append(f"## Table II rows ({ref_cell}, median position / velocity error)\n")
    L.append("| design | end ML phase 1 | begin ML phase 2 | end ML phase 2 | begin OF | touchdown |")
    L.append("|---|---|---|---|---|---|")
    L.append("| paper (Table II) | 16.9 m / 0.18 m/s | 78.2 m / 1.38 m/s | 5.1 m / 0.23 m/s | – | 6.4 m / 0.16 m/s |")
    for d in designs:
        c = d["cells"].get(ref_cell, {})
        cols = [f"{_f(c.get(f'{n}_pos_m'), '{:.2f}')} m / {_f(c.get(f'{n}_vel_mps'), '{:.3f}')} m/s"
                for n in ("end_ml1", "begin_ml2", "end_ml2", "begin_of", "touchdown")]
        L.append(f"| `{d['name']}` | " + " | ".join(cols) + " |")
    L.append("")
    L.append("## Figures\n")
    for f in figures:
        L.append(f"![{f}]({f})\n")
    L.append("## Files\n")
    L.append("`results.json` (everything above, machine-readable), `study.json` (the configuration as run), "
             "`identity.json` (what defines its runs: another configuration into this directory is refused), "
             "`runs/<key>.json` (one per run, the key naming the run and a hash of its task: resume skips the "
             "finished ones), `noise/<design>.json` (measured noise "
             "models, `visinav descend --noise-model` loads them), `loop/<design>/<key>/` (closed-loop landings: "
             "results, trajectory, front-end statistics, Figs. 4–8).\n")
    return "\n".join(L)


# -- figures ---------------------------------------------------------------------------------------------
def _save(fig, path):
    p = savefig_atomic(fig, path)
    plt.close(fig)
    return p


def _fig_wordlength(res, out):
    ref_cell = res["reference_cell"]
    v = res["verdict"]
    fixed = [d for d in res["designs"] if d["frontend"] == "fixed" and isinstance(_bits(d), int)]
    if not fixed:
        return None
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    ref = next(d for d in res["designs"] if d["name"] == v["reference"])
    for ax, key, unit in ((axs[0], "touchdown_pos_m", "m"), (axs[1], "touchdown_vel_mps", "m/s")):
        r = ref["cells"][ref_cell].get(key)
        if r is not None:
            ax.axhline(r, color="k", lw=1, label=f"{v['reference']}")
            ax.axhspan(r * (1 - v["tolerance"]), r * (1 + v["tolerance"]), color="0.85",
                       label=f"±{100 * v['tolerance']:.0f} %")
        for sc, mk in (("BFP", "o-"), ("SCALED", "s--"), ("UNSCALED", "^:")):
            ds = sorted([d for d in fixed if _scaling(d) == sc], key=_bits)
            ok = [d for d in ds if d["cells"].get(ref_cell, {}).get(key) is not None]
            if ok:
                ax.plot([_bits(d) for d in ok], [d["cells"][ref_cell][key] for d in ok], mk, label=f"fixed, FFT {sc}")
            lost = [d for d in ds if d not in ok]
            if lost:
                # no measured noise: the closed loop lost the landing; drawn at the top edge
                ax.plot([_bits(d) for d in lost], [1.0] * len(lost), mk[0], mfc="none", mec="C3", ms=9, mew=1.5,
                        transform=ax.get_xaxis_transform(), clip_on=False, label=f"FFT {sc}: landing lost")
        ax.set_xlabel("data-path width (bits)")
        ax.set_ylabel(f"median touchdown error ({unit})")
        ax.grid(True, alpha=0.3)
        ax.invert_xaxis()
    axs[0].legend(fontsize=8)
    fig.suptitle(f"Landing error vs word length ({ref_cell})", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / "landing_error_vs_wordlength.png")


def _fig_rate(res, out):
    lat0 = res["config"]["latencies_s"][0]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for d in res["designs"]:
        pts = [(c["rate_hz"], c.get("touchdown_pos_m"), c.get("achievable", True)) for c in d["cells"].values()
               if c["rate_hz"] != "paper" and abs(c["latency_s"] - lat0) < 1e-12]
        pts.sort()
        if not pts:
            continue
        (line,) = ax.plot([p[0] for p in pts], [p[1] if p[1] is not None else np.nan for p in pts], "o-", label=d["name"])
        bad = [p for p in pts if not p[2]]
        if bad:
            ax.plot([p[0] for p in bad], [p[1] for p in bad], "o", mfc="white", color=line.get_color())
    ax.set_xscale("log")
    ax.set_xlabel("ML matching rate (Hz)")
    ax.set_ylabel("median touchdown position error (m)")
    ax.axvspan(5, 20, color="0.92", label="paper's FPGA range 5–20 Hz")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(f"Touchdown error vs matching rate (latency {lat0 * 1e3:.0f} ms)", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / "error_vs_rate.png")


def _fig_pareto(res, out):
    ref_cell = res["reference_cell"]
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, front in ((axs[0], "dsp", res["pareto_dsp"]), (axs[1], "bram18", res["pareto_bram"])):
        fixed = [d for d in res["designs"] if d["frontend"] == "fixed"]
        pts = [(d["hardware"][key], d["cells"].get(ref_cell, {}).get("touchdown_pos_m"), d["name"]) for d in fixed]
        lost = 0
        for x, y, n in pts:
            if y is None:  # the closed loop lost the landing: at the top edge
                ax.plot(x, 1.0, "x", color="C3", ms=8, transform=ax.get_xaxis_transform(), clip_on=False)
                ax.annotate(f"{n} (lost)", (x, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                            xytext=(4, -12 - 10 * lost), textcoords="offset points", color="C3")
                lost += 1
                continue
            ax.plot(x, y, "o", color="C3" if n in front else "C0")
            ax.annotate(n, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
        ref = next((d for d in res["designs"] if d["name"] == res["verdict"]["reference"]), None)
        r = ref["cells"].get(ref_cell, {}).get("touchdown_pos_m") if ref else None
        if r is not None:
            tol = res["verdict"]["tolerance"]
            ax.axhline(r, color="k", lw=0.8, label=f"{ref['name']} (reference)")
            ax.axhline(r * (1 + tol), color="k", ls=":", lw=0.8, label=f"+{100 * tol:.0f} %")
        fr = sorted([(x, y) for x, y, n in pts if n in front and y is not None])
        if fr:
            ax.step([p[0] for p in fr], [p[1] for p in fr], "r-", where="post", lw=1, label="Pareto front")
        ax.set_xlabel({"dsp": "DSP slices", "bram18": "BRAM18"}[key])
        ax.set_ylabel("median touchdown position error (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Accuracy against FPGA cost ({ref_cell})", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / "pareto.png")


def _fig_stages(res, out):
    ds = [d for d in res["designs"] if d["stage_stats"]]
    if not ds:
        return None
    names = [d["name"] for d in ds]
    x = np.arange(len(ds))
    fig, axs = plt.subplots(1, 3, figsize=(12, 3.8))
    axs[0].bar(x, [d["stage_stats"]["fft_sqnr_db"] for d in ds], color="C0")
    axs[0].set_ylabel("2-D FFT 1024² SQNR (dB)")
    axs[1].bar(x, [d["stage_stats"]["warp"]["error"]["max_abs"] for d in ds], color="C1", label="max")
    axs[1].bar(x, [d["stage_stats"]["warp"]["error"]["std"] for d in ds], color="C2", label="σ")
    axs[1].set_ylabel("warp error vs float (grey levels)")
    axs[1].legend(fontsize=8)
    axs[2].bar(x - 0.2, [d["stage_stats"]["subpixel_fixed"]["error"]["std"] for d in ds], 0.4, label="fixed")
    axs[2].bar(x + 0.2, [d["stage_stats"]["subpixel_float"]["error"]["std"] for d in ds], 0.4, label="float")
    axs[2].set_ylabel("NCC subpixel error σ (px)")
    axs[2].legend(fontsize=8)
    for ax in axs:
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=40, ha="right", fontsize=7)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("Stage statistics of the bit-accurate models against their float references", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / "stage_stats.png")


def _fig_nees(res, out):
    from estimator import nees_band

    ref = next(d for d in res["designs"] if d["name"] == res["verdict"]["reference"])
    nt = ref.get("nees_t")
    if not nt:
        return None
    lo, hi = nees_band(3, nt["runs"])
    fig, axs = plt.subplots(3, 1, figsize=(7.5, 6.5), sharex=True)
    for ax, k, name in zip(axs, ("p", "v", "att"), ("position", "velocity", "attitude")):
        ax.semilogy(nt["t"], nt[k], "b-", lw=0.8, label=f"average NEES ({nt['runs']} runs)")
        ax.axhline(lo, color="r", ls="--", lw=0.8, label="95 % band")
        ax.axhline(hi, color="r", ls="--", lw=0.8)
        ax.set_ylabel(f"{name} NEES")
        ax.grid(True, alpha=0.3, which="both")
    axs[0].legend(fontsize=8)
    axs[-1].set_xlabel("time (s)")
    fig.suptitle(f"Average NEES, design {ref['name']} with its measured noise ({res['reference_cell']})", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / "nees.png")
