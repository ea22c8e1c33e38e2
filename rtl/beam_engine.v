// beam_engine: the scanning state machine of the scan generator (SPEC.md sections 4 and 5).
//
// Pops tasks from the head of the task FIFO, jumps the beam to the start point, waits the settle cycles and then
// steps the two 28-bit 14.14 position accumulators once per sample, N*A samples per task, with saturation (never
// wrap). After the last sample it takes the final step unless a non-continue task is popped at that edge; a
// continue task popped there starts at the final step's position (connected paths).
//
// For every sample held in the position registers it presents a sample tag (which pixel of which line, the
// line's parameters, whether the position saturated). The beam transform (beam_xform) puts the position on the
// DAC 3 edges later and carries the tag along; the sample delay line then pairs it with the ADC code D+1 edges
// after that. "Shown" in this file means what SPEC.md section 1 calls *held* (in the position registers;
// section 12: the engine's own timing, pops, steps and credits, is that of sections 4 and 5 without the
// transform latency).
//
// SPEC.md (version 1.3) sections implemented here: 1 (held positions, reset), 4 (pop rules, the credit check on
// every TRACK head task, invalid tasks popped and counted, mode 0), 5 (jump, settle, samples, final step,
// continue tasks, saturation and the SAT event / record flag, including a saturating final step that is sample
// 0 of a continue task), 9 (reset state), 10 (diagrams 1 and 4, position rows).
//
// States: IDLE (no task), SETTLE (after a jump, before sample 0), SCAN (a sample is held). Every output is a
// function of the registers only (Moore), except the pop / event strobes, which are next-state information for
// the FIFO and the counters of the same edge.
`default_nettype none
`timescale 1ns/1ps

