// tb_xem3010: Icarus testbench of the XEM3010 board top (make sim-board).
//
// The host side is an FX2 slave-FIFO model (fx2_model); the "analog chain" is a wire from the DAC x pins to the
// ADC pins (ADC code = DAC x code, no analog delay), so with the beam delay D set to PIN_LATENCY = 2 the pixel
// values must be exactly the DAC codes of their samples: this checks the pin-latency figure the README gives.
// Checked: STATUS packet fields, bad-header counting, register write, one TRACK|IMAGE line (every result field
// and every pixel against hand-computed values), and NBP = 20 TRACK lines sent while the host does not read EP6
// (backpressure through the result credits, the task FIFO, host_rx and EP2): all records must arrive,
// in order and exact; then NMX = 10 TRACK|IMAGE lines while the host reads EP6 on random cycles: every pixel and
// result exact and in order, no PIXDROP. Throughout: no FX2 protocol violation, no word lost, PKTEND used for
// the short packets.
`timescale 1ns/1ps

module tb_xem3010;
    localparam [1:0] M_TRACK = 2'b01;
    localparam [1:0] M_IMAGE = 2'b10;

    reg clk1 = 1'b0;
    always #20 clk1 = ~clk1;   // 25 MHz

    wire [7:0]  led_n;
    wire [13:0] dac_x, dac_y, adc_d;
    wire        dac_clk, adc_clk, ifclk;
    wire [15:0] fd;
    wire        slrd_n, slwr_n, sloe_n, pktend_n, flaga, flagb, muxsel;
    wire [1:0]  fifoadr;

    assign adc_d = dac_x;   // analog chain: ADC code = DAC x code, zero delay

    xem3010_top #(.FX2_PKT_WORDS(8)) dut (
        .clk1_i         (clk1),
        .button_n_i     (1'b1),
        .led_n_o        (led_n),
        .dac_x_o        (dac_x),
        .dac_y_o        (dac_y),
        .dac_clk_o      (dac_clk),
        .adc_d_i        (adc_d),
        .adc_clk_o      (adc_clk),
        .fx2_ifclk_o    (ifclk),
        .fx2_fd_io      (fd),
        .fx2_slrd_n_o   (slrd_n),
        .fx2_slwr_n_o   (slwr_n),
        .fx2_sloe_n_o   (sloe_n),
        .fx2_fifoadr_o  (fifoadr),
        .fx2_pktend_n_o (pktend_n),
        .fx2_flaga_i    (flaga),
        .fx2_flagb_i    (flagb),
        .hi_muxsel_o    (muxsel)
    );

    fx2_model #(.PKT_WORDS(8), .NBUF(2), .FX2_DELAY(8)) fx (
        .ifclk       (ifclk),
        .fd          (fd),
        .slrd_n      (slrd_n),
        .slwr_n      (slwr_n),
        .sloe_n      (sloe_n),
        .fifoadr     (fifoadr),
        .pktend_n    (pktend_n),
        .fpga_drives (dut.fd_oe),
        .flaga       (flaga),
        .flagb       (flagb)
    );

    integer fails = 0;
    task check(input cond, input [8*64-1:0] what);
        begin
            if (!cond) begin
                fails = fails + 1;
                $display("%t FAIL: %0s", $time, what);
            end
        end
    endtask

    // ------------------------------------------------------------------------------------------ host -> FPGA
    task send_task(input [27:0] x, input [27:0] y, input [27:0] dx, input [27:0] dy, input [14:0] n,
                   input [3:0] avg, input [15:0] settle, input [13:0] thr, input [7:0] id, input [1:0] mode,
                   input cont);
        begin
            fx.ep2_push(16'hA10C);
            fx.ep2_push({4'h0, x[27:16]});  fx.ep2_push(x[15:0]);
            fx.ep2_push({4'h0, y[27:16]});  fx.ep2_push(y[15:0]);
            fx.ep2_push({{4{dx[27]}}, dx[27:16]}); fx.ep2_push(dx[15:0]);
            fx.ep2_push({{4{dy[27]}}, dy[27:16]}); fx.ep2_push(dy[15:0]);
            fx.ep2_push({1'b0, n});
            fx.ep2_push(settle);
            fx.ep2_push({2'b00, thr});
            fx.ep2_push({id, avg, 1'b0, cont, mode});
        end
    endtask

    task send_reg(input [3:0] addr, input [31:0] data);
        begin
            fx.ep2_push(16'hA203);
            fx.ep2_push({12'h000, addr});
            fx.ep2_push(data[31:16]);
            fx.ep2_push(data[15:0]);
        end
    endtask

    task send_status_req;
        fx.ep2_push(16'hA300);
    endtask

    // ------------------------------------------------------------------------------------------ FPGA -> host
    reg         drain = 1'b0;           // the host reads EP6
    reg  [15:0] pkt [0:10];   // longest packet: RESULT, 11 words
    integer     plen = 0, pneed = 0;
    integer     n_res = 0, n_pix = 0, n_stat = 0, n_bad = 0;
    // decoded records
    reg  [7:0]  r_id [0:63];
    reg  [47:0] r_sw [0:63];
    reg  [31:0] r_sv [0:63];
    reg  [13:0] r_pmin [0:63], r_pmax [0:63];
    reg  [14:0] r_count [0:63], r_nabove [0:63];
    reg  [3:0]  r_flags [0:63];
    reg  [7:0]  p_id [0:1023];
    reg  [13:0] p_index [0:1023], p_value [0:1023];
    reg         p_last [0:1023];
    reg  [15:0] s_word [0:8];            // last STATUS packet, header included

    task take_word(input [15:0] w);
        integer k;
        begin
            if (plen == 0) begin
                if (w[15:12] != 4'hA) begin
                    n_bad = n_bad + 1;
                    $display("%t FAIL: bad header word %h from the FPGA", $time, w);
                    fails = fails + 1;
                end else begin
                    case (w[11:8])
                        4'h1: pneed = 11;
                        4'h2: pneed = 3;
                        4'h3: pneed = 9;
                        default: begin
                            pneed = 0;
                            fails = fails + 1;
                            $display("%t FAIL: unknown packet type %h", $time, w);
                        end
                    endcase
                    if (pneed != 0) begin
                        pkt[0] = w;
                        plen = 1;
                    end
                end
            end else begin
                pkt[plen] = w;
                plen = plen + 1;
            end
            if (plen != 0 && plen == pneed) begin
                plen = 0;
                case (pkt[0][11:8])
                    4'h1: begin
                        r_id[n_res]     = pkt[0][7:0];
                        r_flags[n_res]  = pkt[1][3:0];
                        r_sw[n_res]     = {pkt[2], pkt[3], pkt[4]};
                        r_sv[n_res]     = {pkt[5], pkt[6]};
                        r_pmin[n_res]   = pkt[7][13:0];
                        r_pmax[n_res]   = pkt[8][13:0];
                        r_count[n_res]  = pkt[9][14:0];
                        r_nabove[n_res] = pkt[10][14:0];
                        n_res = n_res + 1;
                    end
                    4'h2: begin
                        p_id[n_pix]    = pkt[0][7:0];
                        p_last[n_pix]  = pkt[1][15];
                        p_index[n_pix] = pkt[1][13:0];
                        p_value[n_pix] = pkt[2][13:0];
                        n_pix = n_pix + 1;
                    end
                    default: begin
                        for (k = 0; k < 9; k = k + 1) s_word[k] = pkt[k];
                        n_stat = n_stat + 1;
                    end
                endcase
            end
        end
    endtask

    reg [15:0] hw;
    reg        drain_rand = 1'b0;   // the host reads EP6 on a random half of the cycles only
    always @(posedge clk1) begin
        if (drain && (!drain_rand || ($random & 1)) && fx.ep6_can_read(1'b0)) begin
            fx.ep6_read(hw);
            take_word(hw);
        end
    end

    task wait_for(input integer what, input integer count, input integer max_cycles);
        integer c;
        begin
            c = 0;
            while (((what == 0) ? n_res : (what == 1) ? n_pix : n_stat) < count && c < max_cycles) begin
                @(posedge clk1);
                c = c + 1;
            end
            if (c >= max_cycles) begin
                fails = fails + 1;
                $display("%t FAIL: timeout waiting for %0d %0s", $time, count,
                         (what == 0) ? "results" : (what == 1) ? "pixels" : "status packets");
            end
        end
    endtask

    // ---------------------------------------------------------------------------------------------- sequence
    localparam NBP = 20;   // lines of the backpressure test
    localparam NMX = 10;   // lines of the mixed-traffic test
    integer i, k, x0, ep2_before;
    initial begin
        if ($test$plusargs("vcd")) begin
            $dumpfile("build/hw/tb_xem3010.vcd");
            $dumpvars(0, tb_xem3010);
        end
        repeat (20) @(posedge clk1);
        drain = 1'b1;

        // 1. STATUS after reset.
        send_status_req;
        wait_for(2, 1, 2000);
        check(s_word[0] == 16'hA300, "STATUS header / sequence 0");
        check(s_word[1] == 16'h0000, "STATUS idle, no errors, D = 0");
        check(s_word[8] == {8'd2, 8'd1}, "STATUS pin latency 2, protocol version 1");
        check(s_word[7] == 16'd0, "STATUS no bad headers yet");

        // 2. A bad header word is discarded and counted; D = 2 (= PIN_LATENCY: the analog chain adds nothing).
        fx.ep2_push(16'h1234);
        send_reg(4'h0, 32'd2);

        // 3. One TRACK|IMAGE line: x = 100.0 .. 107.0, A = 1, T = 103, settle 2.
        send_task(28'd100 << 14, 28'd200 << 14, 28'd1 << 14, 28'd0, 15'd8, 4'd0, 16'd2, 14'd103, 8'h42,
                  M_TRACK | M_IMAGE, 1'b0);
        wait_for(0, 1, 5000);
        wait_for(1, 8, 5000);
        check(r_id[0] == 8'h42 && r_count[0] == 15'd8, "result id / count");
        check(r_pmin[0] == 14'd100 && r_pmax[0] == 14'd107, "result pmin / pmax (pixels = DAC codes, D = 2)");
        check(r_sv[0] == 32'd10 && r_sw[0] == 48'd60, "result sv = 10, sw = 60");
        check(r_nabove[0] == 15'd4 && r_flags[0] == 4'd0, "result nabove = 4, flags = 0");
        for (i = 0; i < 8; i = i + 1) begin
            check(p_id[i] == 8'h42 && p_index[i] == i && p_value[i] == 100 + i && p_last[i] == (i == 7),
                  "pixel id / index / value / last");
        end

        // 4. NBP TRACK lines while the host does not read EP6 (A = 4, N = 16, dx = 2.0, T = 0).
        drain = 1'b0;
        for (k = 0; k < NBP; k = k + 1) begin
            send_task((28'd1000 + 28'd100 * k) << 14, 28'd0, 28'd2 << 14, 28'd0, 15'd16, 4'd2, 16'd0, 14'd0,
                      8'h10 + k, M_TRACK, 1'b0);
        end
        ep2_before = fx.ep2_wr;
        repeat (6000) @(posedge clk1);
        check(fx.ep2_rd < ep2_before, "backpressure reached EP2 (words left unread while EP6 is full)");
        check(n_res == 1, "no result delivered while the host does not read");
        drain = 1'b1;
        wait_for(0, NBP + 1, 30000);
        for (k = 0; k < NBP; k = k + 1) begin
            x0 = 1000 + 100 * k;
            check(r_id[1 + k] == 8'h10 + k && r_count[1 + k] == 15'd16 && r_flags[1 + k] == 4'd0,
                  "backpressure result id / count / flags, in order");
            check(r_pmin[1 + k] == x0 + 3 && r_pmax[1 + k] == x0 + 123, "backpressure result pmin / pmax");
            check(r_sv[1 + k] == 16 * x0 + 1008 && r_sw[1 + k] == 120 * x0 + 10280 &&
                  r_nabove[1 + k] == 15'd16, "backpressure result sv / sw / nabove");
        end

        // 5. Mixed traffic, host reading at random: NMX TRACK|IMAGE lines (A = 16, N = 32, dx = 1.0, T = 0)
        //    sent while results and pixels stream out; no pixel may be dropped (4.7 Mwords/s needed).
        drain_rand = 1'b1;
        for (k = 0; k < NMX; k = k + 1) begin
            send_task((28'd3000 + 28'd600 * k) << 14, 28'd0, 28'd1 << 14, 28'd0, 15'd32, 4'd4, 16'd5, 14'd0,
                      8'h80 + k, M_TRACK | M_IMAGE, 1'b0);
        end
        wait_for(0, NBP + 1 + NMX, 40000);
        wait_for(1, 8 + 32 * NMX, 40000);
        for (k = 0; k < NMX; k = k + 1) begin
            x0 = 3000 + 600 * k;
            check(r_id[NBP + 1 + k] == 8'h80 + k && r_flags[NBP + 1 + k] == 4'd0,
                  "mixed traffic: result id in order, no PIXDROP");
            check(r_pmin[NBP + 1 + k] == x0 + 7 && r_pmax[NBP + 1 + k] == x0 + 503, "mixed: pmin / pmax");
        end
        for (i = 0; i < 32 * NMX; i = i + 1) begin
            k = i / 32;
            check(p_id[8 + i] == 8'h80 + k && p_index[8 + i] == i % 32 &&
                  p_value[8 + i] == 3000 + 600 * k + 16 * (i % 32) + 7 && p_last[8 + i] == (i % 32 == 31),
                  "mixed traffic: pixel id / index / value / last, in order");
        end
        drain_rand = 1'b0;

        // 6. Final STATUS: one bad header, no error flags, D = 2, sequence 1.
        send_status_req;
        wait_for(2, 2, 2000);
        check(s_word[0] == 16'hA301, "STATUS sequence 1");
        check(s_word[1] == 16'h0002, "STATUS idle, no error flags, D = 2");
        check(s_word[2] == 16'd0 && s_word[3] == 16'd0 && s_word[4] == 16'd0 && s_word[5] == 16'd0 &&
              s_word[6] == 16'd0, "STATUS error counters 0");
        check(s_word[7] == 16'd1, "STATUS one bad header counted");

        repeat (400) @(posedge clk1);   // let the PHY commit the last short packet
        check(fx.errors == 0, "no FX2 protocol violation");
        check(fx.ep2_rd == fx.ep2_wr, "every host word consumed");
        check(fx.ep6_rd == fx.ep6_wr && fx.ep6_commit == fx.ep6_wr && plen == 0,
              "every FPGA word committed and read, no partial packet");
        check(fx.commits > 0, "short packets committed with PKTEND");
        check(n_bad == 0 && n_pix == 8 + 32 * NMX && n_res == NBP + 1 + NMX && n_stat == 2, "packet counts");
        $display("tb_xem3010: %0d host words, %0d FPGA words, %0d PKTEND, %0d results, %0d pixels, %0d status",
                 fx.reads, fx.writes, fx.commits, n_res, n_pix, n_stat);
        if (fails == 0) begin
            $display("tb_xem3010: PASS");
        end else begin
            $display("tb_xem3010: FAIL (%0d checks failed)", fails);
        end
        $finish;
    end

    initial begin
        #5_000_000;
        $display("tb_xem3010: FAIL (global timeout)");
        $finish;
    end
endmodule
