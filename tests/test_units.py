"""The arithmetic units of hdl_models/units/, each bit for bit against Python-integer arithmetic
(and Fractions for the rounding of the Newton products), plus their documented error bounds and
configuration checks. The stages' use of them is tested with the stages (test_ncc.py,
test_fft_match.py, test_warp.py, test_harris_stage.py)."""

import math
from fractions import Fraction

import numpy as np
import pytest

from fixedpoint import Rounding
from fixedpoint.errors import ConfigError
from fixedpoint.settings import from_dict, to_dict
from hdl_models.units import box_sums as B
from hdl_models.units import recip as RC
from hdl_models.units import rsqrt as RS
from hdl_models.units.lod import msb_index
from hdl_models.units.params import MAX_DIGITS_FRAC, RsqrtAlgorithm
from tests.fixedpoint_oracle import exact_round

DIGITS = RsqrtAlgorithm.DIGIT_RECURRENCE


def _edge_values(rng, hi_bits=62, count=400):
    """Powers of two, their neighbours, and random values of every width, all below 2**hi_bits."""
    v = {1, 2, 3, (1 << hi_bits) - 1}
    for p in range(1, hi_bits):
        v |= {(1 << p) - 1, 1 << p, (1 << p) + 1}
    for b in rng.integers(1, hi_bits, count):
        v.add(int(rng.integers(1, 1 << int(b), dtype=np.int64)))
    return sorted(v)


# -- leading-one detector ------------------------------------------------------------------------
def test_leading_one_detector_is_bit_length_minus_one():
    rng = np.random.default_rng(1)
    for v in _edge_values(rng, 63):
        assert msb_index(v) == v.bit_length() - 1, v
    assert msb_index(0) == 0 and msb_index(-5) == 0  # no leading one: 0, as documented


def test_the_fft_block_detectors_bit_length_is_the_lod_plus_one():
    from hdl_models.fft_kernels import bitlen

    rng = np.random.default_rng(2)
    for v in _edge_values(rng, 63):
        assert bitlen(v) == v.bit_length(), v
    assert bitlen(0) == 0


# -- rsqrt: Python-integer references ------------------------------------------------------------
def _normalize(x: int, x_frac: int, mfrac: int) -> tuple[int, int]:
    """X = x 2**-x_frac = m 2**-mfrac 4**k, 2**mfrac <= m < 2**(mfrac+2), m truncated."""
    e = x.bit_length() - 1 - x_frac
    k = e // 2
    sh = mfrac - x_frac - 2 * k
    m = x << sh if sh >= 0 else x >> -sh
    assert (1 << mfrac) <= m < (1 << (mfrac + 2))
    return m, k


def _rnd(v: int, s: int, rounding: Rounding) -> int:
    return exact_round(Fraction(v, 1 << s), rounding)


def newton_reference(x: int, x_frac: int, cfg: RS.RsqrtConfig) -> tuple[int, int]:
    """The NEWTON datapath of the module docstring in Python integers (the ROM is the model's:
    its words are synthesis-time constants)."""
    if x <= 0:
        return 0, 0
    F, L = cfg.frac, cfg.lut_bits
    m, k = _normalize(x, x_frac, F)
    y = int(RS.rsqrt_lut(L, F)[(m >> (F + 2 - L)) - (1 << (L - 2))])
    for _ in range(cfg.newton_steps):
        t = _rnd(y * y, F, cfg.rounding)
        u = _rnd(m * t, F, cfg.rounding)
        y = _rnd(y * (3 * (1 << F) - u), F + 1, cfg.rounding)
    return y, k


