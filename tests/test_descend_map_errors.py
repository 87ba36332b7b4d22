"""A landing against a map product with errors: the filter told of them (Schmidt consider blocks,
studies.descend map_errors="consider") stays near-consistent where the filter that takes the
landmarks as exact is overconfident by orders of magnitude."""

import pytest

from fixedpoint.errors import ConfigError
from studies.descend import DescendConfig, run_descent

REAL_SHORT = {"map_product__scale": 1.0}  # the last 120 s of the paper against the DOQ/SRTM-class map


@pytest.fixture(scope="module")
def landings():
    return {me: run_descent("short", "oracle", seed=1, cfg=DescendConfig(map_errors=me),
                            scenario_overrides=REAL_SHORT)["results"] for me in ("consider", "ignore")}


def test_the_filter_that_knows_map_errors_is_far_more_consistent(landings):
    c, i = landings["consider"]["nees"], landings["ignore"]["nees"]
    assert i["position"] > 300.0                 # overconfident: it averages the map's errors away
    assert c["position"] < 10.0 and c["velocity"] < 20.0
    assert c["position"] < i["position"] / 50.0
    assert landings["consider"]["config"]["map_errors"] == "consider"


def test_touchdown_error_is_the_map_products_not_the_pristine_maps(landings):
    td = {p["name"]: p for p in landings["consider"]["phases"]}["touchdown"]
    assert 1.0 < td["pos_err"] < 40.0            # metres: the map's registration (DOQ 4.7 m/axis, SRTM)


def test_a_pristine_map_gets_no_consider_blocks():
    r = run_descent("short", "oracle", seed=0)["results"]
    assert r["config"]["map_errors"] == "none"


def test_unknown_map_errors_mode_is_refused():
    with pytest.raises(ConfigError, match="map_errors"):
        DescendConfig(map_errors="estimate")


def test_the_rectification_error_is_carried_as_fields_shared_between_images():
    """Two landmarks 150 m apart, seen in different images: the rectification displacement the
    filter carries for them (fields map_rect, map_rect_n, map_rect_e) has the specification's
    variance at each, and their covariance is the field's correlation at 150 m (what independent
    per-landmark noise, the earlier model, set to zero)."""
    from types import SimpleNamespace

    import numpy as np

    import sim
    from sim.mapping import field_correlation
    from studies.descend import MapErrorModel
    from tests.test_estimator_synth import SynthWorld, make_filter

    world = sim.load_world("paper", seed=0)
    ekf = make_filter(SynthWorld())
    model = MapErrorModel(world, ekf)
    mp = world.config.map_product
    ev = SimpleNamespace(phase="ml2")
    ne = np.array([[600.0, -300.0], [600.0, -150.0]])
    fm = world.fine_map
    p = [world.local.from_ned(np.array([n, e, -float(fm.height_at(*fm.ned_to_pixel(n, e)[0])[0])])) for n, e in ne]
    # one landmark per image (a second image, so nothing is shared through one batch)
    b = [model.batch(1, ev, np.zeros((1, 2)), pk.reshape(1, 3)) for pk in p]
    st = ekf.state
    names = ("map_rect", "map_rect_n", "map_rect_e")

    def rect_rows(batch):  # (3, n) rows of the landmark's displacement over the state, rect fields only
        rows = np.zeros((3, st.n))
        for name, J in zip(batch.map_block, batch.map_jac):
            if name in names:
                sl = st.block_slice(name)
                rows[:, sl] = J[0][:, :sl.stop - sl.start]
        return rows

    RA, RB = rect_rows(b[0]), rect_rows(b[1])
    R = world.local.R_GtoN
    cov_AA = R @ RA @ st.P @ RA.T @ R.T          # NED
    cov_AB = R @ RA @ st.P @ RB.T @ R.T
    H, sig, Rn = mp.photo_height_m, mp.rect_dem_rmse_m, mp.photo_nadir_spread_m
    for k, axis in enumerate((0, 1)):
        spec = sig ** 2 * ((ne[0, axis] / H) ** 2 + Rn ** 2 / (4 * H ** 2))   # E[(dz (p - nadir)/H)²]
        assert 0.85 * spec < cov_AA[axis, axis] <= 1.0001 * spec          # the kriging residual is the rest
    rho = float(field_correlation(150.0, mp.rect_correlation_m))
    expect = sig ** 2 * rho * (ne[0] * ne[1] / H ** 2 + Rn ** 2 / (4 * H ** 2))
    np.testing.assert_allclose(np.diag(cov_AB)[:2], expect, rtol=0.2)
    assert np.all(np.diag(cov_AB)[:2] > 0.5 * np.diag(cov_AA)[:2])


def test_the_carried_field_keeps_its_tilt_under_a_small_footprint():
    """What a small footprint sees of a field is its tilt: for landmark pairs 50 m apart, the
    structure function the filter carries on its nodes (``var a + var b - 2 cov ab``; the kriging
    residual goes into white noise, which cannot carry a tilt) must be most of the field's
    ``2 σ² (1 - ρ(50 m))``. Kriging from a cell's 4 nodes carries 84 % of it here (fails); from 16, over 90 %."""
    import numpy as np

    from sim.mapping import field_correlation
    from studies.descend import NodeField
    from tests.test_estimator_synth import SynthWorld, make_filter

    ekf = make_filter(SynthWorld())
    sigma, L = 6.0, 500.0
    field = NodeField(ekf, "f", sigma, L, field_correlation)
    rng = np.random.default_rng(2)
    a = rng.uniform(-600, 600, (40, 2))
    ang = rng.uniform(0, 2 * np.pi, 40)
    b = a + 50.0 * np.column_stack([np.cos(ang), np.sin(ang)])
    ne = np.vstack([a, b])
    down = np.tile([0.0, 0.0, 1.0], (len(ne), 1))
    _, Jf = field.rows(ne, down)
    st = ekf.state
    J = Jf[:, 2, :]
    C = J @ st.P[st.block_slice("f"), st.block_slice("f")] @ J.T
    k = len(a)
    i = np.arange(k)
    sf = C[i, i] + C[i + k, i + k] - 2 * C[i, i + k]
    truth = 2 * sigma ** 2 * (1 - float(field_correlation(50.0, L)))
    assert 0.9 < sf.mean() / truth <= 1.02, sf.mean() / truth


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), True, "3"])
def test_a_retirement_margin_that_is_no_distance_is_refused(bad):
    with pytest.raises(ConfigError, match="node_margin_L must be a finite number >= 0"):
        DescendConfig(node_margin_L=bad)


