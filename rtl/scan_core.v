// scan_core: the scan engine of the SEM scan generator; rtl/SPEC.md is its bit-exact, cycle-level contract.
//
// Structure (one clock domain, every output a function of registers only):
//   task FIFO (sync_fifo) -> beam_engine (jump / settle / stepping, position registers, sample tags)
//   -> beam_xform (rotation / scaling / offset, 3 edges: the position after edge e is on the DAC after edge
//      e+3; the sample tags travel along and pick up the XFSAT bit of their DAC code)
//   -> sample_delay (tag of the sample shown on the DAC after edge e reaches the collector at edge e+1+D)
//   -> cog_unit (pixel sum at edge f, pixel push at f+1, product at f+2, line accumulators at f+3)
//   -> pixel FIFO (pushed at f+1) and result FIFO (pushed at f+4)
//   status_regs: DELAY / ERR_CLEAR registers, sticky flags and counters; beam_xform: registers 0x2 .. 0xA.
// Bookkeeping here: the result credit (pending + result occupancy) and the number of popped valid lines not yet
// complete, which together with the engine state and the task FIFO make busy_o.
//
//   refine_unit (SPEC section 14: template correlation beside the CoG; with REF_CFG EN records and line
//   completion K edges later) between cog_unit and the result FIFO.
// SPEC.md (version 1.4) sections implemented here: 3 (ports and depth parameters), 4 (the credit scheme: a
// TRACK task takes a credit, an invalid one none), 7 (busy_o, mode-0 lines included), 9 (reset state); the
// submodules cite theirs.
`default_nettype none
`timescale 1ns/1ps

module scan_core #(
    // Task FIFO depth, a power of two in 2 .. 64.
    parameter TASK_DEPTH = 4,
    // Result FIFO depth (and number of result credits), a power of two in 2 .. 64.
    parameter RES_DEPTH  = 4,
    // Pixel FIFO depth, a power of two in 2 .. 64.
    parameter PIX_DEPTH  = 16
) (
    input  wire        clk_i,
    input  wire        rst_i,

    input  wire        task_valid_i,
    output wire        task_ready_o,
    input  wire [27:0] task_x_i,        // 14.14 unsigned
    input  wire [27:0] task_y_i,        // 14.14 unsigned
    input  wire [27:0] task_dx_i,       // 14.14 signed
    input  wire [27:0] task_dy_i,       // 14.14 signed
    input  wire [14:0] task_n_i,
    input  wire [3:0]  task_avg_i,
    input  wire [15:0] task_settle_i,
    input  wire [13:0] task_thresh_i,
    input  wire [7:0]  task_id_i,
    input  wire [1:0]  task_mode_i,
    input  wire        task_cont_i,

    input  wire        reg_we_i,
    input  wire [3:0]  reg_addr_i,
    input  wire [31:0] reg_wdata_i,

    input  wire [13:0] adc_i,
    output wire [13:0] dac_x_o,
    output wire [13:0] dac_y_o,

    output wire        res_valid_o,
    input  wire        res_ready_i,
    output wire [7:0]  res_id_o,
    output wire [47:0] res_sw_o,
    output wire [31:0] res_sv_o,
    output wire [13:0] res_pmin_o,
    output wire [13:0] res_pmax_o,
    output wire [14:0] res_count_o,
    output wire [14:0] res_nabove_o,
    output wire [3:0]  res_flags_o,
    // Refinement fields of the record (SPEC section 14).
    output wire        res_rok_o,
    output wire [4:0]  res_rk_o,
    output wire [27:0] res_rp_o,
    output wire [39:0] res_rf_o,
    output wire [39:0] res_rg_o,

    output wire        pix_valid_o,
    input  wire        pix_ready_i,
    output wire [13:0] pix_value_o,
    output wire [13:0] pix_index_o,
    output wire [7:0]  pix_id_o,
    output wire        pix_last_o,

    output wire        busy_o,
    output wire [4:0]  err_o,
    output wire [15:0] cnt_sat_o,
    output wire [15:0] cnt_pixdrop_o,
    output wire [15:0] cnt_badtask_o,
    output wire [15:0] cnt_cfgerr_o,
    output wire [15:0] cnt_xfsat_o,
    output wire [5:0]  delay_o
);