def digits_reference(x: int, x_frac: int, mfrac: int, rbits: int) -> tuple[int, int]:
    """The DIGIT_RECURRENCE result as its defining inequality: y**2 m <= 2**(M + 2R) < (y+1)**2 m."""
    if x <= 0:
        return 0, 0
    m, k = _normalize(x, x_frac, mfrac)
    y = math.isqrt((1 << (mfrac + 2 * rbits)) // m)
    assert y * y * m <= 1 << (mfrac + 2 * rbits) < (y + 1) ** 2 * m
    return y, k


@pytest.mark.parametrize("cfg", [RS.RsqrtConfig(), RS.RsqrtConfig(lut_bits=6, newton_steps=2, frac=26),
                                 RS.RsqrtConfig(lut_bits=8, newton_steps=0, frac=13, rounding=Rounding.TRUNCATE),
                                 RS.RsqrtConfig(lut_bits=5, newton_steps=3, frac=17, rounding=Rounding.HALF_EVEN)],
                         ids=["default", "two_steps", "seed_only", "three_steps_odd"])
def test_newton_rsqrt_is_its_datapath_bit_for_bit(cfg):
    rng = np.random.default_rng(2)
    x = _edge_values(rng)
    for xf in (0, 9, -3):
        y, k = RS.rsqrt(np.array(x, np.int64), xf, cfg)
        got = list(zip(y.tolist(), k.tolist()))
        assert got == [newton_reference(v, xf, cfg) for v in x]


@pytest.mark.parametrize("mfrac,rbits", [(20, 20), (20, 12), (14, 16), (30, 16), (13, 13), (0, 8)])
def test_digit_recurrence_rsqrt_is_the_exact_floor(mfrac, rbits):
    rng = np.random.default_rng(3)
    x = _edge_values(rng) + [0, -7]
    for xf in (0, 11):
        y, k = RS.rsqrt_digits(np.array(x, np.int64), xf, mfrac, rbits)
        assert list(zip(y.tolist(), k.tolist())) == [digits_reference(v, xf, mfrac, rbits) for v in x]
        # the scalar kernel gives the same as the tile form, value by value
        for v, yy, kk in zip(x[::25], y[::25].tolist(), k[::25].tolist()):
            assert tuple(int(a) for a in RS.rsqrt_digits_raw(v, xf, mfrac, rbits)) == (yy, kk)


@pytest.mark.parametrize("mfrac,rbits", [(20, 20), (8, 26), (0, 29), (14, 16), (2, 3), (28, 16), (30, 15)])
def test_seeded_digit_recurrence_is_the_exact_floor_on_every_mantissa(mfrac, rbits):
    """The float-seeded vector form of the unit (used where ``seeded_ok``; (30, 15) takes the
    narrow-free branch, (8, 26) the widest seed) is the exact floor on a dense set of mantissas
    with every exact power of two among them, and on values of every width; the digit recurrence
    still serves the widths outside it."""
    assert RS.seeded_ok(mfrac, rbits)
    assert not RS.seeded_ok(30, 16) and not RS.seeded_ok(0, 30) and not RS.seeded_ok(14, 2)
    step = max(1, (3 << mfrac) // 200000)
    m = np.unique(np.concatenate([np.arange(1 << mfrac, 1 << (mfrac + 2), step),
                                  (1 << mfrac) + np.arange(-0, 3), (1 << (mfrac + 2)) - np.arange(1, 4),
                                  [2 << mfrac, (2 << mfrac) + 1, (2 << mfrac) - 1]])).astype(np.int64)
    y, k = RS.rsqrt_digits(m, mfrac, mfrac, rbits)
    assert y.tolist() == [digits_reference(int(v), mfrac, mfrac, rbits)[0] for v in m] and not k.any()
    x = _edge_values(np.random.default_rng(7), count=2000) + [0, -1]
    y, k = RS.rsqrt_digits(np.array(x, np.int64), 5, mfrac, rbits)
    assert list(zip(y.tolist(), k.tolist())) == [digits_reference(v, 5, mfrac, rbits) for v in x]


def test_digit_recurrence_error_is_within_its_bound_and_below_the_exact_value():
    for mfrac, rbits in ((20, 20), (12, 20), (22, 10)):
        m = np.arange(1 << mfrac, 1 << (mfrac + 2), max(1, (3 << mfrac) // 50000), dtype=np.int64)
        y, k = RS.rsqrt_digits(m, mfrac, mfrac, rbits)
        rel = y * 2.0 ** -(rbits + k.astype(np.float64)) * np.sqrt(m * 2.0 ** -mfrac) - 1
        assert rel.max() <= 1e-15 and -rel.min() < RS.digits_error_bound(mfrac, rbits)
    cfg = RS.RsqrtConfig(algorithm=DIGITS)
    assert RS.max_relative_error(cfg) < RS.digits_error_bound(20, 20) == 2.0 ** -19
    # a DIGIT_RECURRENCE RsqrtConfig is the unit with M = R = frac
    x = np.array(_edge_values(np.random.default_rng(4)), np.int64)
    assert all(np.array_equal(a, b) for a, b in zip(RS.rsqrt(x, 3, cfg), RS.rsqrt_digits(x, 3, 20, 20)))


def test_the_scalar_unit_call_takes_either_algorithm():
    cfg = RS.RsqrtConfig(frac=18)
    lut = RS.lut_for(cfg)
    for v in (1, 5, 1 << 40, (1 << 50) + 3):
        assert RS.rsqrt_unit_raw(v, 0, lut, 10, 1, 18, int(cfg.rounding), False) == newton_reference(v, 0, cfg)
        assert RS.rsqrt_unit_raw(v, 0, lut, 10, 1, 18, int(cfg.rounding), True) == digits_reference(v, 0, 18, 18)


def test_rsqrt_algorithm_is_a_checked_field_recorded_only_when_set():
    assert to_dict(RS.RsqrtConfig()) == {"lut_bits": 10, "newton_steps": 1, "frac": 20, "rounding": "HALF_UP"}
    d = to_dict(RS.RsqrtConfig(algorithm=DIGITS))
    assert d["algorithm"] == "DIGIT_RECURRENCE" and from_dict(RS.RsqrtConfig, d) == RS.RsqrtConfig(algorithm=DIGITS)
    assert from_dict(RS.RsqrtConfig, {"algorithm": "digit_recurrence"}).algorithm is DIGITS
    with pytest.raises(ConfigError, match="ncc.rsqrt.algorithm.*not one of NEWTON, DIGIT_RECURRENCE"):
        from_dict(RS.RsqrtConfig, {"algorithm": "cordic"}, "ncc.rsqrt")
    with pytest.raises(ConfigError, match=f"rsqrt.frac must be at most {MAX_DIGITS_FRAC} with rsqrt.algorithm"):
        RS.RsqrtConfig(frac=21, algorithm=DIGITS)
    with pytest.raises(ConfigError, match="rsqrt.algorithm must be an RsqrtAlgorithm"):
        RS.RsqrtConfig(algorithm="newton")
    with pytest.raises(ConfigError, match="mfrac"):
        RS.rsqrt_digits(np.array([3]), 0, 30, 20)


def test_a_units_errors_name_its_field_in_the_design_once():
    from hdl_models.config import FrontendConfig

    for d, msg in (({"ncc": {"rsqrt": {"frac": 24, "algorithm": "digit_recurrence"}}}, r"ncc\.rsqrt\.frac must be at most 20"),
                   ({"prefilter": {"rsqrt": {"lut_bits": 1}}}, r"prefilter\.rsqrt\.lut_bits must be an integer in 2\.\.16"),
                   ({"warp": {"recip": {"newton_steps": 5}}}, r"warp\.recip\.newton_steps must be an integer in 0\.\.4"),
                   ({"fft_match": {"rsqrt_algorithm": "x"}}, r"fft_match\.rsqrt_algorithm: 'x' is not one of")):
        with pytest.raises(ConfigError, match="^" + msg):
            from_dict(FrontendConfig, d)


def test_the_rsqrt_unit_vectors_are_the_unit():
    """The registry's ``rsqrt`` sets (the ncc section's unit alone) hold the Python-integer unit,
    for both algorithms and a narrow NEWTON unit; inputs cover every power of two of XW bits."""
    from vectors.format import read_vector_set
    from vectors.golden import golden_specs

    specs = [s for s in golden_specs() if s.stage == "rsqrt"]
    assert {s.name for s in specs} == {"rsqrt_newton", "rsqrt_digit_recurrence", "rsqrt_newton_narrow"}
    for spec in specs:
        cfg = spec.design().ncc.rsqrt
        vs = read_vector_set(spec.directory)
        x = vs.data["x"].reshape(-1).tolist()
        assert {1 << p for p in range(34)} <= set(x) and min(x) == 1  # XW = 34 at 21 x 21
        ref = digits_reference if cfg.digits else newton_reference
        want = [ref(v, 0, cfg.frac, cfg.frac) if cfg.digits else ref(v, 0, cfg) for v in x]
        got = list(zip(vs.data["y"].reshape(-1).tolist(), vs.data["k"].reshape(-1).tolist()))
        assert got == want, spec.name


# -- reciprocal ----------------------------------------------------------------------------------
def recip_reference(x: int, x_frac: int, cfg: RC.RecipConfig) -> tuple[int, int]:
    """The reciprocal's datapath in Python integers (the ROM is the model's)."""
    if x <= 0:
        return 0, 0
    F, L = cfg.frac, cfg.lut_bits
    p = x.bit_length() - 1
    m = x << (F - p) if F >= p else x >> (p - F)
    assert (1 << F) <= m < (2 << F)
    r = int(RC.recip_lut(L, F)[(m >> (F + 1 - L)) - (1 << (L - 1))])
    for _ in range(cfg.newton_steps):
        t = _rnd(m * r, F, cfg.rounding)
        r = _rnd(r * (2 * (1 << F) - t), F, cfg.rounding)
    return r, p - x_frac


@pytest.mark.parametrize("cfg", [RC.RecipConfig(), RC.RecipConfig(lut_bits=8, newton_steps=2, frac=27),
                                 RC.RecipConfig(lut_bits=4, newton_steps=0, frac=11, rounding=Rounding.HALF_EVEN)],
                         ids=["default", "two_steps", "seed_only"])
def test_reciprocal_is_its_datapath_bit_for_bit(cfg):
    x = _edge_values(np.random.default_rng(5)) + [0, -1]
    for xf in (0, 28):
        r, e = RC.reciprocal(np.array(x, np.int64), xf, cfg)
        assert list(zip(r.tolist(), e.tolist())) == [recip_reference(v, xf, cfg) for v in x]


def test_the_two_seed_rom_units_share_their_checks_but_not_their_bounds():
    with pytest.raises(ConfigError, match=r"recip.lut_bits must be an integer in 1..16, got 0"):
        RC.RecipConfig(lut_bits=0)
    with pytest.raises(ConfigError, match=r"rsqrt.lut_bits must be an integer in 2..16 \(at most the frac"):
        RS.RsqrtConfig(lut_bits=1)
    with pytest.raises(ConfigError, match="recip.frac must be an integer in 2..28"):
        RC.RecipConfig(frac=29)
    with pytest.raises(ConfigError, match="recip.rounding must be a Rounding"):
        RC.RecipConfig(rounding="HALF_UP")
    # a word length is an integer: 20.5 and true were taken (20.5 passed the range test)
    for bad in (20.5, True, "20"):
        with pytest.raises(ConfigError, match=f"rsqrt.frac must be an integer in 2..28.*got {bad!r}"):
            RS.RsqrtConfig(frac=bad)
    assert RC.RecipConfig().frac == 24 and RS.RsqrtConfig().frac == 20


# -- box sums ------------------------------------------------------------------------------------
def test_box_sums_are_the_window_sums():
    rng = np.random.default_rng(6)
    img = rng.integers(-255, 256, (23, 23)).astype(np.int64)
    rows = img.tolist()
    for t in (1, 5, 23):
        K = 23 - t + 1
        s = np.empty((K, K), np.int64)
        q = np.empty((K, K), np.int64)
        B.box_sums(img, t, s, q)
        for y in range(0, K, 3):
            for x in range(0, K, 2):
                win = [v for r in rows[y:y + t] for v in r[x:x + t]]
                assert s[y, x] == sum(win) and q[y, x] == sum(v * v for v in win)
        # any band of window rows (the parallel form) gives the same rows
        s2 = np.full((K, K), -1, np.int64)
        q2 = np.full((K, K), -1, np.int64)
        for lo, hi in ((0, 1), (1, K // 2), (K // 2, K)):
            B.box_sums_block(lo, hi, img, t, s2, q2)
        assert np.array_equal(s2, s) and np.array_equal(q2, q)
    # the largest map the FFT matcher admits stays exact: M*M*255**2 < 2**63 for M = 4096
    assert 4096 * 4096 * 255 ** 2 < 2 ** 63


def test_running_box_rows_are_the_window_sums():
    # the NCC's form: column sums carried from row to row, then a sliding sum along the row
    rng = np.random.default_rng(8)
    img = rng.integers(0, 256, (19, 26)).astype(np.uint8)
    rows = img.astype(int).tolist()
    for h, w in ((1, 1), (5, 7), (19, 3), (4, 26)):
        col, col2 = np.empty(26, np.int64), np.empty(26, np.int64)
        s, q = np.empty(26 - w + 1, np.int64), np.empty(26 - w + 1, np.int64)
        for i in range(19 - h + 1):
            B.running_box_rows(img, i, h, w, col, col2, s, q)
            for j in range(26 - w + 1):
                win = [v for r in rows[i:i + h] for v in r[j:j + w]]
                assert s[j] == sum(win) and q[j] == sum(v * v for v in win)


def test_reflect101_line_sums_are_the_mirrored_window_sums():
    rng = np.random.default_rng(7)
    a, b, c = (rng.integers(-(1 << 20), 1 << 20, (9, 14)).astype(np.int64) for _ in range(3))
    for h in (1, 3, 8):
        for axis in (0, 1):
            n = a.shape[axis]
            if h >= n:
                continue
            out = [np.empty_like(a) for _ in range(3)]
            B.reflect101_sums(a, b, c, h, axis, *out)
            for src, got in zip((a, b, c), out):
                want = np.zeros_like(src)
                for r in range(src.shape[0]):
                    for col in range(src.shape[1]):
                        tot = 0
                        for d in range(-h, h + 1):
                            i = (r if axis == 0 else col) + d
                            i = -i if i < 0 else (2 * n - 2 - i if i >= n else i)
                            tot += int(src[i, col] if axis == 0 else src[r, i])
                        want[r, col] = tot
                assert np.array_equal(got, want), (h, axis)
