"""The fixed-point FFT equals, bit for bit, a plain-Python-integer evaluation of the datapath
described in :mod:`hdl_models.fft` (same twiddle ROM, same rounding), on small sizes, in every
arithmetic mode, forward and inverse, 1-D and 2-D; and the ROM is what its definition says.

The oracle below is written from the module docstring, not from the kernels: textbook radix-2
DIT on a bit-reversed copy, Python ints, rounding by ``divmod``.
"""

from fractions import Fraction
import math

import numpy as np
import pytest

from fixedpoint import Format, Overflow, Rounding
from hdl_models.fft import FFTConfig, FFTScaling, fft, fft2, twiddle_rom


# -- the oracle ------------------------------------------------------------------------------------
def rho(x: int, k: int, rounding: Rounding) -> int:
    """x / 2**k rounded (k >= 0)."""
    if k == 0:
        return x
    q, r = divmod(x, 1 << k)  # floor division: r in [0, 2**k)
    if rounding == Rounding.TRUNCATE:
        return q
    assert rounding == Rounding.HALF_EVEN
    if 2 * r > (1 << k) or (2 * r == (1 << k) and q % 2 == 1):
        return q + 1
    return q


def fit(x: int, w: int, overflow: Overflow) -> tuple[int, bool]:
    lo, hi = -(1 << (w - 1)), (1 << (w - 1)) - 1
    if lo <= x <= hi:
        return x, False
    if overflow == Overflow.SATURATE:
        return (lo if x < lo else hi), True
    return (x - lo) % (1 << w) + lo, True


def mag(v: int) -> int:
    return v if v >= 0 else -v - 1


def bitrev(k: int, m: int) -> int:
    return int(format(k, f"0{m}b")[::-1], 2) if m else 0


