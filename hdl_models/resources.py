"""Resource arithmetic of the timing models: DSP slices per product, block RAMs per memory.

Every estimate is a sum of :class:`Item` lines, each with the formula that produced it, so that a
report can show where a count comes from.

DSP slices per real product (:func:`dsp_per_product`)
----------------------------------------------------
A DSP slice multiplies a signed ``A``-bit by a signed ``B``-bit operand (DSP48E/E1: 25 x 18,
DSP48E2: 27 x 18) and adds the product to a 48-bit value in the same slice. An unsigned w-bit
operand takes w + 1 bits of a signed port. A wider product is split into partial products: the
low pieces of an operand are unsigned, so a signed port carries A - 1 of their bits, and

    slices(wa, wb) = min( ceil((wa-1)/(A-1)) * ceil((wb-1)/(B-1)),   (wa on the A port)
                          ceil((wb-1)/(A-1)) * ceil((wa-1)/(B-1)) )  (wb on the A port)

(the partial products are summed in the slices' post-adders through the cascade). On DSP48E1
this gives 1 slice for 25 x 18, 2 for 35 x 18 and 4 for 35 x 35, the usual decomposition (the
multiplier IP may trade slices for fabric adders differently). Every product is counted on DSP slices, constant ones included (a conservative
choice: a small constant can be shift-and-add in fabric).

Block RAM per memory (:func:`bram18_for`)
-----------------------------------------
One 18-Kib block RAM in simple-dual-port mode (one write, one read port) is 16K x 1, 8K x 2,
4K x 4, 2K x 9, 1K x 18 or 512 x 36. A depth x width memory takes the cheapest tiling,

    bram18(depth, width) = min over (d, w) of ceil(depth / d) * ceil(width / w),

and a memory at most ``lutram_max_depth`` deep goes to distributed RAM (LUTs) instead: the
pipelined FFT's small delay lines, register files. A memory needs one read port per consumer per
clock; two consumers share a RAM's two ports (true dual port), more need copies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

#: Simple-dual-port shapes of one 18-Kib block RAM: (depth, width).
BRAM18_SHAPES = ((16384, 1), (8192, 2), (4096, 4), (2048, 9), (1024, 18), (512, 36))
#: Bits of one 18-Kib block RAM (data bits of the x18 shape; 18,432 with parity).
BRAM18_BITS = 18 * 1024


def signed_bits(word: int, signed: bool) -> int:
    """Bits an operand takes on a signed multiplier port: w, or w + 1 when unsigned."""
    return int(word) + (0 if signed else 1)


def dsp_per_product(wa: int, wb: int, a: int = 25, b: int = 18) -> int:
    """DSP slices for one product of signed ``wa``- and ``wb``-bit operands (see the module doc)."""
    if wa < 1 or wb < 1:
        raise ValueError(f"operand widths must be positive, got {wa} x {wb}")
    if (wa <= a and wb <= b) or (wb <= a and wa <= b):
        return 1

    def tiles(x, y):  # x on the A port, y on the B port
        return math.ceil(max(x - 1, 1) / (a - 1)) * math.ceil(max(y - 1, 1) / (b - 1))

    return min(tiles(wa, wb), tiles(wb, wa))


def bram18_for(depth: int, width: int) -> int:
    """18-Kib block RAMs for a ``depth`` x ``width`` memory (simple dual port), 0 for an empty one."""
    if depth <= 0 or width <= 0:
        return 0
    return min(math.ceil(depth / d) * math.ceil(width / w) for d, w in BRAM18_SHAPES)


@dataclass(frozen=True)
class Item:
    """One line of a resource estimate.

    ``dsp`` slices, ``bram18`` block RAMs, ``lutram_bits`` of distributed RAM and ``ext_bits``
    of external memory, with the ``formula`` that gives them.
    """

    block: str
    what: str
    dsp: int = 0
    bram18: int = 0
    lutram_bits: int = 0
    ext_bits: int = 0
    formula: str = ""
    lut: int = 0  # fabric LUTs (LUT1..6); predicted for the RTL blocks (rtl_block_resources) only
    ff: int = 0

    def as_dict(self) -> dict:
        return {"block": self.block, "what": self.what, "dsp": self.dsp, "bram18": self.bram18,
                "lutram_bits": self.lutram_bits, "ext_bits": self.ext_bits, "lut": self.lut, "ff": self.ff,
                "formula": self.formula}


def _total(fig: str) -> property:
    """The sum of one figure over every line of a Resources."""
    return property(lambda self: sum(getattr(i, fig) for i in self.items), doc=f"total {fig}")


@dataclass
class Resources:
    """A resource estimate: a list of :class:`Item` lines and their totals."""

    items: list = field(default_factory=list)
    # the totals: properties, not fields
    dsp, lut, ff = _total("dsp"), _total("lut"), _total("ff")
    bram18, lutram_bits, ext_bits = _total("bram18"), _total("lutram_bits"), _total("ext_bits")

    def add(self, item: Item) -> None:
        self.items.append(item)

    def extend(self, other: "Resources") -> None:
        self.items.extend(other.items)

    def memory(self, block: str, what: str, depth: int, width: int, copies: int = 1,
               lutram_max_depth: int = 64, external: bool = False) -> Item:
        """Add a depth x width memory (``copies`` of it), in BRAM, LUTRAM or external memory."""
        bits = depth * width * copies
        if external:
            it = Item(block, what, ext_bits=bits,
                      formula=f"{copies} x {depth} x {width} bit = {_mbit(bits)} in external memory")
        elif depth <= lutram_max_depth:
            it = Item(block, what, lutram_bits=bits,
                      formula=f"{copies} x {depth} x {width} bit in distributed RAM (depth <= {lutram_max_depth})")
        else:
            n = bram18_for(depth, width)
            it = Item(block, what, bram18=n * copies,
                      formula=f"{copies} x bram18({depth} x {width}) = {copies} x {n}")
        self.add(it)
        return it

    def products(self, block: str, what: str, count: int, wa: int, wb: int, a: int, b: int) -> Item:
        """Add ``count`` real products of ``wa`` x ``wb`` bits on (a x b)-bit DSP multipliers."""
        k = dsp_per_product(wa, wb, a, b)
        it = Item(block, what, dsp=count * k,
                  formula=f"{count} x {wa}x{wb}-bit product{'s' if count != 1 else ''} x {k} DSP")
        self.add(it)
        return it

    def product(self, block: str, what: str, wa: int, wb: int, a: int, b: int, *, unsigned: bool = False) -> Item:
        """Add one product of ``wa`` x ``wb`` bits, on DSP slices or, below :data:`DSP_MIN_PRODUCT_BITS`, in LUTs.

        ``unsigned`` operands take one more bit each on the signed DSP ports.
        """
        if wa + wb < DSP_MIN_PRODUCT_BITS:
            lut = product_luts(wa, wb)
            it = Item(block, what, lut=lut, formula=f"{wa}x{wb}-bit product: {wa + wb} < {DSP_MIN_PRODUCT_BITS} "
                                                    f"result bits, in LUTs (~{lut})")
        else:
            sa, sb = (wa + 1, wb + 1) if unsigned else (wa, wb)
            k = dsp_per_product(sa, sb, a, b)
            it = Item(block, what, dsp=k, formula=f"{sa}x{sb}-bit product x {k} DSP")
        self.add(it)
        return it

    def add_copies(self, other: "Resources", count: int) -> None:
        """Add ``count`` copies of every line of ``other`` (e.g. one block per lane or per stage)."""
        for i in other.items:
            self.add(Item(i.block, f"{i.what} (x{count})" if count != 1 else i.what, i.dsp * count, i.bram18 * count,
                          i.lutram_bits * count, i.ext_bits * count,
                          f"{count} x ({i.formula})" if count != 1 else i.formula, i.lut * count, i.ff * count))

    def logic(self, block: str, what: str, lut: int, formula: str, ff: int = 0) -> Item:
        """Add fabric logic: ``lut`` LUTs and ``ff`` flip-flops."""
        it = Item(block, what, lut=int(lut), ff=int(ff), formula=formula)
        self.add(it)
        return it

    def by_block(self) -> dict:
        out = {}
        for i in self.items:
            d = out.setdefault(i.block, {"dsp": 0, "bram18": 0, "lutram_bits": 0, "ext_bits": 0})
            d["dsp"] += i.dsp
            d["bram18"] += i.bram18
            d["lutram_bits"] += i.lutram_bits
            d["ext_bits"] += i.ext_bits
        return out


def _mbit(bits: int) -> str:
    return f"{bits / 2 ** 20:.2f} Mib" if bits >= 2 ** 20 else f"{bits / 1024:.1f} Kib"


# --------------------------------------------------------------------------------------------
# The RTL blocks (hdl_models/rtl), counted as synthesis maps them (held against Yosys
# synth_xilinx -family xc7 by hdl_models.synth and tests/test_synth.py). The stage models build
# their products from the same functions (timing_fft: the butterfly; timing_image: the bilinear
# interpolator), so a fix here moves the stage totals of ``visinav rate`` too.
# --------------------------------------------------------------------------------------------

#: A product with fewer result bits than this stays in LUTs: Yosys' mul2dsp maps to DSP48E1 only
#: products of >= 9 result bits (DSP_Y_MINWIDTH), e.g. the bilinear weight ax * ay at F <= 4.
DSP_MIN_PRODUCT_BITS = 9


def product_luts(wa: int, wb: int) -> int:
    """LUTs of a small fabric multiplier: about one LUT per partial-product bit (wa wb; the adder
    tree's LUTs absorb the ANDs)."""
    return max(1, wa * wb)


def requant_luts(in_w: int, in_signed: bool, out_w: int, out_signed: bool, shift: int, rounding: int,
                 overflow: int) -> tuple:
    """LUTs of one fp_requant, by part: (total, formula).

    n = in_w - shift bits survive the shift; ``above`` of them (plus the rounding carry) lie above
    the output word. Rounding (not TRUNCATE) adds 1 on the carry chain (CARRY4, no LUTs: Yosys
    drives its inputs straight from the bits), plus the round-up decision (1) and, for HALF_EVEN /
    HALF_AWAY, the sticky OR of the shift - 1 dropped bits (ceil((shift - 1) / 6), 6-input LUTs).
    SATURATE selects among q, hi and lo per output bit (out_w LUTs) after the range compare: a
    signed output is a two-sided compare of q, a carry chain over the n kept bits (~1 LUT per 2
    bits, ceil(n / 2)) and the above bits (ceil(above / 2)); an unsigned output only checks that
    the above bits are zero (ceil(above / 6)). WRAP keeps the low bits (wires): only the ovf flag
    costs a reduction, ceil(above / 6). A left shift or a TRUNCATE adds nothing.
    """
    n = in_w - max(shift, 0)
    above = max(n + (0 if in_signed else 1) - out_w + (0 if out_signed else 1), 0)
    parts = []
    if rounding and shift > 0:
        parts.append(("round-up", 1))
        if rounding in (2, 3) and shift > 1:
            parts.append(("sticky", math.ceil((shift - 1) / 6)))
    if overflow:
        cmp = math.ceil(n / 2) + math.ceil(above / 2) if out_signed else math.ceil(above / 6)
        parts.append(("saturate", out_w + cmp))
    else:
        parts.append(("ovf", math.ceil(above / 6) if above else 0))
    total = sum(v for _, v in parts)
    return total, " + ".join(f"{k} {v}" for k, v in parts) + f" (n = {n}, above = {above})"


def requant_resources(res: "Resources", block: str, in_w: int, in_signed: bool, out_w: int, out_signed: bool,
                      shift: int, rounding: int, overflow: int, what: str = "requantizer") -> None:
    lut, f = requant_luts(in_w, in_signed, out_w, out_signed, shift, rounding, overflow)
    res.logic(block, what, lut, f"{in_w}->{out_w} bits >> {shift}: {f}")


def butterfly_resources(res: "Resources", block: str, w_in: int, t: int, w_out: int, rounding: int = 2,
                        overflow: int = 1, a: int = 25, b: int = 18, *, conj_full_width: bool = False,
                        fabric: bool = True, what: str = "butterfly") -> None:
    """One radix-2 butterfly with its complex multiply (fp_butterfly.v).

    DSP: four w_in x t products (b_re W_re, b_im W_re, b_re W_im, b_im W_im): fp_butterfly.v takes
    conj(W) for the inverse by subtracting b W_im instead of adding it (the DSP post-adder's sign),
    so W_im stays t bits. ``conj_full_width`` models a core that negates W_im at the sum width
    SW = w_in + t + 2 instead (as fp_butterfly.v did before): synthesis cannot narrow a negation
    (it does not know -W_im fits t + 1 bits), so the two b W'_im products become w_in x SW and
    split across DSPs (6 DSP48E1 at 18 x 18, Yosys 0.71).
    LUT: the four sums a 2**F +- P in fabric carry chains (4 SW: the products leave the DSPs
    separately), per sum four fp_requant at shifts F..F+3 and the 4:1 shift multiplexer
    (w_out), and the magnitude OR (2 LUTs per bit: four XORs and an OR of 8 inputs).
    """
    sw, f = w_in + t + 2, t - 1
    wi = sw if conj_full_width else t
    for part in ("b_re W_re", "b_im W_re"):
        res.product(block, f"{what}: {part}", w_in, t, a, b)
    for part in ("b_re W'_im", "b_im W'_im"):
        res.product(block, f"{what}: {part} (W'_im {wi} bits)", w_in, wi, a, b)
    if not fabric:  # the stage models count DSP and BRAM only
        return
    res.logic(block, f"{what}: sums a 2**F +- P", 4 * sw, f"4 x {sw}-bit fabric adders")
    for k in range(4):
        rq, fq = requant_luts(sw, True, w_out, True, f + k, rounding, overflow)
        res.logic(block, f"{what}: 4 requantizers at shift F+{k}", 4 * rq, f"4 x ({fq})")
    res.logic(block, f"{what}: 4:1 shift multiplexers", 4 * w_out, f"4 x {w_out} bits")
    res.logic(block, f"{what}: magnitude OR", 2 * (w_out - 1), f"2 x {w_out - 1} bits")


def bilinear_weight_bits(F: int, C: int, table: int) -> list:
    """Significant bits of the four weights w00..w11 the tap products see.

    C >= 2F: w = q << (C - 2F) has C - 2F constant-zero LSBs, which synthesis strips from the
    product (wreduce): 2F + 1 bits, except w00 / w11 under OpenCV's table (TABLE = 0), whose
    -/+ z correction fills every one of the C + 1 bits. C < 2F: rounded weights, C + 1 bits.
    """
    if C >= 2 * F:
        full = C + 1
        return [full if table == 0 else 2 * F + 1, 2 * F + 1, 2 * F + 1, full if table == 0 else 2 * F + 1]
    return [C + 1] * 4


def bilinear_resources(res: "Resources", block: str, F: int, C: int, table: int = 1, wround: int = 2,
                       oround: int = 1, a: int = 25, b: int = 18, *, weight_products: bool = True,
                       fabric: bool = True, what: str = "bilinear") -> None:
    """One bilinear interpolator lane (fp_bilinear.v).

    DSP: the weight products q_ab = by_a bx_b are unsigned (F+1)x(F+1), (F+1)xF, Fx(F+1) and FxF
    (by1 = ay and bx1 = ax have no 2**F term), each on a DSP when its result has >= 9 bits; the
    four taps p w are u8 x weight (:func:`bilinear_weight_bits`). ``weight_products`` False: the
    weights come from a ROM (the stage's OPENCV table), not products.
    LUT (as Yosys 0.71 synth_xilinx maps fp_bilinear.v, operator by operator; tests/test_synth.py):
    the output requantizer (C + 10 -> 8 bits) and the complements 2**F - a (2 F inverters).
    Tap sum: a DSP48E1 adds C + A*B in its post-adder (OPMODE 0x35) only for a product whose
    output is not shifted; a weight with C - 2F stripped zero LSBs (C > 2F, see
    :func:`bilinear_weight_bits`) gives a shifted product, so each of the three additions
    needs one unshifted product to stay in the DSPs, the rest are fabric adders of 2F + 10 bits:
    3 with TABLE = 1 (all four shifted), 1 with OpenCV's table (w00 and w11 fill every bit).
    OpenCV's table at C >= 2F: z, the 2F-bit zero test (ceil(2F / 6) LUT6), and w00 - z, w11 + z
    (the decrement's C inverters; the increment rides the carry chain with no LUT).
    C < 2F, every operator of the RTL's weight correction, cw = C + 1: four weight requantizers
    (2F+1 -> cw), the residual 2**C - sum (4 adders of C + 4 bits), the max tree (3 compares
    and 3 cw-bit muxes), the first-max flags (3 cw-bit equalities and their chain) and four
    conditional adds s ? r + res : r (an adder and a 2:1 mux per bit: 2 cw each; Yosys does not
    fold the select into the adder's operand). A cw-bit compare (>=, ==) is a carry chain with
    two LUTs per three bit pairs, 2 ceil(cw / 3).
    """
    if weight_products:
        for name, wa, wb in (("by0 bx0", F + 1, F + 1), ("by0 bx1", F + 1, F), ("by1 bx0", F, F + 1),
                             ("by1 bx1", F, F)):
            res.product(block, f"{what}: weight {name}", wa, wb, a, b, unsigned=True)
    # weights read from a ROM (BRAM) have no constant LSBs synthesis could strip: C + 1 bits each
    bits = bilinear_weight_bits(F, C, table) if weight_products else [C + 1] * 4
    for k, wbits in enumerate(bits):
        res.product(block, f"{what}: tap p{k // 2}{k % 2} x w{k // 2}{k % 2}", 8, wbits, a, b, unsigned=True)
    if not (weight_products and fabric):
        return
    res.logic(block, f"{what}: complements 2**F - a", 2 * F, f"2 x {F} inverters")
    if C > 2 * F:
        # products whose output is not shifted (weights with no stripped LSBs) add in DSPs
        unshifted = sum(wbits == C + 1 for wbits in bits)
        adders = max(3 - unshifted, 0)
        if adders:
            res.logic(block, f"{what}: tap sum in fabric", adders * (2 * F + 10),
                      f"{adders} x {2 * F + 10}-bit adders (3 additions, {unshifted} in DSP post-adders)")
    if C >= 2 * F and table == 0:
        zl = math.ceil(2 * F / 6)
        res.logic(block, f"{what}: OpenCV table's z, w00 - z, w11 + z", C + zl,
                  f"{C} inverters (decrement) + {zl} LUT6 (2F-bit zero test)")
    if C < 2 * F:
        rq, fq = requant_luts(2 * F + 1, False, C + 1, False, 2 * F - C, wround, 1)
        res.logic(block, f"{what}: 4 weight requantizers", 4 * rq, f"4 x ({fq})")
        cw = C + 1
        cmp = 2 * math.ceil(cw / 3)
        res.logic(block, f"{what}: residual 2**C - sum", 4 * (C + 4), f"4 x {C + 4}-bit adders (3 sum, 1 subtract)")
        res.logic(block, f"{what}: max tree", 3 * (cmp + cw), f"3 x (compare {cmp} + mux {cw})")
        res.logic(block, f"{what}: first-max select", 3 * cmp + 2, f"3 x {cw}-bit equality ({cmp}) + 2 for the chain")
        res.logic(block, f"{what}: residual added to one weight", 4 * 2 * cw,
                  f"4 x {cw}-bit conditional adders (adder {cw} + mux {cw})")
    requant_resources(res, block, C + 10, False, 8, False, C, oround, 1, what=f"{what}: output requantizer")


def mul2dsp_dsp(wa: int, wb: int, a: int = 25, b: int = 18) -> int:
    """DSP48E1 for one signed wa x wb product as Yosys' mul2dsp tiles it (synth_xilinx, xc7).

    The wider operand goes on A (swapped once, at the top level only); A beyond ``a`` bits is cut
    into (b - 1)-bit unsigned slices plus the rest, each slice's product then cut again on B beyond
    ``b``: ceil-chunks(A) x ceil-chunks(B). :func:`dsp_per_product` (Vivado's best orientation)
    can be fewer: 26 x 23 is 4 here, 2 there (ncc_rsqrt's m * t).
    """
    wa, wb = max(wa, wb), min(wa, wb)

    def chunks(x, m):
        return 1 + (math.ceil((x - m) / (b - 1)) if x > m else 0)

    return chunks(wa, a) * chunks(wb, b)


def _bitlen(v: int) -> int:
    return int(v).bit_length()


def ncc_engine_resources(res: "Resources", block: str, p, a: int = 25, b: int = 18) -> None:
    """ncc_engine.v (with its ncc_rsqrt) at the RTL parameters ``p(name)``, by its architecture.

    Widths are the RTL's (exact_bits(T*T) and the derived localparams); products are counted as
    Yosys tiles them (:func:`mul2dsp_dsp`; unsigned operands take one more bit), at the widths the
    RTL declares: the rsqrt unit's operands are all YW = F + 6 signed (synthesis does not narrow
    a register by the values it holds). Multiplying by the constants N = T*T and R is a shift when
    they are powers of two, else a product of their own bits.
    """
    T, W = p("T"), p("W")
    L, F = p("RS_L"), p("RS_F")  # RS_STEPS: one datapath, stepped in time (no resources)
    SW_ = p("SCORE_W")
    N, R = T * T, W - T + 1
    SUM_W, SQ_W, DEN_W = _bitlen(255 * N), _bitlen(65025 * N), _bitlen(65025 * N * N)
    NUM_W = DEN_W + 1
    PEAK_W = max(_bitlen(W - 1), 1)
    KMAX = (DEN_W - 1) // 2
    C_W = F + 3
    P_W = NUM_W + C_W
    PS_W = P_W + 2 * KMAX
    SA_W = max(_bitlen(R * R - 1), 1)
    IX_W = _bitlen(W) + 1
    YW, PW = F + 6, 2 * (F + 6)
    pow2 = lambda v: v & (v - 1) == 0  # noqa: E731

    def mul(what, wa, wb, count=1, unsigned=True):
        k = mul2dsp_dsp(wa + unsigned, wb + unsigned, a, b)
        res.add(Item(block, what, dsp=count * k, formula=f"{count} x {wa}x{wb}{'u' if unsigned else 's'} x {k} DSP"))

    # ---- DSP: the row MAC's T products t*p and T squares p*p (8 x 8 unsigned), then the scalar
    # products of S_TIN / S_DENT / S_NUM / S_RSW / S_PROD, and the rsqrt unit's three per step
    mul("row MAC: t*p and p*p", 8, 8, 2 * T)
    mul("S_TIN: pixel**2", 8, 8)
    mul("S_DENT: St**2", SUM_W, SUM_W)
    mul("S_NUM: St*Sp, Sp**2", SUM_W, SUM_W, 2)
    if not pow2(N):  # Stt*N, Stp*N, Spp*N
        mul("S_DENT/S_NUM: sums * N", SQ_W, _bitlen(N), 3)
    mul("S_RSW: yt*yw", F + 2, F + 2)
    mul("S_PROD: num*c", NUM_W, C_W, unsigned=False)
    mul("rsqrt: y*y, m*t", YW, YW, 2, unsigned=False)
    mul("rsqrt: y*(3 - u)", YW, YW + 1, unsigned=False)
    # neighbour address nr * R + nc: a product only when R is no power of two and the address is
    # wide enough for a DSP (Yosys maps products of >= 9 result bits)
    if not pow2(R) and SA_W >= DSP_MIN_PRODUCT_BITS:
        mul("neighbour address nr * R", IX_W + 2, _bitlen(R), unsigned=False)

    # ---- memories (synchronous read): <= 64 words in distributed RAM (RAM32M: 32 x 6, RAM64M:
    # 64 x 3, four LUTs each), deeper in BRAM18. The seed ROM is read into yr, which the Newton
    # step also writes: its read register cannot move into a BRAM, so it is a LUT ROM.
    # A RAM's synchronous read register (t_q, w_q, s_q) is fabric FFs behind distributed RAM; in a
    # block RAM it is the BRAM's own output latch (Yosys folds it in), no fabric FFs (at 21 / 100
    # the window's 800 and the score map's 16).
    read_ff = 0
    for what, depth, width in (("template rows", T, 8 * T), ("window rows", W, 8 * W), ("score map", R * R, SW_)):
        if depth <= 32:
            res.add(Item(block, f"{what} RAM", lut=4 * math.ceil(width / 6), formula=f"{depth}x{width}: RAM32M"))
            read_ff += width
        elif depth <= 64:
            res.add(Item(block, f"{what} RAM", lut=4 * math.ceil(width / 3), formula=f"{depth}x{width}: RAM64M"))
            read_ff += width
        else:
            res.add(Item(block, f"{what} RAM", bram18=bram18_for(depth, width), formula=f"bram18({depth}x{width})"))
    rom_n = 3 * (1 << (L - 2))
    res.logic(block, "rsqrt seed ROM in LUTs", (F + 1) * math.ceil(rom_n / 64), f"{F + 1} bits x ceil({rom_n}/64) LUT6")

    # ---- registers (every reg of the two modules at its declared width)
    ff = {"RAM read registers t_q, w_q, s_q (of distributed RAMs)": read_ff,
          "row buffer": 8 * W,
          "FSM, counters in_r in_c pi pj ta nk, flags": 4 + 5 * IX_W + 4 + 4 + SA_W + 8,
          "St, Stt, Sp, Spp, Stp accumulators": 2 * SUM_W + 3 * SQ_W,
          "rs_x, yt, kt, kw, num_r, den_r, c_r": DEN_W + (F + 2) + 16 + NUM_W + DEN_W + C_W,
          "yy_r, ps_r": 2 * F + 6 + PS_W,
          "peak: best, bi, bj": SW_ + 2 * PEAK_W,
          "position outputs": 1 + 2 * PEAK_W + SW_ + SUM_W + 2 * SQ_W + NUM_W + DEN_W,
          "case outputs": 1 + SUM_W + SQ_W + DEN_W + 16 + 2 * PEAK_W + SW_ + 9 * SW_ + 2,
          "rsqrt: y, k, done, st, step, zero, ra, m, yr, pr, py": (F + 2) + 8 + 1 + 3 + 8 + 1 + L + 2 * YW + 2 * PW}
    for what, n in ff.items():
        res.logic(block, f"FF: {what}", 0, f"{n} FF", ff=n)

    # ---- fabric logic (LUTs)
    lut = {
        # three adder trees of T operands (T - 1 adders each) and the three accumulators
        "row MAC adder trees": (T - 1) * (SUM_W + 2 * SQ_W), "accumulators": SUM_W + 2 * SQ_W + SUM_W + SQ_W,
        # the T window pixels from column pj, w_q >> 8 pj: a barrel shifter of the whole 8W-bit
        # row, one 2:1 stage per bit of pj (IX_W: synthesis does not know pj < R), two stages a LUT6
        "window segment shift": 8 * W * IX_W // 2,
        "num, den_w, den_t subtractions": 3 * (NUM_W + 1),
        # rsqrt: leading-one detector, normalizing shift (F + 2 bits, log2 XW stages of 2:1),
        # 3 * 2**F - u, and the two step rounders
        "rsqrt normalize": DEN_W + (F + 2) * _bitlen(DEN_W), "rsqrt 3 - u": YW,
        # the exact left shift of num * c by 2 KMAX - kt - kw (P_W bits into PS_W, log stages)
        "score shift": PS_W * _bitlen(2 * KMAX),
        "peak compare, score RAM, nbr capture": SW_ // 2 + 9 * SW_,
        "FSM and counters": 8 * IX_W + 2 * SA_W + 20,
    }
    for what, n in lut.items():
        res.logic(block, what, n, f"{n} LUT")
    for what, args in (("rsqrt rounder >> F", (PW, True, YW, True, F, p("RS_ROUND"), 0)),
                       ("rsqrt rounder >> F + 1", (PW, True, YW, True, F + 1, p("RS_ROUND"), 0)),
                       ("norm rounder", (2 * F + 6, True, C_W, True, F, p("NORM_ROUND"), 1)),
                       ("score rounder", (PS_W, True, SW_, True, F + 2 * KMAX - p("SCORE_FRAC"),
                                          p("SCORE_ROUND"), p("SCORE_OVF")))):
        n, f = requant_luts(*args)
        res.logic(block, what, n, f)


def _rtl_param(params: dict, name: str, defaults: dict) -> int:
    return int(params.get(name, defaults[name]))


def rtl_block_resources(block: str, params: dict, a: int = 25, b: int = 18) -> "Resources":
    """The model's DSP48E1, BRAM18, LUT and FF lines for one RTL block (hdl_models/rtl) at ``params``.

    Parameters missing from ``params`` take the RTL's own defaults (read from the Verilog).
    """
    from .synth import rtl_defaults  # the RTL's parameter defaults: one source, the Verilog

    d = rtl_defaults(block)
    p = lambda k: _rtl_param(params, k, d)  # noqa: E731
    res = Resources()
    if block == "fp_requant":
        requant_resources(res, block, p("IN_W"), bool(p("IN_SIGNED")), p("OUT_W"), bool(p("OUT_SIGNED")),
                          p("SHIFT"), p("ROUNDING"), p("OVERFLOW"))
    elif block == "fp_butterfly":
        butterfly_resources(res, block, p("W_IN"), p("T"), p("W_OUT"), p("ROUNDING"), p("OVERFLOW"), a, b)
    elif block == "fp_bilinear":
        bilinear_resources(res, block, p("F"), p("C"), p("TABLE"), p("WROUND"), p("OROUND"), a, b)
    elif block == "ncc_engine":
        ncc_engine_resources(res, block, p, a, b)
    else:
        raise KeyError(f"no resource model for RTL block {block!r}")
    # fp_* blocks are combinational (no registers); ncc_engine counts its own FFs
    return res
