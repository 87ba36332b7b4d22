"""All numba kernels of the world, in one module.

Numba's on-disk cache (``cache=True``) is invalidated when *this file* changes, but not when a
function it calls in *another* file changes: a kernel compiled against an old helper would then
silently keep the old code. So every kernel that calls another one lives here, and the Python
modules (:mod:`sim.noise`, :mod:`sim.surface`, :mod:`sim.shading`, :mod:`sim.render`) wrap them.

Contents: integer hash and value noise, octave sums (:mod:`sim.noise` explains octaves and band
limits), Catmull-Rom bicubic sampling of the real data, grid sampling of the true surface, the
shading model (:mod:`sim.shading`), the ray caster (:mod:`sim.render`) and the camera's effects
(:mod:`sim.sensor`: shadow depth, motion-blur maps, PRNU, sensor).
"""

import math

import numba
import numpy as np

_K1 = np.uint64(0x9E3779B97F4A7C15)
_K2 = np.uint64(0xC2B2AE3D27D4EB4F)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
# lattice indices are shifted positive before hashing (any map of < 1e9 cells per axis)
_OFF = np.int64(1 << 40)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53


@numba.njit(cache=True, inline="always")
def _mix(h):
    # splitmix64 finalizer: a bijective avalanche on 64 bits
    h = h ^ (h >> _S30)
    h = h * _M1
    h = h ^ (h >> _S27)
    h = h * _M2
    h = h ^ (h >> _S31)
    return h


@numba.njit(cache=True, inline="always")
def lattice_value(ix, iy, salt):
    """Hash of lattice point (ix, iy) under ``salt``: a float uniform in [-1, 1)."""
    h = np.uint64(ix + _OFF) * _K1
    h = h ^ (np.uint64(iy + _OFF) * _K2)
    h = _mix(h ^ salt)
    return float(h >> _S11) * _INV53 * 2.0 - 1.0


@numba.njit(cache=True, inline="always")
def _fade(t):
    # quintic smoothstep: C2-continuous noise (so the shading normals are continuous)
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


# 16 unit gradient directions of the gradient noise (index = 4 bits of the lattice hash)
_GRAD = np.array([[math.cos(2.0 * math.pi * (k + 0.5) / 16.0), math.sin(2.0 * math.pi * (k + 0.5) / 16.0)]
                  for k in range(16)])
_NOISE_SCALE = 1.6  # maps the gradient noise's range (about +-0.62) to about +-1


# Gradient selection by a permutation table (Perlin's scheme): two L1-resident lookups instead of
# an integer hash per lattice corner. Period 4096 cells per octave (>= 120 m even for the 3 cm
# octave); each octave's salt picks its own offsets into the table.
_PERM_N = 4096
# int16: the same values in 8 KB instead of 32 KB (the table stays in L1 beside the rasters)
_PERM = np.random.default_rng(20070401).permutation(_PERM_N).astype(np.int16)


@numba.njit(cache=True, inline="always")
def _salt_offsets(salt):
    # the offsets into the permutation table that an octave's salt picks
    a = np.int64(salt & np.uint64(_PERM_N - 1))
    b = np.int64((salt >> np.uint64(12)) & np.uint64(_PERM_N - 1))
    return a, b


@numba.njit(cache=True, inline="always")
def _grad_dot_ab(ix, iy, a, b, du, dv):
    k = np.int64(_PERM[(np.int64(_PERM[(ix + a) & (_PERM_N - 1)]) + iy + b) & (_PERM_N - 1)]) & 15
    return _GRAD[k, 0] * du + _GRAD[k, 1] * dv


@numba.njit(cache=True, inline="always")
def _grad_dot(ix, iy, salt, du, dv):
    a, b = _salt_offsets(salt)
    return _grad_dot_ab(ix, iy, a, b, du, dv)


@numba.njit(cache=True)
def value_noise(u, v, salt):
    """Gradient (Perlin) noise at lattice coordinates (u, v), quintic fade, scaled to about [-1, 1].

    Gradient noise rather than value noise: thresholded (the cover octaves) it gives round blobs
    instead of the lattice's diamonds.
    """
    a, b = _salt_offsets(salt)
    return _value_noise_ab(u, v, a, b)


@numba.njit(cache=True, inline="always")
def _value_noise_ab(u, v, pa, pb):
    # value_noise with the salt's permutation offsets (pa, pb) given (taken once per octave)
    fu = np.floor(u)
    fv = np.floor(v)
    iu = np.int64(fu)
    iv = np.int64(fv)
    du = u - fu
    dv = v - fv
    tu = _fade(du)
    tv = _fade(dv)
    a = _grad_dot_ab(iu, iv, pa, pb, du, dv)
    b = _grad_dot_ab(iu + 1, iv, pa, pb, du - 1.0, dv)
    c = _grad_dot_ab(iu, iv + 1, pa, pb, du, dv - 1.0)
    d = _grad_dot_ab(iu + 1, iv + 1, pa, pb, du - 1.0, dv - 1.0)
    ab = a + (b - a) * tu
    cd = c + (d - c) * tu
    return _NOISE_SCALE * (ab + (cd - ab) * tv)