def oracle_fft1(x, cfg: FFTConfig, inverse: bool, w: int, schedule):
    """One frame: list of (re, im) ints. Returns (output list, overflows, stage shifts)."""
    n, m = cfg.size, cfg.stages
    F = cfg.twiddle_width - 1
    C, S = (list(map(int, a)) for a in twiddle_rom(cfg))
    y = [x[bitrev(k, m)] for k in range(n)]
    count = 0
    shifts = []
    for s in range(m):
        h = 1 << s
        if cfg.scaling == FFTScaling.SCALED:
            k, ws = schedule[s], w
        elif cfg.scaling == FFTScaling.UNSCALED:
            k, ws = 0, w + s + 2
        else:
            orv = 0
            for re, im in y:
                orv |= mag(re) | mag(im)
            head = (w - 1) - orv.bit_length()
            k, ws = max(0, 2 - head), w
        shifts.append(k)
        for g in range(0, n, 2 * h):
            for j in range(h):
                wr, wi = C[j * n // (2 * h)], S[j * n // (2 * h)]
                if inverse:
                    wi = -wi
                (ar, ai), (br, bi) = y[g + j], y[g + j + h]
                pr, pi = br * wr - bi * wi, br * wi + bi * wr
                Ar, Ai = ar << F, ai << F
                outs = []
                for v in (Ar + pr, Ai + pi, Ar - pr, Ai - pi):
                    q, o = fit(rho(v, F + k, cfg.rounding), ws, cfg.overflow)
                    outs.append(q)
                    count += o
                y[g + j] = (outs[0], outs[1])
                y[g + j + h] = (outs[2], outs[3])
    return y, count, shifts


def oracle_fft2(X, cfg: FFTConfig, inverse: bool):
    """One N x N frame (list of rows of (re, im)). Returns (out, exponent, overflows, trace)."""
    n = cfg.size
    bfp = cfg.scaling == FFTScaling.BLOCK_FLOATING_POINT
    rows, er, count = [], [], 0
    for r in range(n):
        y, c, sh = oracle_fft1(X[r], cfg, inverse, cfg.input.word, cfg.row_schedule())
        rows.append(y)
        er.append(sum(sh) if bfp else 0)
        count += c
    w1 = cfg.pass1_format().word
    wt = cfg.transpose_width
    d = wt - w1
    M = [[None] * n for _ in range(n)]
    for r in range(n):
        for c in range(n):
            parts = []
            for v in rows[r][c]:
                if d >= 0:
                    parts.append(v << d)
                else:
                    q, o = fit(rho(v, -d, cfg.rounding), wt, cfg.overflow)
                    parts.append(q)
                    count += o
            M[c][r] = tuple(parts)
    E1 = max(er)
    U = [[tuple(rho(v, E1 - er[r], cfg.rounding) for v in M[c][r]) for r in range(n)] for c in range(n)]
    cols, ec = [], []
    for c in range(n):
        z, cnt, sh = oracle_fft1(U[c], cfg, inverse, wt, cfg.column_schedule())
        cols.append(z)
        ec.append(sum(sh) if bfp else 0)
        count += cnt
    E2 = max(ec)
    out = [[tuple(rho(v, E2 - ec[c], cfg.rounding) for v in cols[c][r]) for c in range(n)] for r in range(n)]
    return out, E1 + E2, count, {"rows": rows, "U": U, "er": er, "ec": ec}


# -- data ------------------------------------------------------------------------------------------
def frames(rng, cfg: FFTConfig, count: int, kind: str, ndim: int):
    w = cfg.input.word
    lo, hi = -(1 << (w - 1)), (1 << (w - 1)) - 1
    shape = (count,) + (cfg.size,) * ndim
    if kind == "full":  # the whole input range, where scaled schedules overflow
        re = rng.integers(lo, hi, shape, endpoint=True)
        im = rng.integers(lo, hi, shape, endpoint=True)
    elif kind == "gauss":  # -6 dBFS complex Gaussian
        re = np.clip(np.round(rng.standard_normal(shape) * (hi + 1) / 6), lo, hi).astype(np.int64)
        im = np.clip(np.round(rng.standard_normal(shape) * (hi + 1) / 6), lo, hi).astype(np.int64)
    elif kind == "extreme":  # every sample at the negative extreme, or alternating extremes
        re = np.full(shape, lo, np.int64)
        im = np.full(shape, lo, np.int64)
        im[1::2] = hi
    else:  # small values and exact ties for the rounding
        re = rng.integers(-7, 8, shape)
        im = rng.integers(-7, 8, shape)
    return re.astype(np.int64), im.astype(np.int64)


CONFIGS_1D = [
    dict(scaling="SCALED"),
    dict(scaling="SCALED", schedule=(0, 3, 1), overflow="WRAP"),
    dict(scaling="SCALED", schedule=(0, 0, 0), overflow="SATURATE"),
    dict(scaling="SCALED", schedule=(2, 0, 1), rounding="TRUNCATE"),
    dict(scaling="UNSCALED"),
    dict(scaling="UNSCALED", rounding="TRUNCATE", twiddle_width=8),
    dict(scaling="BLOCK_FLOATING_POINT"),
    dict(scaling="BLOCK_FLOATING_POINT", rounding="TRUNCATE", input="s8.7", twiddle_width=12),
    dict(scaling="BLOCK_FLOATING_POINT", input="s24.20", twiddle_width=18, twiddle_rounding="TRUNCATE"),
    # registers beyond 32 bits (28 + 5 stages + 1): the kernels' 64-bit multiplier, not the 32-bit one
    dict(scaling="UNSCALED", input="s28.26", twiddle_width=24),
    dict(scaling="UNSCALED", input="s28.26", twiddle_width=24, rounding="TRUNCATE"),
]


def make_cfg(size, **kw):
    from fixedpoint.settings import from_dict

    kw = dict(kw)
    m = int(math.log2(size))
    for name in ("schedule", "col_schedule"):  # a pattern repeated to the size's stage count
        if name in kw:
            kw[name] = (tuple(kw[name]) * 8)[:m]
    kw["size"] = size
    kw.setdefault("transpose_width", 18)
    return from_dict(FFTConfig, kw, "fft")


@pytest.mark.parametrize("size", [8, 16, 32])
@pytest.mark.parametrize("inverse", [False, True])
@pytest.mark.parametrize("kw", CONFIGS_1D, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_fft1d_bit_exact(size, inverse, kw):
    cfg = make_cfg(size, **kw)
    rng = np.random.default_rng(size * 7 + inverse)
    for kind in ("full", "gauss", "extreme", "small"):
        re, im = frames(rng, cfg, 3, kind, 1)
        res = fft(re, im, cfg, inverse=inverse)
        assert res.fmt == cfg.output_format(1)
        for f in range(re.shape[0]):
            x = [(int(a), int(b)) for a, b in zip(re[f], im[f])]
            y, count, shifts = oracle_fft1(x, cfg, inverse, cfg.input.word, cfg.row_schedule())
            got = list(zip(res.re[f].tolist(), res.im[f].tolist()))
            assert got == y, f"{kind} frame {f}: first difference at {next(i for i in range(size) if got[i] != y[i])}"
            assert int(res.overflow[f]) == count
            assert res.stage_shifts[f].tolist() == shifts
            bfp = cfg.scaling == FFTScaling.BLOCK_FLOATING_POINT
            assert int(res.exponent[f]) == (sum(shifts) if bfp else 0)


@pytest.mark.parametrize("inverse", [False, True])
@pytest.mark.parametrize("kw", CONFIGS_1D, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_fft1d_zero_tail_frames_bit_exact(inverse, kw):
    """Frames whose samples beyond the first n / 2**p are zero (the kernels run their first p
    stages on those samples and replicate them): every support length around the powers of two,
    ties and full-range values, scaled schedules that overflow in the replicated stages."""
    cfg = make_cfg(32, **kw)
    rng = np.random.default_rng(17 + inverse)
    for kind in ("full", "gauss", "extreme", "small"):
        re, im = frames(rng, cfg, 12, kind, 1)
        for f, top in enumerate((1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 31)):
            re[f, top:] = 0
            im[f, top:] = 0
            if f % 3 == 1:  # a real frame, as the template's rows
                im[f] = 0
        res = fft(re, im, cfg, inverse=inverse)
        for f in range(re.shape[0]):
            x = [(int(a), int(b)) for a, b in zip(re[f], im[f])]
            y, count, shifts = oracle_fft1(x, cfg, inverse, cfg.input.word, cfg.row_schedule())
            assert list(zip(res.re[f].tolist(), res.im[f].tolist())) == y, f"{kind} frame {f}"
            assert int(res.overflow[f]) == count and res.stage_shifts[f].tolist() == shifts


def test_scaled_overflow_is_detected_in_the_oracle_cases():
    """The 'full' and 'extreme' data do overflow the no-shift schedule (so the count is exercised)."""
    cfg = make_cfg(16, scaling="SCALED", schedule=(0, 0, 0, 0))
    re, im = frames(np.random.default_rng(1), cfg, 2, "extreme", 1)
    res = fft(re, im, cfg)
    assert res.overflowed.all() and res.status["overflow"]["row_pass"] == int(res.overflow.sum()) > 0


CONFIGS_2D = [
    dict(scaling="SCALED", transpose_width=16),
    dict(scaling="SCALED", schedule=(1, 0, 2), col_schedule=(0, 1, 1), transpose_width=14, overflow="WRAP"),
    dict(scaling="SCALED", schedule=(1, 1, 0, 1), rounding="TRUNCATE", transpose_width=20),
    dict(scaling="UNSCALED", transpose_width=22),
    dict(scaling="UNSCALED", transpose_width=16, rounding="TRUNCATE"),
    dict(scaling="BLOCK_FLOATING_POINT", transpose_width=18),
    dict(scaling="BLOCK_FLOATING_POINT", transpose_width=12, rounding="TRUNCATE", twiddle_width=10),
]


@pytest.mark.parametrize("size", [8, 16])
@pytest.mark.parametrize("inverse", [False, True])
@pytest.mark.parametrize("kw", CONFIGS_2D, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_fft2d_bit_exact(size, inverse, kw):
    cfg = make_cfg(size, **kw)
    rng = np.random.default_rng(size + 3 * inverse)
    kinds = ("full", "gauss", "small") if size == 8 else ("gauss",)
    for kind in kinds:
        re, im = frames(rng, cfg, 2, kind, 2)
        res = fft2(re, im, cfg, inverse=inverse, trace=True)
        assert res.fmt == cfg.output_format(2)
        for f in range(re.shape[0]):
            X = [[(int(re[f, r, c]), int(im[f, r, c])) for c in range(size)] for r in range(size)]
            out, exponent, count, tr = oracle_fft2(X, cfg, inverse)
            got = [list(zip(res.re[f, r].tolist(), res.im[f, r].tolist())) for r in range(size)]
            assert got == out, f"{kind} frame {f}"
            assert int(res.exponent[f]) == exponent
            assert int(res.overflow[f]) == count
            assert res.row_exponent[f].tolist() == tr["er"] and res.col_exponent[f].tolist() == tr["ec"]
            rows = [list(zip(res.trace["row_re"][f, r].tolist(), res.trace["row_im"][f, r].tolist()))
                    for r in range(size)]
            assert rows == tr["rows"]
            U = [list(zip(res.trace["col_in_re"][f, c].tolist(), res.trace["col_in_im"][f, c].tolist()))
                 for c in range(size)]
            assert U == tr["U"]


@pytest.mark.parametrize("kw", CONFIGS_2D, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_fft2d_zero_padded_template_frames_bit_exact(kw):
    """A real block at the top left of a zero frame (the matcher's template): its rows and
    columns have zero tails, in the row pass and in the column pass."""
    cfg = make_cfg(16, **kw)
    rng = np.random.default_rng(23)
    for kind in ("full", "gauss", "small"):
        re, im = frames(rng, cfg, 3, kind, 2)
        im[:] = 0
        for f, (h, w) in enumerate(((2, 2), (4, 3), (5, 8))):
            re[f, h:] = 0
            re[f, :, w:] = 0
        res = fft2(re, im, cfg)
        for f in range(re.shape[0]):
            X = [[(int(re[f, r, c]), 0) for c in range(16)] for r in range(16)]
            out, exponent, count, _ = oracle_fft2(X, cfg, False)
            assert [list(zip(res.re[f, r].tolist(), res.im[f, r].tolist())) for r in range(16)] == out, kind
            assert int(res.exponent[f]) == exponent and int(res.overflow[f]) == count


def test_2d_bfp_rows_with_different_exponents_are_aligned():
    """A frame whose rows differ in level exercises the read alignment (E1 - e_r > 0)."""
    cfg = make_cfg(16, scaling="BLOCK_FLOATING_POINT", transpose_width=16)
    rng = np.random.default_rng(5)
    re = rng.integers(-4, 5, (1, 16, 16))
    # one loud row, a tone: its energy lands in two columns of the row-pass output only
    re[0, 3] = np.round(30000 * np.cos(2 * np.pi * 5 * np.arange(16) / 16)).astype(np.int64)
    im = np.zeros_like(re)
    res = fft2(re, im, cfg)
    assert len(set(res.row_exponent[0].tolist())) > 1 and len(set(res.col_exponent[0].tolist())) > 1
    X = [[(int(re[0, r, c]), 0) for c in range(16)] for r in range(16)]
    out, exponent, count, _ = oracle_fft2(X, cfg, False)
    assert [list(zip(res.re[0, r].tolist(), res.im[0, r].tolist())) for r in range(16)] == out
    assert int(res.exponent[0]) == exponent and count == 0


def test_large_frame_bit_exact_against_oracle():
    """One 256-point frame, and one 32 x 32 2-D frame (the kernels' z/y stage split and the grouped
    transposed stores at a non-trivial size)."""
    rng = np.random.default_rng(11)
    cfg = make_cfg(256, scaling="BLOCK_FLOATING_POINT")
    re, im = frames(rng, cfg, 1, "gauss", 1)
    res = fft(re, im, cfg, inverse=True)
    y, count, shifts = oracle_fft1([(int(a), int(b)) for a, b in zip(re[0], im[0])], cfg, True, cfg.input.word, None)
    assert list(zip(res.re[0].tolist(), res.im[0].tolist())) == y
    cfg = make_cfg(32, scaling="SCALED", transpose_width=20)
    re, im = frames(rng, cfg, 1, "gauss", 2)
    res = fft2(re, im, cfg)
    X = [[(int(re[0, r, c]), int(im[0, r, c])) for c in range(32)] for r in range(32)]
    out, exponent, count, _ = oracle_fft2(X, cfg, False)
    assert [list(zip(res.re[0, r].tolist(), res.im[0, r].tolist())) for r in range(32)] == out


@pytest.mark.parametrize("size,t,rounding", [(8, 8, "HALF_EVEN"), (64, 16, "HALF_EVEN"), (1024, 16, "HALF_EVEN"),
                                             (256, 12, "TRUNCATE"), (4096, 24, "HALF_UP")])
def test_twiddle_rom_is_the_quantized_unit_circle(size, t, rounding):
    """C[k] = Q(cos 2 pi k/N), S[k] = Q(-sin 2 pi k/N) rounded exactly from the float64 cos/sin,
    saturating only +1."""
    cfg = make_cfg(size, twiddle_width=t, twiddle_rounding=rounding)
    C, S = twiddle_rom(cfg)
    F = t - 1
    rnd = Rounding[rounding]
    k = np.arange(size // 2)
    for arr, vals in ((C, np.cos(2 * np.pi * k / size)), (S, -np.sin(2 * np.pi * k / size))):
        for q, v in zip(arr.tolist(), vals.tolist()):
            x = Fraction(v) * 2 ** F
            fl = math.floor(x)
            r = x - fl
            if rnd == Rounding.TRUNCATE:
                want = fl
            elif rnd == Rounding.HALF_UP:
                want = fl + (r >= Fraction(1, 2))
            else:
                want = fl + (r > Fraction(1, 2) or (r == Fraction(1, 2) and fl % 2 == 1))
            want = min(want, 2 ** F - 1)
            assert q == want
    assert C[0] == 2 ** F - 1 and S[0] == 0
    assert S[size // 4] == -(2 ** F) and C[size // 4] == 0
