"""One simulated landing: the world, a front end and the EKF in the loop (``visinav descend``).

Algorithm 1 of the paper, step by step:

1. Propagate the filter with every IMU sample (eqs. 7-11).
2. At each image time, clone the camera pose (eqs. 12-13); if the window is full, first use the
   live OF tracks that the oldest clone carries and marginalize it.
3. ``delay_steps`` IMU samples later (footnote 1: processing latency), update with the image's
   measurements: its MLs (eqs. 14-17) and the OF tracks that ended (eqs. 18-19), stacked (IV-F).
   A clone that no track needs (ML-only images) is marginalized at once.
4. Record truth, estimate and 3σ in the local NED frame, NEES per block, and the Table II rows.

The filter starts at the scenario's first IMU sample with the error of IMU-only flight drawn from
its initial covariance (Table II: ~2.7 km, ~10 m/s), seeded. Front ends: ``none`` (IMU only),
``oracle`` (:mod:`frontend.oracle`), ``float``/``fixed`` (:mod:`frontend.pipeline`, the image
pipeline, which also gets the filter's estimate of each image's camera pose).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from estimator import CameraModel, Ekf, FilterParams, MlBatch, Planet, nees
from estimator.consistency import attitude_error as quat_error_angle
from estimator.consistency import imu_errors
from fixedpoint.errors import ConfigError, WorkbenchError
from frontend.oracle import OracleConfig, OracleFrontend
from sim import quaternion as Q

FRONTENDS = ("none", "oracle", "float", "fixed")
MAP_ERRORS = ("consider", "ignore")
CAMERA_ERRORS = ("estimate", "consider", "ignore")
PHASE_ROWS = ("begin_ml1", "end_ml1", "begin_ml2", "end_ml2", "begin_of", "touchdown")

#: trajectory.csv columns (docs/design.md, contract 3), local NED frame at the landing site
TRAJECTORY_COLUMNS = (
    ["t", "alt"]
    + [f"true_p{a}" for a in "ned"] + [f"est_p{a}" for a in "ned"]
    + [f"true_v{a}" for a in "ned"] + [f"est_v{a}" for a in "ned"]
    + [f"sig3_p{a}" for a in "ned"] + [f"sig3_v{a}" for a in "ned"]
    + [f"att_err_{a}_deg" for a in "xyz"] + [f"sig3_att_{a}_deg" for a in "xyz"]
    + ["nees_p", "nees_v", "nees_att"]
)


class DescentError(WorkbenchError):
    """A descent that cannot be run as asked."""


@dataclass(frozen=True)
class PoseEstimate:
    """The filter's estimate of a camera pose (a clone), handed to an image front end so it can
    predict where landmarks fall and size its search windows.

    ``q_GtoC`` (4,) JPL, ``R_GtoC`` (3, 3), ``p_CinG`` (3,), ``P`` (6, 6) covariance of
    [δθ_C, p̃_C] (rad², m²), ``t`` the image time, ``clone_id``.
    """

    t: float
    clone_id: int
    q_GtoC: np.ndarray
    R_GtoC: np.ndarray
    p_CinG: np.ndarray
    P: np.ndarray


def pose_estimate(ekf, cid) -> PoseEstimate:
    q, p, t = ekf.clone_pose(cid)
    return PoseEstimate(float(t), int(cid), q, Q.quat_to_rot_kernel(np.asarray(q, dtype=np.float64)), p,
                        ekf.covariance(cid))


@dataclass(frozen=True)
class DescendConfig:
    """How one landing is run.

    Attributes
    ----------
    delay_steps : int
        IMU samples between an image and its update (footnote 1 of the paper; default 0).
    init_sigma_p_m, init_sigma_v, init_sigma_theta_deg : float
        Per-axis 1σ of the initial error (IMU-only flight before the images: Table II's 2722 m and
        10.45 m/s at the first ML image are ~1570 m and ~6 m/s per axis).
    record_every : int
        Record a trajectory row every this many IMU samples (default 5: 10 Hz at 50 Hz).
    oracle : OracleConfig
    filter : FilterParams
        Its IMU noise densities are replaced by the scenario's IMU's, so the filter is told the
        truth about its sensor unless ``keep_filter_imu_noise`` is set.
    keep_filter_imu_noise : bool
    map_errors : str
        What the filter is told of the map's errors when the map is a product with errors
        (:mod:`sim.mapping`; a pristine map has none): ``"consider"`` (default) carries the
        specification's registration error as a Schmidt consider block (``Ekf.add_map_consider``)
        and each landmark's own map covariance in its measurement noise (``MlBatch.p_cov``);
        ``"ignore"`` tells it nothing (the landmarks are taken as exact: the filter of the
        pristine world, overconfident against a real map).
    camera_errors : str
        What the filter is told of its camera calibration's errors when the camera is calibrated
        with errors (``camera.calib_*`` sigmas > 0): ``"estimate"`` (default) makes the
        calibration's error a state with the calibration's stated sigmas as its prior, estimated
        online (``Ekf.add_camera_consider(..., estimate=True)``,
        :func:`sim.camera.calibration_jacobian`); ``"consider"`` carries it as a Schmidt consider
        block, never corrected; ``"ignore"`` takes the calibrated camera as exact.
    node_margin_L : float
        A map-error node the footprint has left is marginalized once it is farther than the
        footprint's radius plus this many correlation lengths from its centre; a node needed
        again later is re-added from the nodes still carried (:class:`NodeField`), having lost
        what the filter learnt about it beyond them. Default 0: the nodes within the footprint's
        radius and the supports its landmarks are kriged from stay, no others. Measured against 3 (the field's correlation there is
        exp(-9)), oracle, ``paper``, seeds 0-9 side by side: 90.4 against 134.2 CPU-s, touchdown
        12.73 against 12.80 m (medians), mean NEES p / v / att 3.59 / 4.36 / 3.77 against
        3.66 / 4.41 / 3.75 (band 1.68-4.70); the float front end's 10 landings hold Table II's
        factor of two with it (README).
    """

    delay_steps: int = 0
    init_sigma_p_m: float = 1570.0
    init_sigma_v: float = 6.0
    init_sigma_theta_deg: float = 0.3
    record_every: int = 5
    oracle: OracleConfig = field(default_factory=OracleConfig)
    filter: FilterParams = field(default_factory=FilterParams)
    keep_filter_imu_noise: bool = False
    map_errors: str = "consider"
    camera_errors: str = "estimate"
    node_margin_L: float = 0.0

    def __post_init__(self):
        if not (isinstance(self.node_margin_L, (int, float)) and not isinstance(self.node_margin_L, bool)
                and math.isfinite(self.node_margin_L) and self.node_margin_L >= 0):
            raise ConfigError(f"node_margin_L must be a finite number >= 0, got {self.node_margin_L!r}")
        if self.camera_errors not in CAMERA_ERRORS:
            raise ConfigError(f"camera_errors must be one of {', '.join(CAMERA_ERRORS)}, got {self.camera_errors!r}")
        if self.map_errors not in MAP_ERRORS:
            raise ConfigError(f"map_errors must be one of {', '.join(MAP_ERRORS)}, got {self.map_errors!r}")
        if self.delay_steps < 0:
            raise ConfigError(f"delay_steps must be >= 0, got {self.delay_steps}")
        if self.record_every < 1:
            raise ConfigError(f"record_every must be >= 1, got {self.record_every}")
        for n in ("init_sigma_p_m", "init_sigma_v", "init_sigma_theta_deg"):
            if not getattr(self, n) >= 0:
                raise ConfigError(f"{n} must be >= 0, got {getattr(self, n)}")


def initial_estimate(world, imu, cfg: DescendConfig, params: FilterParams, rng):
    """Initial estimate and covariance: truth at the first sample plus an error drawn from P0."""
    st = world.trajectory.state(float(imu.t[0]))
    s = np.repeat([math.radians(cfg.init_sigma_theta_deg), world.imu.bias_g0, cfg.init_sigma_v,
                   world.imu.bias_a0, cfg.init_sigma_p_m], 3)
    s = np.maximum(s, 1e-12)
    P0 = np.diag(s ** 2)
    e = s * rng.standard_normal(15)
    # q_true = δq ⊗ q̂  =>  q̂ = δq⁻¹ ⊗ q_true
    q0 = Q.product(Q.conjugate(Q.small_angle(e[0:3])), st.q_GtoB)
    bg0 = imu.bg[0] - e[3:6]
    v0 = np.asarray(st.v_BinG, float) - e[6:9]
    ba0 = imu.ba[0] - e[9:12]
    p0 = np.asarray(st.p_BinG, float) - e[12:15]
    # the filter cannot know the true initial biases: it starts from zero with the bias prior
    bg0 = bg0 - imu.bg[0]
    ba0 = ba0 - imu.ba[0]
    return Q.normalize(q0), bg0, v0, ba0, p0, P0


class TrajectoryRecorder:
    """The rows of ``trajectory.csv`` (:data:`TRAJECTORY_COLUMNS`) and the errors of the Table II
    rows: :meth:`record` keeps a sample's estimate and covariance blocks, :meth:`table` computes
    every row at the end, :meth:`errors` one sample's errors now."""

    def __init__(self, world):
        self.world = world
        self.R_GtoN = world.local.R_GtoN
        self._k, self._x, self._P = [], [], []

    def errors(self, ekf, st):
        """NED position/velocity errors (est − true), their 3σ, attitude error, NEES per block."""
        R = self.R_GtoN
        e = imu_errors(ekf, st.q_GtoB, st.v_BinG, st.p_BinG)
        P = ekf.P
        Pp, Pv, Pa = P[12:15, 12:15], P[6:9, 6:9], P[0:3, 0:3]
        return {
            "p": -R @ e["position"], "v": -R @ e["velocity"], "att": e["attitude"],
            "sig3_p": 3 * np.sqrt(np.diag(R @ Pp @ R.T)), "sig3_v": 3 * np.sqrt(np.diag(R @ Pv @ R.T)),
            "sig3_att": 3 * np.sqrt(np.diag(Pa)),
            "nees": (nees(e["position"], Pp), nees(e["velocity"], Pv), nees(e["attitude"], Pa)),
        }

    def record(self, ekf, k):
        """Keep what trajectory row ``k`` (an IMU sample) needs; :meth:`table` computes the rows."""
        st = ekf.state
        self._k.append(k)
        self._x.append(st.x[:16].copy())
        self._P.append(st.P[:15, :15].copy())

    def table(self, truth, t):
        """The :data:`TRAJECTORY_COLUMNS` rows of every :meth:`record`, (K, C), from the truth at
        the IMU samples (``truth`` of :meth:`sim.trajectory.Trajectory.state`, times ``t``).

        All rows at once, as :meth:`errors` computes one: each product has the operand shapes it
        has there (a stack of the same small matrices, so the same BLAS call per row and the same
        bits; ``tests/test_descend.py`` holds it to the row-by-row form). Row by row, the 3761
        rows of ``paper`` took ~0.7 CPU-s of a landing's ~10 (numpy's per-call overhead)."""
        k = np.asarray(self._k, dtype=np.int64)
        x, P = np.asarray(self._x), np.asarray(self._P)
        R = self.R_GtoN
        e_att = quat_error_angle(truth.q_GtoB[k], x[:, 0:4])
        e_v = np.asarray(truth.v_BinG, dtype=np.float64)[k] - x[:, 7:10]
        e_p = np.asarray(truth.p_BinG, dtype=np.float64)[k] - x[:, 13:16]
        Pp, Pv, Pa = P[:, 12:15, 12:15], P[:, 6:9, 6:9], P[:, 0:3, 0:3]

        def rot(A, v):                                 # A @ v per row: (3, 3) @ (3,)
            return (A @ v[:, :, None])[:, :, 0]

        def sig3(B):                                   # 3 sqrt(diag(R B Rᵀ)) per row
            return 3 * np.sqrt(np.diagonal(R @ B @ R.T, axis1=1, axis2=2))

        def nees_rows(e, B):                           # eᵀ solve(B, e) per row: (3,) @ (3,)
            return (e[:, None, :] @ np.linalg.solve(B, e[:, :, None]))[:, 0, 0]

        true_p = (np.asarray(truth.p_BinG, dtype=np.float64)[k] - self.world.local.p_origin_inG)[:, None, :] @ R.T
        true_p = true_p[:, 0, :]                       # to_ned of one (1, 3) point per row
        true_v = rot(R, np.asarray(truth.v_BinG, dtype=np.float64)[k])
        return np.column_stack([
            np.asarray(t, dtype=np.float64)[k], np.asarray(truth.alt, dtype=np.float64)[k],
            true_p, true_p + rot(-R, e_p), true_v, true_v + rot(-R, e_v), sig3(Pp), sig3(Pv),
            np.degrees(e_att), np.degrees(3 * np.sqrt(np.diagonal(Pa, axis1=1, axis2=2))),
            nees_rows(e_p, Pp), nees_rows(e_v, Pv), nees_rows(e_att, Pa)])