`ifndef SYNTHESIS
    /* verilator coverage_off */
    initial begin
        if (TASK_DEPTH < 2 || TASK_DEPTH > 64 || (TASK_DEPTH & (TASK_DEPTH - 1)) != 0) begin
            $display("ERROR: scan_core: TASK_DEPTH = %0d, legal: a power of two in 2..64", TASK_DEPTH);
            $finish;
        end
        if (RES_DEPTH < 2 || RES_DEPTH > 64 || (RES_DEPTH & (RES_DEPTH - 1)) != 0) begin
            $display("ERROR: scan_core: RES_DEPTH = %0d, legal: a power of two in 2..64", RES_DEPTH);
            $finish;
        end
        if (PIX_DEPTH < 2 || PIX_DEPTH > 64 || (PIX_DEPTH & (PIX_DEPTH - 1)) != 0) begin
            $display("ERROR: scan_core: PIX_DEPTH = %0d, legal: a power of two in 2..64", PIX_DEPTH);
            $finish;
        end
    end
    /* verilator coverage_on */
`endif

    localparam TASK_W = 172;   // {cont, mode, id, thresh, settle, avg, n, dy, dx, y, x}
    localparam PIX_W  = 37;    // {last, id, index, value}
    localparam REC_W  = 139;   // cog record {flags, nabove, count, pmax, pmin, sv[27:0], sw[40:0], id}
    localparam RES_W  = 253;   // {rg[39:0], rf[39:0], rp[27:0], rk[4:0], rok, cog record}
    localparam ETAG_W = 46;    // beam engine tag {pfirst, plast, llast, sat, idx, avg, thresh, id, mode}
    localparam TAG_W  = 47;    // tag of a sample on the DAC: {engine tag, xfsat}
    localparam CW     = $clog2(RES_DEPTH) + 1;   // width of the credit counter, 0 .. RES_DEPTH

    localparam [CW-1:0] CREDIT_ONE = 1;
    localparam [CW-1:0] CREDIT_MAX = {1'b1, {(CW - 1){1'b0}}};   // RES_DEPTH (a power of two), width-exact

    // ---------------------------------------------------------------- task FIFO
    wire              task_head_valid;
    wire              task_full;
    wire              task_pop;
    wire [TASK_W-1:0] task_head;

    sync_fifo #(.WIDTH(TASK_W), .DEPTH(TASK_DEPTH), .ZERO_EMPTY(0)) u_task_fifo (
        .clk_i   (clk_i),
        .rst_i   (rst_i),
        .push_i  (task_valid_i),
        .data_i  ({task_cont_i, task_mode_i, task_id_i, task_thresh_i, task_settle_i, task_avg_i, task_n_i,
                   task_dy_i, task_dx_i, task_y_i, task_x_i}),
        .pop_i   (task_pop),
        .data_o  (task_head),
        .valid_o (task_head_valid),
        .full_o  (task_full)
    );

    assign task_ready_o = ~task_full;

    // ---------------------------------------------------------------- bookkeeping registers
    reg [CW-1:0] credit_q, credit_d;       // pending TRACK lines + result FIFO occupancy, 0 .. RES_DEPTH
    reg [7:0]    inflight_q, inflight_d;   // popped valid lines not yet complete (at most D+8 <= 71)

`ifdef SCAN_FAULT_CREDIT
    // Test-only fault (rtl-sim's fault_credit model, never synthesized): one credit more than the result FIFO
    // holds, so that the credit invariant check below must fire when the consumer stalls.
    wire credit_ok = (credit_q <= CREDIT_MAX);
`else
    wire credit_ok = (credit_q < CREDIT_MAX);
