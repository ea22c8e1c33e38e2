// tb_smoke: self-checking smoke test of scan_core against the timing diagrams of rtl/SPEC.md section 10 and a
// few directed corner cases (saturation, bad task, register rules, pixel drop, result backpressure).
//
// Not the verification of the core (that is the lockstep comparison with the golden model); a quick check of the
// cycle timing under Icarus:  iverilog -g2005 -Wall -o /tmp/tb rtl/*.v rtl/sim/tb_smoke.v && vvp /tmp/tb
// Cycle model as in the spec: inputs are set, `edge_` applies one rising edge, outputs are read after it.
`default_nettype none
`timescale 1ns/1ps

module tb_smoke;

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
    wire [2:0]  res_flags;
    wire        pix_valid;
    wire [13:0] pix_value, pix_index;
    wire [7:0]  pix_id;
    wire        pix_last;
    wire        busy;
    wire [3:0]  err;
    wire [15:0] cnt_sat, cnt_pixdrop, cnt_badtask, cnt_cfgerr;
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
        .cnt_badtask_o(cnt_badtask), .cnt_cfgerr_o(cnt_cfgerr), .delay_o(delay)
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

    task write_reg;
        input [3:0]  a;
        input [31:0] d;
        begin
            reg_we = 1'b1; reg_addr = a; reg_wdata = d;
            edge_;
            reg_we = 1'b0;
        end
    endtask

    // 14.14 helpers
    function [27:0] fx;   // integer LSBs -> 14.14
        input integer v;
        begin
            fx = v << 14;
        end
    endfunction

    integer i;
    reg [13:0] exp_dac [0:15];

    initial begin
        // ------------------------------------------------------------ reset state
        do_reset;
        check("reset task_ready", task_ready, 1);
        check("reset busy", busy, 0);
        check("reset dac_x", dac_x, 0);
        check("reset res_valid", res_valid, 0);
        check("reset pix_valid", pix_valid, 0);
        check("reset err", err, 0);
        check("reset delay", delay, 0);

        // ------------------------------------------------------------ diagram 1: settle 2, N 3, A 1
        // S = (100.5, 200), d = (+1.25, -2.0): s0 = 100, s1 = 101, s2 = 103, E = 104 (x: 100.5, 101.75, 103, 104.25)
        set_task(fx(100) + 28'd8192, fx(200), fx(1) + 28'd4096, -fx(2), 15'd3, 4'd0, 16'd2, 14'd0, 8'd1, 2'd0, 1'b0);
        edge_;                 // push
        task_valid = 1'b0;
        check("d1 busy after push", busy, 1);
        check("d1 dac before pop", dac_x, 0);
        edge_no = -1;
        edge_;                 // edge 0: pop
        exp_dac[0] = 100; exp_dac[1] = 100; exp_dac[2] = 100; exp_dac[3] = 101; exp_dac[4] = 103; exp_dac[5] = 104;
        exp_dac[6] = 104;
        for (i = 0; i < 7; i = i + 1) begin
            check("d1 dac_x", dac_x, exp_dac[i]);
            if (i < 2) check("d1 dac_y", dac_y, 200);
            else if (i < 6) check("d1 dac_y", dac_y, 200 - 2 * (i - 2));
            if (i < 5) check("d1 busy", busy, 1);
            if (i < 6) edge_;
        end
        // the line (mode 0) is complete at f+4 = (4+1)+4 = 9
        edge_; edge_;   // 8
        check("d1 busy at 8", busy, 1);
        edge_;          // 9
        check("d1 busy at 9", busy, 0);

        // ------------------------------------------------------------ diagram 2: D = 2, TRACK, N = 2
        do_reset;
        write_reg(4'h0, 32'd2);
        check("d2 delay", delay, 2);
        set_task(fx(10), fx(20), fx(1), 28'd0, 15'd2, 4'd0, 16'd0, 14'd100, 8'h5A, 2'b01, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_no = -1;
        adc = 14'd7;
        edge_;   // edge 0: pop, s0 shown
        check("d2 dac e0", dac_x, 10);
        edge_;   // edge 1
        check("d2 dac e1", dac_x, 11);
        adc = 14'd150;     // a0 = adc before edge 3
        edge_;   // edge 2
        check("d2 dac e2 (E)", dac_x, 12);
        adc = 14'd300;     // used at edge 3? no: a0 is before edge 3
        edge_;   // edge 3: a0 = 300 captured
        adc = 14'd40;      // a1, captured at edge 4
        edge_;   // edge 4
        adc = 14'd9999;
        for (i = 5; i <= 7; i = i + 1) begin
            edge_;
            check("d2 res_valid before f+4", res_valid, 0);
            check("d2 res_id 0 while invalid", res_id, 0);
            check("d2 busy", busy, 1);
        end
        edge_;   // edge 8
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
        do_reset;
        set_task(fx(0), fx(0), fx(1), 28'd0, 15'd2, 4'd1, 16'd0, 14'd0, 8'h33, 2'b10, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_no = -1;
        edge_;             // edge 0: s0
        adc = 14'd10;      // a0 at edge 1
        edge_;             // 1
        adc = 14'd13;      // a1 at edge 2: p0 = 11 complete at 2
        edge_;             // 2
        check("d3 pix_valid at f", pix_valid, 0);
        adc = 14'd0;       // a2 at 3 (RAIL)
        edge_;             // 3: p0 pushed (f+1)
        check("d3 pix_valid at f+1", pix_valid, 1);
        check("d3 pix_value", pix_value, 11);
        check("d3 pix_index", pix_index, 0);
        check("d3 pix_id", pix_id, 8'h33);
        check("d3 pix_last", pix_last, 0);
        adc = 14'd5;       // a3 at 4: p1 = floor(5/2) = 2 complete at 4
        pix_ready = 1'b1;  // pop p0 at edge 4
        edge_;             // 4
        check("d3 pix empty after pop", pix_valid, 0);
        check("d3 pix value 0 when empty", pix_value, 0);
        edge_;             // 5: p1 pushed
        pix_ready = 1'b0;
        check("d3 p1 valid", pix_valid, 1);
        check("d3 p1 value", pix_value, 2);
        check("d3 p1 index", pix_index, 1);
        check("d3 p1 last", pix_last, 1);
        check("d3 busy (line completes at 8)", busy, 1);
        edge_; edge_;      // 6, 7
        check("d3 busy at 7", busy, 1);
        edge_;             // 8
        check("d3 busy at 8", busy, 0);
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
        for (i = 0; i < 7; i = i + 1) begin
            check("b2b dac_x", dac_x, exp_dac[i]);
            if (i < 6) edge_;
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
        for (i = 0; i < 7; i = i + 1) begin
            check("cont dac_x", dac_x, exp_dac[i]);
            if (i >= 3 && i <= 5) check("cont dac_y", dac_y, 60 + 3 * (i - 3));
            if (i < 6) edge_;
        end
        // continue from IDLE: sample 0 is the current position (54), no step
        set_task(fx(1), fx(1), fx(1), 28'd0, 15'd1, 4'd0, 16'd5, 14'd0, 8'd3, 2'd0, 1'b1);
        edge_;   // push
        task_valid = 1'b0;
        edge_;   // pop: s0 = 54
        check("cont-idle s0", dac_x, 54);
        edge_;   // final step
        check("cont-idle E", dac_x, 55);

        // ------------------------------------------------------------ saturation, bad task, registers
        do_reset;
        adc = 14'd100;
        // x from 16383 + 0.5 by +0.5: s0 16383.5, s1 saturates to max (SAT sample), E saturates again (final, no flag)
        set_task(fx(16383) + 28'd8192, fx(5), 28'd8192, 28'd0, 15'd2, 4'd0, 16'd0, 14'd0, 8'd9, 2'b01, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_;   // pop
        check("sat s0", dac_x, 16383);
        edge_;   // s1 saturated
        check("sat cnt after s1", cnt_sat, 1);
        check("sat err", err, 4'b0001);
        edge_;   // final step saturates too
        check("sat cnt after E", cnt_sat, 2);
        for (i = 0; i < 6; i = i + 1) edge_;
        check("sat res flags", res_flags, 3'b001);
        check("sat res valid", res_valid, 1);
        // bad task (N = 0) with TRACK: credit available, popped, BADTASK, no result
        set_task(fx(1), fx(1), fx(1), 28'd0, 15'd0, 4'd0, 16'd0, 14'd0, 8'd9, 2'b01, 1'b0);
        edge_;
        task_valid = 1'b0;
        edge_;   // pop
        check("bad err", err, 4'b0101);
        check("bad cnt", cnt_badtask, 1);
        check("bad busy", busy, 0);
        check("bad dac unchanged", dac_x, 16383);
        // DELAY write while not busy, > 63 refused
        write_reg(4'h0, 32'd64);
        check("cfg delay refused", delay, 0);
        check("cfg cnt", cnt_cfgerr, 1);
        write_reg(4'h7, 32'd0);
        check("cfg reserved", cnt_cfgerr, 2);
        write_reg(4'h1, 32'h10);
        check("cfg clear bad data", cnt_cfgerr, 3);
        check("cfg clear bad data err", err, 4'b1101);
        // clear SAT and CFGERR together with a CFGERR-free edge
        write_reg(4'h1, 32'h9);
        check("clear err", err, 4'b0100);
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
        write_reg(4'h1, 32'h4);   // pop of the bad task at this edge
        check("clear+event err", err, 4'b0100);
        check("clear+event cnt", cnt_badtask, 1);
        // DELAY write while busy refused
        set_task(fx(1), fx(1), 28'd0, 28'd0, 15'd4, 4'd0, 16'd0, 14'd0, 8'd9, 2'b00, 1'b0);
        edge_;
        task_valid = 1'b0;
        write_reg(4'h0, 32'd5);
        check("busy delay refused", delay, 0);
        check("busy delay cfgerr", cnt_cfgerr, 1);
        for (i = 0; i < 7; i = i + 1) edge_;
        check("still busy before line completion", busy, 1);
        edge_;
        check("idle again", busy, 0);
        write_reg(4'h0, 32'd5);
        check("delay accepted", delay, 5);

        // ------------------------------------------------------------ pixel drop
        do_reset;
        set_task(fx(0), fx(0), fx(1), 28'd0, 15'd20, 4'd0, 16'd0, 14'd5, 8'd4, 2'b11, 1'b0);
        adc = 14'd1000;
        edge_;
        task_valid = 1'b0;
        for (i = 0; i < 30; i = i + 1) edge_;
        check("drop cnt", cnt_pixdrop, 4);
        check("drop err", err, 4'b0010);
        check("drop res flags", res_flags, 3'b010);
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
        check("bp fifth popped", dac_x, 0);
        check("bp task_ready back", task_ready, 1);

        if (errors == 0) $display("tb_smoke: PASS");
        else $display("tb_smoke: %0d FAILURES", errors);
        $finish;
    end

endmodule

`default_nettype wire
