// Replays a `bilinear` vector set through fp_bilinear: reads ax.hex, ay.hex, taps.hex (4 per
// case, order 00 01 10 11), weights.hex (4 per case) and dst.hex with $readmemh (tb_load),
// interpolates one pixel per case and compares the four weights and the output word for word.
// Parameters CASES, F, C, TABLE, WROUND, OROUND (fp_bilinear's) come from the manifest in
// tb_params.vh; +dir=PATH names the set.
`timescale 1ns/1ps
module tb_bilinear;
    `include "tb_params.vh"  // the parameters, from the set (vectors.rtl_replay.write_tb_params)

    reg  [F-1:0] ax, ay;
    reg  [7:0]   p00, p01, p10, p11;
    wire [C:0]   w00, w01, w10, w11;
    wire [7:0]   dst;
    integer i;

    fp_bilinear #(.F(F), .C(C), .TABLE(TABLE), .WROUND(WROUND), .OROUND(OROUND)) dut (
        .ax(ax), .ay(ay), .p00(p00), .p01(p01), .p10(p10), .p11(p11),
        .w00(w00), .w01(w01), .w10(w10), .w11(w11), .dst(dst));

    `include "tb_ports.vh"  // tb_common.vh, the <port>_m memories and tb_load (write_tb_params)

    initial begin
        tb_load;  // +dir= and every port's .hex
        for (i = 0; i < CASES; i = i + 1) begin
            ax = ax_m[i]; ay = ay_m[i];
            p00 = taps_m[4 * i]; p01 = taps_m[4 * i + 1]; p10 = taps_m[4 * i + 2]; p11 = taps_m[4 * i + 3];
            #1;
            check("weights", i, 0, weights_m[4 * i], w00);
            check("weights", i, 1, weights_m[4 * i + 1], w01);
            check("weights", i, 2, weights_m[4 * i + 2], w10);
            check("weights", i, 3, weights_m[4 * i + 3], w11);
            check("dst", i, 0, dst_m[i], dst);
        end
        tb_result;
    end
endmodule