def _node_key(ij):
    """Node (i, j) -> one int64 that sorts as (i, j) does (|j| < 2^31)."""
    return ij[..., 0] * (1 << 32) + ij[..., 1]


class NodeField:
    """One scalar error field of the map product carried on nodes (consider block ``name``).

    The field (σ ``sigma``, correlation :func:`sim.mapping.field_correlation` over ``L``) lives on
    the nodes of a grid of spacing ``L / sqrt(2)``; a landmark's value is the simple-kriging
    interpolation of the 4 × 4 nodes around its cell, plus the kriging residual in its own noise.
    Why 16 and not the cell's 4: what a small footprint sees of the field is its tilt, and
    kriging from 4 nodes leaves 18 % of the field's structure function at 50 m in the residual
    (3 % of its variance), which the residual's noise cannot carry as a tilt; from 16 nodes, 6 %
    (1 %). Under the tilt the filter read the DEM field's slope along the track as vertical
    velocity (oracle, ``paper``, ML phase 2). Landmarks
    seen again in later images, and their neighbours, see the same nodes, so the filter cannot
    average the field away over images. Nodes join when the footprint reaches them, conditioned
    on the nodes carried (:meth:`estimator.Ekf.extend_consider`), and leave when it is far
    (:meth:`estimator.Ekf.shrink_consider`). What a unit of the field does to a landmark is the
    caller's: a direction (K, 3) in G per landmark.
    """

    def __init__(self, ekf, name: str, sigma: float, L: float, corr, margin_L: float = 0.0):
        self.ekf, self.name, self.sigma, self.L, self._corr = ekf, name, float(sigma), float(L), corr
        self.margin_L = float(margin_L)
        self.step = self.L / math.sqrt(2.0)
        self.nodes: list[tuple[int, int]] = []        # node (i, j) at (i step, j step) NE, in block order
        # the 4 x 4 kriging support around a landmark's cell (i0 - 1 .. i0 + 2, j0 - 1 .. j0 + 2)
        self._offs = np.array([[a, b] for a in range(-1, 3) for b in range(-1, 3)])
        sup = self._offs.astype(float) * self.step
        self._Cinv = np.linalg.inv(self._cov(sup, sup) + 1e-9 * np.eye(len(sup)))
        ekf.add_map_consider(name, np.zeros((0, 0)))

    def _cov(self, a, b):
        """Field correlation between ground points a (m, 2) and b (n, 2)."""
        d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
        return self._corr(d, self.L)

    def _node_ne(self, nodes) -> np.ndarray:
        return np.asarray(nodes, float).reshape(-1, 2) * self.step

    def _update_nodes(self, needed: set, center, radius, shared: dict | None = None,
                      changes: list | None = None) -> None:
        """Retire the nodes the footprint has left and add those ``needed``; ``shared``: see
        :meth:`rows`. The covariance's change goes to ``changes`` (for one
        :meth:`estimator.Ekf.resize_consider` of several fields) or, when None, to the filter now."""
        geo = self._geometry(needed, center, radius, shared)
        keep, B, P_cond = geo["keep"], None, None
        if keep is not None:
            self.nodes = list(geo["kept"])
        new = geo["new"]
        if new:
            s2 = self.sigma ** 2
            C_nn = s2 * geo["c_nn"]
            if self.nodes:
                C_no = s2 * geo["c_no"]
                C_oo = s2 * geo["c_oo"] + 1e-6 * s2 * np.eye(len(self.nodes))
                B = np.linalg.solve(C_oo, C_no.T).T
                P_cond = C_nn - B @ C_no.T
            else:
                B = np.zeros((len(new), 0))
                P_cond = C_nn
            P_cond = P_cond + 1e-6 * s2 * np.eye(len(new))
            self.nodes.extend(new)
        if keep is None and not new:
            return
        change = (self.name, keep, B, P_cond)
        if changes is None:
            self.ekf.resize_consider([change])
        else:
            changes.append(change)

    def _geometry(self, needed: set, center, radius, shared: dict | None) -> dict:
        """What :meth:`_update_nodes` computes from the nodes alone (not from σ): the nodes kept
        (``keep`` None: all), the new ones and the unit-σ correlations among them. A field whose
        nodes, grid and correlation model are those the ``shared`` dict was filled for takes the
        values from it (the same inputs, the same values: the fields of one correlation model carry
        the same nodes, updated with the same support one after the other)."""
        model = (self.L, self._corr, self.step, self.margin_L)
        if shared is not None and shared.get("model") == model and shared.get("before") == self.nodes:
            return shared
        keep, kept = None, self.nodes
        # retire nodes the footprint has left (beyond its radius + node_margin_L; marginalize: exact)
        if self.nodes:
            ne = self._node_ne(self.nodes)
            k = np.hypot(ne[:, 0] - center[0], ne[:, 1] - center[1]) <= radius + self.margin_L * self.L
            k |= np.array([n in needed for n in self.nodes])
            if not k.all():
                keep, kept = k, [n for n, kk in zip(self.nodes, k) if kk]
        new = sorted(needed.difference(kept))
        geo = {"model": model, "before": list(self.nodes), "keep": keep, "kept": kept if keep is not None else None,
               "new": new}
        if new:
            ne_new = self._node_ne(new)
            geo["c_nn"] = self._cov(ne_new, ne_new)
            if kept:
                ne_old = self._node_ne(kept)
                geo["c_no"] = self._cov(ne_new, ne_old)
                geo["c_oo"] = self._cov(ne_old, ne_old)
        if shared is not None:
            shared.clear()
            shared.update(geo)
        return geo

    def support(self, ne):
        """The kriging support of landmarks at ground ``ne`` (K, 2): their 4 × 4 node cells
        (K, 16, 2), weights (K, 16), unit-σ residual variance (K,), the distinct nodes needed and
        the footprint's centre and radius. It depends on the field's ``L`` and correlation function
        only (not its σ), so fields of one correlation model share it (:meth:`MapErrorModel.batch`)."""
        ij0 = np.floor(ne / self.step).astype(np.int64)
        cells = ij0[:, None, :] + self._offs[None, :, :]            # (K, 16, 2)
        c = self._corr(np.hypot(*(ne[:, None, :] - cells * self.step).transpose(2, 0, 1)), self.L)  # (K, 16)
        wts = c @ self._Cinv                                        # the support's covariance is symmetric
        resid = np.maximum(1.0 - np.sum(wts * c, axis=1), 0.0)
        center = ne.mean(axis=0)
        radius = float(np.max(np.hypot(ne[:, 0] - center[0], ne[:, 1] - center[1]))) if len(ne) else 0.0
        _, first = np.unique(_node_key(cells.reshape(-1, 2)), return_index=True)
        needed = set(map(tuple, cells.reshape(-1, 2)[first].tolist()))
        return cells, wts, resid, needed, center, radius

    def rows(self, ne, direction, support=None, shared: dict | None = None, changes: list | None = None):
        """Landmarks at ground ``ne`` (K, 2) whose point moves by ``direction`` (K, 3) per unit of
        the field: (kriging-residual covariance (K, 3, 3), Jacobian (K, 3, d) over the nodes).
        ``support``: :meth:`support` of ``ne``, when a field of the same ``L`` computed it;
        ``shared``: a dict the fields of that support pass one after the other, in which the
        first leaves what depends on the nodes only (their update's geometry, the support nodes'
        columns) for the others, whose nodes are the same (:meth:`MapErrorModel.batch`);
        ``changes``: see :meth:`_update_nodes`."""
        cells, wts, resid, needed, center, radius = support if support is not None else self.support(ne)
        resid = resid * self.sigma ** 2
        self._update_nodes(needed, center, radius, shared, changes)
        if shared is not None and shared.get("col_nodes") == self.nodes:
            col = shared["col"]
        else:
            # each support node's column in the block: node keys sorted once, looked up vectorized
            nodes = np.asarray(self.nodes, dtype=np.int64).reshape(-1, 2)
            order = np.argsort(_node_key(nodes))
            col = order[np.searchsorted(_node_key(nodes)[order], _node_key(cells))]  # (K, 16)
            if shared is not None:
                shared["col_nodes"], shared["col"] = list(self.nodes), col
        Jf = np.zeros((len(ne), 3, len(self.nodes)))
        # the 16 nodes of one landmark are distinct columns: one scatter, no accumulation
        Jf[np.arange(len(ne))[:, None], :, col] = wts[:, :, None] * direction[:, None, :]
        return resid[:, None, None] * np.einsum("ki,kj->kij", direction, direction), Jf