COVER_LO = 0.3
COVER_HI = 0.5


@numba.njit(cache=True, inline="always")
def _cover(x):
    t = (x - COVER_LO) / (COVER_HI - COVER_LO)
    if t <= 0.0:
        return 0.0
    if t >= 1.0:
        return 1.0
    return t * t * (3.0 - 2.0 * t)


@numba.njit(cache=True, inline="always")
def _octave(n, e, tab, k, salt):
    inv = 1.0 / tab[k, 0]
    u = (tab[k, 2] * n - tab[k, 3] * e) * inv + tab[k, 4]
    v = (tab[k, 3] * n + tab[k, 2] * e) * inv + tab[k, 5]
    x = value_noise(u, v, _mix(salt + np.uint64(k)))
    if tab[k, 6] == 1.0:
        return -tab[k, 1] * (_cover(x) - tab[k, 7])
    return tab[k, 1] * x


@numba.njit(cache=True)
def cover_mean(salt, count):
    # mean of the cover transform of value noise, from a fixed lattice of sample points
    s = 0.0
    m = int(np.sqrt(count))
    for i in range(m):
        for j in range(m):
            s += _cover(value_noise(i * 0.37 + 0.11, j * 0.41 + 0.07, salt))
    return s / (m * m)


@numba.njit(cache=True)
def octave_sum(n, e, tab, salt, min_spacing, max_spacing):
    """Sum of the octaves with ``min_spacing <= band < max_spacing`` at ground point (n, e) (m)."""
    s = 0.0
    for k in range(tab.shape[0]):
        sp = tab[k, 8]
        if sp >= min_spacing and sp < max_spacing:
            s += _octave(n, e, tab, k, salt)
    return s


@numba.njit(cache=True)
def octave_sum_faded(n, e, tab, salt, footprint, max_spacing):
    """Sum of the octaves finer than ``max_spacing``, each faded by the pixel footprint (m).

    Weight ``clip(band / footprint - 1, 0, 1)``: 0 for octaves no coarser than the footprint,
    1 from twice the footprint on.
    """
    s = 0.0
    for k in range(tab.shape[0]):
        sp = tab[k, 8]
        if sp >= max_spacing:
            continue
        w = sp / footprint - 1.0
        if w <= 0.0:
            break  # the table is sorted by decreasing spacing: all further octaves are finer
        if w > 1.0:
            w = 1.0
        s += w * _octave(n, e, tab, k, salt)
    return s


@numba.njit(cache=True)
def octave_consts(tab, salt, max_spacing):
    """The octaves of ``tab`` finer than ``max_spacing`` with their per-octave constants, for
    :func:`_octave_sum_faded_c` (what :func:`octave_sum_faded` recomputes at every point): float
    (K, 9) ``[1/lattice, amplitude, cos, sin, u0, v0, cover, cover_mean, band]`` and int64
    (K, 2) the permutation offsets of the octave's salt. Same values, same order."""
    n = 0
    for k in range(tab.shape[0]):
        if tab[k, 8] < max_spacing:
            n += 1
    fc = np.empty((n, 9), dtype=np.float64)
    ic = np.empty((n, 2), dtype=np.int64)
    m = 0
    for k in range(tab.shape[0]):
        if tab[k, 8] >= max_spacing:
            continue
        fc[m, 0] = 1.0 / tab[k, 0]
        for j in range(1, 9):
            fc[m, j] = tab[k, j]
        a, b = _salt_offsets(_mix(salt + np.uint64(k)))
        ic[m, 0] = a
        ic[m, 1] = b
        m += 1
    return fc, ic


@numba.njit(cache=True, inline="always")
def _octave_sum_faded_c(n, e, fc, ic, footprint):
    # octave_sum_faded over the table of octave_consts (bit for bit the same sum)
    s = 0.0
    for k in range(fc.shape[0]):
        sp = fc[k, 8]
        w = sp / footprint - 1.0
        if w <= 0.0:
            break
        if w > 1.0:
            w = 1.0
        inv = fc[k, 0]
        u = (fc[k, 2] * n - fc[k, 3] * e) * inv + fc[k, 4]
        v = (fc[k, 3] * n + fc[k, 2] * e) * inv + fc[k, 5]
        x = _value_noise_ab(u, v, ic[k, 0], ic[k, 1])
        if fc[k, 6] == 1.0:
            o = -fc[k, 1] * (_cover(x) - fc[k, 7])
        else:
            o = fc[k, 1] * x
        s += w * o
    return s


@numba.njit(cache=True, inline="always")
def _cr(t):
    # Catmull-Rom weights for taps -1, 0, 1, 2 at fraction t
    t2 = t * t
    t3 = t2 * t
    return (
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    )


