// tb_smoke: self-checking smoke test of scan_core against the timing diagrams of rtl/SPEC.md section 10 and a
// few directed corner cases (saturation, bad task, register rules, pixel drop, result backpressure), and of the
// beam transform of section 12 (latency 3, identity, rotation, scaling, offset, truncation, saturation and
// XFSAT, commit atomicity, register validation).
//
// Not the verification of the core (that is the lockstep comparison with the golden model); a quick check of the
// cycle timing under Icarus:  make sim-core (iverilog -g2005 -Wall -s tb_smoke rtl/*.v testbenches/verilog/tb_smoke.v)
// Cycle model as in the spec: inputs are set, `edge_` applies one rising edge, outputs are read after it.
// Timing: with the transform, a position held after edge e is on the DAC after edge e+3 (XL), and the sample
// shown there pairs with adc_i before edge e+3+1+D.
`default_nettype none
`timescale 1ns/1ps

module tb_smoke;

    localparam XL = 3;   // beam transform latency in edges

    localparam [3:0] R_DELAY  = 4'h0;
    localparam [3:0] R_ERRCLR = 4'h1;
    localparam [3:0] R_M00    = 4'h2;
    localparam [3:0] R_M01    = 4'h3;
    localparam [3:0] R_M10    = 4'h4;
    localparam [3:0] R_M11    = 4'h5;
    localparam [3:0] R_CX     = 4'h6;
    localparam [3:0] R_CY     = 4'h7;
    localparam [3:0] R_OX     = 4'h8;
    localparam [3:0] R_OY     = 4'h9;
    localparam [3:0] R_COMMIT = 4'hA;

    reg         clk = 1'b0;
    reg         rst = 1'b1;
    reg         task_valid = 1'b0;
    reg  [27:0] task_x = 28'd0, task_y = 28'd0, task_dx = 28'd0, task_dy = 28'd0;
    reg  [14:0] task_n = 15'd1;
    reg  [3:0]  task_avg = 4'd0;
    reg  [15:0] task_settle = 16'd0;
    reg  [13:0] task_thresh = 14'd0;
    reg  [7:0]  task_id = 8'd0;
    reg  [1:0]  task_mode = 2'd0;
    reg         task_cont = 1'b0;
    reg         reg_we = 1'b0;
    reg  [3:0]  reg_addr = 4'd0;
    reg  [31:0] reg_wdata = 32'd0;
    reg  [13:0] adc = 14'd0;
    reg         res_ready = 1'b0;
    reg         pix_ready = 1'b0;

    wire        task_ready;
    wire [13:0] dac_x, dac_y;
    wire        res_valid;
    wire [7:0]  res_id;
    wire [47:0] res_sw;
    wire [31:0] res_sv;
    wire [13:0] res_pmin, res_pmax;
    wire [14:0] res_count, res_nabove;
    wire [3:0]  res_flags;
    wire        pix_valid;
    wire [13:0] pix_value, pix_index;
    wire [7:0]  pix_id;
    wire        pix_last;
    wire        busy;
    wire [4:0]  err;
    wire [15:0] cnt_sat, cnt_pixdrop, cnt_badtask, cnt_cfgerr, cnt_xfsat;
    wire [5:0]  delay;

    scan_core dut (
        .clk_i(clk), .rst_i(rst),
        .task_valid_i(task_valid), .task_ready_o(task_ready),
        .task_x_i(task_x), .task_y_i(task_y), .task_dx_i(task_dx), .task_dy_i(task_dy),
        .task_n_i(task_n), .task_avg_i(task_avg), .task_settle_i(task_settle), .task_thresh_i(task_thresh),
        .task_id_i(task_id), .task_mode_i(task_mode), .task_cont_i(task_cont),
        .reg_we_i(reg_we), .reg_addr_i(reg_addr), .reg_wdata_i(reg_wdata),
        .adc_i(adc), .dac_x_o(dac_x), .dac_y_o(dac_y),
        .res_valid_o(res_valid), .res_ready_i(res_ready), .res_id_o(res_id), .res_sw_o(res_sw),
        .res_sv_o(res_sv), .res_pmin_o(res_pmin), .res_pmax_o(res_pmax), .res_count_o(res_count),
        .res_nabove_o(res_nabove), .res_flags_o(res_flags),
        .pix_valid_o(pix_valid), .pix_ready_i(pix_ready), .pix_value_o(pix_value), .pix_index_o(pix_index),
        .pix_id_o(pix_id), .pix_last_o(pix_last),
        .busy_o(busy), .err_o(err), .cnt_sat_o(cnt_sat), .cnt_pixdrop_o(cnt_pixdrop),
        .cnt_badtask_o(cnt_badtask), .cnt_cfgerr_o(cnt_cfgerr), .cnt_xfsat_o(cnt_xfsat), .delay_o(delay)
    );

    integer errors = 0;
    integer edge_no = 0;   // edges since the test's reference edge

    // One rising edge; outputs settle 1 ns after it.
    task edge_;
        begin
            #5 clk = 1'b1;
            #1;
            #4 clk = 1'b0;
            edge_no = edge_no + 1;
        end
    endtask

    task check;
        input [255:0] what;   // label (text)
        input [63:0]  got;
        input [63:0]  exp;
        begin
            if (got !== exp) begin
                $display("FAIL %0s after edge %0d: got %0d (0x%0h), expected %0d (0x%0h)",
                         what, edge_no, got, got, exp, exp);
                errors = errors + 1;
            end
        end
    endtask

    // Both DAC codes.
    task check_dac;
        input [255:0] what;
        input [13:0]  ex;
        input [13:0]  ey;
        begin
            check(what, dac_x, ex);
            check(what, dac_y, ey);
        end
    endtask

    task do_reset;
        begin
            rst = 1'b1;
            task_valid = 1'b0; reg_we = 1'b0; res_ready = 1'b0; pix_ready = 1'b0; adc = 14'd0;
            edge_;
            rst = 1'b0;
        end
    endtask

    // Put a task on the stream (task_valid stays 1 until cleared by the caller).
    task set_task;
        input [27:0] x, y, dx, dy;
        input [14:0] n;
        input [3:0]  avg;
        input [15:0] settle;
        input [13:0] thr;
        input [7:0]  id;
        input [1:0]  mode;
        input        cont;
        begin
            task_valid = 1'b1;
            task_x = x; task_y = y; task_dx = dx; task_dy = dy; task_n = n; task_avg = avg;
            task_settle = settle; task_thresh = thr; task_id = id; task_mode = mode; task_cont = cont;
        end
    endtask

    // Register write at one edge.
    task write_reg;
        input [3:0]  a;
        input [31:0] d;
        begin
            reg_we = 1'b1; reg_addr = a; reg_wdata = d;
            edge_;
            reg_we = 1'b0;
        end
    endtask

    // Register write that must be refused (CFGERR, counter + 1).
    task write_bad;
        input [3:0]  a;
        input [31:0] d;
        reg   [15:0] c;
        begin
            c = cnt_cfgerr;
            write_reg(a, d);
            check("refused write: CFGERR counted", cnt_cfgerr, c + 16'd1);
            check("refused write: CFGERR flag", err[3], 1);
        end
    endtask

    // Register write that must be accepted (no CFGERR).
    task write_good;
        input [3:0]  a;
        input [31:0] d;
        reg   [15:0] c;
        begin
            c = cnt_cfgerr;
            write_reg(a, d);
            check("accepted write: no CFGERR", cnt_cfgerr, c);
        end
    endtask

    // The eight shadow registers and a commit (9 edges).
    task load_xf;
        input [31:0] m00, m01, m10, m11, cx, cy, ox, oy;
        begin
            write_good(R_M00, m00);
            write_good(R_M01, m01);
            write_good(R_M10, m10);
            write_good(R_M11, m11);
            write_good(R_CX, cx);
            write_good(R_CY, cy);
            write_good(R_OX, ox);
            write_good(R_OY, oy);
            write_good(R_COMMIT, 32'd1);
        end
    endtask

    // Put the beam at rest at (x, y): a one-sample task, no step (push, pop, final step), then let the DAC follow.
    task park;
        input [27:0] x, y;
        begin
            set_task(x, y, 28'd0, 28'd0, 15'd1, 4'd0, 16'd0, 14'd0, 8'd0, 2'd0, 1'b0);
            edge_;
            task_valid = 1'b0;
            edge_; edge_;
            edge_; edge_; edge_;
        end
    endtask

    // 14.14 helpers
    function [27:0] fx;   // integer LSBs -> 14.14
        input integer v;
        begin
            fx = v << 14;
        end
    endfunction

    integer i, e, pe;
    integer n0;
    reg [13:0] exp_dac [0:15];
    reg [27:0] px, py;      // expected positions (identity sweep)
    reg [13:0] ex, ey;

    initial begin
        // ------------------------------------------------------------ reset state
        do_reset;
        check("reset task_ready", task_ready, 1);
        check("reset busy", busy, 0);
        check_dac("reset dac", 0, 0);
        check("reset res_valid", res_valid, 0);
        check("reset pix_valid", pix_valid, 0);
        check("reset err", err, 0);
        check("reset cnt_xfsat", cnt_xfsat, 0);
        check("reset delay", delay, 0);

        // ------------------------------------------------------------ diagram 1: settle 2, N 3, A 1
        // S = (100.5, 200), d = (+1.25, -2.0): s0 = 100, s1 = 101, s2 = 103, E = 104 (x: 100.5, 101.75, 103, 104.25)
        // Positions after edges 0..6: S S s0 s1 s2 E E; on the DAC 3 edges later.
        set_task(fx(100) + 28'd8192, fx(200), fx(1) + 28'd4096, -fx(2), 15'd3, 4'd0, 16'd2, 14'd0, 8'd1, 2'd0, 1'b0);
        edge_;                 // push
        task_valid = 1'b0;
        check("d1 busy after push", busy, 1);
        check("d1 dac before pop", dac_x, 0);
        edge_no = -1;
        edge_;                 // edge 0: pop
        exp_dac[0] = 100; exp_dac[1] = 100; exp_dac[2] = 100; exp_dac[3] = 101; exp_dac[4] = 103; exp_dac[5] = 104;
        exp_dac[6] = 104;
        for (i = 0; i < 7 + XL; i = i + 1) begin
            if (i < XL) begin
                check_dac("d1 dac before the transform latency", 0, 0);
            end else begin
                check("d1 dac_x", dac_x, exp_dac[i - XL]);
                if (i - XL < 2) check("d1 dac_y", dac_y, 200);
                else if (i - XL < 6) check("d1 dac_y", dac_y, 200 - 2 * (i - XL - 2));
            end
            check("d1 busy", busy, 1);
            if (i < 6 + XL) edge_;
        end
        // the line (mode 0): last sample on the DAC after 4+3 = 7, f = 8, complete at f+4 = 12
        edge_;          // 10
        edge_;          // 11
        check("d1 busy at 11", busy, 1);
        edge_;          // 12
        check("d1 busy at 12", busy, 0);

        // ------------------------------------------------------------ diagram 2: D = 2, TRACK, N = 2
        do_reset;
        write_reg(R_DELAY, 32'd2);
        check("d2 delay", delay, 2);
        set_task(fx(10), fx(20), fx(1), 28'd0, 15'd2, 4'd0, 16'd0, 14'd100, 8'h5A, 2'b01, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_no = -1;
        adc = 14'd7;
        edge_;   // edge 0: pop, s0 in the position register
        check("d2 dac e0", dac_x, 0);
        edge_;   // 1
        edge_;   // 2
        check("d2 dac e2", dac_x, 0);
        edge_;   // 3: s0 on the DAC
        check("d2 dac e3 (s0)", dac_x, 10);
        check("d2 dac_y e3", dac_y, 20);
        edge_;   // 4
        check("d2 dac e4 (s1)", dac_x, 11);
        adc = 14'd150;     // not paired (a0 is adc before edge 3+1+2 = 6)
        edge_;   // 5
        check("d2 dac e5 (E)", dac_x, 12);
        adc = 14'd300;     // a0, captured at edge 6
        edge_;   // 6
        adc = 14'd40;      // a1, captured at edge 7 = f
        edge_;   // 7
        adc = 14'd9999;
        for (i = 8; i <= 10; i = i + 1) begin
            edge_;
            check("d2 res_valid before f+4", res_valid, 0);
            check("d2 res_id 0 while invalid", res_id, 0);
            check("d2 busy", busy, 1);
        end
        edge_;   // edge 11
        check("d2 res_valid at f+4", res_valid, 1);
        check("d2 busy at f+4", busy, 0);
        check("d2 id", res_id, 8'h5A);
        check("d2 sv", res_sv, 200);          // t(300) = 200, t(40) = 0
        check("d2 sw", res_sw, 0);            // 0*200 + 1*0
        check("d2 pmin", res_pmin, 40);
        check("d2 pmax", res_pmax, 300);
        check("d2 count", res_count, 2);
        check("d2 nabove", res_nabove, 1);
        check("d2 flags", res_flags, 0);
        res_ready = 1'b1;
        edge_;
        res_ready = 1'b0;
        check("d2 res_valid after pop", res_valid, 0);
        check("d2 res_sw 0 after pop", res_sw, 0);

        // ------------------------------------------------------------ diagram 3: A = 2, N = 2, D = 0, IMAGE
        // samples in the position register after 0..3, on the DAC after 3..6: a0..a3 before edges 4..7
        do_reset;
        set_task(fx(0), fx(0), fx(1), 28'd0, 15'd2, 4'd1, 16'd0, 14'd0, 8'h33, 2'b10, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_no = -1;
        adc = 14'd9999;    // not paired with any sample (edges 0..3)
        edge_;             // edge 0: s0
        edge_;             // 1
        edge_;             // 2
        edge_;             // 3: s0 on the DAC
        adc = 14'd10;      // a0 at edge 4
        edge_;             // 4
        adc = 14'd13;      // a1 at edge 5: p0 = 11 complete at 5
        edge_;             // 5
        check("d3 pix_valid at f", pix_valid, 0);
        adc = 14'd0;       // a2 at 6 (RAIL)
        edge_;             // 6: p0 pushed (f+1)
        check("d3 pix_valid at f+1", pix_valid, 1);
        check("d3 pix_value", pix_value, 11);
        check("d3 pix_index", pix_index, 0);
        check("d3 pix_id", pix_id, 8'h33);
        check("d3 pix_last", pix_last, 0);
        adc = 14'd5;       // a3 at 7: p1 = floor(5/2) = 2 complete at 7
        pix_ready = 1'b1;  // pop p0 at edge 7
        edge_;             // 7
        check("d3 pix empty after pop", pix_valid, 0);
        check("d3 pix value 0 when empty", pix_value, 0);
        edge_;             // 8: p1 pushed
        pix_ready = 1'b0;
        check("d3 p1 valid", pix_valid, 1);
        check("d3 p1 value", pix_value, 2);
        check("d3 p1 index", pix_index, 1);
        check("d3 p1 last", pix_last, 1);
        check("d3 busy (line completes at 11)", busy, 1);
        edge_; edge_;      // 9, 10
        check("d3 busy at 10", busy, 1);
        edge_;             // 11
        check("d3 busy at 11", busy, 0);
        check("d3 no result for IMAGE only", res_valid, 0);

        // ------------------------------------------------------------ back-to-back: B non-continue settle 1
        do_reset;
        set_task(fx(50), fx(60), fx(2), 28'd0, 15'd3, 4'd0, 16'd0, 14'd0, 8'd1, 2'd0, 1'b0);
        edge_;   // push A
        set_task(fx(1000), fx(2000), fx(1), fx(1), 15'd1, 4'd0, 16'd1, 14'd0, 8'd2, 2'd0, 1'b0);
        edge_no = -1;
        edge_;   // edge 0: pop A, push B
        task_valid = 1'b0;
        exp_dac[0] = 50; exp_dac[1] = 52; exp_dac[2] = 54; exp_dac[3] = 1000; exp_dac[4] = 1000; exp_dac[5] = 1001;
        exp_dac[6] = 1001;
        for (i = 0; i < 7 + XL; i = i + 1) begin
            check("b2b dac_x", dac_x, (i < XL) ? 14'd0 : exp_dac[i - XL]);
            if (i < 6 + XL) edge_;
        end

        // ------------------------------------------------------------ back-to-back: C continue
        do_reset;
        set_task(fx(50), fx(60), fx(2), 28'd0, 15'd3, 4'd0, 16'd0, 14'd0, 8'd1, 2'd0, 1'b0);
        edge_;   // push A
        set_task(fx(7777), fx(7777), -fx(1), fx(3), 15'd2, 4'd0, 16'd99, 14'd0, 8'd2, 2'd0, 1'b1);
        edge_no = -1;
        edge_;   // edge 0: pop A, push C
        task_valid = 1'b0;
        // A: 50 52 54, C: s0 = 56 (A's final step), s1 = 55, E = 54
        exp_dac[0] = 50; exp_dac[1] = 52; exp_dac[2] = 54; exp_dac[3] = 56; exp_dac[4] = 55; exp_dac[5] = 54;
        exp_dac[6] = 54;
        for (i = 0; i < 7 + XL; i = i + 1) begin
            check("cont dac_x", dac_x, (i < XL) ? 14'd0 : exp_dac[i - XL]);
            if (i - XL >= 3 && i - XL <= 5) check("cont dac_y", dac_y, 60 + 3 * (i - XL - 3));
            if (i < 6 + XL) edge_;
        end
        // continue from IDLE: sample 0 is the current position (54), no step
        set_task(fx(1), fx(1), fx(1), 28'd0, 15'd1, 4'd0, 16'd5, 14'd0, 8'd3, 2'd0, 1'b1);
        edge_;   // push
        task_valid = 1'b0;
        edge_;   // pop: s0 = 54
        edge_;   // final step: 55
        edge_;
        edge_;   // s0 on the DAC
        check("cont-idle s0", dac_x, 54);
        edge_;   // final step on the DAC
        check("cont-idle E", dac_x, 55);

        // ------------------------------------------------------------ saturation, bad task, registers
        do_reset;
        adc = 14'd100;
        // x from 16383 + 0.5 by +0.5: s0 16383.5, s1 saturates to max (SAT sample), E saturates again (final, no flag)
        set_task(fx(16383) + 28'd8192, fx(5), 28'd8192, 28'd0, 15'd2, 4'd0, 16'd0, 14'd0, 8'd9, 2'b01, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_;   // pop (P)
        edge_;   // P+1: s1 saturated (SAT counts in engine time, not DAC time)
        check("sat cnt after s1", cnt_sat, 1);
        check("sat err", err, 5'b00001);
        edge_;   // P+2: final step saturates too
        check("sat cnt after E", cnt_sat, 2);
        edge_;   // P+3: s0 on the DAC
        check("sat s0", dac_x, 16383);
        check("sat identity never clamps (no XFSAT)", err[4], 0);
        for (i = 0; i < 6; i = i + 1) edge_;   // P+9: record (s1 on the DAC at P+4, f = P+5)
        check("sat res flags", res_flags, 4'b0001);
        check("sat res valid", res_valid, 1);
        // bad task (N = 0) with TRACK: credit available, popped, BADTASK, no result
        set_task(fx(1), fx(1), fx(1), 28'd0, 15'd0, 4'd0, 16'd0, 14'd0, 8'd9, 2'b01, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_;   // pop
        check("bad err", err, 5'b00101);
        check("bad cnt", cnt_badtask, 1);
        check("bad busy", busy, 0);
        check("bad dac unchanged", dac_x, 16383);
        // DELAY write while not busy, > 63 refused
        write_reg(R_DELAY, 32'd64);
        check("cfg delay refused", delay, 0);
        check("cfg cnt", cnt_cfgerr, 1);
        write_reg(4'hB, 32'd0);
        check("cfg reserved", cnt_cfgerr, 2);
        write_reg(R_ERRCLR, 32'h20);   // bit 5 is outside the ERR_CLEAR field (SPEC section 8: [31:5] == 0)
        check("cfg clear bad data", cnt_cfgerr, 3);
        check("cfg clear bad data err", err, 5'b01101);
        // clear SAT and CFGERR together with a CFGERR-free edge
        write_reg(R_ERRCLR, 32'h9);
        check("clear err", err, 5'b00100);
        check("clear cnt_sat", cnt_sat, 0);
        check("clear cnt_cfg", cnt_cfgerr, 0);
        check("clear cnt_bad kept", cnt_badtask, 1);
        // clear BADTASK at the same edge as a BADTASK event: flag 1, counter 1 (it would be 3 without the clear)
        set_task(fx(1), fx(1), fx(1), 28'd0, 15'd1, 4'd15, 16'd0, 14'd0, 8'd9, 2'b00, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_;
        check("bad avg cnt", cnt_badtask, 2);
        set_task(fx(1), fx(1), fx(1), 28'd0, 15'd20000, 4'd0, 16'd0, 14'd0, 8'd9, 2'b00, 1'b0);
        edge_;
        task_valid = 1'b0;
        write_reg(R_ERRCLR, 32'h4);   // pop of the bad task at this edge
        check("clear+event err", err, 5'b00100);
        check("clear+event cnt", cnt_badtask, 1);
        // DELAY write while busy refused
        set_task(fx(1), fx(1), 28'd0, 28'd0, 15'd4, 4'd0, 16'd0, 14'd0, 8'd9, 2'b00, 1'b0);
        edge_;                          // push (a)
        task_valid = 1'b0;
        write_reg(R_DELAY, 32'd5);      // a+1: pop; last sample held after a+4, on the DAC after a+7, f = a+8
        check("busy delay refused", delay, 0);
        check("busy delay cfgerr", cnt_cfgerr, 1);
        for (i = 0; i < 10; i = i + 1) edge_;
        check("still busy before line completion", busy, 1);
        edge_;                          // a+12 = f+4
        check("idle again", busy, 0);
        write_reg(R_DELAY, 32'd5);
        check("delay accepted", delay, 5);

        // ------------------------------------------------------------ pixel drop
        do_reset;
        set_task(fx(0), fx(0), fx(1), 28'd0, 15'd20, 4'd0, 16'd0, 14'd5, 8'd4, 2'b11, 1'b0);
        adc = 14'd1000;
        edge_;
        task_valid = 1'b0;
        for (i = 0; i < 34; i = i + 1) edge_;
        check("drop cnt", cnt_pixdrop, 4);
        check("drop err", err, 5'b00010);
        check("drop res flags", res_flags, 4'b0010);
        check("drop res sv", res_sv, 20 * 995);
        check("drop res sw", res_sw, 190 * 995);
        check("drop nabove", res_nabove, 20);
        check("drop pix head index", pix_index, 0);

        // ------------------------------------------------------------ result backpressure
        do_reset;
        set_task(fx(0), fx(0), fx(1), 28'd0, 15'd1, 4'd0, 16'd0, 14'd0, 8'd0, 2'b01, 1'b0);
        for (i = 0; i < 12; i = i + 1) begin
            task_id = i;
            edge_;
            if (!task_ready) i = 100;   // stop once the FIFO is full
        end
        task_valid = 1'b0;
        for (i = 0; i < 20; i = i + 1) edge_;
        check("bp res_valid", res_valid, 1);
        check("bp head id", res_id, 0);
        check("bp task_ready low", task_ready, 0);
        check("bp busy", busy, 1);
        check("bp engine idle (dac rests at 1)", dac_x, 1);
        res_ready = 1'b1;
        edge_no = -1;
        edge_;   // edge 0: pop result 0
        res_ready = 1'b0;
        check("bp head id 1", res_id, 1);
        edge_;   // edge 1: fifth task popped
        check("bp task_ready back", task_ready, 1);
        edge_; edge_;
        check("bp dac still at rest", dac_x, 1);
        edge_;   // edge 4: the fifth task's sample 0 on the DAC
        check("bp fifth popped", dac_x, 0);

        // ============================================================ beam transform (SPEC section 12)

        // ------------------------------------------------------------ identity passes codes through exactly
        // a 40-sample line with fractional increments in both axes: DAC after pop+3+k = floor(P(k))
        do_reset;
        px = fx(1234) + 28'h2ABC;
        py = fx(9000) + 28'h0123;
        set_task(px, py, 28'h1_2345, 28'hFFF_0001 - 28'h0_8000, 15'd40, 4'd0, 16'd0, 14'd0, 8'd0, 2'd0, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_;   // pop
        edge_; edge_;
        for (i = 0; i < 40; i = i + 1) begin
            edge_;
            check_dac("identity floor(p)", px[27:14], py[27:14]);
            px = px + 28'h1_2345;
            py = py + 28'hFFF_0001 - 28'h0_8000;
        end
        check("identity: no XFSAT", err[4], 0);

        // ------------------------------------------------------------ 90-degree rotation about (8192, 8192)
        // M = [0 -1; 1 0], c = (8192, 8192), o = (8192, 8192).
        // p = (8292.5, 8200.25): q = (100.5, 8.25), u = -8.25 -> -9, v = 100.5 -> 100: (8183, 8292)
        do_reset;
        load_xf(32'd0, 32'hFFFF_0000, 32'h0001_0000, 32'd0, fx(8192), fx(8192), 32'd8192, 32'd8192);
        park(fx(8292) + 28'd8192, fx(8200) + 28'd4096);
        check_dac("rot90 a", 8183, 8292);
        // p = (8000 + 4915/16384, 8100 + 14746/16384): p - c = (-191.70001, -91.09998), q = (-191.75, -91.125)
        // u = 91.125 -> 91, v = -191.75 -> -192: (8283, 8000)
        park(fx(8000) + 28'd4915, fx(8100) + 28'd14746);
        check_dac("rot90 b (negative q, truncation toward -inf)", 8283, 8000);
        check("rot90: the rest at (0, 0) before park maps to (16384, 0): XFSAT", err[4], 1);

        // ------------------------------------------------------------ scale 0.5 (x) and ~2 (y), centre, offset
        // m00 = 0.5, m11 = 1.99998 (0x1FFFF), c = (200, 0), o = (1000, 0)
        // x: p = 101.75, q = -98.25, u = -49.125 -> -50, dac 950
        // y: p = 10 + 2031/16384 = 10.12396, q = trunc_3 = 10.0 (not 10.125), v = 19.99998 -> 19
        do_reset;
        load_xf(32'h0000_8000, 32'd0, 32'd0, 32'h0001_FFFF, fx(200), 32'd0, 32'd1000, 32'd0);
        park(fx(101) + 28'd12288, fx(10) + 28'd2031);
        check_dac("scale 0.5 / 1.99998 with truncated q", 950, 19);

        // ------------------------------------------------------------ offset
        // identity, o = (100, -50): p = (1000.7, 2000.2) -> (1100, 1950)
        do_reset;
        load_xf(32'h0001_0000, 32'd0, 32'd0, 32'h0001_0000, 32'd0, 32'd0, 32'd100, 32'hFFFF_FFCE);
        park(fx(1000) + 28'd11469, fx(2000) + 28'd3277);
        check_dac("offset", 1100, 1950);

        // ------------------------------------------------------------ extremes: no wrap in the products or sums
        // p = 0, c = max: q = -16384.0 (raw -2^17). x: m00 = m01 = -2: u = 65536 (2^35 raw), o = 0: 65536, clamped
        // to 16383 (a wrap would give 0 or -65536). y: m10 = -2, m11 = 0: v = 32768, o = -16386: 16382 exactly.
        do_reset;
        load_xf(32'hFFFE_0000, 32'hFFFE_0000, 32'hFFFE_0000, 32'd0, 32'h0FFF_FFFF, 32'h0FFF_FFFF,
                32'd0, 32'hFFFF_BFFE);
        edge_; edge_; edge_;
        check_dac("extreme products", 16383, 16382);
        check("extreme: XFSAT", err[4], 1);
        // o = -32768: x = 32768, still above 16383
        write_good(R_OX, 32'hFFFF_8000);
        write_good(R_COMMIT, 32'd1);
        edge_; edge_; edge_;
        check_dac("extreme offset", 16383, 16382);

        // ------------------------------------------------------------ saturation and XFSAT timing, both axes
        // beam at rest at (500, 10); commit o = (16000, -20) at edge k: (16500, -10) clamps to (16383, 0) from the
        // DAC after k+3 on; one XFSAT event per edge although both axes clamp.
        do_reset;
        park(fx(500), fx(10));
        write_good(R_OX, 32'd16000);
        write_good(R_OY, 32'hFFFF_FFEC);
        check_dac("shadow offsets invisible", 500, 10);
        edge_no = -1;
        write_good(R_COMMIT, 32'd1);   // edge 0 = k
        check_dac("xfsat k", 500, 10);
        edge_;
        edge_;
        check_dac("xfsat k+2: old set", 500, 10);
        check("xfsat k+2: no flag", err[4], 0);
        check("xfsat k+2: no count", cnt_xfsat, 0);
        edge_;
        check_dac("xfsat k+3: clamped", 16383, 0);
        check("xfsat k+3: flag", err, 5'b10000);
        check("xfsat k+3: count", cnt_xfsat, 1);
        edge_;
        check("xfsat k+4: once per edge", cnt_xfsat, 2);
        for (i = 0; i < 5; i = i + 1) edge_;
        check("xfsat k+9", cnt_xfsat, 7);
        // ERR_CLEAR bit 4 clears XFSAT, but the code is still clamped at that edge: clear first, then the
        // event (flag 1, counter 1); a clear without bit 4 leaves XFSAT alone
        write_reg(R_ERRCLR, 32'h1F);
        check("xfsat cleared, then set by the same edge's event", err, 5'b10000);
        check("xfsat counter restarts at 1", cnt_xfsat, 1);
        check("ERR_CLEAR 0x1F cleared CFGERR", cnt_cfgerr, 0);
        write_reg(R_ERRCLR, 32'h0F);
        check("xfsat survives ERR_CLEAR 0xF", err, 5'b10000);
        check("xfsat counter survives ERR_CLEAR 0xF", cnt_xfsat, 2);
        // offsets back to 0: codes in range again 3 edges after the commit, counting stops
        write_good(R_OX, 32'd0);
        write_good(R_OY, 32'd0);
        write_good(R_COMMIT, 32'd1);   // k'
        n0 = cnt_xfsat;                // 12: still counting until the DAC after k'+2
        edge_; edge_;
        check("xfsat k'+2 still clamped", cnt_xfsat, n0 + 2);
        edge_;
        check_dac("xfsat k'+3 back in range", 500, 10);
        check("xfsat k'+3 counting stopped", cnt_xfsat, n0 + 2);
        check("xfsat sticky", err[4], 1);
        do_reset;
        check("reset clears XFSAT", err, 0);
        check("reset clears cnt_xfsat", cnt_xfsat, 0);

        // ------------------------------------------------------------ XFSAT record flag and its alignment, D = 3
        // m00 = 1.99998: x = 8190 8191 8192 -> 16379 16381 16383; x = 8193 -> 16385, clamped.
        // A: samples 8191 8192 8193 (last sample clamped): flag. B (back-to-back): 8190 8191 8192, its final step
        // 8193 is clamped but is not a sample: no flag. C: the beam rests clamped until C's sample 0 reaches the
        // DAC: no flag. D (back-to-back after C): samples 8193 (clamped) 8192: flag.
        do_reset;
        adc = 14'd100;   // no RAIL
        write_good(R_DELAY, 32'd3);
        load_xf(32'h0001_FFFF, 32'd0, 32'd0, 32'h0001_0000, 32'd0, 32'd0, 32'd0, 32'd0);
        set_task(fx(8191), fx(5), fx(1), 28'd0, 15'd3, 4'd0, 16'd0, 14'd0, 8'd1, 2'b01, 1'b0);
        edge_;   // push A
        set_task(fx(8190), fx(5), fx(1), 28'd0, 15'd3, 4'd0, 16'd0, 14'd0, 8'd2, 2'b01, 1'b0);
        edge_no = -1;
        edge_;   // edge 0 = P: pop A, push B; B popped at P+3
        task_valid = 1'b0;
        exp_dac[0] = 0; exp_dac[1] = 0; exp_dac[2] = 0;
        exp_dac[3] = 16381; exp_dac[4] = 16383; exp_dac[5] = 16383;                      // A
        exp_dac[6] = 16379; exp_dac[7] = 16381; exp_dac[8] = 16383; exp_dac[9] = 16383;  // B, final step
        for (i = 0; i <= 9; i = i + 1) begin
            check("xfrec dac_x", dac_x, exp_dac[i]);
            check("xfrec dac_y", dac_y, (i < XL) ? 14'd0 : 14'd5);
            if (i < 5) check("xfrec cnt A", cnt_xfsat, 0);
            else if (i < 9) check("xfrec cnt A", cnt_xfsat, 1);
            else check("xfrec cnt B final step", cnt_xfsat, 2);
            edge_;
        end
        // now after edge 10; A's last sample on the DAC at 5, f = 9, record at 13; B's at 8, f = 12, record at 16
        edge_; edge_;   // 12
        check("xfrec A not yet", res_valid, 0);
        edge_;          // 13
        check("xfrec A record", res_valid, 1);
        check("xfrec A id", res_id, 1);
        check("xfrec A flags", res_flags, 4'b1000);
        check("xfrec A count", res_count, 3);
        res_ready = 1'b1;
        edge_;          // 14: pop A
        res_ready = 1'b0;
        edge_; edge_;   // 16
        check("xfrec B record", res_valid, 1);
        check("xfrec B id", res_id, 2);
        check("xfrec B flags", res_flags, 4'b0000);
        res_ready = 1'b1;
        edge_;          // 17: pop B
        res_ready = 1'b0;
        check("xfrec B: beam rests clamped", cnt_xfsat, 2 + 17 - 9);
        // C then D
        set_task(fx(100), fx(5), 28'd0, 28'd0, 15'd2, 4'd0, 16'd0, 14'd0, 8'd3, 2'b01, 1'b0);
        edge_;   // push C
        set_task(fx(8193), fx(5), -fx(1), 28'd0, 15'd2, 4'd0, 16'd0, 14'd0, 8'd4, 2'b01, 1'b0);
        edge_no = -1;
        n0 = cnt_xfsat;
        edge_;   // edge 0 = Q: pop C, push D; D popped at Q+2
        task_valid = 1'b0;
        edge_; edge_;   // Q+2: the DAC still shows the clamped rest
        check("xfrec Q+2 clamped", cnt_xfsat, n0 + 3);
        edge_;          // Q+3: C:s0
        check_dac("xfrec C s0 (x 100 * 1.99998)", 199, 5);
        check("xfrec C s0 not clamped", cnt_xfsat, n0 + 3);
        edge_;          // Q+4: C:s1
        edge_;          // Q+5: D:s0 = 8193, clamped
        check_dac("xfrec D s0", 16383, 5);
        check("xfrec D s0 clamped", cnt_xfsat, n0 + 4);
        edge_;          // Q+6: D:s1 = 8192
        check_dac("xfrec D s1", 16383, 5);
        check("xfrec D s1 not clamped", cnt_xfsat, n0 + 4);
        edge_;          // Q+7: final step 8191
        check_dac("xfrec D final", 16381, 5);
        // C: last sample on the DAC at Q+4, f = Q+8, record at Q+12; D: Q+6, Q+10, Q+14
        for (i = 8; i <= 11; i = i + 1) begin
            edge_;
            check("xfrec C not yet", res_valid, 0);
        end
        edge_;          // Q+12
        check("xfrec C record at f+4", res_valid, 1);
        check("xfrec C id", res_id, 3);
        check("xfrec C flags", res_flags, 4'b0000);
        res_ready = 1'b1;
        edge_;          // Q+13: pop C
        res_ready = 1'b0;
        edge_;          // Q+14
        check("xfrec D record", res_valid, 1);
        check("xfrec D id", res_id, 4);
        check("xfrec D flags", res_flags, 4'b1000);

        // ------------------------------------------------------------ commit atomicity on a moving beam
        // Line S = (1000, 2000), d = (1, 2), N = 100 popped at edge 0: position after e = (1000+e, 2000+2e).
        // Shadow writes at edges 5..12 (set B: m = 0.5 I, c = (1000, 2000), o = (3000, 4000)) are invisible;
        // commit at 20: the DAC switches between edges 22 and 23 (first code: B applied to the position after 20).
        // Shadow writes at 21 (m00 = 0.25) and 22 (ox = 5000) right after the commit do not leak into the active
        // set; commit at 23 (set C): the DAC switches between edges 25 and 26.
        do_reset;
        set_task(fx(1000), fx(2000), fx(1), fx(2), 15'd100, 4'd0, 16'd0, 14'd0, 8'd0, 2'd0, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_no = -1;
        edge_;   // edge 0: pop
        for (e = 1; e <= 40; e = e + 1) begin
            reg_we = 1'b1;
            case (e)
                5:       begin reg_addr = R_M00;    reg_wdata = 32'h0000_8000; end
                6:       begin reg_addr = R_M01;    reg_wdata = 32'd0;         end
                7:       begin reg_addr = R_M10;    reg_wdata = 32'd0;         end
                8:       begin reg_addr = R_M11;    reg_wdata = 32'h0000_8000; end
                9:       begin reg_addr = R_CX;     reg_wdata = fx(1000);      end
                10:      begin reg_addr = R_CY;     reg_wdata = fx(2000);      end
                11:      begin reg_addr = R_OX;     reg_wdata = 32'd3000;      end
                12:      begin reg_addr = R_OY;     reg_wdata = 32'd4000;      end
                20:      begin reg_addr = R_COMMIT; reg_wdata = 32'd1;         end
                21:      begin reg_addr = R_M00;    reg_wdata = 32'h0000_4000; end
                22:      begin reg_addr = R_OX;     reg_wdata = 32'd5000;      end
                23:      begin reg_addr = R_COMMIT; reg_wdata = 32'd1;         end
                default: reg_we = 1'b0;
            endcase
            edge_;
            reg_we = 1'b0;
            pe = e - XL;   // the position on the DAC now is the one after edge pe
            if (pe < 0) begin
                ex = 0; ey = 0;                                 // the rest position after reset
            end else if (e < 23) begin
                ex = 1000 + pe; ey = 2000 + 2 * pe;             // identity
            end else if (e < 26) begin
                ex = 3000 + pe / 2; ey = 4000 + pe;             // set B
            end else begin
                ex = 5000 + pe / 4; ey = 4000 + pe;             // set C
            end
            check_dac("commit atomicity", ex, ey);
        end
        check("commit: no CFGERR", cnt_cfgerr, 0);

        // ------------------------------------------------------------ register validation
        do_reset;
        park(fx(1000), fx(2000));
        write_good(R_M00, 32'h0000_8000);   // 0.5: then refused writes must leave it
        write_bad(R_M00, 32'h0002_0000);    // bit 17 set, upper bits clear: not a sign extension
        write_bad(R_M01, 32'hFFFD_0000);    // bit 17 clear, upper bits set
        write_bad(R_M10, 32'h8000_0000);
        write_bad(R_M11, 32'h0004_0000);
        write_bad(R_CX, 32'h1000_0000);     // >= 2^28
        write_bad(R_CY, 32'hFFFF_FFFF);
        write_bad(R_OX, 32'h0000_8000);     // bit 15 set, upper bits clear
        write_bad(R_OY, 32'hFFFF_7FFF);     // bit 15 clear, upper bits set
        write_bad(R_COMMIT, 32'd0);
        write_bad(R_COMMIT, 32'd2);
        write_bad(R_COMMIT, 32'h8000_0001);
        write_bad(11, 32'd0);                // 0xB, 0xC reserved
        write_bad(12, 32'd0);
        write_bad(13, 32'h0008_0000);        // REF_CFG with wdata[31:19] != 0 (SPEC section 14)
        write_bad(13, 32'h8000_0000);
        write_bad(14, 32'd256);              // REF_TADDR >= 256 (REF_TDATA has no bad value)
        check("validation: refused commits changed nothing", dac_x, 1000);
        write_good(R_COMMIT, 32'd1);
        edge_; edge_; edge_;
        check_dac("validation: refused writes left the shadow set", 500, 2000);
        // boundary values are accepted, busy or not
        set_task(fx(1), fx(1), 28'd0, 28'd0, 15'd50, 4'd0, 16'd0, 14'd0, 8'd0, 2'd0, 1'b0);
        edge_;
        task_valid = 1'b0;
        check("validation: busy", busy, 1);
        write_good(R_M00, 32'hFFFE_0000);   // -2.0
        write_good(R_M01, 32'h0001_FFFF);   // +1.99998
        write_good(R_M10, 32'hFFFF_FFFF);   // -2^-16
        write_good(R_M11, 32'd0);
        write_good(R_CX, 32'h0FFF_FFFF);
        write_good(R_CY, 32'd0);
        write_good(R_OX, 32'hFFFF_8000);    // -32768
        write_good(R_OY, 32'h0000_7FFF);    // +32767
        write_good(R_COMMIT, 32'd1);
        check("validation: busy writes", busy, 1);
        check("validation: CFGERR count", cnt_cfgerr, 16);

        // ------------------------------------------------------------ reset restores the identity, DAC 0
        do_reset;
        park(fx(1234) + 28'd100, fx(77));
        load_xf(32'h0000_8000, 32'd0, 32'd0, 32'h0000_8000, 32'd0, 32'd0, 32'd5, 32'd5);
        edge_; edge_; edge_;
        check_dac("before reset", 622, 43);
        do_reset;
        for (i = 0; i < 4; i = i + 1) begin
            check_dac("after reset: DAC 0", 0, 0);
            edge_;
        end
        write_good(R_COMMIT, 32'd1);        // commit of the reset shadow set: the identity
        park(fx(1234) + 28'd100, fx(77));
        check_dac("after reset: identity", 1234, 77);

        if (errors == 0) $display("tb_smoke: PASS");
        else $display("tb_smoke: %0d FAILURES", errors);
        $finish;
    end

endmodule

`default_nettype wire
