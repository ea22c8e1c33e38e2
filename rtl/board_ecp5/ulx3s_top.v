// ulx3s_top: board top of the SEM scan generator for the Radiona ULX3S (Lattice ECP5 LFE5U-85F-6BG381C, CABGA381;
// the 12F/25F/45F boards have the same pinout) with an analog add-on board on the GPIO headers J1/J2 (two
// parallel 14-bit DACs, one parallel 14-bit ADC, 25 MSps). The second board target beside xem3010_top; it exists
// because the ECP5 has an open place-and-route flow (Yosys synth_ecp5, nextpnr-ecp5, ecppack: make bitstream
// BOARD=ecp5). Details: rtl/board_ecp5/README.md; pins: rtl/board_ecp5/ulx3s.lpf.
//
// * Clock: the board's 25 MHz oscillator (ball G2) is the sample clock itself, on a global net; no PLL (the core
//   runs at 25 MHz and nothing here needs another frequency). One clock domain: the DAC latch clock and the ADC
//   encode clock are forwarded copies (ecp5_clk_fwd, ODDRX1F I/O DDR registers).
// * Reset (board_rst_sync, shared with the XEM3010 top): the PWR button btn[0] (active low), asserted
//   asynchronously, released synchronously; also asserted after configuration.
// * DAC / ADC pins: one register stage each way, as on the XEM3010: PIN_LATENCY = 2 cycles in the DAC -> ADC loop
//   (the STATUS packet reports it). The DACs latch on the rising edge of dac_clk_o (the inverted clock, mid-way
//   between two data changes); the ADC samples on the rising edge of adc_clk_o.
// * Host link: the board's FT231X USB-UART (uart_phy: 16-bit words as two bytes, 1 Mbaud by default) carrying the
//   XEM3010's word protocol unchanged (rtl/board/board_core.v: host_rx, scan_core, host_tx, shared with the
//   XEM3010 top). STATUS p6 counts the words host_rx discarded plus the words the UART lost (receive FIFO
//   overrun, framing errors), saturating.
// * LEDs (active high): 0 heartbeat, 1 host link lost a word, 2 busy, 3 reset, 7..4 err[3:0].
`default_nettype none
`timescale 1ns/1ps