@numba.njit(cache=True)
def bicubic(grid, geo, n, e):
    """Catmull-Rom interpolation of ``grid`` at ground point (n, e); ``geo = [n0, e0, dn, de]``
    (row r at north ``n0 - r dn``, column c at east ``e0 + c de``); edges clamped."""
    r = (geo[0] - n) / geo[2]
    c = (e - geo[1]) / geo[3]
    H = grid.shape[0]
    W = grid.shape[1]
    if r < 0.0:
        r = 0.0
    if r > H - 1.0:
        r = H - 1.0
    if c < 0.0:
        c = 0.0
    if c > W - 1.0:
        c = W - 1.0
    r0 = int(np.floor(r))
    c0 = int(np.floor(c))
    wr = _cr(r - r0)
    wc = _cr(c - c0)
    s = 0.0
    for i in range(4):
        ri = min(max(r0 - 1 + i, 0), H - 1)
        row = 0.0
        for j in range(4):
            cj = min(max(c0 - 1 + j, 0), W - 1)
            row += wc[j] * grid[ri, cj]
        s += wr[i] * row
    return s


@numba.njit(cache=True, parallel=True)
def sample_grid_kernel(n0, e0, res, H, W, bh, bhgeo, htab, hsalt, hmin_sp, bla, lageo, atab, asalt, amin_sp):
    dem = np.empty((H, W), dtype=np.float64)
    la = np.empty((H, W), dtype=np.float32)
    for i in numba.prange(H):
        n = n0 - i * res
        for j in range(W):
            e = e0 + j * res
            dem[i, j] = bicubic(bh, bhgeo, n, e) + octave_sum(n, e, htab, hsalt, hmin_sp, np.inf)
            la[i, j] = bicubic(bla, lageo, n, e) + octave_sum(n, e, atab, asalt, amin_sp, np.inf)
    return dem, la


@numba.njit(cache=True, parallel=True)
def heights_kernel(n, e, bh, bhgeo, htab, hsalt):
    out = np.empty(n.shape[0], dtype=np.float64)
    for i in numba.prange(n.shape[0]):
        out[i] = bicubic(bh, bhgeo, n[i], e[i]) + octave_sum(n[i], e[i], htab, hsalt, 0.0, np.inf)
    return out


@numba.njit(cache=True)
def heights_kernel_serial(n, e, bh, bhgeo, htab, hsalt):
    """:func:`heights_kernel` for a few points, where starting the thread pool costs more than the work."""
    out = np.empty(n.shape[0], dtype=np.float64)
    for i in range(n.shape[0]):
        out[i] = bicubic(bh, bhgeo, n[i], e[i]) + octave_sum(n[i], e[i], htab, hsalt, 0.0, np.inf)
    return out


@numba.njit(cache=True, inline="always")
def shade(log_albedo, dh_dn, dh_de, sun_n, sun_e, sun_d, ambient, exposure):
    """Brightness (DN, float, not clipped) of one surface point; see the module docstring."""
    inv = 1.0 / math.sqrt(dh_dn * dh_dn + dh_de * dh_de + 1.0)
    cosi = (-dh_dn * sun_n - dh_de * sun_e - sun_d) * inv
    if cosi < 0.0:
        cosi = 0.0
    return 255.0 * exposure * math.exp(log_albedo) * (ambient + (1.0 - ambient) * cosi)


@numba.njit(cache=True, parallel=True)
def shade_grid_kernel(la, gn, ge, sun, ambient, exposure):
    H, W = la.shape
    out = np.empty((H, W), dtype=np.float64)
    for i in numba.prange(H):
        for j in range(W):
            out[i, j] = shade(la[i, j], gn[i, j], ge[i, j], sun[0], sun[1], sun[2], ambient, exposure)
    return out




# ---------------------------------------------------------------------------------------------
# ray caster (sim.render)
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _bilinear_grad(dem, r, c):
    # height and its derivatives along rows and columns of the bilinear interpolant (r, c inside)
    H = dem.shape[0]
    W = dem.shape[1]
    r0 = int(r)
    c0 = int(c)
    if r0 > H - 2:
        r0 = H - 2
    if c0 > W - 2:
        c0 = W - 2
    tr = r - r0
    tc = c - c0
    h00 = dem[r0, c0]
    h01 = dem[r0, c0 + 1]
    h10 = dem[r0 + 1, c0]
    h11 = dem[r0 + 1, c0 + 1]
    top = h00 + (h01 - h00) * tc
    bot = h10 + (h11 - h10) * tc
    h = top + (bot - top) * tr
    dr = bot - top
    dc = (h01 - h00) * (1.0 - tr) + (h11 - h10) * tr
    return h, dr, dc


@numba.njit(cache=True, inline="always")
def _bilinear(g, r, c):
    H = g.shape[0]
    W = g.shape[1]
    r0 = int(r)
    c0 = int(c)
    if r0 > H - 2:
        r0 = H - 2
    if c0 > W - 2:
        c0 = W - 2
    tr = r - r0
    tc = c - c0
    top = g[r0, c0] + (g[r0, c0 + 1] - g[r0, c0]) * tc
    bot = g[r0 + 1, c0] + (g[r0 + 1, c0 + 1] - g[r0 + 1, c0]) * tc
    return top + (bot - top) * tr


