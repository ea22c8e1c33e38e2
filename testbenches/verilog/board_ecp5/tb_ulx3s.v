// tb_ulx3s: Icarus testbench of the ULX3S board top (make sim-ulx3s).
//
// The host side is a UART model of the FT231X (bytes at the host's own bit time, which may differ from the
// FPGA's); the "analog chain" is a wire from the DAC x pins to the ADC pins, so with the beam delay D set to
// PIN_LATENCY = 2 the pixel values must be the DAC codes of their samples (the same line and the same expected
// values as tb_xem3010). Checked: the STATUS packet; bad-header counting; one TRACK|IMAGE line (every result
// field and every pixel); RTS# flow control (nothing sent while the host holds RTS# high, all of it after);
// receive-FIFO overrun while the FPGA cannot answer: every STATUS request is either answered or counted as lost
// in STATUS p6, none vanishes; an odd byte is realigned by a break (and counted); a host 3 % slow on the bit
// time still works.
`timescale 1ns/1ps

module tb_ulx3s;
    localparam [1:0] M_TRACK = 2'b01;
    localparam [1:0] M_IMAGE = 2'b10;
    localparam CPB = 8;            // FPGA clock cycles per bit
    localparam RXD = 16;           // FPGA receive FIFO depth, words

    reg clk = 1'b0;
    always #20 clk = ~clk;          // 25 MHz

    wire [7:0]  led;
    wire [13:0] dac_x, dac_y, adc_d;
    wire        dac_clk, adc_clk, rxd;
    reg         txd = 1'b1;         // host -> FPGA line
    reg         rts_n = 1'b0;       // host ready to receive

    assign adc_d = dac_x;           // analog chain: ADC code = DAC x code, zero delay

    ulx3s_top #(.CLKS_PER_BIT(CPB), .UART_RX_DEPTH(RXD)) dut (
        .clk_25mhz_i (clk),
        .btn_pwr_n_i (1'b1),
        .led_o       (led),
        .ftdi_txd_i  (txd),
        .ftdi_rxd_o  (rxd),
        .ftdi_nrts_i (rts_n),
        .dac_x_o     (dac_x),
        .dac_y_o     (dac_y),
        .dac_clk_o   (dac_clk),
        .adc_d_i     (adc_d),
        .adc_clk_o   (adc_clk)
    );

    integer fails = 0;
    task check(input cond, input [8*72-1:0] what);
        begin
            if (!cond) begin
                fails = fails + 1;
                $display("%t FAIL: %0s", $time, what);
            end
        end
    endtask

    // ------------------------------------------------------------------------------------------ host -> FPGA
    real bit_ns = CPB * 40.0;       // the host's bit time (changed in test 6)
    task send_byte(input [7:0] b);
        integer k;
        begin
            txd = 1'b0;
            #(bit_ns);
            for (k = 0; k < 8; k = k + 1) begin
                txd = b[k];
                #(bit_ns);
            end
            txd = 1'b1;
            #(bit_ns);
        end
    endtask
    task send_word(input [15:0] w);
        begin
            send_byte(w[7:0]);
            send_byte(w[15:8]);
        end
    endtask
    task send_break;
        begin
            txd = 1'b0;
            #(bit_ns * 12);
            txd = 1'b1;
            #(bit_ns * 2);
        end
    endtask

    // ------------------------------------------------------------------------------------------ shared
    // The packet tasks, the decoder (results kept in a ring of 8, pixels of 64) and wait_for, as in tb_xem3010.
    wire hp_clk = clk;
    localparam HP_NRES = 8;
    localparam HP_NPIX = 64;
`include "host_packets.vh"

    // ------------------------------------------------------------------------------------------ FPGA -> host
    integer     n_bytes = 0, n_frame_err = 0;

    // UART receiver of the host, at the FPGA's nominal bit time (the FPGA's bit time is exact).
    reg [7:0]  rb;
    reg [7:0]  lo_byte;
    reg        have_lo = 1'b0;
    integer    j;
    always @(negedge rxd) begin
        #(CPB * 40.0 * 1.5);
        for (j = 0; j < 8; j = j + 1) begin
            rb[j] = rxd;
            if (j < 7) #(CPB * 40.0);
        end
        #(CPB * 40.0);
        if (rxd !== 1'b1) begin
            n_frame_err = n_frame_err + 1;
            $display("%t FAIL: stop bit from the FPGA is not 1", $time);
        end
        n_bytes = n_bytes + 1;
        if (!have_lo) begin
            lo_byte = rb;
            have_lo = 1'b1;
        end else begin
            have_lo = 1'b0;
            take_word({rb, lo_byte});
        end
    end


    // ---------------------------------------------------------------------------------------------- sequence
    localparam NREQ = RXD + 8;      // STATUS requests sent while the FPGA cannot answer
    integer i, before, lost, answered;
    initial begin
        if ($test$plusargs("vcd")) begin
            $dumpfile("build/hw/tb_ulx3s.vcd");
            $dumpvars(0, tb_ulx3s);
        end
        repeat (20) @(posedge clk);

        // 1. STATUS after reset.
        send_word(16'hA300);
        wait_for(2, 1, 3000);
        check(s_word[0] == 16'hA300, "STATUS header / sequence 0");
        check(s_word[1] == 16'h0000, "STATUS idle, no errors, D = 0");
        check(s_word[7] == 16'd0, "STATUS nothing lost or discarded yet");
        check(s_word[8] == {8'd2, 8'd2}, "STATUS pin latency 2, protocol version 2");

        // 2. A bad header (discarded, counted), D = 2, one TRACK|IMAGE line: x = 100.0 .. 107.0, A = 1, T = 103.
        send_word(16'h1234);
        send_word(16'hA203); send_word(16'h0000); send_word(16'h0000); send_word(16'h0002);
        send_task(28'd100 << 14, 28'd200 << 14, 28'd1 << 14, 28'd0, 15'd8, 4'd0, 16'd2, 14'd103, 8'h42,
                  M_TRACK | M_IMAGE, 1'b0);
        wait_for(0, 1, 20000);
        wait_for(1, 8, 20000);
        check(r_id[0] == 8'h42 && r_count[0] == 15'd8, "result id / count");
        check(r_pmin[0] == 14'd100 && r_pmax[0] == 14'd107, "result pmin / pmax (pixels = DAC codes, D = 2)");
        check(r_sv[0] == 32'd10 && r_sw[0] == 48'd60, "result sv = 10, sw = 60");
        check(r_nabove[0] == 15'd4 && r_flags[0] == 4'd0, "result nabove = 4, flags = 0");
        for (i = 0; i < 8; i = i + 1) begin
            check(p_id[i] == 8'h42 && p_index[i] == i && p_value[i] == 100 + i && p_last[i] == (i == 7),
                  "pixel id / index / value / last");
        end

        // 3. RTS# flow control: nothing leaves while the host holds RTS# high.
        rts_n = 1'b1;
        before = n_bytes;
        send_word(16'hA300);
        repeat (4000) @(posedge clk);
        check(n_bytes == before, "no byte sent while RTS# is high");
        rts_n = 1'b0;
        wait_for(2, 2, 4000);
        check(s_word[0] == 16'hA301 && s_word[7] == 16'd1, "STATUS after RTS#: sequence 1, one bad header");

        // 4. Receive overrun: NREQ STATUS requests while the FPGA cannot send; each is answered or counted lost.
        rts_n = 1'b1;
        before = n_stat;
        for (i = 0; i < NREQ; i = i + 1) send_word(16'hA300);
        rts_n = 1'b0;
        repeat (NREQ * 9 * 20 * CPB + 2000) @(posedge clk);
        answered = n_stat - before;
        send_word(16'hA300);
        wait_for(2, before + answered + 1, 4000);
        lost = s_word[7] - 1;
        $display("tb_ulx3s: overrun test: %0d requests, %0d answered, %0d counted lost", NREQ, answered, lost);
        check(lost > 0, "overrun: the receive FIFO overflowed (test premise)");
        check(answered + lost == NREQ, "overrun: every request answered or counted, none vanished");
        check(led[1] == 1'b1, "LED 1 shows that the host link lost words");

        // 5. An odd byte breaks the word pairing; a break realigns it (and the dropped byte is counted).
        send_byte(8'h00);
        send_break;
        before = n_stat;
        send_word(16'hA300);
        wait_for(2, before + 1, 4000);
        check(s_word[0][15:8] == 8'hA3 && s_word[7] == lost + 2, "after odd byte + break: STATUS, one more lost");

        // 6. A host 3 % slow on the bit time: a full TASK still gets through.
        bit_ns = CPB * 40.0 * 1.03;
        send_task(28'd500 << 14, 28'd0, 28'd1 << 14, 28'd0, 15'd4, 4'd0, 16'd0, 14'd0, 8'h43, M_TRACK, 1'b0);
        wait_for(0, 2, 20000);
        check(r_id[1] == 8'h43 && r_pmin[1] == 14'd500 && r_pmax[1] == 14'd503, "slow host: result of task 0x43");

        repeat (2000) @(posedge clk);
        check(plen == 0 && !have_lo && n_frame_err == 0, "no partial packet or byte, no framing error");
        $display("tb_ulx3s: %0d bytes from the FPGA, %0d results, %0d pixels, %0d status", n_bytes, n_res, n_pix,
                 n_stat);
        if (fails == 0) begin
            $display("tb_ulx3s: PASS");
        end else begin
            $display("tb_ulx3s: FAIL (%0d checks failed)", fails);
        end
        $finish;
    end

    initial begin
        #50_000_000;
        $display("tb_ulx3s: FAIL (global timeout)");
        $finish;
    end
endmodule