class MapErrorModel:
    """What the filter is told of its maps' errors (``DescendConfig.map_errors = "consider"``),
    from the map product's specification (:mod:`sim.mapping`), never from the drawn errors.

    Schmidt consider blocks (:meth:`estimator.Ekf.add_map_consider`), never estimated:

    1. ``"map"`` — the registration common to every landmark of the product (both maps are
       resolutions of one product): georeference shift, DEM offset, rotation, scale (5 numbers,
       :func:`sim.mapping.registration_covariance`), with each landmark's Jacobian.
    2. ``"map_field"`` — the DEM's correlated relative error (6 m over ~500 m), a
       :class:`NodeField` along the down axis.
    3. ``"map_rect"``, ``"map_rect_n"``, ``"map_rect_e"`` — the orthorectification error: the
       photo was rectified on a DEM off by a field ``dz_r`` (7 m RMS over ~500 m), which moves
       the content radially from the photo's nadir by ``dz_r (p − nadir) / H``. The nadir is
       known only to lie within ``photo_nadir_spread_m`` of the map centre ``c``, so the
       displacement is ``dz_r (p − c) / H`` (field ``map_rect``, σ of ``dz_r``) plus
       ``g = dz_r (c − nadir) / H`` (fields ``map_rect_n`` / ``_e``, σ = σ_dz R / (2 H) per axis
       for a nadir uniform in a disc of radius R), each with its down component through the
       DEM's slope where the landmark's height is read. The same content is displaced the same
       in every image that sees it, which an independent per-landmark noise (the earlier model)
       lets the filter average away: seed 2 of ``paper``, oracle, averaged a NEES of 20–30 with
       it, and 3 / 8 / 12 (p / v / att) with the rectification error removed from the world.
    4. ``"map_local"`` — what one image's landmarks share of the rest of their own errors
       (slope-coupled shifts; :func:`sim.mapping.split_footprint_covariance`), a Gauss–Markov
       step per image over the distance the footprint moved (:meth:`estimator.Ekf.decay_consider`).

    What is left of each landmark's own error goes into its measurement noise (``MlBatch.p_cov``).
    The obvious alternative, every landmark's map error as independent measurement noise, lets
    80 landmarks in hundreds of images average away errors they share: measured here, the filter
    then holds its attitude to a fifth of its error after ML phase 1, and the velocity drifts
    from there (``docs/estimator.md``).
    """

    def __init__(self, world, ekf, margin_L: float = 0.0):
        from sim.mapping import LE90_PER_SIGMA, field_correlation, split_footprint_covariance

        self.world, self.ekf = world, ekf
        mp = world.config.map_product
        self._corr, self._split = field_correlation, split_footprint_covariance
        self.L = mp.dem_correlation_m
        self.R_GtoN = world.local.R_GtoN
        ekf.add_map_consider("map", world.map_registration_covariance())
        self.fields = []                                # (NodeField, kind)
        sigma_f = mp.scale * mp.dem_rel_le90_m / LE90_PER_SIGMA
        if sigma_f > 0:
            self.fields.append((NodeField(ekf, "map_field", sigma_f, mp.dem_correlation_m, field_correlation,
                                          margin_L), "dem"))
        sigma_r = mp.scale * mp.rect_dem_rmse_m
        self.rect = sigma_r > 0
        if self.rect:
            H, R = mp.photo_height_m, mp.photo_nadir_spread_m
            self.H = H
            self.center_ne = np.asarray(world.map_product.errors.center_ne, float)
            self.fields.append((NodeField(ekf, "map_rect", sigma_r, mp.rect_correlation_m, field_correlation,
                                          margin_L), "rect"))
            if R > 0:
                for axis in ("n", "e"):
                    self.fields.append((NodeField(ekf, f"map_rect_{axis}", sigma_r * R / (2.0 * H),
                                                   mp.rect_correlation_m, field_correlation, margin_L),
                                        f"rect_{axis}"))
        self._center = None

    def _directions(self, kind, ne, grad):
        """A unit of field ``kind`` moves each landmark by (K, 3) in G."""
        d = np.zeros((len(ne), 3))                     # NED
        if kind == "dem":
            d[:, 2] = 1.0
        else:
            if kind == "rect":
                d[:, :2] = (ne - self.center_ne) / self.H
            else:
                d[:, 0 if kind == "rect_n" else 1] = 1.0
            d[:, 2] = -np.sum(grad * d[:, :2], axis=1)   # its height is read where it moved to
        return d @ self.R_GtoN                          # NED -> G: R_GtoNᵀ d

    def batch(self, cid, ev, uv, p_LinG) -> MlBatch:
        w = self.world
        mp = w.terrain if ev.phase == "ml1" else w.fine_map
        J, cov = mp.landmark_errors_G(p_LinG, dem_field=False, rect=not self.rect)
        ne = np.atleast_2d(w.local.to_ned(p_LinG))[:, :2]
        grad = mp.slope_ne(p_LinG) if self.rect else None
        blocks, jacs = ["map"], [J]
        supports = {}                                   # one kriging support per correlation model
        shared = {}                                     # ... and what its fields' nodes share
        changes = []                                    # the fields' node changes: one re-layout of P
        for field, kind in self.fields:
            key = (field.L, field._corr)                # what NodeField.support depends on
            if key not in supports:
                supports[key] = field.support(ne)
                shared[key] = {}
            c, Jf = field.rows(ne, self._directions(kind, ne, grad), supports[key], shared[key], changes)
            cov = cov + c
            blocks.append(field.name)
            jacs.append(Jf)
        if changes:
            self.ekf.resize_consider(changes)
        # the rest: shared over the footprint (decaying as it moves) and each landmark's own
        shared, own, _, center = self._split(cov, ne, self.L)
        if self._center is None:
            self.ekf.add_map_consider("map_local", shared)   # at the first image: no zero-variance block
        else:
            self.ekf.decay_consider("map_local", float(self._corr(np.hypot(*(center - self._center)), self.L)),
                                    shared)
        self._center = center
        return MlBatch(cid, uv, p_LinG, (*blocks, "map_local"), own, (*jacs, None))


