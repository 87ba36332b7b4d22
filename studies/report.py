"""``report.md`` and the figures of a co-design study (from the ``results.json`` content).

Figures (PNG, beside the report):

* ``landing_error_vs_wordlength.png``: median touchdown position and velocity error vs data-path
  width, one line per FFT scaling, the float design as a band of ±tolerance;
* ``error_vs_rate.png``: median touchdown error vs ML matching rate, per design, with the rates a
  design's hardware cannot reach drawn hollow;
* ``pareto.png``: accuracy against DSP slices and against BRAM18, Pareto front joined;
* ``stage_stats.png``: FFT SQNR, warp error and subpixel σ per design;
* ``nees.png``: average NEES over the descent of the reference design with its 95 % band;
* ``conditions.png``: per statistic, each design's value with its bootstrap CI across the
  conditions (easy to hard), the conditions where it departs from the reference ringed.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .io import savefig_atomic, write_bytes_atomic  # noqa: E402
from .stats import fmt_ci  # noqa: E402

FIGURES = ("landing_error_vs_wordlength.png", "error_vs_rate.png", "pareto.png", "stage_stats.png", "nees.png",
           "conditions.png")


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
             _fig_nees(res, out), fig_conditions(res, out)]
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
    L.extend(_answer_uncertainty(v))
    L.extend(answer_conditions(res))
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
    seen = {"within": "shown", "beyond": "shown beyond", "cannot tell": "seeds cannot tell"}
    for d in designs:
        c = d["cells"].get(ref_cell, {})
        r = vrow[d["name"]]
        td = _f(c.get('touchdown_pos_m'), '{:.3f}')
        if c.get("touchdown_pos_m") is None and d["closed_loop"].get("touchdown_pos_m") is not None:
            td = f"lost ({d['closed_loop']['touchdown_pos_m']:.0f} m in the closed loop)"
        L.append(f"| `{d['name']}` | {_bits(d) or 'float64'} | {_scaling(d)} | {d['hardware']['dsp']} | "
                 f"{d['hardware']['bram18']} | {d['hardware']['frame_hz']:.1f} | {td} | "
                 f"{fmt_ci(r.get('ratio_ci')) if r.get('ratio_ci') else _f(r['ratio'], '{:.3f}')} | "
                 f"{'yes' if r['within'] else 'no'}"
                 f"{' (' + seen[r['paired']['verdict']] + ')' if r.get('paired') and r['ratio'] is not None and d['name'] != v['reference'] else ''} | "
                 f"{_f(c.get('touchdown_vel_mps'), '{:.4f}')} | "
                 f"{_f(c.get('nees_position'))} / {_f(c.get('nees_velocity'))} / {_f(c.get('nees_attitude'))} |")
    L.append(f"\nTouchdown errors are medians over the Monte Carlo seeds in the cell *{ref_cell}*, with the oracle "
             "drawing each design's measured noise; ×ref is the ratio of medians with its 95 % bootstrap CI over the "
             "common seeds (resampled jointly); *shown* means the CI of the median paired difference design − "
             "reference lies inside (or beyond) the tolerance, *seeds cannot tell* that it holds both. DSP/BRAM and "
             "frame rate from `hdl_models.timing` (`visinav rate`). The float design is costed as the default "
             "hardware.\n")
    for d in designs:
        if d.get("noise_error"):
            L.append(f"- `{d['name']}`: no noise model could be measured from its closed loop ({d['noise_error']}); "
                     "it has no Monte Carlo cells and does not qualify. See its closed-loop rows below.")
    if any(d.get("noise_error") for d in designs):
        L.append("")

    L.extend(conditions_section(res))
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
    L.extend(_other_stage_table(designs))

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
    from .stats import MIN_PAIRS

    if cfg["sweep_seeds"] < MIN_PAIRS:
        # the reference cell carries the verdict; these cells show a trend, never a difference
        L.append(f"These cells fly {cfg['sweep_seeds']} seed(s) each (the same for every design): a trend over "
                 f"rates, not a comparison of designs, which needs {MIN_PAIRS} paired seeds (`sweep_seeds`; "
                 f"`visinav study --full` flies 3 at every rate of 1-20 Hz).\n")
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


# -- uncertainty and the conditions axis -------------------------------------------------------------
def _answer_uncertainty(v: dict) -> list[str]:
    """What the common seeds can say of the verdict (``studies.stats``)."""
    rows = {r["name"]: r for r in v["rows"]}
    if not v.get("reference_ci") or v.get("note"):
        return []
    tol = 100 * v["tolerance"]
    L = [f"Uncertainty ({v['reference_ci']['n']} common seeds, 95 % bootstrap CIs): `{v['reference']}` lands at "
         f"{fmt_ci(v['reference_ci'])} m (median)."]
    best = v.get("cheapest_within")
    if best and rows[best].get("paired"):
        p = rows[best]["paired"]
        d = p["diff"]
        txt = {"within": f"the seeds show it within {tol:.0f} %",
               "beyond": f"the seeds show it beyond {tol:.0f} %",
               "cannot tell": f"the seeds cannot tell whether it is within {tol:.0f} %"}[p["verdict"]]
        L.append(f"`{best}`: ×{fmt_ci(rows[best].get('ratio_ci'))} of the reference's median; the median paired "
                 f"difference is {_f(100 * d['est'] if d['est'] is not None else None, '{:+.1f}')} % "
                 f"[{_f(100 * d['lo'] if d['lo'] is not None else None, '{:+.1f}')}, "
                 f"{_f(100 * d['hi'] if d['hi'] is not None else None, '{:+.1f}')}] % of it: {txt}.")
    res_best = v.get("cheapest_within_resolved")
    if res_best and res_best != best:
        L.append(f"The cheapest design that the seeds *show* within {tol:.0f} % is `{res_best}`.")
    elif not res_best:
        L.append(f"No fixed design is *shown* within {tol:.0f} % by these seeds (more seeds narrow the CIs).")
    return [" ".join(L) + "\n"]


_STAT_LABEL = {"lost": "lost (coarse alignment never held in a phase)", "ml_accept": "ML acceptance",
               "ml_outlier_rate": "ML outlier rate", "coarse_success": "coarse-alignment success",
               "ml_sigma_px": "ML σ", "ml_common_px": "ML common error", "touchdown_pos_m": "touchdown error",
               "touchdown_vel_mps": "touchdown velocity error", "nees_position": "position NEES",
               "nees_velocity": "velocity NEES", "nees_attitude": "attitude NEES"}


def answer_conditions(res: dict) -> list[str]:
    cd = res.get("conditions")
    if not cd or not cd.get("departures"):
        return []
    L = [f"**Across conditions** ({', '.join(cd['labels'][c] for c in cd['order'])}; easy to hard), the first "
         f"condition at which each design departs from `{cd['reference']}`:"]
    for name, d in cd["departures"].items():
        f = d["first"]
        if f is None:
            L.append(f"- `{name}`: none shown; in no condition does a statistic leave `{cd['reference']}`'s seed-noise "
                     f"band beyond the tolerance (see the CIs below for what the seeds can resolve).")
        else:
            L.append(f"- `{name}`: **{f['label']}**, by " + ", ".join(_STAT_LABEL.get(s, s) for s in f["statistics"]) + ".")
    return ["\n".join(L) + "\n"]


def conditions_section(res: dict) -> list[str]:
    cd = res.get("conditions")
    if not cd or not cd.get("designs"):
        return []
    tol = cd["tolerance"]
    L = ["## Across conditions: where each design departs from the reference\n"]
    plan = ", ".join(f"{n} {k}" for k, n in sorted(cd["plan"].items()))
    L.append(f"Conditions: descent sun elevation × map-error scale (`map_product.scale`: 0 pristine, 1 the published "
             f"DOQ/SRTM specifications), the descent sun's azimuth the map's + {cd['sun_azimuth_offset_deg']:g}°, at "
             f"the paper schedule, ordered easy to hard (map scale ascending, then sun descending). In each condition "
             f"every design's front end matched the same rendered frames from the same drawn prior errors ({plan}: "
             f"*coarse* frames carry the first, wide prior of their phase and measure the coarse FFT alignment; "
             f"*track* frames carry the prior a reference landing had there), and {len(cd['seeds'])} oracle "
             f"landing(s) per design and condition (seeds {', '.join(str(s) for s in cd['seeds'])}, the same for "
             f"all) drew the noise measured on its frames (`studies/conditions.py`). Values: rates are means over "
             f"units, the rest medians, each with its 95 % bootstrap CI. A design *departs* where the CI of the "
             f"paired difference with `{cd['reference']}` lies wholly on the worse side of 0 and its estimate is "
             f"beyond {100 * tol:.0f} % (fraction points for rates).\n")
    L.append("| design | condition | ML accepted | ML outliers | coarse success | ML σ (px) | ML common (px) | "
             "touchdown (m) | NEES p / v / att | departs by |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    deps = cd.get("departures", {})
    for name, byc in cd["designs"].items():
        for cn in cd["order"]:
            e = byc.get(cn)
            if e is None:
                continue
            if e.get("not_run"):
                L.append(f"| `{name}` | {cd['labels'][cn]} | not run | | | | | | | lost in the closed loop |")
                continue
            st = e["stats"]
            dep = deps.get(name, {}).get("by_condition", {}).get(cn, {})
            why = ", ".join(_STAT_LABEL.get(s, s) for s in dep.get("departs", [])) or ("–" if name != cd["reference"] else "reference")
            td = fmt_ci(st["touchdown_pos_m"])
            if e["lost"]:
                td = "**lost**"
            nees = " / ".join(_f(st[k]["est"]) for k in ("nees_position", "nees_velocity", "nees_attitude"))
            L.append(f"| `{name}` | {cd['labels'][cn]} | {fmt_ci(st['ml_accept'], '{:.2f}')} | "
                     f"{fmt_ci(st['ml_outlier_rate'], '{:.3f}')} | {fmt_ci(st['coarse_success'], '{:.2f}')} | "
                     f"{fmt_ci(st['ml_sigma_px'])} | {fmt_ci(st['ml_common_px'])} | {td} | {nees} | {why} |")
    L.append("")
    notes = [f"- `{n}`, {cd['labels'][cn]}: {e['error']}" + (f" ({', '.join(e['coarse_reasons'])})" if e.get("coarse_reasons") else "")
             for n, byc in cd["designs"].items() for cn, e in byc.items() if e.get("error") and not e.get("not_run")]
    if notes:
        L.append("Where a design has no landings:\n")
        L.extend(notes)
        L.append("")
    L.append("*Lost* means that no coarse trial of a phase held (a closed loop tries up to "
             "`coarse.max_failed_images` images, so with few trials a marginal condition reads lost more readily). "
             "What the pass does not see: errors that grow through the loop (a worse match, a worse prior for the "
             "next frame); the closed-loop landings above measure that, in one condition.\n")
    return L


#: the panels of conditions.png: (statistic, axis label)
_COND_PANELS = (("ml_accept", "ML acceptance"), ("coarse_success", "coarse-alignment success"),
                ("ml_sigma_px", "ML σ (px)"), ("ml_common_px", "ML common error (px)"),
                ("ml_outlier_rate", "ML outlier rate"), ("touchdown_pos_m", "touchdown error (m)"))


def fig_conditions(res, out):
    cd = res.get("conditions")
    if not cd or not cd.get("designs"):
        return None
    order = cd["order"]
    x = np.arange(len(order))
    names = list(cd["designs"])
    fig, axs = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    width = 0.6 / max(len(names), 1)
    for ax, (key, label) in zip(axs.ravel(), _COND_PANELS):
        for j, n in enumerate(names):
            off = (j - 0.5 * (len(names) - 1)) * width
            ys, lo, hi, lost, dep = [], [], [], [], []
            for cn in order:
                e = cd["designs"][n].get(cn)
                ci = ((e or {}).get("stats") or {}).get(key) or {}
                y = ci.get("est")
                ys.append(np.nan if y is None else y)
                lo.append(np.nan if ci.get("lo") is None else y - ci["lo"])
                hi.append(np.nan if ci.get("hi") is None else ci["hi"] - y)
                lost.append(bool(e and e.get("lost")))
                d = cd["departures"].get(n, {}).get("by_condition", {}).get(cn, {})
                dep.append(key in d.get("departs", []) or (key == "touchdown_pos_m" and "lost" in d.get("departs", [])))
            ys = np.array(ys)
            style = "o-" if n == cd["reference"] else "o--"
            (line,) = ax.plot(x + off, ys, style, ms=4, lw=1.2 if n == cd["reference"] else 0.8,
                              color="k" if n == cd["reference"] else None, label=n)
            yerr = np.array([np.nan_to_num(lo), np.nan_to_num(hi)])
            ax.errorbar(x + off, ys, yerr=yerr, fmt="none", ecolor=line.get_color(), elinewidth=0.8, capsize=2)
            dx = [x[i] + off for i in range(len(order)) if dep[i] and np.isfinite(ys[i])]
            dy = [ys[i] for i in range(len(order)) if dep[i] and np.isfinite(ys[i])]
            if dx:
                ax.plot(dx, dy, "o", mfc="none", mec="C3", ms=10, mew=1.5)
            if key == "touchdown_pos_m":
                # a lost landing: at the top edge, as in the other figures
                lx = [x[i] + off for i in range(len(order)) if lost[i]]
                if lx:
                    ax.plot(lx, [1.0] * len(lx), "x", color=line.get_color(), ms=8, mew=1.5,
                            transform=ax.get_xaxis_transform(), clip_on=False)
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, alpha=0.3)
        if key == "touchdown_pos_m":
            ax.set_yscale("log")
    for ax in axs[-1]:
        ax.set_xticks(x)
        ax.set_xticklabels([cd["labels"][c] for c in order], rotation=30, ha="right", fontsize=8)
    axs[0, 0].legend(fontsize=7, ncol=2)
    fig.suptitle(f"Across conditions (easy → hard): median or mean with 95 % bootstrap CI; red rings: departs from "
                 f"{cd['reference']}; ×: landing lost", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / "conditions.png")


#: the stage statistics the table above shows; every other plain number a registered stage's
#: ``StageSpec.stats`` returns goes in the second table
_SHOWN_STAGE_KEYS = {"fft_sqnr_db", "fft_overflows", "fft_match_agree_rate", "fft_match_cases",
                     "fft_match_pos_err_max_px", "fft_match_peak_err_max", "fft_match_overflows", "seconds",
                     "cpu_s"}  # the run's cost (studies.study._dispatch), not a stage's statistic


def _other_stage_table(designs) -> list:
    """The statistics of the registry's other stages (e.g. ``harris_*``, ``prefilter_*``), one
    column per key, for the designs that have them."""
    keys = sorted({k for d in designs for k, v in (d.get("stage_stats") or {}).items()
                   if k not in _SHOWN_STAGE_KEYS and isinstance(v, (int, float)) and not isinstance(v, bool)})
    if not keys:
        return []
    L = ["Other stages of the registry (float against fixed at each design's words; a stage the design "
         "does not select still runs float in its landings):\n",
         "| design | " + " | ".join(f"`{k}`" for k in keys) + " |", "|---|" + "---|" * len(keys)]
    for d in designs:
        s = d.get("stage_stats") or {}
        if not s:
            continue
        L.append(f"| `{d['name']}` | " + " | ".join(_f(s.get(k), "{:.4g}") for k in keys) + " |")
    L.append("")
    return L