module beam_engine (
    input  wire        clk_i,
    input  wire        rst_i,           // synchronous, active high: IDLE at position 0.0

    // Head of the task FIFO.
    input  wire        task_valid_i,    // the task FIFO is non-empty
    input  wire [27:0] task_x_i,        // start x, 14.14 unsigned (ignored for continue)
    input  wire [27:0] task_y_i,        // start y, 14.14 unsigned (ignored for continue)
    input  wire [27:0] task_dx_i,       // increment x, 14.14 signed
    input  wire [27:0] task_dy_i,       // increment y, 14.14 signed
    input  wire [14:0] task_n_i,        // pixel count N, legal 1 .. 16384
    input  wire [3:0]  task_avg_i,      // log2 of averaging A, legal 0 .. 14
    input  wire [15:0] task_settle_i,   // settle cycles (ignored for continue)
    input  wire [13:0] task_thresh_i,   // CoG threshold T
    input  wire [7:0]  task_id_i,       // task id
    input  wire [1:0]  task_mode_i,     // bit 0 TRACK, bit 1 IMAGE
    input  wire        task_cont_i,     // continue: no jump, no settle
    input  wire        credit_ok_i,     // pending + result occupancy < RES_DEPTH: a TRACK task may be popped

    // Strobes for this edge.
    output wire        task_pop_o,      // pop the head task (valid or not)
    output wire        line_start_o,    // a valid task is popped: its line is in flight from now
    output wire        track_start_o,   // a valid TRACK task is popped: it takes a result credit
    output wire        badtask_o,       // an invalid task is popped (BADTASK event)
    output wire        sat_o,           // the step taken at this edge saturates (SAT event)

    // State.
    output wire        idle_o,          // the engine is IDLE
    output wire [27:0] pos_x_o,         // position x, 14.14 unsigned
    output wire [27:0] pos_y_o,         // position y, 14.14 unsigned

    // Tag of the sample held now (meaningful while tag_valid_o).
    output wire        tag_valid_o,     // the position is a sample (SCAN)
    output wire        tag_pfirst_o,    // first sample of its pixel
    output wire        tag_plast_o,     // last sample of its pixel
    output wire        tag_llast_o,     // the pixel is the last one (N-1) of its line
    output wire        tag_sat_o,       // this sample's position was produced by a saturating step
    output wire [13:0] tag_idx_o,       // pixel index i, 0 .. N-1
    output wire [3:0]  tag_avg_o,       // log2 A of the line
    output wire [13:0] tag_thresh_o,    // threshold T of the line
    output wire [7:0]  tag_id_o,        // id of the line
    output wire [1:0]  tag_mode_o       // mode of the line
);

    localparam [1:0] ST_IDLE   = 2'd0;
    localparam [1:0] ST_SETTLE = 2'd1;
    localparam [1:0] ST_SCAN   = 2'd2;

    localparam [27:0] POS_MAX = 28'hFFF_FFFF;   // 16383.99993896 in 14.14

    reg [1:0]  state_q, state_d;      // ST_*
    reg [27:0] pos_x_q, pos_x_d;      // beam x: 14.14 unsigned
    reg [27:0] pos_y_q, pos_y_d;      // beam y: 14.14 unsigned
    reg [27:0] dx_q, dx_d;            // increment x: 14.14 signed (two's complement)
    reg [27:0] dy_q, dy_d;            // increment y: 14.14 signed (two's complement)
    reg [15:0] settle_q, settle_d;    // settle cycles still to wait after this one (valid in SETTLE)
    reg [13:0] sub_q, sub_d;          // sample within the pixel, 0 .. A-1
    reg [13:0] pix_q, pix_d;          // pixel index, 0 .. N-1
    reg [13:0] mask_q, mask_d;        // A-1
    reg [13:0] nm1_q, nm1_d;          // N-1
    reg [3:0]  avg_q, avg_d;          // log2 A
    reg [13:0] thresh_q, thresh_d;    // threshold T
    reg [7:0]  id_q, id_d;            // task id
    reg [1:0]  mode_q, mode_d;        // task mode
    reg        sat_q, sat_d;          // the shown position came from a saturating step

    // ---- task acceptance (section 4) ----
    wire in_scan     = (state_q == ST_SCAN);
    wire last_sub    = (sub_q == mask_q);
    wire last_pix    = (pix_q == nm1_q);
    wire last_sample = in_scan & last_sub & last_pix;
    wire ready       = (state_q == ST_IDLE) | last_sample;
    wire head_bad    = (task_n_i == 15'd0) | (task_n_i > 15'd16384) | (task_avg_i > 4'd14);

    assign task_pop_o    = task_valid_i & ready & (~task_mode_i[0] | credit_ok_i);
    wire   pop_good      = task_pop_o & ~head_bad;
    assign badtask_o     = task_pop_o & head_bad;
    assign line_start_o  = pop_good;
    assign track_start_o = pop_good & task_mode_i[0];

    // ---- one saturating step per axis (section 5) ----
    // The carry out of the 28-bit unsigned add of position and increment pattern differs from the increment's
    // sign exactly when the exact sum leaves 0 .. 2^28-1: below 0 for a negative, above for a positive increment.
    wire [28:0] sum_x  = {1'b0, pos_x_q} + {1'b0, dx_q};
    wire [28:0] sum_y  = {1'b0, pos_y_q} + {1'b0, dy_q};
    wire        ovf_x  = sum_x[28] ^ dx_q[27];
    wire        ovf_y  = sum_y[28] ^ dy_q[27];
    wire [27:0] step_x = ovf_x ? (dx_q[27] ? 28'd0 : POS_MAX) : sum_x[27:0];
    wire [27:0] step_y = ovf_y ? (dy_q[27] ? 28'd0 : POS_MAX) : sum_y[27:0];
    wire        step_sat = ovf_x | ovf_y;

    reg step_take;   // a step (sample k -> k+1 or final step) is taken at this edge
    reg load;        // a valid task is loaded at this edge
    reg jump;        // ... and it is a non-continue task (jump to its start point)

    assign sat_o = step_take & step_sat;

    always @* begin
        state_d   = state_q;
        pos_x_d   = pos_x_q;
        pos_y_d   = pos_y_q;
        dx_d      = dx_q;
        dy_d      = dy_q;
        settle_d  = settle_q;
        sub_d     = sub_q;
        pix_d     = pix_q;
        mask_d    = mask_q;
        nm1_d     = nm1_q;
        avg_d     = avg_q;
        thresh_d  = thresh_q;
        id_d      = id_q;
        mode_d    = mode_q;
        sat_d     = sat_q;
        step_take = 1'b0;
        load      = 1'b0;
        jump      = 1'b0;

        case (state_q)
            ST_IDLE: begin
                sat_d = 1'b0;   // sample 0 of a continue task from IDLE is not a step
                if (pop_good) begin
                    load = 1'b1;
                    jump = ~task_cont_i;
                end
            end
            ST_SETTLE: begin
                if (settle_q == 16'd0) begin
                    state_d = ST_SCAN;   // sample 0 = start point, counters were cleared by the load
                end else begin
                    settle_d = settle_q - 16'd1;
                end
            end
            ST_SCAN: begin
                if (!last_sub || !last_pix) begin
                    step_take = 1'b1;
                    if (last_sub) begin
                        sub_d = 14'd0;
                        pix_d = pix_q + 14'd1;
                    end else begin
                        sub_d = sub_q + 14'd1;
                    end
                end else if (pop_good && !task_cont_i) begin
                    load = 1'b1;        // the new task's jump replaces the final step
                    jump = 1'b1;
                end else begin
                    step_take = 1'b1;   // final step; sample 0 of a continue task if one is popped
                    if (pop_good) begin
                        load = 1'b1;
                    end else begin
                        state_d = ST_IDLE;
                    end
                end
            end
            default: begin
                state_d = ST_IDLE;
            end
        endcase

        if (step_take) begin
            pos_x_d = step_x;
            pos_y_d = step_y;
            sat_d   = step_sat;
        end

        if (load) begin
            state_d  = ST_SCAN;
            dx_d     = task_dx_i;
            dy_d     = task_dy_i;
            sub_d    = 14'd0;
            pix_d    = 14'd0;
            mask_d   = ~(14'h3FFF << task_avg_i);     // 2^avg - 1
            nm1_d    = task_n_i[13:0] - 14'd1;        // N-1 (N = 16384 has [13:0] = 0)
            avg_d    = task_avg_i;
            thresh_d = task_thresh_i;
            id_d     = task_id_i;
            mode_d   = task_mode_i;
            if (jump) begin
                pos_x_d = task_x_i;
                pos_y_d = task_y_i;
                sat_d   = 1'b0;
                if (task_settle_i != 16'd0) begin
                    state_d  = ST_SETTLE;
                    settle_d = task_settle_i - 16'd1;
                end
            end
        end
    end

    always @(posedge clk_i) begin
        if (rst_i) begin
            state_q  <= ST_IDLE;
            pos_x_q  <= 28'd0;
            pos_y_q  <= 28'd0;
            sat_q    <= 1'b0;
        end else begin
            state_q  <= state_d;
            pos_x_q  <= pos_x_d;
            pos_y_q  <= pos_y_d;
            sat_q    <= sat_d;
        end
    end

    // Task parameters: loaded with a task, only read in SETTLE / SCAN, so they need no reset.
    always @(posedge clk_i) begin
        dx_q     <= dx_d;
        dy_q     <= dy_d;
        settle_q <= settle_d;
        sub_q    <= sub_d;
        pix_q    <= pix_d;
        mask_q   <= mask_d;
        nm1_q    <= nm1_d;
        avg_q    <= avg_d;
        thresh_q <= thresh_d;
        id_q     <= id_d;
        mode_q   <= mode_d;
    end

    assign idle_o       = (state_q == ST_IDLE);
    assign pos_x_o      = pos_x_q;
    assign pos_y_o      = pos_y_q;

    assign tag_valid_o  = in_scan;
    assign tag_pfirst_o = (sub_q == 14'd0);
    assign tag_plast_o  = last_sub;
    assign tag_llast_o  = last_pix;
    assign tag_sat_o    = sat_q;
    assign tag_idx_o    = pix_q;
    assign tag_avg_o    = avg_q;
    assign tag_thresh_o = thresh_q;
    assign tag_id_o     = id_q;
    assign tag_mode_o   = mode_q;

`ifdef FORMAL
    `define SCAN_INV_CHECKS
`elsif SYNTHESIS
`else
    `define SCAN_INV_CHECKS
`endif
    // Not part of the design's coverage (rtl_coverage): checks, never true in a correct run.
    /* verilator coverage_off */
`ifdef SCAN_INV_CHECKS
    // Invariant checks (not synthesized): a step never wraps the 28-bit position (SPEC section 5): it moves
    // in the direction of the increment's sign and is the exact sum unless that leaves 0 .. 2^28-1.
    // Simulation: "SCAN_ASSERT pos <instance>: ..." and $stop; formal/ proves the same expressions.
    wire inv_step_x = (dx_q[27] ? (step_x <= pos_x_q) : (step_x >= pos_x_q)) &&
                      (ovf_x || (step_x == pos_x_q + dx_q));
    wire inv_step_y = (dy_q[27] ? (step_y <= pos_y_q) : (step_y >= pos_y_q)) &&
                      (ovf_y || (step_y == pos_y_q + dy_q));
    // The fourth state code is never reached (the case default is only for synthesis and X-safety).
    wire inv_state  = (state_q != 2'd3);
`endif
`ifndef SYNTHESIS
    always @(posedge clk_i) begin
        if (!rst_i && step_take && (!inv_step_x || !inv_step_y)) begin
            $display("SCAN_ASSERT pos %m: position step wraps (x %h + %h -> %h, y %h + %h -> %h) at %0t",
                     pos_x_q, dx_q, step_x, pos_y_q, dy_q, step_y, $time);
            $stop;
        end
        if (!rst_i && !inv_state) begin
            $display("SCAN_ASSERT state %m: engine state %0d is not a state at %0t", state_q, $time);
            $stop;
        end
    end
`endif
    /* verilator coverage_on */
`ifdef FORMAL
    always @(posedge clk_i) begin
        if (!rst_i) begin
            assert (inv_step_x);
            assert (inv_step_y);
            assert (inv_state);
        end
    end
`endif

endmodule

`default_nettype wire
