"""The real-signal 2-D FFT (:mod:`hdl_models.fft_real`) equals, bit for bit, a plain-Python-integer
evaluation of the datapath its docstring specifies, built on the 1-D oracle of
``test_fft_bitexact`` (textbook radix-2 DIT, Python ints): forward and inverse, every scaling
mode, zero-padded templates, row subsets; and its values are numpy's real FFTs within the
full-plane core's accuracy."""

import numpy as np
import pytest

from fixedpoint import Rounding
from hdl_models.fft import FFTError, FFTScaling, fft2
from hdl_models.fft_real import half_width, irfft2, rfft2
from tests.test_fft_bitexact import CONFIGS_2D, fit, make_cfg, oracle_fft1, rho


def _into(v: int, k: int, wt: int, cfg) -> tuple[int, int]:
    if k <= 0:
        return v << -k, 0
    q, o = fit(rho(v, k, cfg.rounding), wt, cfg.overflow)
    return q, int(o)


def oracle_rfft2(x, cfg):
    """x: N rows of N ints. Returns (out[k][r] (re, im), exponent, counts, er, ec)."""
    n, h = cfg.size, cfg.size // 2
    bfp = cfg.scaling == FFTScaling.BLOCK_FLOATING_POINT
    wt = cfg.transpose_width
    d = wt - cfg.pass1_format().word
    counts = {"row_pass": 0, "transpose": 0, "col_pass": 0}
    M = [[None] * n for _ in range(h + 1)]
    er = []
    for j in range(h):
        z = [(x[2 * j][c], x[2 * j + 1][c]) for c in range(n)]
        Z, cnt, sh = oracle_fft1(z, cfg, False, cfg.input.word, cfg.row_schedule())
        counts["row_pass"] += cnt
        er.append(sum(sh) if bfp and any(v != (0, 0) for v in z) else 0)
        for k in range(h + 1):
            q = (-k) % n
            sa = (Z[k][0] + Z[q][0], Z[k][1] - Z[q][1])
            sb = (Z[k][1] + Z[q][1], Z[q][0] - Z[k][0])
            for r, s in ((2 * j, sa), (2 * j + 1, sb)):
                parts = []
                for v in s:
                    p, o = _into(v, 1 - d, wt, cfg)
                    parts.append(p)
                    counts["transpose"] += o
                M[k][r] = tuple(parts)
    E1 = max(er)
    cols, ec = [], []
    for k in range(h + 1):
        U = [tuple(rho(v, E1 - er[r // 2], cfg.rounding) for v in M[k][r]) for r in range(n)]
        y, cnt, sh = oracle_fft1(U, cfg, False, wt, cfg.column_schedule())
        cols.append(y)
        ec.append(sum(sh) if bfp and any(v != (0, 0) for v in U) else 0)
        counts["col_pass"] += cnt
    E2 = max(ec)
    out = [[tuple(rho(v, E2 - ec[k], cfg.rounding) for v in cols[k][r]) for r in range(n)] for k in range(h + 1)]
    return out, E1 + E2, counts, er, ec


def oracle_irfft2(P, cfg, rows):
    """P[k][r] (re, im), k = 0..N/2. Returns (out rows [rows][N] ints, exponent, counts)."""
    n, h = cfg.size, cfg.size // 2
    bfp = cfg.scaling == FFTScaling.BLOCK_FLOATING_POINT
    wt = cfg.transpose_width
    d = wt - cfg.pass1_format().word
    counts = {"row_pass": 0, "transpose": 0, "pack": 0, "col_pass": 0}
    G = []
    ea = []
    for k in range(h + 1):
        g, cnt, sh = oracle_fft1(P[k], cfg, True, cfg.input.word, cfg.row_schedule())
        counts["row_pass"] += cnt
        ea.append(sum(sh) if bfp and any(v != (0, 0) for v in P[k]) else 0)
        row = []
        for v in g:
            parts = []
            for c in v:
                p, o = _into(c, -d, wt, cfg)
                parts.append(p)
                counts["transpose"] += o
            row.append(tuple(parts))
        G.append(row)  # G[k][y]
    EA = max(ea)
    out, eb = [], []
    for j in range((rows + 1) // 2):
        a, b = 2 * j, 2 * j + 1
        V = [None] * n
        for q in range(n):
            k = q if q <= h else n - q
            ar, ai = G[k][a]
            br, bi = G[k][b]
            if k in (0, h):
                ai = bi = 0
            if q > h:
                ai, bi = -ai, -bi
            s = 1 + EA - ea[k]
            parts = []
            for v in (ar - bi, ai + br):
                p, o = fit(rho(v, s, cfg.rounding), wt, cfg.overflow)
                parts.append(p)
                counts["pack"] += int(o)
            V[q] = tuple(parts)
        z, cnt, sh = oracle_fft1(V, cfg, True, wt, cfg.column_schedule())
        counts["col_pass"] += cnt
        eb.append((sum(sh) if bfp and any(v != (0, 0) for v in V) else 0) + 1)
        out.append(z)
    EB = max(eb)
    res = []
    for j, z in enumerate(out):
        for part in (0, 1):
            if 2 * j + part < rows:
                res.append([rho(v[part], EB - eb[j], cfg.rounding) for v in z])
    return res, EA + EB, counts


def _real_frame(rng, cfg, kind, rows):
    w = cfg.input.word
    lo, hi = -(1 << (w - 1)), (1 << (w - 1)) - 1
    n = cfg.size
    if kind == "full":
        x = rng.integers(lo, hi, (rows, n), endpoint=True)
    elif kind == "gauss":
        x = np.clip(np.round(rng.standard_normal((rows, n)) * (hi + 1) / 6), lo, hi)
    elif kind == "template":  # a block at the top left, zeros elsewhere
        x = np.zeros((rows, n))
        x[:, : max(2, n // 3)] = rng.integers(lo // 2, hi // 2, (rows, max(2, n // 3)))
    else:  # small values: rounding ties
        x = rng.integers(-7, 8, (rows, n))
    return x.astype(np.int64)


def _padded(x, n):
    full = np.zeros((n, n), np.int64)
    full[: x.shape[0]] = x
    return full


@pytest.mark.parametrize("size", [8, 16])
@pytest.mark.parametrize("kw", CONFIGS_2D, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_rfft2_bit_exact(size, kw):
    cfg = make_cfg(size, **kw)
    rng = np.random.default_rng(size + 31)
    for kind, rows in (("full", size), ("gauss", size), ("small", size), ("template", 3), ("gauss", size - 1)):
        _assert_rfft2_is_the_oracles(_real_frame(rng, cfg, kind, rows), cfg, f"{kind}, {rows} rows")


def _assert_rfft2_is_the_oracles(x, cfg, what):
    size = cfg.size
    res = rfft2(x, cfg)
    out, exponent, counts, er, ec = oracle_rfft2(_padded(x, size).tolist(), cfg)
    got = [list(zip(res.re[k].tolist(), res.im[k].tolist())) for k in range(half_width(size))]
    assert got == out, what
    assert int(res.exponent) == exponent and res.status["overflow"] == counts
    assert res.row_exponent.tolist() == er and res.col_exponent.tolist() == ec
    assert res.fmt == cfg.output_format(2)


@pytest.mark.parametrize("kw", [CONFIGS_2D[0], CONFIGS_2D[5], CONFIGS_2D[6]],
                         ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_rfft2_of_a_few_rows_skips_the_empty_groups_bit_exact(kw):
    """At 64 points the row pass writes groups of 16 rows: a template of 3 or 20 rows leaves whole
    groups unwritten, which the column pass reads as zeros - after a full frame has left its data
    in the same scratch memories (a stale word read would show)."""
    size = 64
    cfg = make_cfg(size, **kw)
    rng = np.random.default_rng(64)
    for kind, rows in (("full", size), ("template", 3), ("full", size), ("gauss", 20), ("small", 17)):
        _assert_rfft2_is_the_oracles(_real_frame(rng, cfg, kind, rows), cfg, f"{kind}, {rows} rows")


@pytest.mark.parametrize("size", [8, 16])
@pytest.mark.parametrize("kw", CONFIGS_2D, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_irfft2_bit_exact(size, kw):
    cfg = make_cfg(size, **kw)
    rng = np.random.default_rng(size + 37)
    w = cfg.input.word
    lo, hi = -(1 << (w - 1)), (1 << (w - 1)) - 1
    hp = half_width(size)
    for kind, rows in (("full", size), ("gauss", size), ("small", size - 3), ("gauss", 1)):
        if kind == "full":
            pr, pi = (rng.integers(lo, hi, (hp, size), endpoint=True) for _ in range(2))
        elif kind == "gauss":
            pr, pi = (np.clip(np.round(rng.standard_normal((hp, size)) * (hi + 1) / 6), lo, hi).astype(np.int64)
                      for _ in range(2))
        else:
            pr, pi = (rng.integers(-7, 8, (hp, size)) for _ in range(2))
        res = irfft2(pr, pi, cfg, rows)
        P = [list(zip(pr[k].tolist(), pi[k].tolist())) for k in range(hp)]
        out, exponent, counts = oracle_irfft2(P, cfg, rows)
        assert res.re.tolist() == out, f"{kind}, {rows} rows"
        assert int(res.exponent) == exponent and res.status["overflow"] == counts
        assert res.re.shape == (rows, size) and res.fmt == cfg.output_format(2)


def test_bfp_packed_rows_with_different_levels_are_aligned():
    """Row pairs of different level (the read alignment E_1 - e_j > 0) and a tone in one row."""
    cfg = make_cfg(16, scaling="BLOCK_FLOATING_POINT", transpose_width=16)
    rng = np.random.default_rng(5)
    x = rng.integers(-4, 5, (16, 16))
    x[3] = np.round(30000 * np.cos(2 * np.pi * 5 * np.arange(16) / 16)).astype(np.int64)
    res = rfft2(x, cfg)
    assert len(set(res.row_exponent.tolist())) > 1 and len(set(res.col_exponent.tolist())) > 1
    out, exponent, counts, _, _ = oracle_rfft2(x.tolist(), cfg)
    assert [list(zip(res.re[k].tolist(), res.im[k].tolist())) for k in range(9)] == out
    assert int(res.exponent) == exponent and sum(counts.values()) == 0


@pytest.mark.parametrize("scaling", ["BLOCK_FLOATING_POINT", "UNSCALED"])
def test_real_transforms_are_numpys_within_the_full_cores_accuracy(scaling):
    """rfft2 ~= numpy.fft.rfft2 and irfft2 ~= N**2 numpy.fft.irfft2, with an error of the order of
    the full-plane core's on the same input (a real design, not a different approximation)."""
    n = 256
    cfg = make_cfg(n, scaling=scaling, transpose_width=18 if scaling == "BLOCK_FLOATING_POINT" else 28)
    rng = np.random.default_rng(9)
    x = np.clip(np.round(rng.standard_normal((n, n)) * 2 ** 17 / 6), -2 ** 17, 2 ** 17 - 1).astype(np.int64)
    half = rfft2(x, cfg)
    want = np.fft.fft2(x.astype(np.float64) * 2.0 ** -cfg.input.frac)[:, : n // 2 + 1].T
    err_half = np.abs(half.value() - want).max() / np.abs(want).max()
    full = fft2(x, np.zeros_like(x), cfg)
    err_full = np.abs(full.value()[:, : n // 2 + 1].T - want).max() / np.abs(want).max()
    assert err_half < 4 * err_full and err_half < 1e-3

    # the inverse of a Hermitian half plane (that of a real frame) to real rows
    p = np.clip(np.round(np.fft.rfft2(rng.standard_normal((n, n))).T * 2 ** 17 / 2000), -2 ** 17, 2 ** 17 - 1)
    pr, pi = p.real.astype(np.int64), p.imag.astype(np.int64)
    back = irfft2(pr, pi, cfg, rows=n - 17)
    val = back.re.astype(np.float64) * 2.0 ** (int(back.exponent) - back.fmt.frac)
    ref = np.fft.irfft2((pr + 1j * pi).T * 2.0 ** -cfg.input.frac, s=(n, n)) * n * n
    assert np.abs(val - ref[: n - 17]).max() / np.abs(ref).max() < 1e-3


def test_bad_inputs_are_named():
    cfg = make_cfg(16, scaling="BLOCK_FLOATING_POINT")
    with pytest.raises(FFTError, match="raw integers"):
        rfft2(np.zeros((16, 16)), cfg)
    with pytest.raises(FFTError, match=r"\[R, N\]"):
        rfft2(np.zeros((17, 16), np.int64), cfg)
    with pytest.raises(FFTError, match="do not fit"):
        rfft2(np.full((4, 16), 1 << 20, np.int64), cfg)
    with pytest.raises(FFTError, match=r"\[N/2 \+ 1, N\]"):
        irfft2(np.zeros((16, 16), np.int64), np.zeros((16, 16), np.int64), cfg)
    with pytest.raises(FFTError, match="rows"):
        irfft2(np.zeros((9, 16), np.int64), np.zeros((9, 16), np.int64), cfg, rows=0)
    with pytest.raises(FFTError, match="do not fit"):
        irfft2(np.full((9, 16), 1 << 20, np.int64), np.zeros((9, 16), np.int64), cfg)


def test_storage_of_inputs_and_outputs_does_not_change_a_bit():
    """int32 outputs where the format fits them, narrow and strided inputs: the same bits as int64
    C-order; an out_dtype that cannot hold the outputs is refused, naming the format."""
    cfg = make_cfg(16, scaling="BLOCK_FLOATING_POINT")
    rng = np.random.default_rng(4)
    x = rng.integers(-2000, 2000, (16, 16))
    ref = rfft2(x, cfg)
    for other in (rfft2(x.astype(np.int32), cfg, out_dtype=np.int32), rfft2(np.asfortranarray(x), cfg),
                  rfft2(x.astype(np.int16), cfg)):
        assert np.array_equal(other.re, ref.re) and np.array_equal(other.im, ref.im)
    assert rfft2(x, cfg, out_dtype=np.int32).re.dtype == np.int32
    back = irfft2(ref.re, ref.im, cfg)
    assert np.array_equal(irfft2(ref.re.T.copy().T, ref.im.astype(np.int32), cfg, out_dtype=np.int32).re, back.re)
    wide = make_cfg(16, scaling="UNSCALED", transpose_width=28)  # 33-bit outputs
    assert wide.output_format(2).word > 32
    with pytest.raises(FFTError, match="out_dtype int32 cannot hold the outputs"):
        rfft2(x, wide, out_dtype=np.int32)
    with pytest.raises(FFTError, match="out_dtype float64 cannot hold"):
        irfft2(ref.re, ref.im, cfg, out_dtype=np.float64)


def test_rounding_modes_differ():
    """The rounding field reaches the split and the pack (TRUNCATE and HALF_EVEN differ)."""
    rng = np.random.default_rng(3)
    x = rng.integers(-7, 8, (16, 16))
    a = rfft2(x, make_cfg(16, scaling="BLOCK_FLOATING_POINT", transpose_width=14))
    b = rfft2(x, make_cfg(16, scaling="BLOCK_FLOATING_POINT", transpose_width=14, rounding=Rounding.TRUNCATE))
    assert not np.array_equal(a.re, b.re)
