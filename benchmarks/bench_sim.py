"""Speed of the synthetic world: one 768x484 descent frame (ray cast onto the DEM, after numba
warm-up) at the paper's altitudes, and the IMU of the whole descent.

Peer of the render: OpenCV ``warpPerspective`` of the orthoimage by the flat-ground homography of
the same pose into a 768x484 image (what a flat-world renderer would cost). The target is under
50 ms per frame on the 2-core reference machine. The single-thread time and the CPU time are
reported too: on a shared machine the wall time of the parallel kernel also counts other
processes (with both cores free it is about half the single-thread time).

Beside each render row, the same frame with every camera effect on (``sim.REALISTIC_CAMERA``:
cast shadows, auto-exposure, motion blur over the exposure, optics PSF, electron sensor with
PRNU, lens distortion), its peer the effects-off render of the same run; the target is the same
50 ms. The shadow grids are built in the warm-up render (once per raster and sun). Its note
splits the frame into its stages (best of the runs each): the ray cast (with the shadow lookup
and the lens's rays), the motion blur, the PSF, the sensor, and the rest (the pose from the
trajectory, the frame's level and slab, auto-exposure, Python).
"""

from __future__ import annotations

import time

import numpy as np

try:
    from benchmarks.common import best_time, markdown_table, row
except ImportError:  # run as a script from benchmarks/
    from common import best_time, markdown_table, row


def _cpu_best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        c = time.process_time()
        fn()
        best = min(best, time.process_time() - c)
    return best


_STAGES = (("ray cast", "render", "render_kernel"), ("blur", "sensor", "motion_blur"),
           ("PSF", "sensor", "gaussian_psf"), ("sensor", "sensor", "sensor_kernel"))


def _stage_times(world, t, repeat: int) -> dict:
    """Best wall time (s) of each stage of ``world.render(t)`` (the functions of :data:`_STAGES`
    wrapped by a timer for the runs, then restored) and of the whole frame (``"total"``)."""
    import importlib

    best = {label: float("inf") for label, _, _ in _STAGES}
    saved = []

    def timed(label, f):
        def g(*a, **k):
            t0 = time.perf_counter()
            r = f(*a, **k)
            best[label] = min(best[label], time.perf_counter() - t0)
            return r
        return g

    try:
        for label, mod, name in _STAGES:
            m = importlib.import_module(f"sim.{mod}")
            saved.append((m, name, getattr(m, name)))
            setattr(m, name, timed(label, getattr(m, name)))
        best["total"] = best_time(lambda: world.render(t), repeat=repeat)
    finally:
        for m, name, f in saved:
            setattr(m, name, f)
    return {k: v for k, v in best.items() if v != float("inf")}


def _stage_note(st: dict) -> str:
    parts = [f"{k} {v * 1e3:.1f}" for k, v in st.items() if k != "total"]
    rest = st["total"] - sum(v for k, v in st.items() if k != "total")
    return "stages (ms): " + ", ".join(parts) + f", rest {rest * 1e3:.1f}"


def _homography(world, t):
    """Flat-ground homography orthoimage -> image of the pose at ``t`` (plane at the nadir height)."""
    import cv2

    m = world.terrain
    st = world.state(t)
    R_GtoC, p_CinG = world.camera.pose(st.q_GtoB, st.p_BinG)
    rc = m.G_to_pixel(p_CinG[None])[0]
    d = 0.2 * float(st.alt) / m.m_per_px  # a ground square well inside the view (map pixels)
    pts = np.array([[rc[0] + dr, rc[1] + dc] for dr in (-d, d) for dc in (-d, d)])
    h = float(m.height_at(rc[0], rc[1])[0])
    ned = np.stack([m.north0 - pts[:, 0] * m.m_per_px, m.east0 + pts[:, 1] * m.m_per_px, -h * np.ones(4)], axis=1)
    uv = world.camera.world_to_pixel(R_GtoC, p_CinG, m.local.from_ned(ned))
    H, _ = cv2.findHomography(pts[:, ::-1].astype(np.float32), uv.astype(np.float32))
    return H


def run(quick: bool = False) -> list[dict]:
    import cv2
    import numba

    import sim

    repeat = 3 if quick else 7
    t_build = time.perf_counter()
    world = sim.load_world("paper", seed=0)
    world.terrain  # noqa: B018 - builds the 7 m map
    t_build = time.perf_counter() - t_build
    rows = [row("build world + 7 m/px map (7x8 km)", t_build, "s", note="includes numba cache load")]
    from sim.config import REALISTIC_CAMERA

    real = sim.load_world("paper", seed=0, camera=REALISTIC_CAMERA)
    alts = (3500.0, 700.0) if quick else (3500.0, 1500.0, 700.0, 200.0, 50.0)
    for alt in alts:
        t = world.trajectory.time_at_altitude(alt)
        img, info = world.render(t)  # warm-up: compiles/loads the kernel and builds the raster
        ours = best_time(lambda: world.render(t), repeat=repeat)
        cpu = _cpu_best(lambda: world.render(t), repeat)
        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            one = best_time(lambda: world.render(t), repeat=repeat)
        finally:
            numba.set_num_threads(threads)
        H = _homography(world, t)
        ortho = np.ascontiguousarray(world.terrain.ortho)
        peer = best_time(lambda: cv2.warpPerspective(ortho, H, (768, 484), flags=cv2.INTER_LINEAR), repeat=repeat)
        st = _stage_times(world, t, repeat)
        rows.append(row(f"render 768x484 at {alt:.0f} m ({info.level_m_per_px:g} m raster)", ours, "s",
                        "cv2.warpPerspective (flat ground)", peer, target="< 50 ms",
                        note=f"{threads} threads; 1 thread {one * 1e3:.0f} ms; CPU {cpu * 1e3:.0f} ms; "
                             f"{info.offmap_pixels} off-map px; {_stage_note(st)}"))
        _, rinfo = real.render(t)  # warm-up: the effect kernels, the shadow grid of this raster
        eff = best_time(lambda: real.render(t), repeat=repeat)
        ecpu = _cpu_best(lambda: real.render(t), repeat)
        est = _stage_times(real, t, repeat)
        rows.append(row(f"render 768x484 at {alt:.0f} m, every camera effect on", eff, "s",
                        "same frame, effects off", ours, target="< 50 ms",
                        note=f"{threads} threads; CPU {ecpu * 1e3:.0f} ms; {rinfo.blur_samples} blur samples "
                             f"({rinfo.blur_px:.1f} px), {rinfo.shadowed_pixels} shadowed px, "
                             f"exposure {rinfo.exposure_time * 1e3:.2f} ms; {_stage_note(est)}"))
    ours = best_time(lambda: world.imu_samples(noise=True), repeat=repeat)
    n = len(world.imu_samples(noise=False).t)
    rows.append(row(f"IMU samples, whole descent ({n} at {world.imu.rate_hz:g} Hz, noisy)", ours, "s",
                    target="< 1 s", note="truth + noise, vectorized jets"))
    return rows


if __name__ == "__main__":
    rows = run()
    print(markdown_table(rows))
    for r in rows:
        if r["note"]:
            print(f"- {r['name']}: {r['note']}")
