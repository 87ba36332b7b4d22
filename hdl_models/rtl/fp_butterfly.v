// fp_butterfly: one radix-2 decimation-in-time butterfly of the fixed-point FFT core, with its
// complex multiply, exactly as hdl_models/fft.py specifies it (fft_kernels._bfly):
//
//   W       = w_re + j w_im            the twiddle ROM words, s{T}.{T-1} (C[k] = Q(cos), S[k] = Q(-sin))
//   W'      = inverse ? conj(W) : W    the inverse transform multiplies by conj(W)
//   P       = b W'                     P_re = b_re W'_re - b_im W'_im, P_im = b_re W'_im + b_im W'_re,
//                                      exact (no rounding of the product); conj(W) is taken by
//                                      adding / subtracting the b W_im products (the DSP post-adder's
//                                      sign), not by negating W_im: -S[N/4] = +2**(T-1) needs T + 1
//                                      bits, and a negation at the sum width would split the
//                                      products over two DSP48s each
//   A       = a * 2**F                 a aligned to the binary point of P, F = T - 1
//   x       = fit(rho(A + P, F + shift), W_OUT)      (re and im separately)
//   y       = fit(rho(A - P, F + shift), W_OUT)
//
// rho(v, s) = v / 2**s rounded by ROUNDING (0 TRUNCATE = floor, 2 HALF_EVEN = convergent), applied
// ONCE to the exact sum; fit() is the overflow handling by OVERFLOW (0 WRAP, 1 SATURATE). Both are
// fp_requant (the verified register requantizer), one instance per component and per stage shift
// 0..3 (fp_round_shift4 below; shift is the stage's right shift: the scaling schedule's entry, or
// block floating point's max(0, 2 - headroom)). ovf_count counts the out-of-range fits (0..4: the IP's OVFLO source);
// mag_or is the OR of the four outputs' one's-complement magnitudes (v ^ (v >>> msb)), the value the
// block-floating-point detector OR-reduces over a stage to find the next stage's headroom.
//
// Purely combinational and synthesizable; the sums are W_IN + T + 2 bits (a DSP48 computes
// C + A*B with C = a << F for widths up to its 48-bit post-adder). Register around it to pipeline.
`timescale 1ns/1ps
module fp_butterfly #(
    parameter integer W_IN     = 18,  // word of the stage's input registers a, b
    parameter integer T        = 18,  // twiddle word
    parameter integer W_OUT    = 18,  // word of the register the stage writes
    parameter integer ROUNDING = 2,   // 0 TRUNCATE, 2 HALF_EVEN (the FFT IP cores' two options)
    parameter integer OVERFLOW = 1    // 0 WRAP, 1 SATURATE
) (
    input  wire [W_IN-1:0]  a_re, a_im,  // a
    input  wire [W_IN-1:0]  b_re, b_im,  // b, multiplied by the twiddle
    input  wire [T-1:0]     w_re, w_im,  // the twiddle W
    input  wire             inverse,     // use conj(W)
    input  wire [1:0]       shift,       // the stage's run-time right shift, 0..3
    output wire [W_OUT-1:0] x_re, x_im,  // x = fit(rho(A + P))
    output wire [W_OUT-1:0] y_re, y_im,  // y = fit(rho(A - P))
    output wire [2:0]       ovf_count,   // out-of-range fits, 0..4
    output wire [W_OUT-2:0] mag_or       // OR of the four outputs' one's-complement magnitudes
);
    localparam integer F  = T - 1;
    // exact sums: |A| < 2**(W_IN-1+F), |P| <= 2 * 2**(W_IN-1) * 2**F: W_IN + T + 1 bits; one spare
    localparam integer SW = W_IN + T + 2;

    localparam integer PW = W_IN + T;  // a W_IN x T signed product, exact

    // the four W_IN x T products at their own width (one DSP48 each), then sign-extended to SW
    wire signed [PW-1:0] m_rr = $signed(b_re) * $signed(w_re);
    wire signed [PW-1:0] m_ir = $signed(b_im) * $signed(w_re);
    wire signed [PW-1:0] m_ri = $signed(b_re) * $signed(w_im);
    wire signed [PW-1:0] m_ii = $signed(b_im) * $signed(w_im);
    wire signed [SW-1:0] brwr = {{(SW-PW){m_rr[PW-1]}}, m_rr};
    wire signed [SW-1:0] biwr = {{(SW-PW){m_ir[PW-1]}}, m_ir};
    wire signed [SW-1:0] brwi = {{(SW-PW){m_ri[PW-1]}}, m_ri};
    wire signed [SW-1:0] biwi = {{(SW-PW){m_ii[PW-1]}}, m_ii};
    wire signed [SW-1:0] ar = {{(SW-W_IN){a_re[W_IN-1]}}, a_re};
    wire signed [SW-1:0] ai = {{(SW-W_IN){a_im[W_IN-1]}}, a_im};

    // W' = conj(W) when inverse: the b W_im products change sign (subtracted instead of added)
    wire signed [SW-1:0] p_re = inverse ? brwr + biwi : brwr - biwi;
    wire signed [SW-1:0] p_im = inverse ? biwr - brwi : biwr + brwi;
    wire signed [SW-1:0] al_re = ar <<< F;
    wire signed [SW-1:0] al_im = ai <<< F;

    wire signed [SW-1:0] s0 = al_re + p_re;  // x_re
    wire signed [SW-1:0] s1 = al_im + p_im;  // x_im
    wire signed [SW-1:0] s2 = al_re - p_re;  // y_re
    wire signed [SW-1:0] s3 = al_im - p_im;  // y_im

    // rho + fit of each sum, at the stage's shift
    wire o0, o1, o2, o3;
    fp_round_shift4 #(.IN_W(SW), .OUT_W(W_OUT), .BASE(F), .ROUNDING(ROUNDING), .OVERFLOW(OVERFLOW))
        r0 (.x(s0), .shift(shift), .y(x_re), .ovf(o0)),
        r1 (.x(s1), .shift(shift), .y(x_im), .ovf(o1)),
        r2 (.x(s2), .shift(shift), .y(y_re), .ovf(o2)),
        r3 (.x(s3), .shift(shift), .y(y_im), .ovf(o3));
    assign ovf_count = {2'b00, o0} + {2'b00, o1} + {2'b00, o2} + {2'b00, o3};

    // one's-complement magnitudes (what an OR-reduction max detector sees), less their MSB: always 0
    wire [W_OUT-2:0] m0 = x_re[W_OUT-2:0] ^ {(W_OUT-1){x_re[W_OUT-1]}};
    wire [W_OUT-2:0] m1 = x_im[W_OUT-2:0] ^ {(W_OUT-1){x_im[W_OUT-1]}};
    wire [W_OUT-2:0] m2 = y_re[W_OUT-2:0] ^ {(W_OUT-1){y_re[W_OUT-1]}};
    wire [W_OUT-2:0] m3 = y_im[W_OUT-2:0] ^ {(W_OUT-1){y_im[W_OUT-1]}};
    assign mag_or = m0 | m1 | m2 | m3;
endmodule

// (a helper of fp_butterfly only, so it lives in fp_butterfly's file)
/* verilator lint_off DECLFILENAME */
// fp_round_shift4: fit(rho(x, BASE + shift), OUT_W) for a run-time shift 0..3: four fp_requant
// instances (constant shifts) and a multiplexer, as a barrel shifter in front of one rounder would
// give the same bits.
module fp_round_shift4 #(
    // fp_butterfly's: the exact sum's word, W_OUT, F and the modes (defaults: the 18-bit design)
    parameter integer IN_W = 38, OUT_W = 18, BASE = 17, ROUNDING = 2, OVERFLOW = 1
) (
    input  wire [IN_W-1:0]  x,
    input  wire [1:0]       shift,
    output wire [OUT_W-1:0] y,
    output wire             ovf
);
    wire [OUT_W-1:0] y0, y1, y2, y3;
    wire             v0, v1, v2, v3;
    fp_requant #(.IN_W(IN_W), .IN_SIGNED(1), .OUT_W(OUT_W), .OUT_SIGNED(1), .SHIFT(BASE + 0),
                 .ROUNDING(ROUNDING), .OVERFLOW(OVERFLOW)) q0 (.x(x), .y(y0), .ovf(v0));
    fp_requant #(.IN_W(IN_W), .IN_SIGNED(1), .OUT_W(OUT_W), .OUT_SIGNED(1), .SHIFT(BASE + 1),
                 .ROUNDING(ROUNDING), .OVERFLOW(OVERFLOW)) q1 (.x(x), .y(y1), .ovf(v1));
    fp_requant #(.IN_W(IN_W), .IN_SIGNED(1), .OUT_W(OUT_W), .OUT_SIGNED(1), .SHIFT(BASE + 2),
                 .ROUNDING(ROUNDING), .OVERFLOW(OVERFLOW)) q2 (.x(x), .y(y2), .ovf(v2));
    fp_requant #(.IN_W(IN_W), .IN_SIGNED(1), .OUT_W(OUT_W), .OUT_SIGNED(1), .SHIFT(BASE + 3),
                 .ROUNDING(ROUNDING), .OVERFLOW(OVERFLOW)) q3 (.x(x), .y(y3), .ovf(v3));
    assign y   = (shift == 2'd0) ? y0 : (shift == 2'd1) ? y1 : (shift == 2'd2) ? y2 : y3;
    assign ovf = (shift == 2'd0) ? v0 : (shift == 2'd1) ? v1 : (shift == 2'd2) ? v2 : v3;
endmodule
/* verilator lint_on DECLFILENAME */
