// tb_xem3010: Icarus testbench of the XEM3010 board top (make sim-board).
//
// The host side is an FX2 slave-FIFO model (fx2_model); the "analog chain" is a wire from the DAC x pins to the
// ADC pins (ADC code = DAC x code, no analog delay), so with the beam delay D set to PIN_LATENCY = 2 the pixel
// values must be exactly the DAC codes of their samples: this checks the pin-latency figure the README gives.
// Checked: STATUS packet fields, bad-header counting, register write, one TRACK|IMAGE line (every result field
// and every pixel against hand-computed values), and NBP = 20 TRACK lines sent while the host does not read EP6
// (backpressure through the result credits, the task FIFO, host_rx and EP2): all records must arrive,
// in order and exact; then NMX = 10 TRACK|IMAGE lines while the host reads EP6 on random cycles: every pixel and
// result exact and in order, no PIXDROP; burst fairness, dy round trip, CAN; then the refinement fields of the
// RESULT packet (template loaded through REG_WRITE 0xD-0xF, the sums against the SPEC's formula) and, on every
// RESULT, its check word. Throughout: no FX2 protocol violation, no word lost, PKTEND used for the short packets.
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

    reg adc_from_y = 1'b0;   // step 7 wires the ADC to the DAC y pins instead
    assign adc_d = adc_from_y ? dac_y : dac_x;   // analog chain: ADC code = DAC code, zero delay

    wire        can_tx;   // CAN TXD, looped back to RXD (step 9)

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
        .hi_muxsel_o    (muxsel),
        .can_tx_o       (can_tx),
        .can_rx_i       (can_tx)      // transceiver loopback, no other node on the bus (nobody ACKs)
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

    // ------------------------------------------------------------------------------------------ host link
    // One host word into EP2; the packet tasks, the decoder and wait_for are shared with tb_ulx3s.
    task send_word(input [15:0] w);
        fx.ep2_push(w);
    endtask
    wire hp_clk = clk1;
    localparam HP_NRES = 64;
    localparam HP_NPIX = 1024;
