"""The OpenCV-peer table: each bit-accurate FPGA stage against the OpenCV call a user would make
instead, on the same input, with 2 threads and with one thread each (issue 17's targets).

Input: scikit-image's lunar photograph (``moon()``, 512 x 512, shipped in the package) upscaled
to 1024 x 1024 (bicubic; ``frontend.fft_stats.match_cases``), the map of every row:

- ``fft_match`` of a 128 x 128 template cut from it (gain, offset and noise added) with the
  default :class:`~hdl_models.fft_config.FFTMatchConfig` (whatever is default, so this table
  follows the design), the map spectrum stored (as the hardware keeps it) and computed, against
  ``cv2.matchTemplate(TM_CCOEFF_NORMED)``. Targets <= 1.0x stored, <= 2x computed.
- ``ncc`` of 100 templates 21 x 21 in windows 100 x 100 cut from the map (each template from
  inside its window, plus noise), against 100 ``cv2.matchTemplate`` calls. Target <= 1.0x.
- ``warp`` of the map to 1024 x 1024 through a perspective homography (the front end's call: the
  image only), against ``cv2.warpPerspective(INTER_LINEAR | WARP_INVERSE_MAP)``. Target <= 2x.
- the LVS-class frame, the three back to back (fft_match with the stored spectrum), timed as one,
  against the OpenCV frame (the three OpenCV calls). Target <= 1.0x.
- the same fft_match rows and frame in the real-signal FFT design (``fft_match.real_fft``: two
  real rows per FFT frame, the half spectrum, the inverse on the rows the score reads; its own
  bits, not the default design's), against the same peers and targets.

Every figure is the best of several rounds in which ours and its peer are called in turn (the two
cores are shared; load drifts hit both alike). ``--quick``: a 256 x 256 map, 64 x 64 template,
20 NCC templates (a smoke run; the targets are for the full sizes).
"""

from __future__ import annotations

import dataclasses

import numpy as np

try:
    from benchmarks.common import best_of_turns, markdown_table, one_thread, row
except ImportError:  # run as a script from benchmarks/
    from common import best_of_turns, markdown_table, one_thread, row

#: The warp's homography (output -> source), as in ``bench_warp_ncc``: a rotation, a scale and a
#: perspective of a few per cent across the image.
H_WARP = np.array([[0.92, 0.12, 30.0], [-0.1, 0.95, 20.0], [2e-5, 3e-5, 1.0]])


def _config(quick: bool):
    """The default FFTMatchConfig (quick: the same with a 256-px map and a 64-px template)."""
    from hdl_models.fft_config import FFTMatchConfig

    cfg = FFTMatchConfig()
    if quick:
        cfg = dataclasses.replace(cfg, template_size=64, fft=dataclasses.replace(cfg.fft, size=256))
    return cfg


def _ncc_inputs(mp: np.ndarray, n: int, tsize: int, wsize: int, seed: int = 0):
    """``n`` windows cut from the map at seeded positions, each with a template from inside it
    (Gaussian noise of 2 grey levels): uint8 [n, t, t], [n, w, w]."""
    rng = np.random.default_rng(seed)
    at = rng.integers(0, mp.shape[0] - wsize + 1, (n, 2))
    off = rng.integers(0, wsize - tsize + 1, (n, 2))
    w = np.stack([mp[r:r + wsize, c:c + wsize] for r, c in at])
    t = np.stack([w[k, r:r + tsize, c:c + tsize] for k, (r, c) in enumerate(off)]).astype(np.float64)
    t = np.clip(np.round(t + rng.normal(0.0, 2.0, t.shape)), 0, 255).astype(np.uint8)
    return t, w