def _add_camera_consider(ekf, cal, cc, estimate: bool) -> None:
    """The calibration's stated errors as the block ``"camera"``, estimated or considered
    (``DescendConfig.camera_errors``)."""
    from sim.camera import calibration_errors, calibration_jacobian

    idx, sig = calibration_errors(cc.calib_focal_sigma, cc.calib_principal_point_sigma_px, cc.calib_distortion_sigma)
    ekf.add_camera_consider("camera", np.diag(sig ** 2), lambda uv: calibration_jacobian(cal, uv, idx), estimate=estimate)


def _phase_row(name, t, alt, e):
    return {"name": name, "t": float(t), "altitude": float(alt), "pos_err": float(np.linalg.norm(e["p"])),
            "vel_err": float(np.linalg.norm(e["v"])),
            "pos_sig3": [float(x) for x in e["sig3_p"]], "vel_sig3": [float(x) for x in e["sig3_v"]],
            "att_sig3_deg": [float(np.degrees(x)) for x in e["sig3_att"]]}


def run_descent(scenario: str = "paper", frontend: str = "oracle", seed: int = 0,
                cfg: DescendConfig | None = None, world=None, image_frontend=None, progress=None,
                scenario_overrides: dict | None = None) -> dict:
    """Fly one landing; returns the results dict and the trajectory table.

    ``image_frontend`` (for ``float``/``fixed``) is an object with ``ml(event, estimate)`` ->
    an :class:`frontend.oracle.MlMeasurement`-like result, ``of(event, clone_id, estimate)`` ->
    (ended tracks, σ px), ``end_tracks_with(clone_id)``, ``noise`` (a NoiseModel for σ),
    ``needs_estimate = True`` and optionally ``start(world, seed)``; ``estimate`` is a
    :class:`PoseEstimate`. ``scenario_overrides`` go to :func:`sim.load_world` (e.g.
    ``{"schedule__ml2_rate_hz": 5.0}`` for another matching rate).

    Returns
    -------
    dict with ``results`` (the ``results.json`` content), ``trajectory`` ((K, C) float array of
    :data:`TRAJECTORY_COLUMNS`), ``images`` (per image: t, alt, MLs measured/used/rejected, OF
    tracks ended/used). With an image front end that has ``summary()`` (:mod:`frontend.pipeline`),
    ``results["frontend_stats"]`` holds its run statistics and ``frontend_images`` its per-image rows.
    """
    import sim

    if frontend not in FRONTENDS:
        raise DescentError(f"unknown front end {frontend!r} (known: {', '.join(FRONTENDS)})")
    if frontend in ("float", "fixed") and image_frontend is None:
        raise DescentError(f"front end {frontend!r} needs the image pipeline (frontend.pipeline)")
    cfg = cfg or DescendConfig()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DescentError(f"seed must be a non-negative integer, got {seed!r}")
    t_wall = time.perf_counter()
    world = world or sim.load_world(scenario, seed=int(seed), **(scenario_overrides or {}))
    imu = world.imu_samples(noise=True)
    params = cfg.filter
    if not cfg.keep_filter_imu_noise:
        import dataclasses

        params = dataclasses.replace(params, sigma_g=world.imu.sigma_g, sigma_wg=world.imu.sigma_wg,
                                     sigma_a=world.imu.sigma_a, sigma_wa=world.imu.sigma_wa)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x1417]))
    q0, bg0, v0, ba0, p0, P0 = initial_estimate(world, imu, cfg, params, rng)
    # the filter's camera is the calibrated one (the truth only when calibration is perfect)
    cal = getattr(world, "calibrated_camera", world.camera)
    ekf = Ekf(params, CameraModel.from_object(cal),
              Planet.from_object(world.planet),
              float(imu.t[0]), q0, p0, v0, b_g=bg0, b_a=ba0, P0=P0)
    # the filter knows its maps have errors (from their specification, not the drawn ones)
    map_consider = frontend != "none" and cfg.map_errors == "consider" and world.map_product is not None
    map_model = MapErrorModel(world, ekf, cfg.node_margin_L) if map_consider else None
    # ... and that its camera's calibration has errors (from the calibration's sigmas)
    cam_consider = frontend != "none" and cfg.camera_errors != "ignore" and cal is not world.camera
    if cam_consider:
        _add_camera_consider(ekf, cal, world.config.camera, estimate=cfg.camera_errors == "estimate")
    fe = None
    if frontend == "oracle":
        fe = OracleFrontend(world, cfg.oracle, seed=int(seed))
    elif frontend in ("float", "fixed"):
        fe = image_frontend
    events = sorted(world.image_schedule, key=lambda e: e.t) if fe is not None else []
    # image front ends predict from the filter's estimate; the oracle needs none
    needs_estimate = bool(getattr(fe, "needs_estimate", False))
    if fe is not None and hasattr(fe, "start"):
        fe.start(world, seed=int(seed))
    truth = world.trajectory.state(imu.t)
    rec = TrajectoryRecorder(world)
    images, phases = [], {}
    first = {"ml1": None, "ml2": None, "of": None}
    last = {"ml1": None, "ml2": None}
    ev_i = 0
    pending = []  # (process at sample index, event, clone id)
    K = imu.t.size

    def truth_at(k):
        return type("S", (), {"t": imu.t[k], "q_GtoB": truth.q_GtoB[k], "v_BinG": truth.v_BinG[k],
                              "p_BinG": truth.p_BinG[k], "alt": truth.alt[k]})

    def process(k, ev, cid):
        st = truth_at(k)
        # the Table II rows need the errors before the first image of a phase and after its
        # images (each is 3 NEES solves and a few products: not for every image when not needed)
        ml_phases = [ph for ph in ("ml1", "ml2") if ev.ml and (ev.phase == ph or (ph == "ml2" and ev.phase == "ml2+of"))]
        need_before = any(first[ph] is None for ph in ml_phases) or (ev.of and first["of"] is None)
        before = rec.errors(ekf, st) if need_before else None
        info = {"t": ev.t, "alt": ev.alt, "phase": ev.phase, "ml_measured": 0, "ml_used": 0, "ml_rejected": 0,
                "of_ended": 0, "of_used": 0, "of_rejected": 0, "ml_outliers": 0}
        ml, of, sig_ml, sig_of = [], [], None, None
        est = pose_estimate(ekf, cid) if needs_estimate else None
        if ev.ml:
            m = fe.ml(ev, est) if needs_estimate else fe.ml(ev)
            info["ml_measured"] = len(m.uv)
            info["ml_outliers"] = int(np.sum(m.outlier)) if hasattr(m, "outlier") else 0
            if len(m.uv):
                if map_model is not None:
                    ml = [map_model.batch(cid, ev, m.uv, m.p_LinG)]
                else:
                    ml = [MlBatch(cid, m.uv, m.p_LinG)]
                sig_ml = m.sigma_px
        if ev.of:
            tracks, sig_of = fe.of(ev, cid, est) if needs_estimate else fe.of(ev, cid)
            info["of_ended"] = len(tracks)
            of = tracks
        reports = []
        if ml and of and abs(sig_ml - sig_of) < 1e-12:
            reports.append(ekf.update(ml=ml, of=of, sigma_px=sig_ml, marginalize=False))
        else:
            if ml:
                reports.append(ekf.update(ml=ml, sigma_px=sig_ml, marginalize=False))
            if of:
                reports.append(ekf.update(of=of, sigma_px=sig_of, marginalize=False))
        for r in reports:
            info["ml_used"] += r.ml_used
            info["of_used"] += r.of_used
            info["ml_rejected"] += r.ml_rejected_total
            info["of_rejected"] += r.of_rejected_total
        if not ev.of and cid in ekf.clone_ids:
            ekf.marginalize(cid)  # an ML-only clone has served its one update
        after = rec.errors(ekf, st) if ml_phases else None
        images.append(info)
        for ph in ml_phases:
            if first[ph] is None:
                first[ph] = (ev, before)
            last[ph] = (ev, after)
        if ev.of and first["of"] is None:
            first["of"] = (ev, before)

    ev_t = np.array([e.t for e in events], dtype=np.float64)
    k = 0
    while k < K:
        t_k = float(imu.t[k])
        if k > 0:
            # images inside (t_{k-1}, t_k]: clone at the image's own time
            while ev_i < len(events) and events[ev_i].t <= t_k:
                ev = events[ev_i]
                ev_i += 1
                if ev.t < float(imu.t[0]):
                    continue
                if ekf.window_full and ekf.clone_ids:
                    old = ekf.clone_ids[0]
                    ending = fe.end_tracks_with(old) if hasattr(fe, "end_tracks_with") else []
                    if ending:
                        ekf.update(of=ending, sigma_px=fe.noise.table("of").at(ev.alt)[0], marginalize=False)
                    if old in ekf.clone_ids:
                        ekf.marginalize(old)
                cid = ekf.augment(ev.t)
                pending.append((k + cfg.delay_steps, ev, cid))
        # the samples k..k_end have nothing to do between them (no image, no delayed update, no
        # record): one propagate_many call, the filter's compiled loop (the same steps as one by one)
        k_end = min(K - 1, k + (-k) % cfg.record_every)
        if pending:
            k_end = min(k_end, max(pending[0][0], k))
        if ev_i < len(events):
            k_end = min(k_end, max(int(np.searchsorted(imu.t, ev_t[ev_i], side="left")) - 1, k))
        if progress is not None:
            k_end = min(k_end, k + (-k) % 500)
        k0 = max(k, 1)
        if k_end >= k0:
            ekf.propagate_many(imu.t[k0:k_end + 1], imu.wm[k0:k_end + 1], imu.am[k0:k_end + 1])
        k = k_end
        while pending and pending[0][0] <= k:
            _, ev, cid = pending.pop(0)
            process(k, ev, cid)
        if k % cfg.record_every == 0 or k == K - 1:
            rec.record(ekf, k)
        if progress is not None and k % 500 == 0:
            progress(k / K)
        k += 1
    # Table II rows
    for name, key, which in (("begin_ml1", "ml1", first), ("end_ml1", "ml1", last), ("begin_ml2", "ml2", first),
                             ("end_ml2", "ml2", last), ("begin_of", "of", first)):
        if which.get(key) is not None:
            ev, e = which[key]
            phases[name] = _phase_row(name, ev.t, ev.alt, e)
    e_td = rec.errors(ekf, truth_at(K - 1))
    phases["touchdown"] = _phase_row("touchdown", imu.t[-1], truth.alt[-1], e_td)
    traj = rec.table(truth, imu.t)
    col = {c: i for i, c in enumerate(TRAJECTORY_COLUMNS)}
    nees_mean = {"position": float(np.mean(traj[:, col["nees_p"]])),
                 "velocity": float(np.mean(traj[:, col["nees_v"]])),
                 "attitude": float(np.mean(traj[:, col["nees_att"]]))}
    c = ekf.counts
    counts = {"ml_updates": int(c.get("ml_updates", 0)), "of_updates": int(c.get("of_updates", 0)),
              "ml_used": int(c.get("ml_used", 0)), "of_used": int(c.get("of_used", 0)),
              "ml_rejected": int(c.get("ml_rejected", 0)), "of_rejected": int(c.get("of_rejected", 0)),
              "ml_outliers_injected": int(sum(i["ml_outliers"] for i in images)),
              "images": len(images), "iterated_updates": int(c.get("iterated_updates", 0)),
              "health_events": len(getattr(ekf.health, "events", []) or [])}
    results = {"scenario": scenario if isinstance(scenario, str) else "custom", "frontend": frontend,
               "seed": int(seed), "phases": [phases[n] for n in PHASE_ROWS if n in phases],
               "nees": nees_mean, "counts": counts,
               "wall_time_s": time.perf_counter() - t_wall,
               "flight_time_s": float(imu.t[-1] - imu.t[0]),
               "config": {"delay_steps": cfg.delay_steps, "filter": params.to_dict(),
                          "oracle": _plain(cfg.oracle), "map_errors": cfg.map_errors if map_consider else "none",
                          "camera_errors": cfg.camera_errors if cam_consider else "none",
                          "node_margin_L": cfg.node_margin_L}}
    out = {"results": results, "trajectory": traj, "images": images}
    if fe is not None and hasattr(fe, "summary"):
        # an image front end: its statistics against the truth (counts, rejections, match errors,
        # per-frame times) go into results.json; the per-image rows and raw errors stay in memory
        results["frontend_stats"] = fe.summary()
        out["frontend_images"] = list(getattr(fe, "image_stats", []))
    return out


def _plain(dc):
    from fixedpoint.settings import to_dict

    return to_dict(dc)
