// Replays an `fft_butterfly` vector set through fp_butterfly: reads every port's .hex file with
// $readmemh, drives one butterfly per case and compares all six output ports word for word.
// Parameters CASES, W_IN, T, W_OUT, ROUNDING, OVERFLOW (fp_butterfly's) come from the manifest
// in tb_params.vh; +dir=PATH names the set.
// Prints one MISMATCH line per differing word (the first 20) and one RESULT line.
`timescale 1ns/1ps
module tb_butterfly;
    `include "tb_params.vh"  // the parameters, from the set (vectors.rtl_replay.write_tb_params)

    reg  [W_IN-1:0]  a_re, a_im, b_re, b_im;
    reg  [T-1:0]     w_re, w_im;
    reg              inverse;
    reg  [1:0]       shift;
    wire [W_OUT-1:0] x_re, x_im, y_re, y_im;
    wire [2:0]       ovf_count;
    wire [W_OUT-2:0] mag_or;
    integer i;

    fp_butterfly #(.W_IN(W_IN), .T(T), .W_OUT(W_OUT), .ROUNDING(ROUNDING), .OVERFLOW(OVERFLOW)) dut (
        .a_re(a_re), .a_im(a_im), .b_re(b_re), .b_im(b_im), .w_re(w_re), .w_im(w_im),
        .inverse(inverse), .shift(shift), .x_re(x_re), .x_im(x_im), .y_re(y_re), .y_im(y_im),
        .ovf_count(ovf_count), .mag_or(mag_or));

    `include "tb_ports.vh"  // tb_common.vh, the <port>_m memories and tb_load (write_tb_params)

    initial begin
        tb_load;  // +dir= and every port's .hex
        for (i = 0; i < CASES; i = i + 1) begin
            a_re = a_re_m[i]; a_im = a_im_m[i]; b_re = b_re_m[i]; b_im = b_im_m[i];
            w_re = w_re_m[i]; w_im = w_im_m[i]; inverse = inverse_m[i][0]; shift = shift_m[i];
            #1;
            check("x_re", i, 0, x_re_m[i], x_re);
            check("x_im", i, 0, x_im_m[i], x_im);
            check("y_re", i, 0, y_re_m[i], y_re);
            check("y_im", i, 0, y_im_m[i], y_im);
            check("overflow", i, 0, overflow_m[i], ovf_count);
            check("mag_or", i, 0, mag_or_m[i], mag_or);
        end
        tb_result;
    end
endmodule
