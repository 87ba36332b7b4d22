// ncc_engine: the NCC correlator stage of hdl_models.ncc, bit-exact, sequential (a row MAC).
//
// Correlates a T x T template against every position (i, j) of a W x W window (R = W - T + 1
// positions per axis, row-major), as hdl_models.ncc.ncc does for one case:
//   St, Stt  template sum and sum of squares (accumulated while the template streams in),
//   den_t  = n Stt - St**2,  (yt, kt) = rsqrt(den_t)   (den_t = 0: yt = 0, every score 0),
//   per position: Sp, Spp, Stp  box sums of the window patch and the cross-correlation sum,
//   num    = n Stp - St Sp,  den_w = n Spp - Sp**2,  (yw, kw) = rsqrt(max(den_w, 1)),
//   c      = requant(yt * yw, F -> F, F + 3 bits, NORM_ROUND, saturate), 0 when den_w = 0 (flat),
//   score  = requant(num * c, F + kt + kw - S, SCORE_W, SCORE_ROUND, SCORE_OVF), computed as the
//            model's FAST path does: an exact left shift by 2 KMAX - kt - kw, then the constant
//            rounding shift F + 2 KMAX - S (the same single rounding; no variable rounder),
//   peak   = first maximum of the score map in row-major order (strict >, as first_max),
// and then reads the 3 x 3 scores around the peak back from the score RAM for the subpixel step
// (neighbours outside the map read as 0, flagged by nbr_row_ok / nbr_col_ok: the model fits an
// axis only when 0 < peak < R - 1 on it). All sums are exact at the widths of exact_bits(T*T);
// they need fewer bits than the model's acc_word, which only checks that they fit.
//
// Interface (one case at a time; cocotb- and $readmemh-bench friendly, no backpressure on input
// beyond in_ready):
//   in_valid/in_ready/in_pixel : T*T template pixels row-major, then W*W window pixels row-major.
//   pos_valid/pos_ready        : one beat per position, row-major, with pos_row/pos_col, score and
//                                the exact intermediates (sum_w, sum_ww, sum_tw, num, den_w); the
//                                engine waits while pos_valid && !pos_ready (tie pos_ready = 1 to
//                                stream at full rate).
//   done                       : one-clock pulse at the end of the case; the case outputs (sum_t,
//                                sum_tt, den_t, flat, peak_*, nbr*) hold until the next case
//                                starts (the first template pixel accepted).
//
// Architecture: sequential, one position at a time. The template (T words of 8T bits) and the
// window (W words of 8W bits) are stored a row per word; per position the row MAC reads one
// template row and one window row per clock and forms the T products t*p, T squares p*p and the
// pixel sum of that row (T multipliers + T squarers + adder trees, hdl function row_mac), so the
// exact sums of a position take T clocks. Then num/den (S_NUM), the shared rsqrt unit
// (ncc_rsqrt: LUT seed + Newton), the norm product c, the shifted product num * c and the score
// rounding (fp_requant) follow, one register stage each; the score goes out, into the score RAM
// and into the running first-maximum.
//
// Cycle count per case (= per window), in_valid and pos_ready held high, RS = 2 + 4 * RS_STEPS:
//   T*T            template in (St, Stt accumulate on the fly)
//   + 1 + RS + 2   den_t and its rsqrt
//   + W*W          window in
//   + R*R * (T + RS + 8)   per position: T + 1 row MAC (one-clock RAM read lag), num/den,
//                          rsqrt (RS + 2), norm, product, score, output beat
//   + 11           3 x 3 neighbour read-back (10) and done (1)
// Default T = 21, W = 100, one Newton step: 441 + 9 + 10000 + 6400 * 35 + 11 = 234461 clocks
// (1.56 ms at 150 MHz); the bench measures it exactly (tests/test_rtl_ncc.py). The model's timing
// figures assume the full 441-MAC array (positions_per_clock = 1); this is the row-parallel
// reference datapath of the same arithmetic, 35 clocks per position.
//
// Synthesizable Verilog-2005: template, window and score map in RAMs with synchronous reads,
// the seed ROM initialized with $readmemh (ncc_rsqrt), the only system task. No `real`.
`timescale 1ns/1ps
module ncc_engine #(
    parameter integer T           = 21,   // template side (ncc.template_size)
    parameter integer W           = 100,  // window side (ncc.window_size)
    parameter integer RS_L        = 10,   // ncc.rsqrt.lut_bits
    parameter integer RS_STEPS    = 1,    // ncc.rsqrt.newton_steps
    parameter integer RS_F        = 20,   // ncc.rsqrt.frac
    parameter integer RS_ROUND    = 1,    // ncc.rsqrt.rounding (0 TRUNCATE 1 HALF_UP 2 HALF_EVEN 3 HALF_AWAY)
    parameter integer NORM_ROUND  = 2,    // ncc.norm_rounding
    parameter integer SCORE_W     = 16,   // ncc.score_fmt word
    parameter integer SCORE_FRAC  = 14,   // ncc.score_fmt frac
    parameter integer SCORE_ROUND = 2,    // ncc.score_rounding
    parameter integer SCORE_OVF   = 1,    // ncc.score_overflow (0 WRAP 1 SATURATE)
    parameter         LUT_FILE    = "ncc_rsqrt_lut.hex",  // rsqrt_lut(RS_L, RS_F), one word a line
    // derived widths (do not override): the exact formats of hdl_models.ncc.exact_bits(T*T).
    // The products are 64-bit by their first operand: 65025 N**2 passes 2**31 from T = 14 on,
    // and a tool that evaluates the argument as a 32-bit integer (Yosys 0.71 does; Icarus widens
    // it to bitlen's 64-bit input) sizes DEN_W from a wrapped value (64 at T = 14, 16 and 21, 31
    // at T = 17) and synthesizes an engine whose scores are constant 0.
    parameter integer N           = T * T,
    parameter integer R           = W - T + 1,
    parameter integer SUM_W       = bitlen(64'd255 * N),
    parameter integer SQ_W        = bitlen(64'd65025 * N),
    parameter integer DEN_W       = bitlen(64'd65025 * N * N),
    parameter integer NUM_W       = DEN_W + 1,
    parameter integer PEAK_W      = (bitlen32(W - 1) > 1) ? bitlen32(W - 1) : 1
) (
    input  wire                   clk,
    input  wire                   rst,
    // pixel stream in
    input  wire                   in_valid,
    output wire                   in_ready,
    input  wire [7:0]             in_pixel,
    // one beat per position
    output reg                    pos_valid,
    input  wire                   pos_ready,
    output reg  [PEAK_W-1:0]      pos_row,
    output reg  [PEAK_W-1:0]      pos_col,
    output reg  [SCORE_W-1:0]     score,
    output reg  [SUM_W-1:0]       sum_w,
    output reg  [SQ_W-1:0]        sum_ww,
    output reg  [SQ_W-1:0]        sum_tw,
    output reg  [NUM_W-1:0]       num,     // signed
    output reg  [DEN_W-1:0]       den_w,
    // per case, valid from done
    output reg                    done,
    output reg  [SUM_W-1:0]       sum_t,
    output reg  [SQ_W-1:0]        sum_tt,
    output reg  [DEN_W-1:0]       den_t,
    output reg  [15:0]            flat,    // flat-window positions, saturating at 65535
    output reg  [PEAK_W-1:0]      peak_row,
    output reg  [PEAK_W-1:0]      peak_col,
    output reg  [SCORE_W-1:0]     peak_score,
    output reg  [9*SCORE_W-1:0]   nbr,     // 3x3 scores around the peak, [(dr+1)*3+(dc+1)] slices
    output reg                    nbr_row_ok,  // 0 < peak_row < R - 1
    output reg                    nbr_col_ok   // 0 < peak_col < R - 1
);
    // bits of a non-negative constant (Python's int.bit_length), 64-bit
    function integer bitlen;
        input [63:0] v;
        integer b;
        begin
            bitlen = 0;
            for (b = 0; b < 64; b = b + 1)
                if (v[b]) bitlen = b + 1;
        end
    endfunction
    // the same for a 32-bit argument (W, T and their differences), zero-extended to 64 bits
    function integer bitlen32;
        input [31:0] v;
        begin
            bitlen32 = bitlen({32'd0, v});
        end
    endfunction

    localparam integer F     = RS_F;
    localparam integer KMAX  = (DEN_W - 1) / 2;        // largest rsqrt exponent of a denominator
    localparam integer C_W   = F + 3;                  // the norm register c (signed)
    localparam integer P_W   = NUM_W + C_W;            // num * c
    localparam integer PS_W  = P_W + 2 * KMAX;         // num * c << (2 KMAX - kt - kw)
    localparam integer SSHIFT = F + 2 * KMAX - SCORE_FRAC;
    localparam integer SA_W  = bitlen(R * R - 1) > 0 ? bitlen(R * R - 1) : 1;
    localparam integer IX_W  = bitlen32(W) + 1;  // loop counters up to W
    localparam integer TA_W  = (T > 1) ? bitlen32(T - 1) : 1;  // template row address
    localparam integer WA_W  = (W > 1) ? bitlen32(W - 1) : 1;  // window row address
    // loop bounds at the counter widths (T <= W < 2**IX_W, R - 1 < 2**PEAK_W)
    localparam integer TM1   = T - 1;
    localparam integer WM1   = W - 1;
    localparam integer RM1   = R - 1;
    localparam integer KMAX2 = 2 * KMAX;               // <= 63: DEN_W <= 64
    localparam [IX_W-1:0]   T_I    = T[IX_W-1:0];
    localparam [IX_W-1:0]   TM1_I  = TM1[IX_W-1:0];
    localparam [IX_W-1:0]   WM1_I  = WM1[IX_W-1:0];
    localparam [IX_W-1:0]   RM1_I  = RM1[IX_W-1:0];
    localparam [PEAK_W-1:0] RM1_P  = RM1[PEAK_W-1:0];
    localparam [7:0]        KMAX2_8 = KMAX2[7:0];

    // ---- memories, one image row per word (synchronous read): a template row and a window row
    // per clock feed the T multipliers of the row MAC
    reg [8*T-1:0]     tmem [0:T-1];
    reg [8*W-1:0]     wmem [0:W-1];
    reg [SCORE_W-1:0] smem [0:R*R-1];
    reg [8*T-1:0]     t_q;
    reg [8*W-1:0]     w_q;
    reg [SCORE_W-1:0] s_q;
    wire [TA_W-1:0]   t_ra;                // read addresses, from the loop counters below
    wire [WA_W-1:0]   w_ra;
    wire [SA_W-1:0]   s_ra;
    wire              tw_en;               // read enables (the FSM's read states)
    wire              s_en;
    always @(posedge clk) begin
        if (tw_en) begin
            t_q <= tmem[t_ra];
            w_q <= wmem[w_ra];
        end
        if (s_en) s_q <= smem[s_ra];
    end

    // ---- the rsqrt unit, shared: den_t once, then den_w per position
    reg               rs_start;
    reg  [DEN_W-1:0]  rs_x;
    wire [F+1:0]      rs_y;
    wire [7:0]        rs_k;
    wire              rs_done;
    ncc_rsqrt #(.XW(DEN_W), .L(RS_L), .STEPS(RS_STEPS), .F(F), .ROUND(RS_ROUND), .LUT_FILE(LUT_FILE))
        u_rsqrt (.clk(clk), .rst(rst), .start(rs_start), .x(rs_x), .y(rs_y), .k(rs_k), .done(rs_done));

    // ---- FSM
    localparam [3:0] S_TIN = 4'd0, S_DENT = 4'd1, S_RST = 4'd2, S_WIN = 4'd3, S_MAC = 4'd4,
                     S_NUM = 4'd5, S_RSW = 4'd6, S_NORM = 4'd7, S_SCORE = 4'd8, S_OUT = 4'd9,
                     S_NBR = 4'd10, S_DONE = 4'd11, S_PROD = 4'd12;
    reg [3:0] st;
    assign in_ready = (st == S_TIN) || (st == S_WIN);

    reg [IX_W-1:0] in_r, in_c;             // row and column of the next pixel in
    // the row being received, shifted in from the top (its oldest byte shifts out unread)
    /* verilator lint_off UNUSEDSIGNAL */
    reg [8*W-1:0]  rowbuf;
    /* verilator lint_on UNUSEDSIGNAL */
    wire [8*W-1:0] rowbuf_n = {in_pixel, rowbuf[8*W-1:8]};  // after k shifts pixel 0 is byte W-k
    reg [SUM_W-1:0] st_acc;
    reg [SQ_W-1:0]  stt_acc;
    reg [F+1:0]     yt;
    reg [7:0]       kt;
    reg             flat_t;

    // position and MAC loop
    reg [IX_W-1:0]  pi, pj;                // position
    reg [IX_W-1:0]  ta;                    // template row being read
    reg [SA_W-1:0]  sad;                   // score address of (pi, pj)
    reg             rd_v, rd_last;         // a read issued last clock (RAM data valid now)
    reg [SUM_W-1:0] sp;
    reg [SQ_W-1:0]  spp, stp;
    reg signed [NUM_W-1:0] num_r;
    reg [DEN_W-1:0] den_r;
    reg [7:0]       kw;
    reg signed [C_W-1:0] c_r;

    // num = n Stp - St Sp, den_w = n Spp - Sp**2, den_t = n Stt - St**2 (S_NUM, S_DENT): exact in
    // NUM_W + 1 signed bits (each product < 2**DEN_W)
    // (num fits NUM_W bits: the top bit of num_v, the shared width, goes unread)
    /* verilator lint_off UNUSEDSIGNAL */
    reg signed [NUM_W:0] num_v, den_v;
    /* verilator lint_on UNUSEDSIGNAL */
    // n at that width (zero-extended through 64 bits): the products by n are computed modulo
    // 2**(NUM_W+1) at every T, as the 32-bit integer operand did at the default (NUM_W + 1 > 32)
    localparam [31:0]          N32 = N;
    localparam [63:0]          N64 = {32'd0, N32};
    localparam signed [NUM_W:0] N_S = N64[NUM_W:0];
    // the unsigned sums as non-negative signed operands (a zero sign bit prepended)
    wire signed [SUM_W:0]  st_s  = {1'b0, st_acc};
    wire signed [SQ_W:0]   stt_s = {1'b0, stt_acc};
    wire signed [SUM_W:0]  sp_s  = {1'b0, sp};
    wire signed [SQ_W:0]   spp_s = {1'b0, spp};
    wire signed [SQ_W:0]   stp_s = {1'b0, stp};
    wire signed [F+2:0]    yt_s  = {1'b0, yt};
    wire signed [F+2:0]    yw_s  = {1'b0, rs_y};

    // the row MAC: template row ta against the T window pixels of row pi + ta from column pj
    // (T multipliers for Stp, T squarers for Spp, three adder trees); {sum p, sum p*p, sum t*p}
    localparam integer MAC_W = SUM_W + 2 * SQ_W;
    function [MAC_W-1:0] row_mac;
        input [8*T-1:0] trow;
        input [8*T-1:0] wseg;
        reg [SUM_W-1:0] s1;
        reg [SQ_W-1:0]  s2, s3;
        reg [7:0]       pw, pt;
        integer         j;
        begin
            s1 = 0;
            s2 = 0;
            s3 = 0;
            for (j = 0; j < T; j = j + 1) begin
                pw = wseg[8 * j +: 8];
                pt = trow[8 * j +: 8];
                s1 = s1 + {{(SUM_W-8){1'b0}}, pw};  // zero-extended pixel
                s2 = s2 + pw * pw;
                s3 = s3 + pt * pw;
            end
            row_mac = {s1, s2, s3};
        end
    endfunction

    // c = requant(yt * yw, F, F + 3 bits signed, NORM_ROUND, saturate): yy_r = yt * yw registered
    // (S_RSW), c_w read in S_NORM
    reg  signed [2*F+5:0] yy_r;
    wire [C_W-1:0] c_w;
    // the overflow flags of the two rounders go unread (saturation or wrap is all that matters)
    /* verilator lint_off UNUSEDSIGNAL */
    wire           norm_ovf, score_ovf;
    /* verilator lint_on UNUSEDSIGNAL */
    fp_requant #(.IN_W(2*F+6), .IN_SIGNED(1), .OUT_W(C_W), .OUT_SIGNED(1), .SHIFT(F),
                 .ROUNDING(NORM_ROUND), .OVERFLOW(1)) rq_norm (.x(yy_r), .y(c_w), .ovf(norm_ovf));

    // score = requant((num * c) << (2 KMAX - kt - kw), F + 2 KMAX - S, score format): ps_r is
    // registered in S_PROD, s_w read in S_SCORE
    reg  signed [PS_W-1:0] ps_r;
    wire [SCORE_W-1:0] s_w;
    fp_requant #(.IN_W(PS_W), .IN_SIGNED(1), .OUT_W(SCORE_W), .OUT_SIGNED(1), .SHIFT(SSHIFT),
                 .ROUNDING(SCORE_ROUND), .OVERFLOW(SCORE_OVF)) rq_score (.x(ps_r), .y(s_w), .ovf(score_ovf));

    // peak tracking and neighbour read-back
    reg [SCORE_W-1:0] best;
    wire signed [SCORE_W-1:0] s_ws   = s_w;   // scores compare signed
    wire signed [SCORE_W-1:0] best_s = best;
    reg [PEAK_W-1:0]  bi, bj;
    reg [3:0]         nk;                   // neighbour being read (0..8), issued addresses
    reg               nrd_v;
    reg [3:0]         nk_q;
    reg               nin_q;                // the neighbour read lies inside the map
    wire [3:0] nk_r = nk / 4'd3;            // neighbour row offset + 1
    wire [3:0] nk_c = nk % 4'd3;            // neighbour column offset + 1
    // signed neighbour coordinates at IX_W + 2 bits (non-negative operands zero-extended)
    localparam integer NW = IX_W + 2;
    localparam integer AW = 2 * IX_W + 4;
    localparam integer ONE = 1;
    localparam signed [NW-1:0] ONE_N = ONE[NW-1:0];
    localparam signed [NW-1:0] R_N   = R[NW-1:0];
    localparam signed [AW-1:0] R_A   = R[AW-1:0];
    wire signed [NW-1:0] nk_rs = {{(NW-4){1'b0}}, nk_r};
    wire signed [NW-1:0] nk_cs = {{(NW-4){1'b0}}, nk_c};
    wire signed [NW-1:0] bi_s = {{(NW-PEAK_W){1'b0}}, bi};
    wire signed [NW-1:0] bj_s = {{(NW-PEAK_W){1'b0}}, bj};
    wire signed [NW-1:0] nr   = bi_s + nk_rs - ONE_N;
    wire signed [NW-1:0] nc_  = bj_s + nk_cs - ONE_N;
    wire nin = (nr >= 0) && (nr < R_N) && (nc_ >= 0) && (nc_ < R_N);
    wire signed [AW-1:0] nr_a = {{(AW-NW){nr[NW-1]}}, nr};    // sign-extended
    wire signed [AW-1:0] nc_a = {{(AW-NW){nc_[NW-1]}}, nc_};
    // only the low SA_W bits address the score map (nra is in [0, R*R) when nin): the rest,
    // headroom of the signed product, goes unread
    /* verilator lint_off UNUSEDSIGNAL */
    wire signed [AW-1:0] nra = nr_a * R_A + nc_a;
    /* verilator lint_on UNUSEDSIGNAL */

    assign tw_en = (st == S_MAC) && (ta < T_I);
    assign s_en  = (st == S_NBR) && (nk < 9);
    // read addresses truncated to the RAM depths: in range whenever tw_en (ta < T, pi + ta < W)
    // (the counters' top bits are zero there and go unread)
    /* verilator lint_off UNUSEDSIGNAL */
    wire [IX_W-1:0] w_ra_full = pi + ta;
    wire [IX_W-1:0] ta_full   = ta;
    /* verilator lint_on UNUSEDSIGNAL */
    assign t_ra = ta_full[TA_W-1:0];
    assign w_ra = w_ra_full[WA_W-1:0];
    assign s_ra = nra[SA_W-1:0];

    integer q;
    reg [SUM_W-1:0] row_s;                  // row MAC results (blocking temporaries in S_MAC)
    reg [SQ_W-1:0]  row_ss, row_st;
    // w_q shifted down to column pj: only its low T pixels feed the row MAC
    /* verilator lint_off UNUSEDSIGNAL */
    reg [8*W-1:0]   w_seg;
    /* verilator lint_on UNUSEDSIGNAL */
    always @(posedge clk) begin
        rs_start <= 1'b0;
        done     <= 1'b0;
        rd_v     <= 1'b0;
        rd_last  <= 1'b0;
        nrd_v    <= 1'b0;
        if (rst) begin
            st        <= S_TIN;
            in_r      <= 0;
            in_c      <= 0;
            st_acc    <= 0;
            stt_acc   <= 0;
            pos_valid <= 1'b0;
        end else begin
            case (st)
                // template pixels in: accumulate St, Stt; store each row when complete
                S_TIN: if (in_valid) begin
                    rowbuf <= rowbuf_n;
                    if (in_r == 0 && in_c == 0) begin  // a new case: clear the accumulators
                        st_acc  <= {{(SUM_W-8){1'b0}}, in_pixel};
                        stt_acc <= in_pixel * in_pixel;
                    end else begin
                        st_acc  <= st_acc + {{(SUM_W-8){1'b0}}, in_pixel};
                        stt_acc <= stt_acc + in_pixel * in_pixel;
                    end
                    if (in_c == TM1_I) begin
                        tmem[in_r[TA_W-1:0]] <= rowbuf_n[8*W-1 -: 8*T];  // in_r < T
                        in_c <= 0;
                        if (in_r == TM1_I) begin
                            in_r <= 0;
                            st   <= S_DENT;
                        end else
                            in_r <= in_r + 1;
                    end else
                        in_c <= in_c + 1;
                end
                S_DENT: begin
                    // blocking temporary of this clock (read in the same state only)
                    /* verilator lint_off BLKSEQ */
                    den_v     = stt_s * N_S - st_s * st_s;
                    /* verilator lint_on BLKSEQ */
                    sum_t    <= st_acc;
                    sum_tt   <= stt_acc;
                    den_t    <= den_v[DEN_W-1:0];
                    flat_t   <= (den_v == 0);
                    rs_x     <= den_v[DEN_W-1:0];
                    rs_start <= 1'b1;
                    st       <= S_RST;
                end
                S_RST: if (rs_done) begin
                    yt <= flat_t ? {(F+2){1'b0}} : rs_y;
                    kt <= flat_t ? 8'd0 : rs_k;
                    st <= S_WIN;
                end
                // window pixels in, stored a row at a time
                S_WIN: if (in_valid) begin
                    rowbuf <= rowbuf_n;
                    if (in_c == WM1_I) begin
                        wmem[in_r[WA_W-1:0]] <= rowbuf_n;  // in_r < W
                        in_c <= 0;
                        if (in_r == WM1_I) begin
                            in_r <= 0;
                            pi <= 0; pj <= 0; ta <= 0; sad <= 0;
                            sp <= 0; spp <= 0; stp <= 0;
                            flat <= 0;
                            st <= S_MAC;
                        end else
                            in_r <= in_r + 1;
                    end else
                        in_c <= in_c + 1;
                end
                // T row reads of (template row ta, window row pi + ta); row MAC one clock later
                S_MAC: begin
                    if (ta < T_I) begin  // the RAMs read row ta at this edge
                        rd_v    <= 1'b1;
                        rd_last <= (ta == TM1_I);
                        ta      <= ta + 1;
                    end
                    if (rd_v) begin
                        // blocking temporaries of this clock (combinational row MAC)
                        /* verilator lint_off BLKSEQ */
                        w_seg = w_q >> (8 * pj);  // the T pixels from column pj (a barrel shift)
                        {row_s, row_ss, row_st} = row_mac(t_q, w_seg[8*T-1:0]);  // combinational
                        /* verilator lint_on BLKSEQ */
                        sp  <= sp + row_s;
                        spp <= spp + row_ss;
                        stp <= stp + row_st;
                        if (rd_last) st <= S_NUM;
                    end
                end
                S_NUM: begin
                    // blocking temporaries of this clock
                    /* verilator lint_off BLKSEQ */
                    num_v     = stp_s * N_S - st_s * sp_s;
                    den_v     = spp_s * N_S - sp_s * sp_s;
                    /* verilator lint_on BLKSEQ */
                    num_r    <= num_v[NUM_W-1:0];
                    den_r    <= den_v[DEN_W-1:0];
                    rs_x     <= (den_v > 0) ? den_v[DEN_W-1:0] : {{(DEN_W-1){1'b0}}, 1'b1};
                    rs_start <= 1'b1;
                    st       <= S_RSW;
                end
                S_RSW: if (rs_done) begin
                    yy_r <= yt_s * yw_s;
                    kw   <= rs_k;
                    st   <= S_NORM;
                end
                S_NORM: begin
                    c_r <= (den_r == 0) ? {C_W{1'b0}} : c_w;
                    st  <= S_PROD;
                end
                S_PROD: begin  // num * c (P_W bits), sign-extended and shifted left exactly
                    ps_r <= (num_r * c_r) <<< (KMAX2_8 - kt - kw);
                    st   <= S_SCORE;
                end
                S_SCORE: begin
                    smem[sad] <= s_w;
                    if ((pi == 0 && pj == 0) || (s_ws > best_s)) begin
                        best <= s_w;
                        bi   <= pi[PEAK_W-1:0];
                        bj   <= pj[PEAK_W-1:0];
                    end
                    if (den_r == 0 && flat != 16'hffff) flat <= flat + 1;
                    pos_valid <= 1'b1;
                    pos_row   <= pi[PEAK_W-1:0];
                    pos_col   <= pj[PEAK_W-1:0];
                    score     <= s_w;
                    sum_w     <= sp;
                    sum_ww    <= spp;
                    sum_tw    <= stp;
                    num       <= num_r;
                    den_w     <= den_r;
                    st        <= S_OUT;
                end
                S_OUT: if (pos_ready) begin
                    pos_valid <= 1'b0;
                    sp <= 0; spp <= 0; stp <= 0;
                    ta <= 0;
                    sad <= sad + 1;
                    if (pj == RM1_I) begin
                        pj <= 0;
                        if (pi == RM1_I) begin
                            nk <= 0;
                            st <= S_NBR;
                        end else begin
                            pi <= pi + 1;
                            st <= S_MAC;
                        end
                    end else begin
                        pj <= pj + 1;
                        st <= S_MAC;
                    end
                end
                // read the 3 x 3 neighbourhood of the peak back from the score RAM
                S_NBR: begin
                    if (nk < 9) begin
                        nrd_v <= 1'b1;  // the score RAM reads neighbour nk at this edge
                        nk_q  <= nk;
                        nin_q <= nin;
                        nk    <= nk + 1;
                    end
                    if (nrd_v) begin
                        for (q = 0; q < 9; q = q + 1)
                            if (q[3:0] == nk_q)
                                nbr[q*SCORE_W +: SCORE_W] <= nin_q ? s_q : {SCORE_W{1'b0}};
                        if (nk_q == 8) st <= S_DONE;
                    end
                end
                S_DONE: begin
                    peak_row   <= bi;
                    peak_col   <= bj;
                    peak_score <= best;
                    nbr_row_ok <= (bi > 0) && (bi < RM1_P);
                    nbr_col_ok <= (bj > 0) && (bj < RM1_P);
                    done       <= 1'b1;
                    st         <= S_TIN;
                end
                default: st <= S_TIN;
            endcase
        end
    end
endmodule