`include "host_packets.vh"

    // ------------------------------------------------------------------------------------------ FPGA -> host
    reg         drain = 1'b0;           // the host reads EP6
    reg [15:0] hw;
    reg        drain_rand = 1'b0;   // the host reads EP6 on a random half of the cycles only
    always @(posedge clk1) begin
        if (drain && (!drain_rand || ($random & 1)) && fx.ep6_can_read(1'b0)) begin
            fx.ep6_read(hw);
            take_word(hw);
        end
    end


    // ------------------------------------------------------------------------------ FX2 bus monitors (pins)
    // Checked at every FX2 edge (posedge IFCLK, where the FX2 acts on the strobes), from the fx2_phy contract in
    // rtl/board/fx2_phy.v and rtl/board/README.md. Each kind of violation prints at most MON_MSGS FAIL lines
    // (bounded log) but every occurrence counts into `fails`.
    localparam integer PHY_BURST   = 32;    // xem3010_top: fx2_phy BURST
    localparam integer PHY_PKTEND  = 250;   // xem3010_top: fx2_phy PKTEND_IDLE
    localparam integer MON_MSGS    = 5;
    integer m_win = 0, m_burst = 0, m_pe = 0, m_rst = 0;   // violations per monitor
    integer win_strobes = 0;     // SLWR / PKTEND strobes in the current FPGA-drives-FD window
    reg     win_wr = 1'b0;       // the FPGA drives FD (bus turned to EP6)
    integer rd_waiting = 0;      // reads since the bus last drove EP6 while the PHY had a word EP6 had room for
    integer since_wr = -1;       // FX2 edges since the last SLWR strobe, -1: none yet
    reg     turned = 1'b0;       // the bus left EP6 (or a read happened) since the last SLWR strobe
    integer pe_exact = 0;        // PKTENDs checked for the exact idle gap (no turnaround since the last write)
    always @(posedge ifclk) begin
        // (a) A turnaround to EP6 is made only for something to write: every window in which the FPGA drives FD
        //     holds at least one SLWR or PKTEND strobe (fx2_phy: ST_RD -> ST_RD2WR only on tx_want).
        if (dut.fd_oe === 1'b1) begin
            if (!win_wr) begin
                win_wr      = 1'b1;
                win_strobes = 0;
            end
            if (slwr_n === 1'b0 || pktend_n === 1'b0) win_strobes = win_strobes + 1;
            rd_waiting = 0;
        end else if (win_wr) begin
            win_wr = 1'b0;
            if (win_strobes == 0) begin
                m_win = m_win + 1;
                fails = fails + 1;
                if (m_win <= MON_MSGS) $display("%t FAIL: bus turned to EP6 and back with no SLWR / PKTEND", $time);
            end
        end
        // (b) Burst fairness: while the PHY holds a word for the host and EP6 has room (FLAGB high), at most
        //     BURST reads of EP2 are issued before the bus turns to EP6 (README: bursts of up to 32 words when
        //     both directions have work); +2 for the flag / decision pipeline.
        if (slrd_n === 1'b0 && dut.u_fx2.txf_valid === 1'b1 && flagb === 1'b1) begin
            rd_waiting = rd_waiting + 1;
            if (rd_waiting == PHY_BURST + 3) begin
                m_burst = m_burst + 1;
                fails = fails + 1;
                if (m_burst <= MON_MSGS)
                    $display("%t FAIL: %0d EP2 reads while EP6 waits (BURST = %0d): the IN side is starved", $time,
                             rd_waiting, PHY_BURST);
            end
        end
        // (c) PKTEND timing: a short packet is committed after PKTEND_IDLE idle cycles, i.e. its PKTEND strobe comes
        //     PKTEND_IDLE + 1 FX2 edges after the last SLWR strobe when the bus stayed on EP6 (never earlier; later
        //     only if the bus served EP2 in between).
        if (slrd_n === 1'b0 || dut.fd_oe !== 1'b1) turned = 1'b1;
        if (since_wr >= 0) since_wr = since_wr + 1;
        if (pktend_n === 1'b0) begin
            if (since_wr >= 0 && (since_wr < PHY_PKTEND + 1 || (!turned && since_wr != PHY_PKTEND + 1))) begin
                m_pe = m_pe + 1;
                fails = fails + 1;
                if (m_pe <= MON_MSGS)
                    $display("%t FAIL: PKTEND %0d FX2 edges after the last SLWR (expected %0d%0s)", $time, since_wr,
                             PHY_PKTEND + 1, turned ? " or more" : "");
            end
            if (since_wr >= 0 && !turned) pe_exact = pe_exact + 1;
            since_wr = -1;
        end
        if (slwr_n === 1'b0) begin
            since_wr = 0;
            turned   = 1'b0;
        end
    end

    // (d) Reset: the FX2 pins are known levels, and the PHY's bus-control state is defined (not x: Icarus starts every reg at x) in every cycle after
    //     the synchronous reset is released -- the reset puts the bus state machine in ST_RD with SLOE asserted.
    always @(negedge clk1) begin
        if (dut.rst === 1'b0 && ^{slrd_n, slwr_n, pktend_n, sloe_n, fifoadr, dut.fd_oe} === 1'bx) begin
            m_rst = m_rst + 1;
            fails = fails + 1;
            if (m_rst <= MON_MSGS)
                $display("%t FAIL: FX2 pin unknown after reset: SLRD#=%b SLWR#=%b PKTEND#=%b SLOE#=%b FIFOADR=%b",
                         $time, slrd_n, slwr_n, pktend_n, sloe_n, fifoadr);
        end
        if (dut.rst === 1'b0 &&
            ^{dut.u_fx2.state_q, dut.u_fx2.rd_q, dut.u_fx2.wr_q, dut.u_fx2.pe_q, dut.u_fx2.oe_q, dut.u_fx2.sloe_q,
              dut.u_fx2.adr_q, dut.u_fx2.cred_q, dut.u_fx2.pkt_q, dut.u_fx2.pend_q, dut.u_fx2.idle_q,
              dut.u_fx2.burst_q} === 1'bx) begin
            m_rst = m_rst + 1;
            fails = fails + 1;
            if (m_rst <= MON_MSGS)
                $display("%t FAIL: fx2_phy control state unknown after reset (state_q = %b)", $time,
                         dut.u_fx2.state_q);
        end
    end

    // ---------------------------------------------------------------------------------------------- sequence
    localparam NBP = 20;   // lines of the backpressure test
    localparam NMX = 10;   // lines of the mixed-traffic test
    localparam NJUNK = 200;   // bad header words of the fairness test
    integer i, k, x0, ep2_before;
    integer tf [0:11], tg [0:11];   // refinement template entries 0 .. 11 (step 10)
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
        check(s_word[8] == {8'd2, 8'd2}, "STATUS pin latency 2, protocol version 2");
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

        // 6. Burst fairness: one TRACK|IMAGE line (A = 16, N = 64, dx = 1.0) streams pixels out while NJUNK bad
        //    header words are queued on EP2 (host_rx discards them as fast as they arrive, so EP2 stays busy for
        //    ~2 * NJUNK cycles); monitor (b) checks that EP6 still gets its turn every BURST reads.
        send_task(28'd5000 << 14, 28'd0, 28'd1 << 14, 28'd0, 15'd64, 4'd4, 16'd5, 14'd0, 8'hC0, M_TRACK | M_IMAGE,
                  1'b0);
        for (i = 0; i < NJUNK; i = i + 1) fx.ep2_push(16'h1234);
        wait_for(0, NBP + 2 + NMX, 20000);
        wait_for(1, 8 + 32 * NMX + 64, 20000);
        check(r_id[NBP + 1 + NMX] == 8'hC0 && r_flags[NBP + 1 + NMX] == 4'd0 &&
              r_pmin[NBP + 1 + NMX] == 5007 && r_pmax[NBP + 1 + NMX] == 5007 + 16 * 63, "fairness: result");
        for (i = 0; i < 64; i = i + 1) begin
            check(p_id[8 + 32 * NMX + i] == 8'hC0 && p_index[8 + 32 * NMX + i] == i &&
                  p_value[8 + 32 * NMX + i] == 5007 + 16 * i, "fairness: pixel id / index / value");
        end

        // 7. dy round trip, bit 0 included: ADC = DAC y code, A = 1, N = 8, dx = 0, y0 = 500 + 16383/16384,
        //    dy = 2 + 1/16384 (odd raw value). Sample k is held at y0 + k * dy, DAC code floor(.) (rtl/SPEC.md):
        //    500 at k = 0, then 500 + 2k + 1 -- the +1 comes only from dy bit 0 (without it: 500 + 2k).
        repeat (50) @(posedge clk1);
        adc_from_y = 1'b1;
        send_task(28'd2000 << 14, (28'd500 << 14) | 28'd16383, 28'd0, (28'd2 << 14) | 28'd1, 15'd8, 4'd0, 16'd2,
                  14'd0, 8'hD1, M_TRACK | M_IMAGE, 1'b0);
        send_task(28'd2000 << 14, (28'd600 << 14), 28'd0, -((28'd2 << 14) | 28'd1), 15'd8, 4'd0, 16'd2,
                  14'd0, 8'hD2, M_TRACK | M_IMAGE, 1'b0);
        wait_for(0, NBP + 4 + NMX, 5000);
        wait_for(1, 8 + 32 * NMX + 64 + 16, 5000);
        adc_from_y = 1'b0;
        for (i = 0; i < 8; i = i + 1) begin
            check(p_id[8 + 32 * NMX + 64 + i] == 8'hD1 && p_index[8 + 32 * NMX + 64 + i] == i &&
                  p_value[8 + 32 * NMX + 64 + i] == ((i == 0) ? 500 : 500 + 2 * i + 1),
                  "dy (odd, positive): pixel = floor(y0 + k * dy)");
            // y0 = 600.0, dy = -(2 + 1/16384): y_k = 600 - 2k - k/16384, floor = 600 - 2k - 1 for k >= 1
            check(p_id[8 + 32 * NMX + 64 + 8 + i] == 8'hD2 && p_index[8 + 32 * NMX + 64 + 8 + i] == i &&
                  p_value[8 + 32 * NMX + 64 + 8 + i] == ((i == 0) ? 600 : 600 - 2 * i - 1),
                  "dy (odd, negative): pixel = floor(y0 + k * dy)");
        end

        // 8. Final STATUS: 1 + NJUNK bad headers, no error flags, D = 2, sequence 1.
        send_status_req;
        wait_for(2, 2, 2000);
        check(s_word[0] == 16'hA301, "STATUS sequence 1");
        check(s_word[1] == 16'h0002, "STATUS idle, no error flags, D = 2");
        check(s_word[2] == 16'd0 && s_word[3] == 16'd0 && s_word[4] == 16'd0 && s_word[5] == 16'd0 &&
              s_word[6] == 16'd0, "STATUS error counters 0");
        check(s_word[7] == 1 + NJUNK, "STATUS 1 + NJUNK bad headers counted");

        // 9. CAN: a CAN_FRAME packet comes out on CAN_TX (SOF, identifier, RTR, IDE, r0, DLC after destuffing,
        //    25 clocks per bit at the default 1 Mbit/s); with nobody to ACK, CAN_STATUS shows the frame still
        //    queued, ACK errors counted, nothing sent.
        send_can(11'h123, 4'd8, 64'h0011_2233_4455_6677);
        begin : can_check
            integer c, nb, run;
            reg [18:0] bits;
            reg last;
            c = 0;
            while (can_tx !== 1'b0 && c < 4000) begin
                @(posedge clk1);
                c = c + 1;
            end
            check(c < 4000, "CAN: SOF on CAN_TX after a CAN_FRAME packet");
            repeat (12) @(posedge clk1);
            nb = 0; run = 0; last = 1'b1;
            while (nb < 19) begin
                if (run == 5) begin
                    check(can_tx != last, "CAN: stuff bit after 5 equal bits");
                    run = 1;
                    last = can_tx;
                end else begin
                    bits = {bits[17:0], can_tx};
                    run = (nb != 0 && can_tx == last) ? run + 1 : 1;
                    last = can_tx;
                    nb = nb + 1;
                end
                repeat (25) @(posedge clk1);
            end
            check(bits[18] == 1'b0 && bits[17:7] == 11'h123 && bits[6:4] == 3'b000 && bits[3:0] == 4'd8,
                  "CAN: SOF, id 0x123, RTR/IDE/r0 dominant, DLC 8 on CAN_TX");
        end
        repeat (4000) @(posedge clk1);   // past the ACK slot of the first attempt (~130 bits of 25 clocks)
        send_can_status_req;
        wait_for(3, 1, 2000);
        check(n_cstat == 1 && c_word[0] == 16'hA402, "CAN_STATUS packet, sequence 2 (shared with STATUS)");
        check(c_word[1][3:0] == 4'd1 && c_word[3] == 16'd0, "CAN_STATUS: the frame is still queued, txok 0");
        check(c_word[7][15:8] != 8'd0, "CAN_STATUS: ACK errors counted (nobody ACKs)");

        // 10. Refinement (SPEC.md section 14) through RESULT p10 .. p18. Every record so far was taken with the
        //     unit off: its refinement fields are 0. Then the template is loaded with REG_WRITE packets (0xE
        //     TADDR = 0, 0xF TDATA x 12, entries 12 .. 255 stay 0 from power-up) and the unit enabled (0xD:
        //     EN, H = 1, B = 1); a TRACK line (A = 4 >= K = 3, N = 10 pixels p_i = 15000 + 4i + 1: four DAC codes
        //     averaged, D = 2) must carry P, k* and F, G at k* as the SPEC's sums give them (computed here from
        //     the template and the pixels; |F| > 2^32 so the top words carry bits), and a line with A = 2 < K
        //     must come back unrefined (rok 0, zero fields). The check word of every RESULT was verified by the
        //     decoder (n_chk_bad).
        for (k = 0; k < NBP + 4 + NMX; k = k + 1) begin
            check(r_rok[k] == 1'b0 && r_rk[k] == 5'd0 && r_rp[k] == 28'd0 && r_rf[k] == 40'd0 && r_rg[k] == 40'd0,
                  "refinement off: zero refinement fields");
        end
        for (i = 0; i < 12; i = i + 1) begin
            tf[i] = 32767 - 100 * i;
            tg[i] = -32768 + 50 * i;
        end
        send_reg(4'hE, 32'd0);
        for (i = 0; i < 12; i = i + 1) send_reg(4'hF, {tg[i][15:0], tf[i][15:0]});
        send_reg(4'hD, 32'd1 | (32'd1 << 1) | (32'd1 << 5));
        send_task(28'd15000 << 14, 28'd0, 28'd1 << 14, 28'd0, 15'd10, 4'd2, 16'd2, 14'd0, 8'hE1, M_TRACK, 1'b0);
        send_task(28'd15000 << 14, 28'd0, 28'd1 << 14, 28'd0, 15'd10, 4'd1, 16'd2, 14'd0, 8'hE2, M_TRACK, 1'b0);
        wait_for(0, NBP + 6 + NMX, 5000);
        begin : refine_check
            integer kk, jj, pi, best_k;
            reg signed [47:0] fk, gk, best_f, best_g;
            reg [27:0] psum;
            psum = 0;
            for (i = 0; i < 10; i = i + 1) psum = psum + 15000 + 4 * i + 1;
            best_k = 0; best_f = 0; best_g = 0;
            for (kk = -1; kk <= 1; kk = kk + 1) begin
                fk = 0; gk = 0;
                for (i = 0; i < 10; i = i + 1) begin
                    pi = 15000 + 4 * i + 1;
                    jj = i - 1 - kk;
                    if (jj >= 0 && jj < 12) begin
                        fk = fk + pi * tf[jj];
                        gk = gk + pi * tg[jj];
                    end
                end
                if (kk == -1 || fk > best_f) begin
                    best_k = kk; best_f = fk; best_g = gk;
                end
            end
            k = NBP + 4 + NMX;
            check(r_id[k] == 8'hE1 && r_rok[k] == 1'b1, "refined line: rok = 1");
            check(r_rk[k] == best_k[4:0] && r_rp[k] == psum, "refined line: k* and P as the SPEC's sums");
            check(r_rf[k] == best_f[39:0] && r_rg[k] == best_g[39:0], "refined line: F and G at k*");
            check(best_f > 48'sh1_0000_0000 && best_g < -48'sh1_0000_0000, "refinement test sums exceed 32 bits");
            check(r_id[k + 1] == 8'hE2 && r_rok[k + 1] == 1'b0 && r_rk[k + 1] == 5'd0 && r_rp[k + 1] == 28'd0 &&
                  r_rf[k + 1] == 40'd0 && r_rg[k + 1] == 40'd0 && r_count[k + 1] == 15'd10,
                  "A < K: not refined, zero fields, CoG record as always");
        end
        check(n_chk_bad == 0 && n_rsv_bad == 0, "every RESULT check word and reserved bit right");

        repeat (400) @(posedge clk1);   // let the PHY commit the last short packet
        check(fx.errors == 0, "no FX2 protocol violation");
        check(fx.ep2_rd == fx.ep2_wr, "every host word consumed");
        check(fx.ep6_rd == fx.ep6_wr && fx.ep6_commit == fx.ep6_wr && plen == 0,
              "every FPGA word committed and read, no partial packet");
        check(fx.commits > 0, "short packets committed with PKTEND");
        check(n_bad == 0 && n_pix == 8 + 32 * NMX + 64 + 16 && n_res == NBP + 6 + NMX && n_stat == 2, "packet counts");
        check(pe_exact > 0, "PKTEND idle gap measured at least once with the bus left on EP6");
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
