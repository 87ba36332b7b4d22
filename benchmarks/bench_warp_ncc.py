"""Speed of the bit-accurate ``ncc`` and ``warp`` against OpenCV and the float references, same run.

- NCC: 100 templates of 21x21 px in 100x100 px windows (the JPL correlator's workload), the
  fixed model against ``cv2.matchTemplate(TM_CCOEFF_NORMED)`` (float32, SIMD C++) and against
  the float64 reference ``frontend.ncc_ref``. Target: at most OpenCV's time (the OpenCV-peer
  table, ``bench_peers.py``, has the same rows).
- Warp: one 1024x1024 output (the JPL remapper's size) of a 1024x1024 source through a
  perspective homography, the fixed model (PROJECTIVE, and AFFINE) against
  ``cv2.warpPerspective(INTER_LINEAR | WARP_INVERSE_MAP)``; and 100 templates of 21x21 from one
  descent image. Target: within 2x of OpenCV. The model is called as the front end calls it:
  the image only, like OpenCV (``keep_coords=False``); a second row adds the ``coords`` port
  (8 MB of coordinates per 1024x1024 warp, for test vectors), which OpenCV has no peer of.

Every figure is the best of several runs, ours and its peer measured alternately. Other work shares the cores, and a parallel region
whose second thread is descheduled waits for it, so each comparison is made twice: with the
default threads of both libraries, and with one thread each (the per-core cost, which load
disturbs much less). The model writes its raw u8 output as uint8, as OpenCV does.
"""

from __future__ import annotations

import numpy as np

try:
    from benchmarks.common import best_of_turns, best_time, markdown_table, one_thread, row
except ImportError:  # run as a script from benchmarks/
    from common import best_of_turns, best_time, markdown_table, one_thread, row


def _ncc_rows(quick: bool, repeat: int) -> list[dict]:
    import cv2

    from frontend import ncc_ref
    from frontend.warp_ncc_stats import ncc_cases
    from hdl_models.ncc import NCCConfig, ncc

    n = 20 if quick else 100
    t, w, _ = ncc_cases(n, seed=0, template=21, window=100)
    cfg = NCCConfig()
    fixed = ncc(t, w, cfg)  # compile / warm up
    ncc_ref.ncc(t[:2], w[:2], cfg)

    def opencv():
        return [cv2.matchTemplate(w[k], t[k], cv2.TM_CCOEFF_NORMED) for k in range(n)]

    ours, peer = best_of_turns([lambda: ncc(t, w, cfg), opencv], repeat)
    ref = best_time(lambda: ncc_ref.ncc(t, w, cfg), repeat)
    with one_thread():
        ours1, peer1 = best_of_turns([lambda: ncc(t, w, cfg), opencv], repeat)
    cv = np.stack(opencv())
    err = float(np.abs(fixed.score_value - cv).max())
    label = f"ncc fixed, {n} templates 21x21 in 100x100"
    return [
        row(label, ours, "s", "cv2.matchTemplate CCOEFF_NORMED (float32)", peer, target="<= 1x OpenCV",
            note=f"{n * 80 * 80 / ours / 1e6:.1f} M scores/s; max |fixed - OpenCV| {err:.1e} (incl. near-flat windows)"),
        row(label + ", 1 thread each", ours1, "s", "cv2.matchTemplate CCOEFF_NORMED (float32)", peer1,
            target="<= 1x OpenCV", note="per-core cost"),
        row(label, ours, "s", "frontend.ncc_ref (float64)", ref, note="same sums, float64 normalization"),
    ]


def _warp_rows(quick: bool, repeat: int) -> list[dict]:
    import cv2

    from frontend import warp_ref
    from frontend.warp_ncc_stats import warp_cases
    from hdl_models.warp import Mapping, WarpConfig, warp
    from vectors.stages.warp import textured_sources

    size = 256 if quick else 1024
    src = textured_sources(np.random.default_rng(0), 1, size)[0]
    H = np.array([[0.92, 0.12, 30.0], [-0.1, 0.95, 20.0], [2e-5, 3e-5, 1.0]])
    proj, aff = WarpConfig(), WarpConfig(mapping=Mapping.AFFINE)
    warp(src, H, (size, size), proj)
    warp(src, H, (size, size), aff)

    def opencv():
        return cv2.warpPerspective(src, H, (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)

    ours, peer = best_of_turns([lambda: warp(src, H, (size, size), proj, keep_coords=False), opencv], repeat)
    ours_c, peer_c = best_of_turns([lambda: warp(src, H, (size, size), proj), opencv], repeat)
    ours_aff = best_time(lambda: warp(src, H, (size, size), aff, keep_coords=False), repeat)
    fixed = warp(src, H, (size, size), proj)
    fl = warp_ref.warp(src, H, (size, size), proj)
    inside = (fl.coords >= 1).all(axis=-1) & (fl.coords <= size - 2).all(axis=-1)
    within = float(np.mean(np.abs(fixed.dst_value - fl.dst)[inside] <= 1.0))
    ref = best_time(lambda: warp_ref.warp(src, H, (size, size), proj), max(2, repeat // 2))
    with one_thread():
        ours1, peer1 = best_of_turns([lambda: warp(src, H, (size, size), proj, keep_coords=False), opencv], repeat)
    rows = [
        row(f"warp fixed PROJECTIVE {size}x{size}", ours, "s", "cv2.warpPerspective INTER_LINEAR", peer,
            target="<= 2x OpenCV", note=f"{size * size / ours / 1e6:.0f} M px/s; {100 * within:.3f} % of interior "
                                        f"pixels within 1 grey level of float64"),
        row(f"warp fixed PROJECTIVE {size}x{size}, 1 thread each", ours1, "s", "cv2.warpPerspective INTER_LINEAR",
            peer1, target="<= 2x OpenCV", note="per-core cost"),
        row(f"warp fixed PROJECTIVE {size}x{size} + coords port", ours_c, "s", "cv2.warpPerspective INTER_LINEAR",
            peer_c, note="also writes the source coordinates of every pixel (int32 x, y)"),
        row(f"warp fixed AFFINE {size}x{size}", ours_aff, "s", "cv2.warpPerspective INTER_LINEAR", peer,
            note="per-template affine generator (no divider); large outputs leave its accuracy range"),
        row(f"warp fixed PROJECTIVE {size}x{size}", ours, "s", "frontend.warp_ref (float64, numpy)", ref),
    ]
    n = 20 if quick else 100
    tsrc, tH = warp_cases(n, seed=1, src_size=64, out_size=21)
    warp(tsrc, tH, (21, 21), proj)

    def opencv_templates():
        return [cv2.warpPerspective(tsrc[k], tH[k], (21, 21), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
                for k in range(n)]

    ours_t, peer_t = best_of_turns([lambda: warp(tsrc, tH, (21, 21), proj, keep_coords=False), opencv_templates], repeat)
    rows.append(row(f"warp fixed, {n} templates 21x21", ours_t, "s", "cv2.warpPerspective per template", peer_t,
                    note="one call for the batch (host-side H checks included) vs one OpenCV call each"))
    return rows


def run(quick: bool = False) -> list[dict]:
    repeat = 3 if quick else 7
    return _ncc_rows(quick, repeat) + _warp_rows(quick, repeat)


if __name__ == "__main__":
    import sys

    print(markdown_table(run(quick="--quick" in sys.argv)))
