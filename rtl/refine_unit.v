// refine_unit: template correlation at 2H+1 candidate centres beside the CoG (SPEC.md section 14).
//
// Registers REF_CFG / REF_TADDR / REF_TDATA (0xD..0xF, refused while busy), a 256-entry template of (f, g)
// signed 16-bit pairs (one block RAM, synchronous read, never reset), and for each pixel of a refined line
// (EN, TRACK, A >= K) one candidate per edge through a read / multiply / accumulate pipeline:
//   edge f+1      : the pixel completed at f is latched (p, i, first, last); candidate counter s = 0.
//   edge f+2+s    : template entry j = i - B - (s - H) read (block RAM, registered output).
//   edge f+3+s    : p * f_j and p * g_j registered (two MULT18X18); 0 if j is outside 0..255.
//   edge f+4+s    : accumulators F[s], G[s] (distributed RAM, 32 x 38 bits each) += products (restart on the
//                   line's first pixel); P += p at s = 0; on the last pixel the running best (largest F, the
//                   first on ties) is updated, final after edge f+3+K.
// A >= K guarantees that the next pixel is latched no earlier than the edge of the current one's last read.
// Records: with EN every cog record enters a small FIFO at f+4 and a token travels K edges; at f+4+K the head
// leaves for the result FIFO with the refinement fields (zero unless the line was refined), and the line's
// completion is delayed by the same K. With EN = 0 everything passes straight through.
//
// SPEC.md (version 1.4) sections implemented here: 14 (registers, which lines are refined, the sums, k*, record
// fields, timing f+4+K), 8 (CFGERR of a refused write), 6 (record order and completion with the unit).
`default_nettype none
`timescale 1ns/1ps