def _cases(quick: bool):
    """The calls of the table: {name: (ours, OpenCV's)}, and the labels."""
    import cv2

    from frontend.fft_stats import match_cases
    from hdl_models import fft_match as fm
    from hdl_models.ncc import NCCConfig, ncc
    from hdl_models.warp import WarpConfig, warp

    cfg = _config(quick)
    M, T = cfg.map_size, cfg.template_size
    tp, mp, _, _ = match_cases(cfg, 1, seed=1, images=("moon",))[0]
    n = 20 if quick else 100
    t, w = _ncc_inputs(mp, n, 21, 100)
    ncfg, wcfg = NCCConfig(), WarpConfig()
    spec = fm.map_spectrum(mp, cfg)
    rcfg = dataclasses.replace(cfg, real_fft=True)
    rspec = fm.map_spectrum(mp, rcfg)
    inv = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP

    def cv_match():
        return cv2.matchTemplate(mp, tp, cv2.TM_CCOEFF_NORMED)

    def cv_ncc():
        return [cv2.matchTemplate(w[k], t[k], cv2.TM_CCOEFF_NORMED) for k in range(n)]

    def cv_warp():
        return cv2.warpPerspective(mp, H_WARP, (M, M), flags=inv)

    def ours_warp():
        return warp(mp, H_WARP, (M, M), wcfg, keep_coords=False)

    cases = {"ncc": (lambda: ncc(t, w, ncfg), cv_ncc), "warp": (ours_warp, cv_warp)}
    labels = {"ncc": (f"ncc {n} x 21x21 in 100x100", f"cv2.matchTemplate TM_CCOEFF_NORMED x {n}", 1.0),
              "warp": (f"warp {M}x{M} PROJECTIVE", "cv2.warpPerspective INTER_LINEAR", 2.0)}
    match_peer, frame_peer = "cv2.matchTemplate TM_CCOEFF_NORMED", "OpenCV frame (the three OpenCV calls)"
    # the fft_match rows and the frame in each design: the default, and the real-signal one
    for key, name, c, sp in (("", "", cfg, spec), ("_real", " real_fft", rcfg, rspec)):
        cases["stored" + key] = (lambda c=c, sp=sp: fm.fft_match(tp, mp, c, sp), cv_match)
        cases["computed" + key] = (lambda c=c: fm.fft_match(tp, mp, c), cv_match)
        cases["frame" + key] = (lambda c=c, sp=sp: (fm.fft_match(tp, mp, c, sp), ncc(t, w, ncfg), ours_warp()),
                                lambda: (cv_match(), cv_ncc(), cv_warp()))
        labels["stored" + key] = (f"fft_match{name} {T}x{T} in {M}x{M}, map spectrum stored", match_peer, 1.0)
        labels["computed" + key] = (f"fft_match{name} {T}x{T} in {M}x{M}, map spectrum computed", match_peer, 2.0)
        labels["frame" + key] = (f"LVS-class frame{',' + name if name else ''} (fft_match stored + ncc + warp)",
                                 frame_peer, 1.0)
    order = ("stored", "computed", "ncc", "warp", "frame", "stored_real", "computed_real", "frame_real")
    cases, labels = {k: cases[k] for k in order}, {k: labels[k] for k in order}  # (the table's row order)
    for ours, peer in cases.values():  # compile, warm up, fill the scratch memories
        ours()
        peer()
    return cases, labels


def run(quick: bool = False) -> list[dict]:
    import numba

    repeat = 3 if quick else 11  # (best of 11 turns: the 2-thread figures swing by ~10 % between runs)
    cases, labels = _cases(quick)
    times = {f"{numba.get_num_threads()} threads": {k: best_of_turns(list(fns), repeat) for k, fns in cases.items()}}
    with one_thread():
        times["1 thread each"] = {k: best_of_turns(list(fns), repeat) for k, fns in cases.items()}
    rows = []
    for key, (label, peer, target) in labels.items():
        for threads, got in times.items():
            ours, theirs = got[key]
            met = "met" if ours <= target * theirs else "NOT met"
            rows.append(row(f"{label}, {threads}", ours, "s", peer, theirs, target=f"<= {target:g}x OpenCV",
                            note=met))
    return rows


if __name__ == "__main__":
    import sys

    print(markdown_table(run(quick="--quick" in sys.argv)))