`endif

    // ---------------------------------------------------------------- beam engine
    wire        line_start, track_start, badtask_ev, sat_ev, eng_idle;
    wire        tag_valid, tag_pfirst, tag_plast, tag_llast, tag_sat;
    wire [13:0] tag_idx, tag_thresh;
    wire [3:0]  tag_avg;
    wire [7:0]  tag_id;
    wire [1:0]  tag_mode;
    wire [27:0] pos_x, pos_y;

    beam_engine u_beam (
        .clk_i         (clk_i),
        .rst_i         (rst_i),
        .task_valid_i  (task_head_valid),
        .task_x_i      (task_head[27:0]),
        .task_y_i      (task_head[55:28]),
        .task_dx_i     (task_head[83:56]),
        .task_dy_i     (task_head[111:84]),
        .task_n_i      (task_head[126:112]),
        .task_avg_i    (task_head[130:127]),
        .task_settle_i (task_head[146:131]),
        .task_thresh_i (task_head[160:147]),
        .task_id_i     (task_head[168:161]),
        .task_mode_i   (task_head[170:169]),
        .task_cont_i   (task_head[171]),
        .credit_ok_i   (credit_ok),
        .task_pop_o    (task_pop),
        .line_start_o  (line_start),
        .track_start_o (track_start),
        .badtask_o     (badtask_ev),
        .sat_o         (sat_ev),
        .idle_o        (eng_idle),
        .pos_x_o       (pos_x),
        .pos_y_o       (pos_y),
        .tag_valid_o   (tag_valid),
        .tag_pfirst_o  (tag_pfirst),
        .tag_plast_o   (tag_plast),
        .tag_llast_o   (tag_llast),
        .tag_sat_o     (tag_sat),
        .tag_idx_o     (tag_idx),
        .tag_avg_o     (tag_avg),
        .tag_thresh_o  (tag_thresh),
        .tag_id_o      (tag_id),
        .tag_mode_o    (tag_mode)
    );

    // ---------------------------------------------------------------- beam transform
    wire              xf_ok, xfsat_ev, xf_xfsat, xf_valid;
    wire [ETAG_W-1:0] xf_tag;

    beam_xform #(.TAG_W(ETAG_W)) u_xform (
        .clk_i       (clk_i),
        .rst_i       (rst_i),
        .reg_we_i    (reg_we_i),
        .reg_addr_i  (reg_addr_i),
        .reg_wdata_i (reg_wdata_i),
        .reg_ok_o    (xf_ok),
        .pos_x_i     (pos_x),
        .pos_y_i     (pos_y),
        .tag_valid_i (tag_valid),
        .tag_i       ({tag_pfirst, tag_plast, tag_llast, tag_sat, tag_idx, tag_avg, tag_thresh, tag_id, tag_mode}),
        .dac_x_o     (dac_x_o),
        .dac_y_o     (dac_y_o),
        .xfsat_o     (xf_xfsat),
        .xfsat_ev_o  (xfsat_ev),
        .tag_valid_o (xf_valid),
        .tag_o       (xf_tag)
    );

    // ---------------------------------------------------------------- beam delay
    wire [5:0]       delay;
    wire             delay_wr;
    wire             dly_valid;
    wire [TAG_W-1:0] dly_tag;

    sample_delay #(.WIDTH(TAG_W)) u_delay (
        .clk_i      (clk_i),
        .rst_i      (rst_i),
        .delay_i    (delay),
        .delay_wr_i (delay_wr),
        .valid_i    (xf_valid),
        .data_i     ({xf_tag, xf_xfsat}),
        .valid_o    (dly_valid),
        .data_o     (dly_tag)
    );

    // ---------------------------------------------------------------- averaging and CoG
    wire        pix_full, pix_push, pixdrop_ev, pix_last, px_valid, px_track;
    wire [3:0]  px_avg;
    wire [13:0] pix_value, pix_index;
    wire [7:0]  pix_id;
    wire        cog_rec_push, cog_line_done;
    wire [7:0]  rec_id;
    wire [40:0] rec_sw;
    wire [27:0] rec_sv;
    wire [13:0] rec_pmin, rec_pmax;
    wire [14:0] rec_count, rec_nabove;
    wire [3:0]  rec_flags;

    cog_unit u_cog (
        .clk_i        (clk_i),
        .rst_i        (rst_i),
        .valid_i      (dly_valid),
        .pfirst_i     (dly_tag[46]),
        .plast_i      (dly_tag[45]),
        .llast_i      (dly_tag[44]),
        .sat_i        (dly_tag[43]),
        .xfsat_i      (dly_tag[0]),
        .idx_i        (dly_tag[42:29]),
        .avg_i        (dly_tag[28:25]),
        .thresh_i     (dly_tag[24:11]),
        .id_i         (dly_tag[10:3]),
        .mode_i       (dly_tag[2:1]),
        .adc_i        (adc_i),
        .pix_full_i   (pix_full),
        .pix_push_o   (pix_push),
        .pix_value_o  (pix_value),
        .pix_index_o  (pix_index),
        .pix_id_o     (pix_id),
        .pix_last_o   (pix_last),
        .pixdrop_o    (pixdrop_ev),
        .px_valid_o   (px_valid),
        .px_track_o   (px_track),
        .px_avg_o     (px_avg),
        .rec_push_o   (cog_rec_push),
        .rec_id_o     (rec_id),
        .rec_sw_o     (rec_sw),
        .rec_sv_o     (rec_sv),
        .rec_pmin_o   (rec_pmin),
        .rec_pmax_o   (rec_pmax),
        .rec_count_o  (rec_count),
        .rec_nabove_o (rec_nabove),
        .rec_flags_o  (rec_flags),
        .line_done_o  (cog_line_done)
    );

    // ---------------------------------------------------------------- refinement (SPEC section 14)
    wire             ref_ok, rec_push, line_done;
    wire [RES_W-1:0] res_in;

    refine_unit #(.RES_DEPTH(RES_DEPTH), .REC_W(REC_W)) u_refine (
        .clk_i       (clk_i),
        .rst_i       (rst_i),
        .reg_we_i    (reg_we_i),
        .reg_addr_i  (reg_addr_i),
        .reg_wdata_i (reg_wdata_i),
        .busy_i      (busy_o),
        .reg_ok_o    (ref_ok),
        .px_valid_i  (px_valid),
        .px_value_i  (pix_value),
        .px_index_i  (pix_index),
        .px_last_i   (pix_last),
        .px_track_i  (px_track),
        .px_avg_i    (px_avg),
        .rec_push_i  (cog_rec_push),
        .rec_i       ({rec_flags, rec_nabove, rec_count, rec_pmax, rec_pmin, rec_sv, rec_sw, rec_id}),
        .line_done_i (cog_line_done),
        .res_push_o  (rec_push),
        .res_o       (res_in),
        .line_done_o (line_done)
    );

    // ---------------------------------------------------------------- pixel FIFO
    wire [PIX_W-1:0] pix_head;

    sync_fifo #(.WIDTH(PIX_W), .DEPTH(PIX_DEPTH), .ZERO_EMPTY(1)) u_pix_fifo (
        .clk_i   (clk_i),
        .rst_i   (rst_i),
        .push_i  (pix_push),
        .data_i  ({pix_last, pix_id, pix_index, pix_value}),
        .pop_i   (pix_ready_i),
        .data_o  (pix_head),
        .valid_o (pix_valid_o),
        .full_o  (pix_full)
    );

    assign pix_value_o = pix_head[13:0];
    assign pix_index_o = pix_head[27:14];
    assign pix_id_o    = pix_head[35:28];
    assign pix_last_o  = pix_head[36];

    // ---------------------------------------------------------------- result FIFO
    wire [RES_W-1:0] res_head;
    wire             res_full;   // never 1 when a record is pushed (credit scheme)

    sync_fifo #(.WIDTH(RES_W), .DEPTH(RES_DEPTH), .ZERO_EMPTY(1)) u_res_fifo (
        .clk_i   (clk_i),
        .rst_i   (rst_i),
        .push_i  (rec_push),
        .data_i  (res_in),
        .pop_i   (res_ready_i),
        .data_o  (res_head),
        .valid_o (res_valid_o),
        .full_o  (res_full)
    );

    assign res_id_o     = res_head[7:0];
    assign res_sw_o     = {7'd0, res_head[48:8]};
    assign res_sv_o     = {4'd0, res_head[76:49]};
    assign res_pmin_o   = res_head[90:77];
    assign res_pmax_o   = res_head[104:91];
    assign res_count_o  = res_head[119:105];
    assign res_nabove_o = res_head[134:120];
    assign res_flags_o  = res_head[138:135];
    assign res_rok_o    = res_head[139];
    assign res_rk_o     = res_head[144:140];
    assign res_rp_o     = res_head[172:145];
    assign res_rf_o     = res_head[212:173];
    assign res_rg_o     = res_head[252:213];

`ifdef FORMAL
    `define SCAN_INV_CHECKS
`elsif SYNTHESIS
`else
    `define SCAN_INV_CHECKS
