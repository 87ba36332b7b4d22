"""Timing and resource models of the template warp and the NCC correlator engines.

Each engine operation (one warped template, one template searched in its window) has an
``interval`` - clocks between the starts of back-to-back operations - and a ``latency`` - one
operation alone, first input to result - at the engine's own clock (``warp.clock_mhz``,
``ncc.clock_mhz``); k operations back to back take (k - 1) interval + latency.

Warp, one T_o x T_o output (:func:`warp_timing`)
------------------------------------------------
``warp.pixels_per_clock`` = p interpolator lanes produce adjacent pixels of an output row (a
row's last beat masks its idle lanes)::

    interval = T_o ceil(T_o / p)            latency = interval + L_coord + L_interp

with, in clocks (d = ``platform.dsp_pipeline``, r = ``platform.bram_read_latency``, s = Newton
steps), L_coord = 5 + r + 2 s d + d for PROJECTIVE (accumulate u, v, w; leading one and
normaliser; seed ROM; Newton products; numerator register; the final product; barrel shift and
round) or 2 for AFFINE (accumulate, round), and L_interp = r + d + d + 3 (tap read from the
frame buffer, weight products or weight ROM, tap products, adder tree and rounding).

DSP slices per lane, every product at its exact width (:mod:`hdl_models.resources`):
PROJECTIVE 2 s products of (F_r + 2) x (F_r + 2) bits (reciprocal Newton steps) and 2 of
num_fmt.word x (F_r + 2) (u = U_n r, v = V_n r); PRODUCT weights 4 of (F + 2) x (F + 2); taps 4 of
9 x (C + 2) (u8 tap, u(C + 1) weight). Block RAM per two lanes (a RAM has two read ports): the
reciprocal seed ROM, 2**(L - 1) x (F_r + 1) bits, and for OPENCV weights the table 2**(2F) x 4C.
The taps come from the current image's frame buffer, banked 2 x 2 (even/odd row and column) so
that any 2 x 2 neighbourhood is one read per bank; p lanes need ceil(p / 2) copies of it (counted
with the frame buffers in :mod:`hdl_models.timing`).

NCC, one T x T template in a W x W window (:func:`ncc_timing`)
-------------------------------------------------------------
The window streams in raster order through T - 1 line buffers into a T x T array of
multipliers against the template held in registers (loaded from the warp, double-buffered); with
``ncc.positions_per_clock`` = p lanes computing adjacent positions and
``platform.ncc_mac_fold`` = f (T*T/f multipliers per lane, each position accumulated over f
clocks), a beat of p pixels enters every f clocks and the last valid position completes with the
last pixel::

    interval = f W ceil(W / p)              latency = interval + L_mac + L_norm + L_sub

L_mac = d + ceil(log2(T*T/f)) (products, adder tree), L_norm = 2 d + 1 + (2 + r + 3 s d) + 2 d + 2
(numerator and window energy, rsqrt, c = y_t y_w, num c, round and peak compare), L_sub = the
subpixel fit on the 3 x 3 scores around the peak: moments and products (2 + 2 d for QUADRATIC, 2
for PARABOLA) and a radix-2 divider, one quotient bit per clock (subpixel_fmt.frac + 2). The
peak search and the subpixel fit of one template overlap the next template's window (the score
map is double-buffered), so they add to the latency, not the interval. The window stream makes
W*W - (W - T + 1)**2 of the cycles idle for the MAC array: 36 % at 21 in 100, the cost of line
buffers (a design that reads a column per clock from a 2-D buffer would avoid it).

DSP per lane: T*T/f products of 9 x 9 bits (u8 x u8), the sums' products S_t S_p, S_p**2,
n S_tp and n S_pp at the exact widths of :func:`hdl_models.ncc.exact_bits`, 3 s rsqrt products
of (F + 2) x (F + 2), y_t y_w and num c; plus one template normalizer (n S_tt, S_t**2, 3 s rsqrt
products) and, for QUADRATIC, the six moment products of the subpixel fit. Block RAM per lane:
line buffers ceil(W/p) x 8 (T - 1) p, column sums ceil(W/p) x p (bits(255 T) + bits(255**2 T)),
the score map (double-buffered) and the rsqrt seed ROM per two lanes.

Published figures (:mod:`hdl_models.timing`, ``PUBLISHED``): JPL's FPGA correlator (D. S. Clouse
and M. Morales, NASA Tech Briefs, techbriefs.com article 22397) searches up to 100 templates of
21 x 21 px in independent 100 x 100 px areas at 10 Hz "using only a fraction of the FPGA fabric";
JPL's homography remapper (NASA Tech Briefs article 22400) warps 1K x 1K images at 10 Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .ncc import NCCConfig, Subpixel, exact_bits
from .platform import DesignError, PlatformConfig
from .resources import Resources, bilinear_resources
from .units.params import RsqrtAlgorithm
from .warp import Mapping, WarpConfig, WeightTable


@dataclass
class Clocked:
    """What an engine does, timed in clocks of its own clock: the common part of
    :class:`OpTiming` (one operation of an engine model) and :class:`hdl_models.timing.BlockRow`
    (one row of the frame budget), so that both count clocks and seconds by the same rule.

    Attributes
    ----------
    name, engine : str
        The operation (or row) and the engine that runs it.
    clock_mhz : float
        The engine's clock, MHz.
    clock_field : str
        The design field that sets it (``platform.clock_mhz``, ``warp.clock_mhz``, ...).
    interval, latency : int
        Clocks between the starts of back-to-back operations; clocks of one operation alone.
    formulas : dict
        ``{"interval": text, "latency": text}`` (and the like): how the figures were reached.
    notes : list of str
    """

    name: str
    engine: str
    clock_mhz: float
    clock_field: str
    interval: int
    latency: int
    # keyword-only: each subclass adds its own positional fields after ``latency``
    formulas: dict = field(default_factory=dict, kw_only=True)
    notes: list = field(default_factory=list, kw_only=True)

    def clocks(self, k: int) -> int:
        """Clocks for k operations back to back: (k - 1) interval + latency (0 for k <= 0)."""
        return 0 if k <= 0 else (k - 1) * self.interval + self.latency

    def seconds(self, cycles: int) -> float:
        """``cycles`` of the engine's clock, in seconds."""
        return cycles / (self.clock_mhz * 1e6)

    @property
    def latency_s(self) -> float:
        return self.seconds(self.latency)

    @property
    def ops_per_s(self) -> float:
        """Throughput: operations per second back to back, clock / interval."""
        return self.clock_mhz * 1e6 / self.interval


