// fp_bilinear: the bilinear interpolation of one output pixel of the template warp, exactly as
// hdl_models/warp.py specifies it (steps 2, 3, 5 and 6 of its "Bilinear interpolation of one
// pixel"; the tap fetch of step 4, with its border substitution, is the memory side and not here):
//
//   ax, ay      the F fractional bits of the source coordinates (X & (2**F - 1)), u{F}.{F}
//   p00..p11    the taps src[y0, x0], src[y0, x0+1], src[y0+1, x0], src[y0+1, x0+1], u8
//   bx0 = 2**F - ax, bx1 = ax, by0 = 2**F - ay, by1 = ay                     u(F+1).F
//   q_ab = by_a * bx_b                                                       u(2F+1).2F, exact
//   C >= 2F:  w_ab = q_ab << (C - 2F); TABLE = 0 (OpenCV's BilinearTab_i): at ax = ay = 0 the
//             weights are (2**C - 1, 0, 0, 1)
//   C <  2F:  w_ab = rho(q_ab, 2F - C) by WROUND, then 2**C - sum is added to the largest
//             weight (the first in tap order on ties), so that the weights sum to 2**C
//   acc = p00 w00 + p01 w01 + p10 w10 + p11 w11                              exact, u(C+8).C
//   dst = requant(acc, C -> 0 fractional bits, u8, OROUND, SATURATE)
//
// WROUND / OROUND: 0 TRUNCATE, 1 HALF_UP, 2 HALF_EVEN, 3 HALF_AWAY (fp_requant's codes). The
// weights leave as u(C+1).C (w00 = 2**C at integer coordinates with TABLE = 1). Combinational and
// synthesizable: four (F+1) x (F+1) products for the weights and four 8 x (C+1) for the taps.
`timescale 1ns/1ps
module fp_bilinear #(
    parameter integer F      = 8,   // coord_frac
    parameter integer C      = 16,  // coef_bits
    parameter integer TABLE  = 1,   // 0 OPENCV, 1 PRODUCT
    parameter integer WROUND = 2,   // weight_rounding (C < 2F only)
    parameter integer OROUND = 1    // out_rounding
) (
    input  wire [F-1:0] ax,
    input  wire [F-1:0] ay,
    input  wire [7:0]   p00,
    input  wire [7:0]   p01,
    input  wire [7:0]   p10,
    input  wire [7:0]   p11,
    output wire [C:0]   w00,
    output wire [C:0]   w01,
    output wire [C:0]   w10,
    output wire [C:0]   w11,
    output wire [7:0]   dst
);
    localparam integer QW = 2 * F + 1;           // width of the weight products
    localparam [F:0] ONE = {1'b1, {F{1'b0}}};     // 2**F

    wire [F:0] bx0 = ONE - {1'b0, ax};
    wire [F:0] bx1 = {1'b0, ax};
    wire [F:0] by0 = ONE - {1'b0, ay};
    wire [F:0] by1 = {1'b0, ay};

    generate
        if (C >= 2 * F) begin : g_exact
            // the exact products, scaled up; OpenCV's table moves one LSB from w00 to w11 at (0, 0)
            wire z = (TABLE == 0) && (ax == {F{1'b0}}) && (ay == {F{1'b0}});
            // the factors zero-extended to C + 1 bits (C - F >= F >= 1 pad bits), so that the
            // products q_ab <= 2**2F and their shifts <= 2**C are computed in C + 1 bits, exactly
            localparam integer PX = C - F;
            wire [C:0] cx0 = {{PX{1'b0}}, bx0};
            wire [C:0] cx1 = {{PX{1'b0}}, bx1};
            wire [C:0] cy0 = {{PX{1'b0}}, by0};
            wire [C:0] cy1 = {{PX{1'b0}}, by1};
            wire [C:0] e00 = (cy0 * cx0) << (C - 2 * F);
            wire [C:0] e01 = (cy0 * cx1) << (C - 2 * F);
            wire [C:0] e10 = (cy1 * cx0) << (C - 2 * F);
            wire [C:0] e11 = (cy1 * cx1) << (C - 2 * F);
            assign w00 = e00 - {{C{1'b0}}, z};
            assign w01 = e01;
            assign w10 = e10;
            assign w11 = e11 + {{C{1'b0}}, z};
        end else begin : g_rounded
            // each product rounded to C fractional bits (no overflow: at most 2**C), then the
            // residual 2**C - sum (a few LSBs, either sign) added to the largest weight
            wire [QW-1:0] q00 = by0 * bx0;
            wire [QW-1:0] q01 = by0 * bx1;
            wire [QW-1:0] q10 = by1 * bx0;
            wire [QW-1:0] q11 = by1 * bx1;
            wire [C:0] r00, r01, r10, r11;
            // the weight requantizers cannot overflow (each product <= 2**2F): their flags go unread
            /* verilator lint_off UNUSEDSIGNAL */
            wire unused0, unused1, unused2, unused3;
            /* verilator lint_on UNUSEDSIGNAL */
            fp_requant #(.IN_W(QW), .IN_SIGNED(0), .OUT_W(C + 1), .OUT_SIGNED(0), .SHIFT(2 * F - C),
                         .ROUNDING(WROUND), .OVERFLOW(1)) rq0 (.x(q00), .y(r00), .ovf(unused0));
            fp_requant #(.IN_W(QW), .IN_SIGNED(0), .OUT_W(C + 1), .OUT_SIGNED(0), .SHIFT(2 * F - C),
                         .ROUNDING(WROUND), .OVERFLOW(1)) rq1 (.x(q01), .y(r01), .ovf(unused1));
            fp_requant #(.IN_W(QW), .IN_SIGNED(0), .OUT_W(C + 1), .OUT_SIGNED(0), .SHIFT(2 * F - C),
                         .ROUNDING(WROUND), .OVERFLOW(1)) rq2 (.x(q10), .y(r10), .ovf(unused2));
            fp_requant #(.IN_W(QW), .IN_SIGNED(0), .OUT_W(C + 1), .OUT_SIGNED(0), .SHIFT(2 * F - C),
                         .ROUNDING(WROUND), .OVERFLOW(1)) rq3 (.x(q11), .y(r11), .ovf(unused3));
            // 2**C - sum modulo 2**(C+1): the weight it is added to ends in 0..2**C, so the low
            // C + 1 bits of the residual give its exact sum
            wire [C:0] res = {1'b1, {C{1'b0}}} - r00 - r01 - r10 - r11;
            wire [C:0] m01 = (r00 >= r01) ? r00 : r01;
            wire [C:0] m23 = (r10 >= r11) ? r10 : r11;
            wire [C:0] mx  = (m01 >= m23) ? m01 : m23;
            // the first weight, in tap order, that equals the maximum takes the residual
            wire s0 = (r00 == mx);
            wire s1 = !s0 && (r01 == mx);
            wire s2 = !s0 && !s1 && (r10 == mx);
            wire s3 = !s0 && !s1 && !s2;
            assign w00 = s0 ? r00 + res : r00;
            assign w01 = s1 ? r01 + res : r01;
            assign w10 = s2 ? r10 + res : r10;
            assign w11 = s3 ? r11 + res : r11;
        end
    endgenerate

    // products and accumulator: each p w <= 255 * 2**C, and the weights sum to 2**C
    localparam integer AW = C + 10;
    wire [AW-1:0] acc = p00 * w00 + p01 * w01 + p10 * w10 + p11 * w11;  // unsigned, AW-bit context
    /* verilator lint_off UNUSEDSIGNAL */
    wire dst_ovf;  // cannot be set: acc + 2**(C-1) < 256 * 2**C, so it goes unread
    /* verilator lint_on UNUSEDSIGNAL */
    fp_requant #(.IN_W(AW), .IN_SIGNED(0), .OUT_W(8), .OUT_SIGNED(0), .SHIFT(C), .ROUNDING(OROUND),
                 .OVERFLOW(1)) rq_out (.x(acc), .y(dst), .ovf(dst_ovf));
endmodule