`endif
    // Not part of the design's coverage (rtl_coverage): checks, never true in a correct run.
    /* verilator coverage_off */
`ifdef SCAN_INV_CHECKS
    // Invariant checks (SPEC section 6, result credits; section 7, busy): simulation prints
    // "SCAN_ASSERT <group> <instance>: <what>" and calls $stop (rtl-sim turns that into a failed step, the Icarus
    // tests look for the line); formal/ proves the same expressions. Not synthesized.
    wire [CW:0] credit_next_max = {1'b0, credit_q} + {{CW{1'b0}}, 1'b1};
    // A record never finds the result FIFO full: the credit was reserved when its line started.
    wire inv_res_room      = !(rec_push && res_full);
    // The credit counter stays within 0 .. RES_DEPTH and never wraps.
    wire inv_credit_range  = (credit_q <= CREDIT_MAX);
    wire inv_credit_no_ovf = !(track_start && !res_pop && (credit_next_max > {1'b0, CREDIT_MAX}));
    wire inv_credit_no_unf = !(res_pop && !track_start && (credit_q == {CW{1'b0}}));
    // Lines in flight: never below 0, never past the 8-bit counter (at most D + 8 <= 71 lines).
    wire inv_inflight      = !(line_done && !line_start && (inflight_q == 8'd0)) &&
                             !(line_start && !line_done && (inflight_q == 8'hFF));
`endif
`ifndef SYNTHESIS
    always @(posedge clk_i) begin
        if (!rst_i) begin
            if (!inv_res_room) begin
                $display("SCAN_ASSERT credit %m: result record pushed into a full result FIFO at %0t", $time);
                $stop;
            end
            if (!inv_credit_range || !inv_credit_no_ovf || !inv_credit_no_unf) begin
                $display("SCAN_ASSERT credit %m: credit counter %0d out of 0..%0d (start %b, pop %b) at %0t",
                         credit_q, RES_DEPTH, track_start, res_pop, $time);
                $stop;
            end
            if (!inv_inflight) begin
                $display("SCAN_ASSERT inflight %m: lines-in-flight counter %0d wraps (start %b, done %b) at %0t",
                         inflight_q, line_start, line_done, $time);
                $stop;
            end
        end
    end
`endif
    /* verilator coverage_on */
`ifdef FORMAL
    always @(posedge clk_i) begin
        if (!rst_i) begin
            assert (inv_res_room);
            assert (inv_credit_range);
            assert (inv_credit_no_ovf);
            assert (inv_credit_no_unf);
            assert (inv_inflight);
            // Reachability (tools/formal.sh job core_cover): the bounded check must be deep enough for the
            // credits to run out with the result FIFO full, and for a record to arrive with every credit taken.
            cover (res_full && !credit_ok);
            cover (rec_push && (credit_q == CREDIT_MAX));
        end
    end
`endif

    // ---------------------------------------------------------------- credit, lines in flight, busy
    wire res_pop = res_valid_o & res_ready_i;

    always @* begin
        case ({track_start, res_pop})
            2'b10:   credit_d = credit_q + CREDIT_ONE;
            2'b01:   credit_d = credit_q - CREDIT_ONE;
            default: credit_d = credit_q;
        endcase
        case ({line_start, line_done})
            2'b10:   inflight_d = inflight_q + 8'd1;
            2'b01:   inflight_d = inflight_q - 8'd1;
            default: inflight_d = inflight_q;
        endcase
    end

    always @(posedge clk_i) begin
        if (rst_i) begin
            credit_q   <= {CW{1'b0}};
            inflight_q <= 8'd0;
        end else begin
            credit_q   <= credit_d;
            inflight_q <= inflight_d;
        end
    end

    assign busy_o = ~eng_idle | task_head_valid | (inflight_q != 8'd0);

    // ---------------------------------------------------------------- registers, flags, counters
    status_regs u_status (
        .clk_i         (clk_i),
        .rst_i         (rst_i),
        .reg_we_i      (reg_we_i),
        .reg_addr_i    (reg_addr_i),
        .reg_wdata_i   (reg_wdata_i),
        .busy_i        (busy_o),
        .sat_ev_i      (sat_ev),
        .pixdrop_ev_i  (pixdrop_ev),
        .badtask_ev_i  (badtask_ev),
        .xfsat_ev_i    (xfsat_ev),
        .xf_ok_i       (xf_ok | ref_ok),
        .err_o         (err_o),
        .cnt_sat_o     (cnt_sat_o),
        .cnt_pixdrop_o (cnt_pixdrop_o),
        .cnt_badtask_o (cnt_badtask_o),
        .cnt_cfgerr_o  (cnt_cfgerr_o),
        .cnt_xfsat_o   (cnt_xfsat_o),
        .delay_o       (delay),
        .delay_wr_o    (delay_wr)
    );

    assign delay_o = delay;

endmodule

`default_nettype wire
