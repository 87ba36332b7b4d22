// Replays a `requantize` vector set through fp_requant: reads x.hex, y.hex and overflow.hex with
// $readmemh and compares every output word and every case's overflow count.
// Parameters CASES, LENGTH and fp_requant's IN_W, IN_SIGNED, OUT_W, OUT_SIGNED, SHIFT, ROUNDING,
// OVERFLOW come from the manifest in tb_params.vh; +dir=PATH names the set.
`timescale 1ns/1ps
module tb_requant;
    `include "tb_params.vh"  // the parameters, from the set (vectors.rtl_replay.write_tb_params)

    reg  [IN_W-1:0]  x;
    wire [OUT_W-1:0] y;
    wire             ovf;
    integer i, c, count;

    fp_requant #(.IN_W(IN_W), .IN_SIGNED(IN_SIGNED), .OUT_W(OUT_W), .OUT_SIGNED(OUT_SIGNED),
                 .SHIFT(SHIFT), .ROUNDING(ROUNDING), .OVERFLOW(OVERFLOW)) dut (.x(x), .y(y), .ovf(ovf));

    `include "tb_ports.vh"  // tb_common.vh, the <port>_m memories and tb_load (write_tb_params)

    initial begin
        tb_load;  // +dir= and every port's .hex
        for (c = 0; c < CASES; c = c + 1) begin
            count = 0;
            for (i = 0; i < LENGTH; i = i + 1) begin
                x = x_m[c * LENGTH + i];
                #1;
                check("y", c, i, y_m[c * LENGTH + i], y);
                count = count + ovf;
            end
            // the set's overflow count saturates at 16 bits
            check("overflow", c, 0, overflow_m[c], (count < 65535) ? count : 16'hffff);
        end
        tb_result;
    end
endmodule
