// Replays an `ncc` vector set through ncc_engine: streams template.hex and window.hex in with
// $readmemh, and compares every output word: per position score, sum_w, sum_ww, sum_tw, num,
// den_w (and the beat's row/col order); per case sum_t, sum_tt, den_t, flat, peak, peak_score,
// and the 3x3 neighbourhood with its edge flags against the expected score map (what the
// subpixel step reads). The `subpixel` port is not compared: the engine stops at the peak.
// Parameters (vectors.rtl_replay.ncc_bench_params) come from the manifest in tb_params.vh: CASES,
// ncc_engine's T, W, RS_L, RS_STEPS, RS_F, RS_ROUND, NORM_ROUND, SCORE_W, SCORE_FRAC, SCORE_ROUND,
// SCORE_OVF, LUT_FILE, then STALL, and the set's port words SUM_W, SQ_W, DEN_W, NUM_W, PEAK_W (the
// engine derives its own from T and prints them, WIDTHS, which rtl_replay compares with these);
// +dir=PATH names the set.
// STALL = 1 drops in_valid and pos_ready pseudo-randomly (seeded) to exercise the handshakes.
`timescale 1ns/1ps
module tb_ncc_engine;
    `include "tb_params.vh"  // the parameters, from the set (vectors.rtl_replay.write_tb_params)
    localparam integer SEED = 1;  // of the stalls: every stalled run stalls alike

    localparam integer N      = T * T;
    localparam integer R      = W - T + 1;
    localparam integer RR     = R * R;

    reg clk = 0, rst = 1;
    always #5 clk = ~clk;

    reg                  in_valid = 0;
    reg  [7:0]           in_pixel = 0;
    wire                 in_ready;
    wire                 pos_valid;
    reg                  pos_ready = 1;
    wire [PEAK_W-1:0]    pos_row, pos_col, peak_row, peak_col;
    wire [SCORE_W-1:0]   score, peak_score;
    wire [SUM_W-1:0]     sum_w, sum_t;
    wire [SQ_W-1:0]      sum_ww, sum_tw, sum_tt;
    wire [NUM_W-1:0]     num;
    wire [DEN_W-1:0]     den_w, den_t;
    wire [15:0]          flat;
    wire [9*SCORE_W-1:0] nbr;
    wire                 nbr_row_ok, nbr_col_ok, done;

    ncc_engine #(.T(T), .W(W), .RS_L(RS_L), .RS_STEPS(RS_STEPS), .RS_F(RS_F), .RS_ROUND(RS_ROUND),
                 .NORM_ROUND(NORM_ROUND), .SCORE_W(SCORE_W), .SCORE_FRAC(SCORE_FRAC),
                 .SCORE_ROUND(SCORE_ROUND), .SCORE_OVF(SCORE_OVF), .LUT_FILE(LUT_FILE)) dut (
        .clk(clk), .rst(rst), .in_valid(in_valid), .in_ready(in_ready), .in_pixel(in_pixel),
        .pos_valid(pos_valid), .pos_ready(pos_ready), .pos_row(pos_row), .pos_col(pos_col),
        .score(score), .sum_w(sum_w), .sum_ww(sum_ww), .sum_tw(sum_tw), .num(num), .den_w(den_w),
        .done(done), .sum_t(sum_t), .sum_tt(sum_tt), .den_t(den_t), .flat(flat),
        .peak_row(peak_row), .peak_col(peak_col), .peak_score(peak_score), .nbr(nbr),
        .nbr_row_ok(nbr_row_ok), .nbr_col_ok(nbr_col_ok));

    integer seed;
    integer c, ci, i, beats, pr, pc, dr, dc, rr, cc, idx, cycles;
    // clock count: a case takes the clocks from its first pixel's acceptance to its done
    reg [63:0] cyc = 0;
    reg [63:0] t_first [0:CASES-1];
    always @(posedge clk) cyc <= cyc + 1;
    reg [SCORE_W-1:0] en;
    reg [PEAK_W-1:0]  e_row, e_col;

    `include "tb_ports.vh"  // tb_common.vh, the <port>_m memories and tb_load (write_tb_params)

    // stimulus: every case's template then window, one pixel per accepted beat (its own loop
    // variable ci: c belongs to the output side)
    initial begin
        seed = SEED;
        // the engine's derived port widths, which the test compares with the manifest's words
        $display("WIDTHS sum=%0d sq=%0d den=%0d num=%0d peak=%0d", dut.SUM_W, dut.SQ_W, dut.DEN_W, dut.NUM_W,
                 dut.PEAK_W);
        tb_load;  // +dir= and every port's .hex
        repeat (3) @(posedge clk);
        rst <= 0;
        for (ci = 0; ci < CASES; ci = ci + 1) begin
            for (i = 0; i < N + W * W; i = i + 1) begin
                if (STALL) while (($random(seed) & 3) == 0) begin
                    in_valid <= 0;
                    @(posedge clk);
                end
                in_valid <= 1;
                in_pixel <= (i < N) ? template_m[ci * N + i] : window_m[ci * W * W + i - N];
                @(posedge clk);
                while (!in_ready) @(posedge clk);
                if (i == 0) t_first[ci] = cyc;  // cyc read here is this edge's count
            end
            in_valid <= 0;
            @(posedge done);  // the next case streams in after this one's results
        end
    end

    // output side: position beats, then the case results at done
    initial begin
        beats = 0;
        c = 0;
        cycles = 0;
        @(negedge rst);
        while (c < CASES) begin
            @(posedge clk);
            if (STALL) pos_ready <= ($random(seed) & 1);
            if (pos_valid && pos_ready) begin
                idx = c * RR + beats;
                // one exact compare of the whole beat; the per-word checks name what differs
                e_row = beats / R;
                e_col = beats % R;
                if ({pos_row, pos_col, score, sum_w, sum_ww, sum_tw, num, den_w} ===
                    {e_row, e_col, score_m[idx],
                     sum_w_m[idx], sum_ww_m[idx], sum_tw_m[idx], num_m[idx], den_w_m[idx]} &&
                    beats < RR)
                    words = words + 8;
                else begin
                check("pos_row", c, beats, beats / R, pos_row);
                check("pos_col", c, beats, beats % R, pos_col);
                check("score", c, beats, score_m[idx], score);
                check("sum_w", c, beats, sum_w_m[idx], sum_w);
                check("sum_ww", c, beats, sum_ww_m[idx], sum_ww);
                check("sum_tw", c, beats, sum_tw_m[idx], sum_tw);
                check("num", c, beats, num_m[idx], num);
                check("den_w", c, beats, den_w_m[idx], den_w);
                end
                beats = beats + 1;
            end
            if (done) begin  // registered at the previous edge
                cycles = cycles + (cyc - t_first[c]);
                check("beats", c, 0, RR, beats);
                check("sum_t", c, 0, sum_t_m[c], sum_t);
                check("sum_tt", c, 0, sum_tt_m[c], sum_tt);
                check("den_t", c, 0, den_t_m[c], den_t);
                check("flat", c, 0, flat_m[c], flat);
                check("peak", c, 0, peak_m[2 * c], peak_row);
                check("peak", c, 1, peak_m[2 * c + 1], peak_col);
                check("peak_score", c, 0, peak_score_m[c], peak_score);
                pr = peak_m[2 * c];
                pc = peak_m[2 * c + 1];
                check("nbr_row_ok", c, 0, (pr > 0 && pr < R - 1), nbr_row_ok);
                check("nbr_col_ok", c, 0, (pc > 0 && pc < R - 1), nbr_col_ok);
                for (dr = -1; dr <= 1; dr = dr + 1)
                    for (dc = -1; dc <= 1; dc = dc + 1) begin
                        rr = pr + dr;
                        cc = pc + dc;
                        en = (rr >= 0 && rr < R && cc >= 0 && cc < R) ? score_m[c * RR + rr * R + cc] : 0;
                        check("nbr", c, (dr + 1) * 3 + dc + 1, en, nbr[((dr + 1) * 3 + dc + 1) * SCORE_W +: SCORE_W]);
                    end
                beats = 0;
                c = c + 1;
            end
        end
        $display("CYCLES total=%0d per_case=%0d", cycles, cycles / CASES);
        tb_result;
    end

    // a hung engine must fail, not hang the test
    initial begin
        #(64'd10 * (64'd4 * CASES * (N + W * W + RR * (N + 32) + 64)) + 1000);
        $display("RESULT errors=%0d words=%0d timeout", errors + 1, words);
        $finish;
    end
endmodule