def test_the_retirement_margin_bounds_the_carried_nodes():
    """A node the footprint has left is carried while within radius + margin L of it: with no
    margin, only the support of the image's landmarks stays (measured in the oracle landing)."""
    import numpy as np

    from studies.descend import NodeField

    class _Ekf:
        def __init__(self):
            self.sizes = {}

        def add_map_consider(self, name, P):
            self.sizes[name] = 0

        def resize_consider(self, changes):
            for name, keep, B, P in changes:
                if keep is not None:
                    self.sizes[name] = int(np.sum(keep))
                if P is not None:
                    self.sizes[name] += P.shape[0]

    from sim.mapping import field_correlation

    carried = {}
    for margin in (3.0, 0.0):
        ekf = _Ekf()
        f = NodeField(ekf, "f", 5.0, 500.0, field_correlation, margin)
        for x in np.arange(0.0, 6000.0, 250.0):               # a footprint sliding east
            ne = np.array([[0.0, x], [100.0, x + 150.0], [-120.0, x - 90.0]])
            f.rows(ne, np.tile([0.0, 0.0, 1.0], (3, 1)))
        carried[margin] = ekf.sizes["f"]
    # no margin: the 4 x 4 kriging supports of the last image's three landmarks, nothing behind
    step = 500.0 / np.sqrt(2.0)
    last = np.array([[0.0, x], [100.0, x + 150.0], [-120.0, x - 90.0]])
    support = {(int(i) + a, int(j) + b) for i, j in np.floor(last / step) for a in range(-1, 3) for b in range(-1, 3)}
    assert carried[0.0] == len(support)
    assert carried[3.0] > carried[0.0]         # 3 L behind the footprint stays


def test_fields_of_one_correlation_model_share_their_kriging_support():
    """MapErrorModel.batch computes NodeField.support once per (L, correlation) and passes it to
    every field of that model: a field's rows from another field's support (another σ, another
    direction) must be its own rows, bit for bit."""
    import numpy as np

    from sim.mapping import field_correlation
    from studies.descend import NodeField
    from tests.test_estimator_synth import SynthWorld, make_filter

    ne = np.random.default_rng(5).uniform(-800, 800, (30, 2))
    d = np.random.default_rng(6).standard_normal((30, 3))
    own = NodeField(make_filter(SynthWorld()), "f", 7.0, 500.0, field_correlation)
    shared = NodeField(make_filter(SynthWorld()), "f", 2.0, 500.0, field_correlation)
    other = NodeField(make_filter(SynthWorld()), "g", 2.0, 500.0, field_correlation)
    c1, J1 = shared.rows(ne, d, own.support(ne))
    c2, J2 = other.rows(ne, d)
    assert np.array_equal(c1, c2) and np.array_equal(J1, J2)
    assert shared.nodes == other.nodes


def test_fields_of_one_correlation_model_share_their_node_geometry():
    """MapErrorModel.batch also passes one ``shared`` dict to the fields of a correlation model:
    the first leaves its node update's geometry (kept nodes, new nodes, unit-σ correlations) and
    the support nodes' columns there, the others take them. Two filters fed the same footprints,
    one with the dict and one without, must carry the same covariance and Jacobians bit for bit,
    also while nodes leave and join (a footprint sliding east), and a field whose nodes differ
    from the dict's must not take it."""
    import numpy as np

    from sim.mapping import field_correlation
    from studies.descend import NodeField
    from tests.test_estimator_synth import SynthWorld, make_filter

    def fields(ekf):
        return [NodeField(ekf, n, s, 500.0, field_correlation) for n, s in (("a", 7.0), ("b", 2.0), ("c", 0.5))]

    e1, e2 = make_filter(SynthWorld()), make_filter(SynthWorld())
    f1, f2 = fields(e1), fields(e2)
    rng = np.random.default_rng(7)
    for x in np.arange(0.0, 3000.0, 300.0):
        ne = np.column_stack([rng.uniform(-300, 300, 12), x + rng.uniform(-300, 300, 12)])
        d = rng.standard_normal((12, 3))
        sup = f1[0].support(ne)
        shared = {}
        for a, b in zip(f1, f2):
            c1, J1 = a.rows(ne, d, sup, shared)
            c2, J2 = b.rows(ne, d, sup)
            assert np.array_equal(c1, c2) and np.array_equal(J1, J2)
        assert np.array_equal(e1.P, e2.P)
    # a field with other nodes than the dict was filled for computes its own
    lone = NodeField(make_filter(SynthWorld()), "z", 1.0, 500.0, field_correlation)
    ref = NodeField(make_filter(SynthWorld()), "z", 1.0, 500.0, field_correlation)
    c1, J1 = lone.rows(ne, d, sup, shared)
    c2, J2 = ref.rows(ne, d, sup)
    assert np.array_equal(c1, c2) and np.array_equal(J1, J2) and lone.nodes == ref.nodes