@dataclass
class OpTiming(Clocked):
    """One engine operation (see :class:`Clocked`), and the engine's resources."""

    resources: Resources

    def as_dict(self) -> dict:
        return {"name": self.name, "engine": self.engine, "clock_mhz": self.clock_mhz, "interval": self.interval,
                "latency": self.latency, "formulas": dict(self.formulas), "notes": list(self.notes),
                "dsp": self.resources.dsp, "bram18": self.resources.bram18}


def warp_latency_terms(cfg: WarpConfig, plat: PlatformConfig) -> dict:
    """The pipeline latencies of the warp (clocks), by part."""
    d, r = plat.dsp_pipeline, plat.bram_read_latency
    s = cfg.recip.newton_steps
    coord = 2 if cfg.mapping is Mapping.AFFINE else 5 + r + 2 * s * d + d
    weights = r if cfg.weight_table is WeightTable.OPENCV else d + (1 if cfg.coef_bits < 2 * cfg.coord_frac else 0)
    interp = r + weights + d + 3
    return {"coordinates": coord, "interpolation": interp}


def warp_timing(cfg: WarpConfig, plat: PlatformConfig, out_size: int, name: str = "warp") -> OpTiming:
    """One ``out_size`` x ``out_size`` warped output on ``cfg.pixels_per_clock`` lanes."""
    p = cfg.pixels_per_clock
    if p > out_size:
        raise DesignError(f"warp.pixels_per_clock = {p} exceeds the {out_size}-pixel rows it warps here "
                          f"({name}); at most {out_size} lanes can be used")
    interval = out_size * math.ceil(out_size / p)
    terms = warp_latency_terms(cfg, plat)
    latency = interval + sum(terms.values())
    dev = plat.spec
    res = Resources()
    b = "warp"
    F, C, Fr = cfg.coord_frac, cfg.coef_bits, cfg.recip.frac
    if cfg.mapping is Mapping.PROJECTIVE:
        s = cfg.recip.newton_steps
        if s:
            res.products(b, "reciprocal Newton steps", 2 * s * p, Fr + 2, Fr + 2, dev.dsp_a, dev.dsp_b)
        res.products(b, "coordinates u = U r, v = V r", 2 * p, cfg.num_fmt.word, Fr + 2, dev.dsp_a, dev.dsp_b)
        res.memory(b, "reciprocal seed ROM (per 2 lanes)", 1 << (cfg.recip.lut_bits - 1), Fr + 1,
                   copies=math.ceil(p / 2), lutram_max_depth=plat.lutram_max_depth)
    product = cfg.weight_table is WeightTable.PRODUCT
    if not product:
        res.memory(b, "bilinear weight ROM (per 2 lanes)", 1 << (2 * F), 4 * C, copies=math.ceil(p / 2),
                   lutram_max_depth=plat.lutram_max_depth)
    # weight and tap products of one lane: the formula of the RTL block fp_bilinear (synthesis-checked)
    lane = Resources()
    bilinear_resources(lane, b, F, C, 1 if product else 0, int(cfg.weight_rounding), int(cfg.out_rounding),
                       dev.dsp_a, dev.dsp_b, weight_products=product, fabric=False)
    res.add_copies(lane, p)
    f = {"interval": f"T_o ceil(T_o / p) = {out_size} x ceil({out_size} / {p})",
         "latency": f"interval + L_coord {terms['coordinates']} + L_interp {terms['interpolation']}"}
    notes = []
    if out_size % p:
        notes.append(f"{p} lanes on {out_size}-px rows: the last beat of a row uses {out_size % p} lane(s)")
    return OpTiming(name, "warp", cfg.clock_mhz, "warp.clock_mhz", interval, latency, res, formulas=f, notes=notes)