@numba.njit(cache=True)
def bilinear_points(g, rows, cols, out):
    """:func:`sim.terrain.bilinear` point by point, in place of its nine numpy passes (~0.2 CPU-s
    of an oracle landing: DEM lookups of every candidate landmark and the slopes): each point by
    the numpy form's operations in its order, so the same bits (``tests/test_sim_terrain.py``).
    A row or column whose floor is not an int64 (NaN, inf, beyond 2^63) takes index 0, as numpy's
    cast (INT64_MIN on x86) clipped does."""
    H = g.shape[0]
    W = g.shape[1]
    for i in range(rows.shape[0]):
        r = rows[i]
        c = cols[i]
        fr = math.floor(r) if math.isfinite(r) else 0.0
        fc = math.floor(c) if math.isfinite(c) else 0.0
        r0 = int(fr) if -9.2e18 < fr < 9.2e18 else 0
        c0 = int(fc) if -9.2e18 < fc < 9.2e18 else 0
        r0 = min(max(r0, 0), H - 2)
        c0 = min(max(c0, 0), W - 2)
        tr = r - r0
        tc = c - c0
        top = g[r0, c0] * (1.0 - tc) + g[r0, c0 + 1] * tc
        bot = g[r0 + 1, c0] * (1.0 - tc) + g[r0 + 1, c0 + 1] * tc
        out[i] = top * (1.0 - tr) + bot * tr


@numba.njit(cache=True, inline="always")
def _bilinear_u8(g, r, c):
    # _bilinear of a uint8 grid, in float (uint8 differences would wrap around)
    H = g.shape[0]
    W = g.shape[1]
    r0 = int(r)
    c0 = int(c)
    if r0 > H - 2:
        r0 = H - 2
    if c0 > W - 2:
        c0 = W - 2
    tr = r - r0
    tc = c - c0
    a = float(g[r0, c0])
    b = float(g[r0, c0 + 1])
    d = float(g[r0 + 1, c0])
    e = float(g[r0 + 1, c0 + 1])
    top = a + (b - a) * tc
    bot = d + (e - d) * tc
    return top + (bot - top) * tr


@numba.njit(cache=True, inline="always")
def _gauss(seed, idx):
    # counter-based, approximately standard normal: the sum of four uniforms (the 16-bit fields of
    # one hash of (seed, idx)), centred and scaled to unit variance; tails end at +-3.46 sigma.
    # A pixel's noise depends on the seed and the pixel only (parallel and reproducible), and costs
    # one hash instead of Box-Muller's log/sqrt/cos.
    h = _mix(seed ^ (np.uint64(idx) * _K1))
    m = np.uint64(0xFFFF)
    u = float(h & m) + float((h >> np.uint64(16)) & m) + float((h >> np.uint64(32)) & m) + float(h >> np.uint64(48))
    return (u * (1.0 / 65536.0) + 4.0 * 0.5 / 65536.0 - 2.0) * 1.7320508075688772


@numba.njit(cache=True, inline="always")
def shade_lit(log_albedo, dh_dn, dh_de, sun_n, sun_e, sun_d, ambient, exposure, lit):
    """:func:`shade` with the direct light scaled by ``lit`` (1 lit, 0 in a cast shadow)."""
    inv = 1.0 / math.sqrt(dh_dn * dh_dn + dh_de * dh_de + 1.0)
    cosi = (-dh_dn * sun_n - dh_de * sun_e - sun_d) * inv
    if cosi < 0.0:
        cosi = 0.0
    return 255.0 * exposure * math.exp(log_albedo) * (ambient + (1.0 - ambient) * cosi * lit)


