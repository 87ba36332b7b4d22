// fp_requant: the register requantizer of fixedpoint.requantize, in every mode.
//
// Changes the format of a raw fixed-point word: drop SHIFT = src.frac - dst.frac LSBs with the
// named rounding (SHIFT < 0: shift left, exactly), then overflow handling into OUT_W bits.
// Bit-exact with fixedpoint.kernels.requant (replayed against emitted vectors by tb_requant.v).
//
//   ROUNDING  0 TRUNCATE (floor)   1 HALF_UP (ties to +inf)
//             2 HALF_EVEN (ties to even, "convergent")   3 HALF_AWAY (ties away from zero)
//   OVERFLOW  0 WRAP (keep the low OUT_W bits)   1 SATURATE (clamp to the range)
//   ovf       1 when the rounded value lies outside the output range (before wrap/saturate)
//
// Purely combinational; synthesizable. Pipeline it by registering x and y around it.
`timescale 1ns/1ps
module fp_requant #(
    parameter integer IN_W       = 24,
    parameter integer IN_SIGNED  = 1,
    parameter integer OUT_W      = 16,
    parameter integer OUT_SIGNED = 1,
    parameter integer SHIFT      = 4,
    parameter integer ROUNDING   = 2,
    parameter integer OVERFLOW   = 1
) (
    input  wire [IN_W-1:0]  x,
    output wire [OUT_W-1:0] y,
    output wire             ovf
);
    localparam integer ASHIFT = (SHIFT < 0) ? -SHIFT : SHIFT;
    // one bit for an unsigned input's sign, one for the rounding carry, room for a left shift
    localparam integer W = IN_W + ASHIFT + OUT_W + 3;

    wire signed [W-1:0] xs = (IN_SIGNED != 0) ? {{(W-IN_W){x[IN_W-1]}}, x} : {{(W-IN_W){1'b0}}, x};
    wire signed [W-1:0] q;

    generate
        if (SHIFT > 0) begin : g_right
            wire signed [W-1:0] fl   = xs >>> SHIFT;           // floor
            wire                half = xs[SHIFT-1];            // the first dropped bit
            wire                sticky;                        // any dropped bit below it
            if (SHIFT > 1) begin : g_sticky
                assign sticky = |xs[SHIFT-2:0];
            end else begin : g_nosticky
                assign sticky = 1'b0;
            end
            wire up = (ROUNDING == 1) ? half :
                      (ROUNDING == 2) ? (half & (sticky | fl[0])) :
                      (ROUNDING == 3) ? (half & (sticky | ~xs[W-1])) :
                                        1'b0;
            assign q = fl + {{(W-1){1'b0}}, up};
        end else begin : g_left
            assign q = xs <<< ASHIFT;
        end
    endgenerate

    // output range as W-bit signed constants
    wire signed [W-1:0] hi = (OUT_SIGNED != 0) ? ((({{(W-1){1'b0}}, 1'b1}) <<< (OUT_W-1)) - 1)
                                        : ((({{(W-1){1'b0}}, 1'b1}) <<< OUT_W) - 1);
    wire signed [W-1:0] lo = (OUT_SIGNED != 0) ? -(({{(W-1){1'b0}}, 1'b1}) <<< (OUT_W-1)) : {W{1'b0}};
    wire over  = (q > hi);
    wire under = (q < lo);
    assign ovf = over | under;
    assign y = (OVERFLOW == 1 && over)  ? hi[OUT_W-1:0] :
               (OVERFLOW == 1 && under) ? lo[OUT_W-1:0] :
                                          q[OUT_W-1:0];
endmodule