def ncc_latency_terms(cfg: NCCConfig, plat: PlatformConfig) -> dict:
    """The pipeline latencies of the correlator (clocks), by part."""
    d, r = plat.dsp_pipeline, plat.bram_read_latency
    f = plat.ncc_mac_fold
    T = cfg.template_size
    s = cfg.rsqrt.newton_steps
    mac = d + max(1, math.ceil(math.log2(max(2, T * T // f))))
    norm = 2 * d + 1 + (2 + r + 3 * s * d) + 2 * d + 2
    sub = (2 + 2 * d if cfg.subpixel is Subpixel.QUADRATIC else 2) + cfg.subpixel_fmt.frac + 2 + 1
    return {"mac": mac, "normalize": norm, "subpixel": sub}


def check_ncc(cfg: NCCConfig, plat: PlatformConfig) -> None:
    if cfg.rsqrt.algorithm is not RsqrtAlgorithm.NEWTON:
        # the latency and resource terms below are the seed-ROM + Newton unit's (as the RTL's)
        raise DesignError(f"ncc.rsqrt.algorithm = {cfg.rsqrt.algorithm.value}: the correlator's timing and "
                          f"resources are modelled for the newton unit only (as its RTL); time a newton design")
    T, W = cfg.template_size, cfg.window_size
    f = plat.ncc_mac_fold
    if (T * T) % f:
        divs = [k for k in range(1, T * T + 1) if (T * T) % k == 0]
        raise DesignError(f"platform.ncc_mac_fold = {f} does not divide the {T}x{T} = {T * T} products of "
                          f"a position (ncc.template_size = {T}); use one of {divs[:12]}")
    R = W - T + 1
    if cfg.positions_per_clock > R:
        raise DesignError(f"ncc.positions_per_clock = {cfg.positions_per_clock} exceeds the {R} positions of a "
                          f"score row (ncc.window_size - ncc.template_size + 1)")


def ncc_timing(cfg: NCCConfig, plat: PlatformConfig, name: str = "ncc") -> OpTiming:
    """One ``template_size`` template searched in a ``window_size`` window (see the module docstring)."""
    check_ncc(cfg, plat)
    T, W, p, f = cfg.template_size, cfg.window_size, cfg.positions_per_clock, plat.ncc_mac_fold
    interval = f * W * math.ceil(W / p)
    terms = ncc_latency_terms(cfg, plat)
    latency = interval + sum(terms.values())
    dev = plat.spec
    n = T * T
    eb = exact_bits(n, W * W)
    sb = eb["sum"][1] + 1
    ssb = eb["sum_sq"][1] + 1
    nb = n.bit_length() + 1
    F = cfg.rsqrt.frac
    s = cfg.rsqrt.newton_steps
    res = Resources()
    b = "ncc"
    res.products(b, "MAC array t x w (u8 x u8)", p * (n // f), 9, 9, dev.dsp_a, dev.dsp_b)
    res.products(b, "S_t S_p and S_p^2", 2 * p, sb, sb, dev.dsp_a, dev.dsp_b)
    res.products(b, "n S_tp and n S_pp", 2 * p, nb, ssb, dev.dsp_a, dev.dsp_b)
    if s:
        res.products(b, "window rsqrt Newton steps", 3 * s * p, F + 2, F + 2, dev.dsp_a, dev.dsp_b)
    res.products(b, "c = y_t y_w", p, F + 2, F + 2, dev.dsp_a, dev.dsp_b)
    res.products(b, "num c", p, eb["num"][1], F + 3, dev.dsp_a, dev.dsp_b)
    res.products(b, "template normalizer n S_tt, S_t^2", 2, max(nb, sb), ssb, dev.dsp_a, dev.dsp_b)
    if s:
        res.products(b, "template rsqrt Newton steps", 3 * s, F + 2, F + 2, dev.dsp_a, dev.dsp_b)
    if cfg.subpixel is Subpixel.QUADRATIC:
        mw = cfg.score_fmt.word + 5
        res.products(b, "subpixel moment products", 6, mw, mw, dev.dsp_a, dev.dsp_b)
    lut = plat.lutram_max_depth
    beats = math.ceil(W / p)
    res.memory(b, f"line buffers ({T - 1} rows)", beats, 8 * (T - 1) * p, lutram_max_depth=lut)
    res.memory(b, "column sums S_p, S_pp", beats, p * (((255 * T).bit_length()) + (255 * 255 * T).bit_length()),
               lutram_max_depth=lut)
    R = W - T + 1
    res.memory(b, "score map (double-buffered, subpixel fit)", 2 * R * R, cfg.score_fmt.word, lutram_max_depth=lut)
    res.memory(b, "rsqrt seed ROM (per 2 lanes, + template)", 3 << (cfg.rsqrt.lut_bits - 2), F + 1,
               copies=math.ceil((p + 1) / 2), lutram_max_depth=lut)
    fm = {"interval": f"f W ceil(W / p) = {f} x {W} x ceil({W} / {p})",
          "latency": f"interval + L_mac {terms['mac']} + L_norm {terms['normalize']} + L_sub {terms['subpixel']}"}
    idle = 1.0 - (R * R) / float(W * W)
    notes = [f"raster window stream: {100 * idle:.0f} % of the positions streamed are invalid (row and column ends)",
             f"template registers: 2 x {T}x{T} x 8 bit flip-flops (double-buffered), not block RAM"]
    return OpTiming(name, "ncc", cfg.clock_mhz, "ncc.clock_mhz", interval, latency, res, formulas=fm, notes=notes)