@numba.njit(cache=True, parallel=True)
def render_kernel(dnbuf, offmap, litbuf, rowsum, R_CtoN, o, fx, fy, cx, cy, rays, use_rays, dem, gn, ge, la, n0, e0, res,
                  h_top, slope, ofc, oic, sun, ambient, exposure, f_mean, tol, shadow, use_shadow, shadow_lit_blocks,
                  shadow_block):
    """Ray-cast every pixel onto the raster height field and shade the hit (sim.render).

    dnbuf (H, W) float64 receives the noise-free brightness (DN, not clipped); offmap (H, W) uint8
    is set to 1 where the ray leaves the raster, looks above the horizon or finds no surface.
    ``h_top`` is an upper bound of the heights the frame can see (the marching starts there).
    ``use_rays``: the pixel's ray is ``rays[y, x]`` (undistorted normalized coordinates, a lens
    with distortion) instead of ``((x - cx)/fx, (y - cy)/fy)``. ``use_shadow``: the direct light
    is scaled by the raster grid ``shadow`` (lit fraction in 1/255, uint8, bilinear at the hit),
    written to litbuf (H, W) float32 (1 where not shadowed or not used); ``shadow_lit_blocks``
    (:func:`shadow_lit_blocks_kernel` of block size ``shadow_block``) marks the blocks of the grid
    that are lit throughout, where the lookup is 1 without reading the grid (a few kB instead of
    MB: the grid is mostly lit). rowsum (H, 3) float64 receives
    per row the sum of the on-map pixels' DN, their count and the count of shadowed ones (the
    auto-exposure's metering). ``ofc, oic``: the albedo octaves finer than the raster's band with
    their constants (:func:`octave_consts`), added per pixel faded by its footprint.

    A raster spacing ``res`` that is a power of two (4, 1, 0.25 m) is divided by as a multiply
    by its exact inverse (the same result, bit for bit, without a division in the marching's
    dependency chain); any other spacing is divided by.
    """
    Hr = dem.shape[0]
    m, _ = math.frexp(res)
    pow2 = m == 0.5
    inv_res = 1.0 / res
    Wr = dem.shape[1]
    H = dnbuf.shape[0]
    W = dnbuf.shape[1]
    cam_h = -o[2]
    for y in numba.prange(H):
        s_prev = -1.0  # hit distance of the previous pixel of this row (rows are independent)
        row_sum = 0.0
        row_n = 0.0
        row_shadow = 0.0
        for x in range(W):
            if use_rays:
                dx = rays[y, x, 0]
                dy = rays[y, x, 1]
            else:
                dx = (x - cx) / fx
                dy = (y - cy) / fy
            d0 = R_CtoN[0, 0] * dx + R_CtoN[0, 1] * dy + R_CtoN[0, 2]
            d1 = R_CtoN[1, 0] * dx + R_CtoN[1, 1] * dy + R_CtoN[1, 2]
            d2 = R_CtoN[2, 0] * dx + R_CtoN[2, 1] * dy + R_CtoN[2, 2]
            inv = 1.0 / math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            d0 *= inv
            d1 *= inv
            d2 *= inv
            offmap[y, x] = 1
            dnbuf[y, x] = 0.0
            litbuf[y, x] = 1.0
            if d2 <= 1e-6:
                s_prev = -1.0
                continue
            dh = math.sqrt(d0 * d0 + d1 * d1)
            # f(s) = height of the ray point above the terrain; f(s_top) >= 0
            s_top = (cam_h - h_top) / d2
            if s_top < 0.0:
                s_top = 0.0
            # If slope * dh < d2, f'(s) = -d2 - grad(h).d_h < 0 everywhere: f is monotone, the ray
            # meets the surface once, and safeguarded Newton from any start finds that hit.
            # Otherwise march conservatively from s_top: a step f / (d2 + slope dh) cannot pass
            # the first intersection; Newton once close.
            monotone = slope * dh < 0.98 * d2
            cons = d2 + slope * dh
            s = s_prev if (monotone and s_prev > s_top) else s_top
            s_lo = s_top
            s_hi = 1e300
            hit = False
            rr = 0.0
            cc = 0.0
            for _ in range(80):
                n = o[0] + s * d0
                e = o[1] + s * d1
                if pow2:
                    rr = (n0 - n) * inv_res
                    cc = (e - e0) * inv_res
                else:
                    rr = (n0 - n) / res
                    cc = (e - e0) / res
                if rr < 0.0 or cc < 0.0 or rr > Hr - 1.0 or cc > Wr - 1.0:
                    if s > s_lo and s_hi == 1e300 and monotone:
                        # a guess beyond the raster: retreat toward the bracket's low end
                        s_hi = s
                        s = 0.5 * (s_lo + s)
                        continue
                    break
                h, hr, hc = _bilinear_grad(dem, rr, cc)
                f = cam_h - s * d2 - h
                if f < tol and f > -tol:
                    hit = True
                    break
                # df/ds = -d2 - dh/dn d0 - dh/de d1, with dh/dn = -hr/res, dh/de = hc/res
                if pow2:
                    fp = -d2 + (hr * d0 - hc * d1) * inv_res
                else:
                    fp = -d2 + (hr * d0 - hc * d1) / res
                if f > 0.0:
                    s_lo = s
                    if not monotone and s_hi == 1e300 and (f > 2.0 * res or fp >= -0.05 * d2):
                        s_new = s + f / cons
                    else:
                        s_new = s - f / fp if fp < 0.0 else -1.0
                else:
                    s_hi = s
                    s_new = s - f / fp if fp < 0.0 else -1.0
                if not (s_new > s_lo and s_new < s_hi):
                    s_new = 0.5 * (s_lo + s_hi) if s_hi < 1e300 else s_lo + f / cons
                s = s_new
            if not hit:
                s_prev = -1.0
                continue
            s_prev = s
            n = o[0] + s * d0
            e = o[1] + s * d1
            a = _bilinear(la, rr, cc)
            footprint = s / f_mean / max(d2, 0.3)
            a += _octave_sum_faded_c(n, e, ofc, oic, footprint)
            if use_shadow:
                rb = int(rr)
                cb = int(cc)
                if rb > Hr - 2:
                    rb = Hr - 2
                if cb > Wr - 2:
                    cb = Wr - 2
                if shadow_lit_blocks[rb // shadow_block, cb // shadow_block]:
                    lit = 1.0  # the bilinear of four 255s, exactly; the grid is not read
                else:
                    lit = _bilinear_u8(shadow, rr, cc) / 255.0
                litbuf[y, x] = lit
                if lit < 0.5:
                    row_shadow += 1.0
                dn = shade_lit(a, _bilinear(gn, rr, cc), _bilinear(ge, rr, cc), sun[0], sun[1], sun[2], ambient,
                               exposure, lit)
            else:
                dn = shade(a, _bilinear(gn, rr, cc), _bilinear(ge, rr, cc), sun[0], sun[1], sun[2], ambient, exposure)
            dnbuf[y, x] = dn
            offmap[y, x] = 0
            row_sum += dn
            row_n += 1.0
        rowsum[y, 0] = row_sum
        rowsum[y, 1] = row_n
        rowsum[y, 2] = row_shadow


# ---------------------------------------------------------------------------------------------
# camera effects (sim.sensor)
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _outer_depth(i, j, geo, outer):
    # shadow depth of the enclosing raster at post (i, j) of this one (0 outside it)
    n = geo[0] - i * geo[2]
    e = geo[1] + j * geo[2]
    r = (geo[3] - n) / geo[5]
    c = (e - geo[4]) / geo[5]
    if r < 0.0 or c < 0.0 or r > outer.shape[0] - 1.0 or c > outer.shape[1] - 1.0:
        return 0.0
    return _bilinear(outer, r, c)


@numba.njit(cache=True)
def _shadow_sweep(dem, S, t, step, geo, tan_el, outer, has_outer, transposed):
    """One sweep of :func:`shadow_depth_kernel` down the rows of ``dem`` (a view: the raster or
    its transpose), ``step`` the row step toward the sun, ``t`` its column slope."""
    H = dem.shape[0]
    W = dem.shape[1]
    drop = geo[2] * math.sqrt(1.0 + t * t) * tan_el
    for k in range(H):
        i = H - 1 - k if step > 0 else k
        iu = i + step
        for j in range(W):
            h = float(dem[i, j])
            ju = j + t
            if iu < 0 or iu > H - 1 or ju < 0.0 or ju > W - 1.0:
                o = 0.0
                if has_outer:
                    o = _outer_depth(j, i, geo, outer) if transposed else _outer_depth(i, j, geo, outer)
                s = h + o
            else:
                j0 = int(ju)
                if j0 > W - 2:
                    j0 = W - 2
                f = ju - j0
                su = S[iu, j0] * (1.0 - f) + S[iu, j0 + 1] * f - drop
                s = su if su > h else h
            S[i, j] = s


@numba.njit(cache=True)
def shadow_lit_blocks_kernel(lit, B):
    """1 where block (i, j) of the lit grid (H, W) uint8 is 255 at every post of rows
    ``i B .. (i + 1) B`` and columns ``j B .. (j + 1) B`` (blocks overlap their neighbours by one
    post, so the four posts of a bilinear lookup at a cell of the block are inside it), else 0."""
    H = lit.shape[0]
    W = lit.shape[1]
    nb_r = -(-H // B)
    nb_c = -(-W // B)
    out = np.ones((nb_r, nb_c), dtype=np.uint8)
    for i in range(H):
        for j in range(W):
            if lit[i, j] != 255:
                bi = i // B
                bj = j // B
                out[bi, bj] = 0
                # the post is also the last row/column of the block above/left of it
                if bi > 0 and i == bi * B:
                    out[bi - 1, bj] = 0
                if bj > 0 and j == bj * B:
                    out[bi, bj - 1] = 0
                if bi > 0 and bj > 0 and i == bi * B and j == bj * B:
                    out[bi - 1, bj - 1] = 0
    return out


@numba.njit(cache=True)
def shadow_depth_kernel(dem, geo, dr, dc, tan_el, outer, has_outer, depth):
    """Depth (m) of every raster post below the shadow surface of the terrain, >= 0.

    The shadow surface is ``S(p) = max(h(p), S(p + u) - |u| tan(el))`` with ``u`` one step
    toward the sun along the dominant raster axis (``(dr, dc)`` in rows/cols, the dominant
    component +-1, the other interpolated linearly in the upstream line): one sweep from the sun's
    side, O(posts). A post is in a cast shadow where ``S > h``. Posts whose upstream step leaves
    the raster take the enclosing raster's depth (``outer`` on the georeference ``geo = [n0, e0,
    res, outer_n0, outer_e0, outer_res]``) when ``has_outer``, else 0 (lit from outside).
    """
    H = dem.shape[0]
    W = dem.shape[1]
    S = np.empty((H, W), dtype=np.float64)
    # sweep along the dominant axis: rows as they are, or columns through the transposed views
    if abs(dr) >= abs(dc):
        _shadow_sweep(dem, S, dc / abs(dr), 1 if dr > 0 else -1, geo, tan_el, outer, has_outer, False)
    else:
        _shadow_sweep(dem.T, S.T, dr / abs(dc), 1 if dc > 0 else -1, geo, tan_el, outer, has_outer, True)
    for i in range(H):
        for j in range(W):
            depth[i, j] = S[i, j] - dem[i, j]


@numba.njit(cache=True, parallel=True, fastmath=True)
def blur_maps_kernel(mapx, mapy, G, fx, fy, cx, cy, rays, use_rays, dist, use_dist):
    """Where each pixel of each sub-exposure image reads the mid-exposure image (motion blur).

    ``G[k]`` (K, 3, 3) maps the ray ``r = (x_n, y_n, 1)`` of an output pixel in sub-exposure
    camera k to the direction, in the mid-exposure camera C0, of the ground point it sees:
    ``G r`` (see :func:`sim.sensor.motion_blur`). Its projection into C0 (through the lens
    ``dist`` when ``use_dist``) goes to ``mapx[k], mapy[k]`` (K, H, W) float32 (column, row), for
    ``cv2.remap``. A point behind C0 maps to the pixel itself.
    """
    K = mapx.shape[0]
    H = mapx.shape[1]
    W = mapx.shape[2]
    k1 = dist[0]
    k2 = dist[1]
    p1 = dist[2]
    p2 = dist[3]
    k3 = dist[4]
    for y in numba.prange(H):
        for k in range(K):
            for x in range(W):
                if use_rays:
                    rx = rays[y, x, 0]
                    ry = rays[y, x, 1]
                else:
                    rx = (x - cx) / fx
                    ry = (y - cy) / fy
                P2 = G[k, 2, 0] * rx + G[k, 2, 1] * ry + G[k, 2, 2]
                if P2 <= 1e-12:
                    mapx[k, y, x] = x
                    mapy[k, y, x] = y
                    continue
                iz = 1.0 / P2
                xn = (G[k, 0, 0] * rx + G[k, 0, 1] * ry + G[k, 0, 2]) * iz
                yn = (G[k, 1, 0] * rx + G[k, 1, 1] * ry + G[k, 1, 2]) * iz
                if use_dist:
                    r2 = xn * xn + yn * yn
                    g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                    xd = g * xn + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn)
                    yd = g * yn + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn
                    xn = xd
                    yn = yd
                mapx[k, y, x] = fx * xn + cx
                mapy[k, y, x] = fy * yn + cy


@numba.njit(cache=True, inline="always")
def _uniform(seed, idx):
    # counter-based uniform in (0, 1)
    h = _mix(seed ^ (np.uint64(idx) * _K1))
    return (float(h >> _S11) + 0.5) * _INV53


@numba.njit(cache=True, parallel=True)
def prnu_kernel(out, prnu, prnu_seed):
    """PRNU gain map (H, W): ``1 + prnu g``, ``g`` a standard normal of (``prnu_seed``, pixel)."""
    H = out.shape[0]
    W = out.shape[1]
    for y in numba.prange(H):
        for x in range(W):
            out[y, x] = 1.0 + prnu * _gauss(prnu_seed, y * W + x)


@numba.njit(cache=True, parallel=True)
def sensor_kernel(img, dn, offmap, fill, add_noise, noise_seed, read2, shot, electrons, gain, full_well, read_e,
                  prnu_map, use_prnu):
    """Sensor and quantization: noise-free DN (H, W) float64 -> uint8 image (H, W).

    ``use_prnu``: each pixel's response is scaled by ``prnu_map`` (H, W) (:func:`prnu_kernel`, the
    camera's fixed pattern). Then, with ``add_noise``, either (``electrons`` false) additive
    noise of variance ``read2 + shot DN`` (DN^2), or (``electrons``) the signal in electrons
    ``DN gain`` (e-/DN) with Poisson shot noise and normal read noise ``read_e`` (e-): below 30 e-
    the Poisson count by inversion plus the read noise, above it their normal limit (one draw of
    variance ``e + read_e^2``); clipped at ``full_well`` (e-), back to DN. Rounded half up to
    0..255; off-map pixels get ``fill`` (no noise). The noise of a pixel is a function of
    ``noise_seed`` and the pixel only (reproducible, independent of the thread schedule).
    """
    H = img.shape[0]
    W = img.shape[1]
    shot_seed = noise_seed ^ np.uint64(0x5D0751A3C2B1E4F7)
    read_var = read_e * read_e
    for y in numba.prange(H):
        for x in range(W):
            if offmap[y, x]:
                img[y, x] = fill
                continue
            v = dn[y, x]
            idx = y * W + x
            if use_prnu:
                v = v * prnu_map[y, x]
            if electrons:
                e = v * gain
                if e < 0.0:
                    e = 0.0
                if add_noise:
                    if e < 30.0:
                        u = _uniform(shot_seed, idx)
                        p = math.exp(-e)
                        cdf = p
                        k = 0
                        while u > cdf and k < 200:
                            k += 1
                            p *= e / k
                            cdf += p
                        e = float(k) + read_e * _gauss(noise_seed, idx)
                    else:
                        e += math.sqrt(e + read_var) * _gauss(noise_seed, idx)
                if e > full_well:
                    e = full_well  # the ADC's full scale is the full well (noise above it is clipped too)
                v = e / gain
            elif add_noise:
                var = read2 + shot * max(v, 0.0)
                v += math.sqrt(var) * _gauss(noise_seed, idx)
            q = math.floor(v + 0.5)
            if q < 0.0:
                q = 0.0
            if q > 255.0:
                q = 255.0
            img[y, x] = np.uint8(q)


@numba.njit(cache=True)
def fourier_sum(n, e, wave_ne, phase):
    """``sqrt(2 / M) sum_m cos(k_m . (n, e) + phase_m)`` at one ground point (m): the random-
    Fourier-feature field of :func:`sim.mapping.gaussian_field` (``wave_ne`` (M, 2) rad/m)."""
    s = 0.0
    for m in range(wave_ne.shape[0]):
        s += math.cos(wave_ne[m, 0] * n + wave_ne[m, 1] * e + phase[m])
    return s * math.sqrt(2.0 / wave_ne.shape[0])


@numba.njit(cache=True, parallel=True)
def fourier_field(n, e, wave_ne, phase):
    """:func:`fourier_sum` at ground points (n, e) (N,) -> (N,)."""
    out = np.empty(n.shape[0], dtype=np.float64)
    for i in numba.prange(n.shape[0]):
        out[i] = fourier_sum(n[i], e[i], wave_ne, phase)
    return out


@numba.njit(cache=True)
def fourier_field_serial(n, e, wave_ne, phase):
    """:func:`fourier_field` on one thread, the same values bit for bit (one image's landmarks)."""
    out = np.empty(n.shape[0], dtype=np.float64)
    for i in range(n.shape[0]):
        out[i] = fourier_sum(n[i], e[i], wave_ne, phase)
    return out


@numba.njit(cache=True, parallel=True)
def octave_field(n, e, tab, salt):
    """Sum of every octave of ``tab`` at ground points (n, e) (m) (N,) -> (N,): a seeded random
    field that is a pure function of ground position (the map product's error fields)."""
    out = np.empty(n.shape[0], dtype=np.float64)
    for i in numba.prange(n.shape[0]):
        out[i] = octave_sum(n[i], e[i], tab, salt, 0.0, np.inf)
    return out


@numba.njit(cache=True)
def octave_field_serial(n, e, tab, salt):
    """:func:`octave_field` on one thread, the same values bit for bit: for the few points of
    one image (a parallel launch costs ~10 ms, the points ~0.05 ms)."""
    out = np.empty(n.shape[0], dtype=np.float64)
    for i in range(n.shape[0]):
        out[i] = octave_sum(n[i], e[i], tab, salt, 0.0, np.inf)
    return out


@numba.njit(cache=True)
def undistort_newton(x, y, x0, y0, k1, k2, p1, p2, k3, iterations, tol, per_point):
    """Newton's inversion of the Brown-Conrady lens (:func:`sim.camera.undistort`) in place on
    ``x, y`` (started at the distorted ``x0, y0``). The arithmetic is :func:`sim.camera.distort`'s
    and its Jacobian's, term for term in numpy's order (no fastmath: bit for bit the same); the
    batch stops when its largest residual is below ``tol`` (NaN: never), or with ``per_point``
    each point on its own residual."""
    n = x.shape[0]
    active = np.ones(n, dtype=np.bool_)
    for _ in range(iterations):
        worst = 0.0
        nan = False
        left = 0
        for i in range(n):
            if not active[i]:
                continue
            px = x[i]
            py = y[i]
            r2 = px * px + py * py
            a = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            f0 = (a * px + 2.0 * p1 * px * py + p2 * (r2 + 2.0 * px * px)) - x0[i]
            f1 = (a * py + p1 * (r2 + 2.0 * py * py) + 2.0 * p2 * px * py) - y0[i]
            da = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
            j11 = a + 2.0 * px * px * da + 2.0 * p1 * py + 6.0 * p2 * px
            j12 = 2.0 * px * py * da + 2.0 * p1 * px + 2.0 * p2 * py
            j21 = 2.0 * px * py * da + 2.0 * p1 * px + 2.0 * p2 * py
            j22 = a + 2.0 * py * py * da + 6.0 * p1 * py + 2.0 * p2 * px
            det = j11 * j22 - j12 * j21
            x[i] = px - (j22 * f0 - j12 * f1) / det
            y[i] = py - (-j21 * f0 + j11 * f1) / det
            a0 = abs(f0)
            a1 = abs(f1)
            if per_point:
                # np.max of the point's two residuals < tol (a NaN keeps it going)
                if a0 < tol and a1 < tol:
                    active[i] = False
                else:
                    left += 1
            else:
                if a0 != a0 or a1 != a1:
                    nan = True
                if a0 > worst:
                    worst = a0
                if a1 > worst:
                    worst = a1
        if per_point:
            if left == 0:
                break
        elif not nan and worst < tol:
            break
