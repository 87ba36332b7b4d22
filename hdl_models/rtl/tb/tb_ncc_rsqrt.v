// Replays reciprocal square roots through ncc_rsqrt: x.hex in, y.hex and k.hex expected (written
// from hdl_models.rsqrt.rsqrt by tests/test_rtl_ncc.py); compares every y and k and the latency.
// Parameters COUNT, XW and ncc_rsqrt's L, STEPS, F, ROUND, LUT_FILE (an RsqrtConfig) come in
// tb_params.vh (vectors.rtl_replay.write_tb_params); +dir=PATH names the directory of the three files.
`timescale 1ns/1ps
module tb_ncc_rsqrt;
    `include "tb_params.vh"  // the parameters, from the set (vectors.rtl_replay.write_tb_params)

    reg            clk = 0, rst = 1, start = 0;
    reg  [XW-1:0]  x = 0;
    wire [F+1:0]   y;
    wire [7:0]     k;
    wire           done;
    integer i, lat;
    always #5 clk = ~clk;

    ncc_rsqrt #(.XW(XW), .L(L), .STEPS(STEPS), .F(F), .ROUND(ROUND), .LUT_FILE(LUT_FILE))
        dut (.clk(clk), .rst(rst), .start(start), .x(x), .y(y), .k(k), .done(done));

    `include "tb_ports.vh"  // tb_common.vh, the <port>_m memories and tb_load (write_tb_params)

    initial begin
        tb_load;  // +dir= and every port's .hex
        repeat (2) @(posedge clk);
        rst <= 0;
        for (i = 0; i < COUNT; i = i + 1) begin
            x <= x_m[i];
            start <= 1;
            @(posedge clk);
            start <= 0;
            lat = 0;
            while (!done) begin
                @(posedge clk);
                lat = lat + 1;
            end
            check("y", 0, i, y_m[i], y);
            check("k", 0, i, k_m[i], k);
            // done is seen one clock after it is registered: latency 2 + 4 * STEPS (not a word)
            if (lat != 3 + 4 * STEPS) begin
                if (errors < 20)
                    $display("MISMATCH port latency case 0 index %0d expected %0d got %0d", i, 3 + 4 * STEPS, lat);
                errors = errors + 1;
            end
        end
        tb_result;
    end
endmodule