module ulx3s_top #(
    // scan_core task FIFO depth, a power of two in 2 .. 64.
    parameter TASK_DEPTH   = 4,
    // scan_core result FIFO depth, a power of two in 2 .. 64.
    parameter RES_DEPTH    = 4,
    // scan_core pixel FIFO depth, a power of two in 2 .. 64.
    parameter PIX_DEPTH    = 16,
    // UART clock cycles per bit, 4 .. 65535: 25 = 1 Mbaud at 25 MHz (an exact FT231X baud rate).
    parameter CLKS_PER_BIT = 25,
    // UART receive FIFO depth in words, a power of two in 4 .. 1024 (the host's pacing rule depends on it).
    parameter UART_RX_DEPTH = 64
) (
    // Clock and reset.
    input  wire        clk_25mhz_i,       // 25 MHz oscillator, ball G2
    input  wire        btn_pwr_n_i,       // btn[0] (PWR), 0 = pressed = reset

    output wire [7:0]  led_o,             // LEDs, 1 = lit

    // FT231X USB-UART.
    input  wire        ftdi_txd_i,        // FT231X TXD -> FPGA
    output wire        ftdi_rxd_o,        // FPGA -> FT231X RXD
    input  wire        ftdi_nrts_i,       // FT231X RTS#: 0 = the host side accepts data

    // Analog add-on board on J1/J2 (pin assignment assumed, see ulx3s.lpf).
    output wire [13:0] dac_x_o,           // DAC x code (straight binary), registered
    output wire [13:0] dac_y_o,           // DAC y code (straight binary), registered
    output wire        dac_clk_o,         // DAC latch clock, both DACs (inverted core clock)
    input  wire [13:0] adc_d_i,           // ADC code (straight binary), registered
    output wire        adc_clk_o          // ADC encode clock (core clock phase)
);

    // Register stages between the core and the DAC / ADC pins (one each way).
    localparam PIN_LATENCY = 2;

    // ---------------------------------------------------------------- clock and reset
    wire clk = clk_25mhz_i;   // nextpnr puts the clock input on a global net
    wire rst;                 // synchronous to clk, active high

    board_rst_sync #(
        .STAGES (4)
    ) u_rst (
        .clk_i  (clk),
        .arst_i (~btn_pwr_n_i),
        .rst_o  (rst)
    );

    ecp5_clk_fwd #(.INVERT(1)) u_fwd_dac (.clk_i(clk), .clk_pad_o(dac_clk_o));
    ecp5_clk_fwd #(.INVERT(0)) u_fwd_adc (.clk_i(clk), .clk_pad_o(adc_clk_o));

    // ---------------------------------------------------------------- DAC / ADC pin registers
    wire [13:0] core_dac_x;
    wire [13:0] core_dac_y;
    reg  [13:0] dac_x_q;   // the core's DAC code of the previous cycle
    reg  [13:0] dac_y_q;
    reg  [13:0] adc_q;     // the ADC pins at the previous edge

    always @(posedge clk) begin
        dac_x_q <= core_dac_x;
        dac_y_q <= core_dac_y;
        adc_q   <= adc_d_i;
    end

    assign dac_x_o = dac_x_q;
    assign dac_y_o = dac_y_q;

    // ---------------------------------------------------------------- host link (FT231X UART)
    wire        rx_valid, rx_ready;
    wire [15:0] rx_data;
    wire        tx_valid, tx_ready;
    wire [15:0] tx_data;
    wire [15:0] uart_lost;     // words the UART lost (uart_phy)
    reg  [15:0] link_err_q;    // STATUS p6 (below)

    uart_phy #(
        .CLKS_PER_BIT (CLKS_PER_BIT),
        .RX_DEPTH     (UART_RX_DEPTH)
    ) u_uart (
        .clk_i      (clk),
        .rst_i      (rst),
        .rxd_i      (ftdi_txd_i),
        .txd_o      (ftdi_rxd_o),
        .cts_n_i    (ftdi_nrts_i),
        .rx_valid_o (rx_valid),
        .rx_ready_i (rx_ready),
        .rx_data_o  (rx_data),
        .tx_valid_i (tx_valid),
        .tx_ready_o (tx_ready),
        .tx_data_i  (tx_data),
        .lost_o     (uart_lost)
    );

    // No CAN node on this board (issue 13 part 5 puts it on the XEM3010 only): a CAN_FRAME packet is consumed
    // and dropped, a CAN_STATUS_REQ is answered with an all-zero CAN_STATUS packet (txok 0: nothing was sent).
    wire        can_valid, status_can, status_taken;
    wire [10:0] can_id;
    wire [3:0]  can_dlc;
    wire [63:0] can_data;
    wire        unused_can = &{1'b0, can_valid, can_id, can_dlc, can_data, status_can, status_taken};

    // ---------------------------------------------------------------- host packets and the core (board_core)
    wire        busy;
    wire [3:0]  err;           // sticky flags 3..0 (XFSAT, bit 4, is in STATUS only)
    wire [15:0] host_rx_err;   // host_rx: discarded header words

    board_core #(
        .TASK_DEPTH  (TASK_DEPTH),
        .RES_DEPTH   (RES_DEPTH),
        .PIX_DEPTH   (PIX_DEPTH),
        .PIN_LATENCY (PIN_LATENCY)
    ) u_bc (
        .clk_i           (clk),
        .rst_i           (rst),
        .rx_valid_i      (rx_valid),
        .rx_ready_o      (rx_ready),
        .rx_data_i       (rx_data),
        .tx_valid_o      (tx_valid),
        .tx_ready_i      (tx_ready),
        .tx_data_o       (tx_data),
        .adc_i           (adc_q),
        .dac_x_o         (core_dac_x),
        .dac_y_o         (core_dac_y),
        .busy_o          (busy),
        .err_o           (err),
        .rx_err_o        (host_rx_err),
        .status_rx_err_i (link_err_q),
        .can_valid_o     (can_valid),
        .can_ready_i     (1'b1),
        .can_id_o        (can_id),
        .can_dlc_o       (can_dlc),
        .can_data_o      (can_data),
        .status_can_o    (status_can),
        .status_taken_o  (status_taken),
        .can_state_i     (2'd0),
        .can_tec_i       (9'd0),
        .can_rec_i       (8'd0),
        .can_q_level_i   (4'd0),
        .can_flags_i     (3'd0),
        .can_mode_i      (4'd0),
        .can_txok_i      (16'd0),
        .can_rxok_i      (16'd0),
        .can_ovf_i       (8'd0),
        .can_rej_i       (8'd0),
        .can_arb_i       (8'd0),
        .can_bit_i       (8'd0),
        .can_ack_i       (8'd0),
        .can_stuff_i     (8'd0),
        .can_form_i      (8'd0),
        .can_crc_i       (8'd0),
        .can_busoff_i    (8'd0)
    );

    // STATUS p6: words host_rx discarded + words the UART lost, saturating at 65535 (registered: the sum is
    // read one cycle late, which the STATUS packet cannot tell apart from a word arriving a cycle later).
    wire [16:0] lost_sum = {1'b0, host_rx_err} + {1'b0, uart_lost};
    always @(posedge clk) begin
        link_err_q <= lost_sum[16] ? 16'hFFFF : lost_sum[15:0];
    end

    // ---------------------------------------------------------------- LEDs
    reg  [23:0] beat_q;    // heartbeat divider: bit 23 toggles at 25 MHz / 2^24 = 1.49 Hz
    wire [23:0] beat_d = beat_q + 24'd1;
    reg  [7:0]  led_q;     // LED drive, 1 = lit (registered: no combinational path to the pins)

    always @(posedge clk) begin
        if (rst) begin
            beat_q <= 24'd0;
        end else begin
            beat_q <= beat_d;
        end
        led_q <= {err[3:0], rst, busy, (uart_lost != 16'd0), beat_q[23]};
    end

    assign led_o = led_q;

endmodule

`default_nettype wire
