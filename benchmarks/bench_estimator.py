"""Speed of the estimator (issue 7): propagation step, ML and OF updates at the paper's sizes, and
the projected time of a whole 376 s descent.

``run(quick=False) -> list[dict]`` returns rows with keys ``name, value, unit, peer, peer_value,
ratio, target, note`` (``ratio = value / peer_value`` when there is a peer). ``python
benchmarks/bench_estimator.py [--quick] [--json FILE]`` prints the table.

Sizes from the paper (section V, Table II, docs/design.md): window N = 20, IMU 50 Hz, up to 80 MLs
per image; ML phase 1 3 Hz for 60 s, ML phase 2 1 Hz for 134 s, OFs 3 Hz for the last 34 s.
Target: the whole descent 100× faster than real time on one core (< 3.76 s).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimator import CameraModel, Ekf, FilterParams, OfTrack, Planet  # noqa: E402
from estimator.blas import single_threaded_blas  # noqa: E402
from sim.quaternion import from_rotation, to_rotation  # noqa: E402

DESCENT_S = 376.0
IMU_HZ = 50.0
N_STEPS = int(DESCENT_S * IMU_HZ)          # 18,800
ML_IMAGES = 60 * 3 + 134 * 1              # phase 1 at 3 Hz, phase 2 at 1 Hz
OF_IMAGES = 34 * 3
PAPER_RATE_HZ = 20.0                      # C++ estimator, 2 GHz CPU, N = 20 (section V-A)

# A Mars-like point-mass planet (the estimator takes any caller's model)
GM = 4.282837e13
R_PLANET = 3.3895e6
OMEGA = np.array([0.0, 0.0, 7.088e-5])


def _gravity(p):
    r = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
    return (-GM / r**3) * p


def _gravity_gradient(p):
    r = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
    u = p / r
    return (GM / r**3) * (3.0 * np.outer(u, u) - np.eye(3))


PLANET = Planet(tuple(OMEGA), _gravity, _gravity_gradient)
CAMERA = CameraModel(fx=1115.0, fy=1138.0, cx=383.5, cy=241.5, width=768, height=484,
                     q_BtoC=(0.0, 0.0, 0.0, 1.0), p_CinB=(0.1, 0.0, 0.2))


def _initial(alt=1500.0):
    up = np.array([0.6, 0.0, 0.8])
    east = np.array([0.0, 1.0, 0.0])
    north = np.cross(up, east)
    R_BtoG = np.stack([east, -north, -up], axis=1)    # camera (= body z) looks down
    p = (R_PLANET + alt) * up
    return from_rotation(R_BtoG.T), p, up


def _new_filter(params):
    q, p, up = _initial()
    P0 = np.diag(np.repeat([1e-3, 1e-5, 0.5, 1e-3, 20.0], 3) ** 2)
    v = -10.0 * up + 3.0 * np.array([0.0, 1.0, 0.0])    # descending under the parachute
    return Ekf(params, CAMERA, PLANET, 0.0, q, p, v, P0=P0)


def _imu_stream(q_GtoB, p, n, rate=2 * math.pi):
    """Readings of a body spinning at ``rate`` about its z axis while hanging under a parachute."""
    t = np.arange(n + 1) / IMU_HZ
    C = to_rotation(q_GtoB)
    g_B = C @ (-_gravity(p) + np.cross(OMEGA, np.cross(OMEGA, p)))
    wm = np.zeros((n + 1, 3))
    am = np.zeros((n + 1, 3))
    for k, tk in enumerate(t):
        c, s = math.cos(rate * tk), math.sin(rate * tk)
        Rz = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]])
        wm[k] = [0.01 * math.sin(tk), 0.02 * math.cos(tk), rate]
        am[k] = Rz @ g_B + [0.05 * math.sin(3 * tk), 0.0, 0.1]
    return t, wm, am


def _filter_with_window(params, n_clones=20, steps_between=17):
    ekf = _new_filter(params)
    q, p, _ = _initial()
    t, wm, am = _imu_stream(q, p, n_clones * steps_between + 2)
    k = 0
    ekf.propagate(t[0], wm[0], am[0])
    for _ in range(n_clones):
        for _ in range(steps_between):
            k += 1
            ekf.propagate(t[k], wm[k], am[k])
        ekf.augment()
    return ekf


def _landmarks_seen_by(ekf, cid, n, rng, sigma=1.0):
    q_C, p_C, _ = ekf.clone_pose(cid)
    R = to_rotation(q_C)
    u = rng.uniform(20, CAMERA.width - 20, n)
    v = rng.uniform(20, CAMERA.height - 20, n)
    depth = 1500.0 + rng.uniform(-30, 30, n)
    rays = np.stack([(u - CAMERA.cx) / CAMERA.fx, (v - CAMERA.cy) / CAMERA.fy, np.ones(n)], 1) * depth[:, None]
    L = p_C + rays @ R          # p_L = p_C + Rᵀ p^C
    uv = np.stack([u, v], 1) + rng.normal(0, sigma, (n, 2))
    return uv, L


def _of_tracks(ekf, n_tracks, length, rng, sigma=1.0):
    ids = ekf.clone_ids[-length:]
    tracks = []
    q0, p0, _ = ekf.clone_pose(ids[-1])
    for _ in range(n_tracks):
        # a ground point seen by the newest clone, projected into the older ones
        uv, L = _landmarks_seen_by(ekf, ids[-1], 1, rng, 0.0)
        obs = []
        for c in ids:
            qc, pc, _ = ekf.clone_pose(c)
            pl = to_rotation(qc) @ (L[0] - pc)
            obs.append((c, np.array([CAMERA.fx * pl[0] / pl[2] + CAMERA.cx,
                                     CAMERA.fy * pl[1] / pl[2] + CAMERA.cy]) + rng.normal(0, sigma, 2)))
        tracks.append(OfTrack(obs))
    return tracks


def _time_propagation(params, n_steps, n_clones=20):
    ekf = _filter_with_window(params, n_clones)
    q, p, _ = _initial()
    t, wm, am = _imu_stream(q, p, n_steps)
    t = t + ekf.t + 1.0 / IMU_HZ
    t0 = time.perf_counter()
    for k in range(n_steps):
        ekf.propagate(t[k], wm[k], am[k])
    return (time.perf_counter() - t0) / n_steps, ekf


def _peer_propagation(n_steps, n=135):
    """The textbook float peer: Φ and Q_d by one 30×30 matrix exponential per step (Van Loan),
    ``P_EE ← Φ P Φᵀ + Q_d``, ``P_EC ← Φ P_EC`` in numpy (the estimate itself not included)."""
    rng = np.random.default_rng(0)
    F = rng.normal(0, 0.1, (15, 15))
    Qc = np.diag(np.full(15, 1e-8))
    A = rng.normal(size=(n, n))
    P = A @ A.T / n
    dt = 1.0 / IMU_HZ
    M = np.zeros((30, 30))
    t0 = time.perf_counter()
    for _ in range(n_steps):
        M[:15, :15] = -F
        M[:15, 15:] = Qc
        M[15:, 15:] = F.T
        E = scipy.linalg.expm(M * dt)
        Phi = E[15:, 15:].T
        Qd = Phi @ E[:15, 15:]
        P[:15, :15] = Phi @ P[:15, :15] @ Phi.T + Qd
        P[:15, 15:] = Phi @ P[:15, 15:]
        P[15:, :15] = P[:15, 15:].T
    return (time.perf_counter() - t0) / n_steps


def _time_updates(params, reps, make_inputs):
    """Median time of augment + update (+ marginalize at the end) on copies of a full window."""
    base = _filter_with_window(params)
    rng = np.random.default_rng(1)
    times, reports = [], []
    for _ in range(reps):
        ekf = copy.deepcopy(base)
        t0 = time.perf_counter()
        cid = ekf.augment()                       # the image's clone (the window is full: marginalizes)
        ml, of = make_inputs(ekf, cid, rng)
        t1 = time.perf_counter()
        rep = ekf.update(ml=ml, of=of)
        t2 = time.perf_counter()
        times.append((t1 - t0, t2 - t1))
        reports.append(rep)
    a = np.median([x[0] for x in times])
    u = np.median([x[1] for x in times])
    return a, u, reports[-1]


def run(quick: bool = False) -> list[dict]:
    """Measure and return the benchmark rows (see the module docstring). One core: BLAS is kept
    single-threaded for the filter and for the peer alike."""
    with single_threaded_blas():
        return _run(quick)


def _run(quick: bool) -> list[dict]:
    params = FilterParams(window=20)
    rows = []
    n_prop = 2000 if quick else N_STEPS
    # warm up (numba compile or cache load) before timing
    _time_propagation(params, 50)
    step_s, ekf_prop = _time_propagation(params, n_prop)
    peer_s = _peer_propagation(200 if quick else 1000)
    rows.append(dict(name="propagation step (N=20 clones, P 135x135)", value=step_s * 1e6, unit="us",
                     peer="scipy expm Van Loan + numpy", peer_value=peer_s * 1e6,
                     ratio=step_s / peer_s, target="< 100 us",
                     note=f"mean of {n_prop} Ekf.propagate calls incl. the Python gravity callback "
                          f"(gradient every {params.gravity_gradient_every} steps)"))

    # a steady ML phase: the previous ML image was recent, so no iterated update (timed below)
    params = FilterParams(window=20, iterate_after_gap_s=-1.0)

    def ml80(ekf, cid, rng):
        uv, L = _landmarks_seen_by(ekf, cid, 80, rng)
        return [(cid, uv, L)], []

    reps = 10 if quick else 40
    aug_s, ml_s, rep_ml = _time_updates(params, reps, ml80)
    rows.append(dict(name="ML update (N=20, 80 MLs)", value=ml_s * 1e3, unit="ms", peer=None,
                     peer_value=None, ratio=None, target=None,
                     note=f"gating, QR {rep_ml.rows}->{rep_ml.rows_compressed} rows, Joseph; "
                          f"{rep_ml.ml_used} used, {rep_ml.iterations} iteration(s)"))
    rate = 1.0 / (aug_s + ml_s)
    rows.append(dict(name="image rate (augment + 80-ML update)", value=rate, unit="Hz",
                     peer="paper C++ estimator, 2 GHz CPU, N=20", peer_value=PAPER_RATE_HZ,
                     ratio=rate / PAPER_RATE_HZ, target=">= 20 Hz", note=f"augment {aug_s * 1e3:.3f} ms"))

    def of40(ekf, cid, rng):
        return [], _of_tracks(ekf, 40, 12, rng)

    aug2_s, of_s, rep_of = _time_updates(params, reps, of40)
    rows.append(dict(name="OF update (N=20, 40 tracks x 12 views)", value=of_s * 1e3, unit="ms",
                     peer=None, peer_value=None, ratio=None, target=None,
                     note=f"triangulation, Givens nullspace, gating, QR {rep_of.rows}->"
                          f"{rep_of.rows_compressed} rows; {rep_of.of_used} used"))

    def iekf(ekf, cid, rng):
        return ml80(ekf, cid, rng)

    it_params = FilterParams(window=20, iterate_after_gap_s=0.0)
    _, it_s, rep_it = _time_updates(it_params, max(3, reps // 4), iekf)
    rows.append(dict(name="iterated ML update (N=20, 80 MLs)", value=it_s * 1e3, unit="ms",
                     peer=None, peer_value=None, ratio=None, target=None,
                     note=f"{rep_it.iterations} iterations (first image after a gap)"))

    total = N_STEPS * step_s + ML_IMAGES * (aug_s + ml_s) + OF_IMAGES * (aug2_s + of_s)
    rows.append(dict(name="projected 376 s descent", value=total, unit="s", peer="real time",
                     peer_value=DESCENT_S, ratio=total / DESCENT_S, target="< 3.76 s (100x real time)",
                     note=f"{N_STEPS} steps + {ML_IMAGES} ML images (80 MLs) + {OF_IMAGES} OF images "
                          f"(40 tracks); {DESCENT_S / total:.0f}x real time"))
    return rows


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--json", type=Path, help="also write the rows to this JSON file")
    a = ap.parse_args(argv)
    rows = run(quick=a.quick)
    cols = ["name", "value", "unit", "peer", "peer_value", "ratio", "target", "note"]
    widths = [max(len(c), *(len(_fmt(r[c])) for r in rows)) for c in cols]
    print("  ".join(c.ljust(w) for c, w in zip(cols, widths)))
    for r in rows:
        print("  ".join(_fmt(r[c]).ljust(w) for c, w in zip(cols, widths)))
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