module refine_unit #(
    parameter RES_DEPTH = 4,
    parameter REC_W     = 139      // width of the cog record
) (
    input  wire             clk_i,
    input  wire             rst_i,

    input  wire             reg_we_i,
    input  wire [3:0]       reg_addr_i,
    input  wire [31:0]      reg_wdata_i,
    input  wire             busy_i,         // busy_o before this edge
    output wire             reg_ok_o,       // the write at this edge is accepted by a refinement register

    // Pixel completing at the last edge (cog stage 0 outputs, consumed at this edge f+1).
    input  wire             px_valid_i,
    input  wire [13:0]      px_value_i,
    input  wire [13:0]      px_index_i,
    input  wire             px_last_i,
    input  wire             px_track_i,
    input  wire [3:0]       px_avg_i,

    // Cog record and line completion (f+4).
    input  wire             rec_push_i,
    input  wire [REC_W-1:0] rec_i,
    input  wire             line_done_i,

    // To the result FIFO and the line bookkeeping.
    output wire             res_push_o,
    output wire [REC_W+113:0] res_o,        // {rg[39:0], rf[39:0], rp[27:0], rk[4:0], rok, cog record}
    output wire             line_done_o
);

    // ---------------------------------------------------------------- registers
    localparam [3:0] A_CFG = 4'hD, A_TADDR = 4'hE, A_TDATA = 4'hF;

    reg        en_q;
    reg [3:0]  h_q;
    reg [13:0] b_q;
    reg [7:0]  taddr_q;
    reg [31:0] tpl_mem [0:255];    // {g, f}

    wire wr_cfg   = reg_we_i && (reg_addr_i == A_CFG);
    wire wr_taddr = reg_we_i && (reg_addr_i == A_TADDR);
    wire wr_tdata = reg_we_i && (reg_addr_i == A_TDATA);
    wire cfg_ok   = ~busy_i && (reg_wdata_i[31:19] == 13'd0);
    wire taddr_ok = ~busy_i && (reg_wdata_i[31:8] == 24'd0);
    wire tdata_ok = ~busy_i;

    assign reg_ok_o = (wr_cfg && cfg_ok) || (wr_taddr && taddr_ok) || (wr_tdata && tdata_ok);

    integer t;
    initial begin
        // SPEC section 14: every template entry is 0 at power-up (block RAM initial contents).
        for (t = 0; t < 256; t = t + 1) tpl_mem[t] = 32'd0;
    end

    always @(posedge clk_i) begin
        if (rst_i) begin
            en_q    <= 1'b0;
            h_q     <= 4'd0;
            b_q     <= 14'd0;
            taddr_q <= 8'd0;
        end else begin
            if (wr_cfg && cfg_ok) begin
                en_q <= reg_wdata_i[0];
                h_q  <= reg_wdata_i[4:1];
                b_q  <= reg_wdata_i[18:5];
            end
            if (wr_taddr && taddr_ok)
                taddr_q <= reg_wdata_i[7:0];
            else if (wr_tdata && tdata_ok)
                taddr_q <= taddr_q + 8'd1;
        end
    end

    // Template write port (not reset: SPEC section 14, reset keeps the template).
    always @(posedge clk_i) begin
        if (!rst_i && wr_tdata && tdata_ok)
            tpl_mem[taddr_q] <= reg_wdata_i;
    end

    wire [4:0] k_m1 = {h_q, 1'b0};          // K - 1 = 2H
    // A >= K: A = 2^avg, K = 2H + 1 <= 31.
    wire [15:0] a_val  = 16'd1 << px_avg_i;
    wire        a_ok   = (a_val >= {11'd0, k_m1} + 16'd1);
    wire        refine = en_q & px_track_i & a_ok;

    // ---------------------------------------------------------------- latch and candidate counter
    reg        run_q;                // candidates of the latched pixel are being read
    reg [4:0]  s_q;                  // candidate slot s = k + H
    reg [13:0] pv_q, pi_q;
    reg        pfirst_q, plast_q;

    always @(posedge clk_i) begin
        if (rst_i) begin
            run_q <= 1'b0;
            s_q   <= 5'd0;
        end else if (px_valid_i && refine) begin
            run_q <= 1'b1;
            s_q   <= 5'd0;
        end else if (run_q) begin
            run_q <= (s_q != k_m1);
            s_q   <= s_q + 5'd1;
        end
    end

    always @(posedge clk_i) begin
        if (px_valid_i && refine) begin
            pv_q     <= px_value_i;
            pi_q     <= px_index_i;
            pfirst_q <= (px_index_i == 14'd0);
            plast_q  <= px_last_i;
        end
    end

    // ---------------------------------------------------------------- read stage
    // j = i - B - (s - H), 16-bit two's complement (|j| < 2^15).
    wire [15:0] jx  = {2'd0, pi_q} - {2'd0, b_q} - {11'd0, s_q} + {12'd0, h_q};
    wire        jok = (jx[15:8] == 8'd0);

    reg        r_v_q;
    reg        r_jok_q, r_first_q, r_last_q;
    reg [4:0]  r_s_q;
    reg [13:0] r_p_q;
    reg [31:0] r_tpl_q;

    always @(posedge clk_i) begin
        if (run_q) r_tpl_q <= tpl_mem[jx[7:0]];
    end

    always @(posedge clk_i) begin
        if (rst_i) r_v_q <= 1'b0;
        else       r_v_q <= run_q;
        if (run_q) begin
            r_jok_q   <= jok;
            r_first_q <= pfirst_q;
            r_last_q  <= plast_q;
            r_s_q     <= s_q;
            r_p_q     <= pv_q;
        end
    end

    // ---------------------------------------------------------------- multiply stage
    // 18 x 18 signed (one MULT18X18 each); |p f| < 2^30, so the low 31 bits are the exact product.
    wire signed [17:0] m_p = {4'd0, r_p_q};
    wire signed [17:0] m_f = {{2{r_tpl_q[15]}}, r_tpl_q[15:0]};
    wire signed [17:0] m_g = {{2{r_tpl_q[31]}}, r_tpl_q[31:16]};
    wire signed [35:0] prod_f = m_p * m_f;
    wire signed [35:0] prod_g = m_p * m_g;
    wire [9:0] unused_prod_hi = {prod_f[35:31], prod_g[35:31]};   // sign copies of bit 30

    reg        m_v_q, m_first_q, m_last_q;
    reg [4:0]  m_s_q;
    reg [13:0] m_pv_q;
    reg [30:0] mf_q, mg_q;          // signed 31-bit products (14-bit unsigned x 16-bit signed)

    always @(posedge clk_i) begin
        if (rst_i) m_v_q <= 1'b0;
        else       m_v_q <= r_v_q;
        if (r_v_q) begin
            m_first_q <= r_first_q;
            m_last_q  <= r_last_q;
            m_s_q     <= r_s_q;
            m_pv_q    <= r_p_q;
            mf_q      <= r_jok_q ? prod_f[30:0] : 31'd0;
            mg_q      <= r_jok_q ? prod_g[30:0] : 31'd0;
        end
    end

    // ---------------------------------------------------------------- accumulate stage
    reg [37:0] accf_mem [0:31];
    reg [37:0] accg_mem [0:31];
    reg [27:0] psum_q;
    reg [37:0] bestf_q, bestg_q;
    reg [4:0]  bests_q;

    wire [37:0] accf_old = m_first_q ? 38'd0 : accf_mem[m_s_q];
    wire [37:0] accg_old = m_first_q ? 38'd0 : accg_mem[m_s_q];
    wire [37:0] accf_new = accf_old + {{7{mf_q[30]}}, mf_q};
    wire [37:0] accg_new = accg_old + {{7{mg_q[30]}}, mg_q};
    wire        better   = (m_s_q == 5'd0) || ($signed(accf_new) > $signed(bestf_q));

    always @(posedge clk_i) begin
        if (m_v_q) begin
            accf_mem[m_s_q] <= accf_new;
            accg_mem[m_s_q] <= accg_new;
        end
    end

    always @(posedge clk_i) begin
        if (rst_i) begin
            psum_q  <= 28'd0;
            bestf_q <= 38'd0;
            bestg_q <= 38'd0;
            bests_q <= 5'd0;
        end else if (m_v_q) begin
            if (m_s_q == 5'd0)
                psum_q <= (m_first_q ? 28'd0 : psum_q) + {14'd0, m_pv_q};
            if (m_last_q && better) begin
                bestf_q <= accf_new;
                bestg_q <= accg_new;
                bests_q <= m_s_q;
            end
        end
    end

    // ---------------------------------------------------------------- record delay (EN): f+4 -> f+4+K
    // Refined-line flag of the pixel passing each cog stage: f+1 (latched here), f+2, f+3; at f+4 the record.
    reg ref1_q, ref2_q, ref3_q;
    always @(posedge clk_i) begin
        if (rst_i) begin
            ref1_q <= 1'b0;
            ref2_q <= 1'b0;
            ref3_q <= 1'b0;
        end else begin
            ref1_q <= px_valid_i & refine;
            ref2_q <= ref1_q;
            ref3_q <= ref2_q;
        end
    end

    reg [30:0] rtok_q, ltok_q;       // tokens: rtok_q[m] after edge f+4+m
    // A token keeps shifting after its tap (bit 2H); an accepted REF_CFG write (busy_o = 0: every token has
    // passed its tap) clears them, or a larger H would tap a used token again (a record popped from the empty
    // delay FIFO and a second line completion).
    always @(posedge clk_i) begin
        if (rst_i || (wr_cfg && cfg_ok)) begin
            rtok_q <= 31'd0;
            ltok_q <= 31'd0;
        end else begin
            rtok_q <= {rtok_q[29:0], rec_push_i & en_q};
            ltok_q <= {ltok_q[29:0], line_done_i & en_q};
        end
    end
    wire rtok = rtok_q[k_m1];
    wire ltok = ltok_q[k_m1];

    wire [REC_W:0] dq_head;
    wire           dq_valid, dq_full;

    sync_fifo #(.WIDTH(REC_W + 1), .DEPTH(RES_DEPTH), .ZERO_EMPTY(1)) u_dq (
        .clk_i   (clk_i),
        .rst_i   (rst_i),
        .push_i  (rec_push_i & en_q),
        .data_i  ({ref3_q, rec_i}),
        .pop_i   (rtok),
        .data_o  (dq_head),
        .valid_o (dq_valid),
        .full_o  (dq_full)
    );

    wire        rok = dq_head[REC_W];
    wire [39:0] rf  = rok ? {{2{bestf_q[37]}}, bestf_q} : 40'd0;
    wire [39:0] rg  = rok ? {{2{bestg_q[37]}}, bestg_q} : 40'd0;
    wire [27:0] rp  = rok ? psum_q : 28'd0;
    wire [4:0]  rk  = rok ? (bests_q - {1'b0, h_q}) : 5'd0;

    assign res_push_o  = en_q ? rtok : rec_push_i;
    assign res_o       = en_q ? {rg, rf, rp, rk, rok, dq_head[REC_W-1:0]} : {114'd0, rec_i};
    assign line_done_o = en_q ? ltok : line_done_i;

`ifdef FORMAL
    `define SCAN_INV_CHECKS
`elsif SYNTHESIS
`else
    `define SCAN_INV_CHECKS
`endif
    // Not part of the design's coverage (rtl_coverage): checks, never true in a correct run.
    /* verilator coverage_off */
`ifdef SCAN_INV_CHECKS
    // The record delay FIFO never overflows (at most RES_DEPTH records in flight, credit scheme) and a token
    // always finds its record; a refined pixel never arrives while the previous one's candidates are read.
    wire inv_dq_room   = !(rec_push_i && en_q && dq_full && !rtok);
    wire inv_dq_head   = !(rtok && !dq_valid);
    wire inv_no_overrun = !(px_valid_i && refine && run_q && (s_q != k_m1));
`endif
`ifndef SYNTHESIS
    always @(posedge clk_i) begin
        if (!rst_i && (!inv_dq_room || !inv_dq_head || !inv_no_overrun)) begin
            $display("SCAN_ASSERT refine %m: delay FIFO room %b, head %b, pixel overrun %b at %0t",
                     inv_dq_room, inv_dq_head, inv_no_overrun, $time);
            $stop;
        end
    end
`endif
    /* verilator coverage_on */
`ifdef FORMAL
    always @(posedge clk_i) begin
        if (!rst_i) begin
            assert (inv_dq_room);
            assert (inv_dq_head);
            assert (inv_no_overrun);
        end
    end
`endif

endmodule

`default_nettype wire
