// Replays reciprocal square roots through ncc_rsqrt: x.hex in, y.hex and k.hex expected (written
// from hdl_models.rsqrt.rsqrt by tests/test_rtl_ncc.py); compares every y and k and the latency.
// Parameters mirror an RsqrtConfig; +dir=PATH names the directory of the three files.
`timescale 1ns/1ps
module tb_ncc_rsqrt;
    parameter integer COUNT    = 1;
    parameter integer XW       = 34;
    parameter integer L        = 10;
    parameter integer STEPS    = 1;
    parameter integer F        = 20;
    parameter integer ROUND    = 1;
    parameter         LUT_FILE = "ncc_rsqrt_lut.hex";

    reg  [XW-1:0]  xs [0:COUNT-1];
    reg  [F+1:0]   ys [0:COUNT-1];
    reg  [7:0]     ks [0:COUNT-1];
    reg            clk = 0, rst = 1, start = 0;
    reg  [XW-1:0]  x = 0;
    wire [F+1:0]   y;
    wire [7:0]     k;
    wire           done;
    reg  [1023:0]  dir;
    integer i, errors, lat;
    always #5 clk = ~clk;

    ncc_rsqrt #(.XW(XW), .L(L), .STEPS(STEPS), .F(F), .ROUND(ROUND), .LUT_FILE(LUT_FILE))
        dut (.clk(clk), .rst(rst), .start(start), .x(x), .y(y), .k(k), .done(done));

    initial begin
        if (!$value$plusargs("dir=%s", dir)) begin
            $display("RESULT error=no +dir given");
            $finish;
        end
        $readmemh({dir, "/x.hex"}, xs);
        $readmemh({dir, "/y.hex"}, ys);
        $readmemh({dir, "/k.hex"}, ks);
        errors = 0;
        repeat (2) @(posedge clk);
        rst <= 0;
        for (i = 0; i < COUNT; i = i + 1) begin
            x <= xs[i];
            start <= 1;
            @(posedge clk);
            start <= 0;
            lat = 0;
            while (!done) begin
                @(posedge clk);
                lat = lat + 1;
            end
            // done is seen one clock after it is registered: latency 2 + 4 * STEPS
            if (y !== ys[i] || k !== ks[i] || lat != 3 + 4 * STEPS) begin
                if (errors < 10)
                    $display("MISMATCH port y case 0 index %0d x=%h expected %h/%0d got %h/%0d latency %0d",
                             i, xs[i], ys[i], ks[i], y, k, lat);
                errors = errors + 1;
            end
        end
        $display("RESULT errors=%0d words=%0d", errors, 2 * COUNT);
        $finish;
    end
endmodule
