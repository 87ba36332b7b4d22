"""Figures in the style of the paper's Figs. 4-8.

Figs. 5/7: velocity/position error in the local NED frame (blue solid) with the filter's 3σ bounds
(red dashed), one panel per axis; Figs. 6/8: the same zoomed on the final 300 m of descent;
Fig. 4: number of mapped landmarks per image vs altitude. Inputs are the columns of
``trajectory.csv`` (see :data:`studies.descend_io.TRAJECTORY_COLUMNS`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .io import savefig_atomic


def pyplot():
    # matplotlib (~1.2 s to import) only where a figure is drawn: figure_specs() and the figure
    # workers' parent (studies.figure_workers) do without it
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


AXES = ("n", "e", "d")
# figure margins (fractions of the figure): room for 6-character tick labels and the axis labels
_ERROR_MARGINS = {"left": 0.12, "right": 0.98, "top": 0.94, "bottom": 0.07, "hspace": 0.08}
_ML_MARGINS = {"left": 0.11, "right": 0.98, "top": 0.90, "bottom": 0.15}
LABELS = {"n": "x (North)", "e": "y (East)", "d": "z (Down)"}


def _errors(tr: dict, kind: str):
    """(err[3, K], sig3[3, K]) for kind 'p' (position) or 'v' (velocity)."""
    err = np.stack([tr[f"est_{kind}{a}"] - tr[f"true_{kind}{a}"] for a in AXES])
    sig = np.stack([tr[f"sig3_{kind}{a}"] for a in AXES])
    return err, sig


def error_figure(tr: dict, kind: str, title: str, zoom_alt: float | None = None, phases=None):
    """Error and ±3σ per NED axis vs time; ``zoom_alt`` keeps only altitudes below it."""
    t, alt = tr["t"], tr["alt"]
    err, sig = _errors(tr, kind)
    sel = np.ones_like(t, dtype=bool) if zoom_alt is None else alt <= zoom_alt
    unit = "m" if kind == "p" else "m/s"
    plt = pyplot()
    fig, axs = plt.subplots(3, 1, figsize=(7.5, 7.0), sharex=True)
    for i, a in enumerate(AXES):
        ax = axs[i]
        ax.plot(t[sel], err[i, sel], "b-", lw=1.0, label="error")
        ax.plot(t[sel], sig[i, sel], "r--", lw=1.0, label="±3σ")
        ax.plot(t[sel], -sig[i, sel], "r--", lw=1.0)
        ax.set_ylabel(f"{LABELS[a]} ({unit})")
        ax.grid(True, alpha=0.3)
        if zoom_alt is None:
            # the 3σ of the first seconds (km) would flatten the rest: clip to the later range
            later = sel & (t > t[0] + 0.1 * (t[-1] - t[0]))
            if later.any():
                lim = 1.3 * max(np.max(np.abs(err[i, later])), np.max(sig[i, later]))
                if np.isfinite(lim) and lim > 0:
                    ax.set_ylim(-lim, lim)
        for ph in phases or []:
            if sel.any() and t[sel][0] <= ph["t"] <= t[sel][-1]:
                ax.axvline(ph["t"], color="0.6", lw=0.6)
                if i == 0:
                    ax.text(ph["t"], ax.get_ylim()[1], f" {ph['name']} {ph['altitude']:.0f} m",
                            fontsize=6, va="top", ha="right", rotation=90, color="0.4")
    axs[0].legend(loc="upper right", fontsize=8)
    axs[-1].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    # fixed margins, not tight_layout() and a tight bounding box: each of those is one more pass
    # over every tick and label (the figures' main cost: 0.47 -> 0.30 CPU-s a figure, measured)
    fig.subplots_adjust(**_ERROR_MARGINS)
    return fig


def ml_count_figure(image_alt, ml_counts, title="Number of detected MLs vs. altitude"):
    fig, ax = pyplot().subplots(figsize=(7.0, 3.2))
    ax.plot(image_alt, ml_counts, "b.", ms=4)
    ax.set_xlabel("altitude (m)")
    ax.set_ylabel("MLs per image")
    ax.invert_xaxis()
    ax.grid(True, alpha=0.3)
    ax.set_title(title, fontsize=10)
    fig.subplots_adjust(**_ML_MARGINS)
    return fig


ML_FIGURE = "fig4_mls_per_image.png"
_ERROR_SPECS = [("fig5_velocity_error.png", "v", "Velocity error in NED (blue) and 3σ bounds (red dashed)", None),
                ("fig6_velocity_error_final300m.png", "v", "Velocity error, final 300 m before touchdown", 300.0),
                ("fig7_position_error.png", "p", "Position error in NED (blue) and 3σ bounds (red dashed)", None),
                ("fig8_position_error_final300m.png", "p", "Position error, final 300 m before touchdown", 300.0)]


def figure_names(tr: dict, ml_counts=None) -> list[str]:
    """The files :func:`write_descent_figures` writes for these inputs, in its order."""
    names = [name for name, _, _, zoom in _ERROR_SPECS if zoom is None or np.any(tr["alt"] <= zoom)]
    return names + ([ML_FIGURE] if ml_counts is not None and len(ml_counts) else [])


def write_descent_figures(out: str | Path, tr: dict, phases=None, image_alt=None, ml_counts=None,
                          only=None) -> list[Path]:
    """Write fig5..fig8 (and fig4 when ML counts are given) as PNG into ``out``; ``only``: just
    those of these file names (the figure workers share the figures out)."""
    out = Path(out)
    paths = []
    names = figure_names(tr, ml_counts)
    want = set(names if only is None else only) & set(names)
    if not want:
        return paths
    plt = pyplot()
    for name, kind, title, zoom in _ERROR_SPECS:
        if name not in want:
            continue
        fig = error_figure(tr, kind, title, zoom, phases)
        paths.append(savefig_atomic(fig, out / name, tight=False))
        plt.close(fig)
    if ML_FIGURE in want:
        fig = ml_count_figure(image_alt, ml_counts)
        paths.append(savefig_atomic(fig, out / ML_FIGURE, tight=False))
        plt.close(fig)
    return paths
