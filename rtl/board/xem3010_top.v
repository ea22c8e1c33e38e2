// xem3010_top: board top of the SEM scan generator for the Opal Kelly XEM3010 (Spartan-3 xc3s1000/xc3s1500,
// fg320) with the analog extension board (two parallel 14-bit DACs, one parallel 14-bit ADC, 25 MSps).
//
// What is here (details and the host protocol: rtl/board/README.md; pins and timing: rtl/board/xem3010.ucf):
// * Clocking (board_clk): the 25 MHz sample clock comes straight from the CY22393 PLL output CLK1 (programmed to
//   25 MHz), through IBUFG and a de-skew DCM onto a BUFG. One clock domain for the whole design: the DAC clock,
//   the ADC encode clock and the FX2's IFCLK are forwarded copies of it (board_clk_fwd, IOB DDR registers).
// * Reset (board_rst_sync): push button (active low) or DCM not locked, asserted asynchronously, released
//   synchronously; also asserted after configuration.
// * DAC / ADC pins: every data pin has an IOB register. They add PIN_LATENCY = 2 cycles to the DAC -> ADC loop
//   (one on the way out, one on the way in); the firmware adds them to the beam-delay register D (the STATUS
//   packet reports the figure). The DACs latch on the rising edge of dac_clk_o, which is the inverted clock
//   (mid-way between two data changes); the ADC samples on the rising edge of adc_clk_o (clock phase) and its
//   data are captured at the next rising edge.
// * Host interface: the XEM3010's Cypress FX2 as a 16-bit synchronous slave FIFO (fx2_phy), carrying a
//   word-serial packet protocol (host_rx: tasks, register writes, status requests; host_tx: results with the
//   refinement fields, pixels, status), both with scan_core in board_core (shared with the ULX3S top). This needs FX2 firmware of our own (slave FIFO, EP2 OUT / EP6 IN, external IFCLK); the Opal Kelly
//   FrontPanel firmware and its FPGA-side HDL (okHost & co.) are proprietary netlists that cannot be used in this
//   open flow, so the FrontPanel API does not talk to this design.
// * CAN (issue 13 part 5): the CAN 2.0A position transmitter can_tx (rtl/can/can_tx.v, rtl/CAN_SPEC.md) at its
//   default bit timing (1 Mbit/s at 25 MHz). Its transmit queue is fed by the host's CAN_FRAME packets (host_rx
//   holds a frame until the queue has room: nothing is lost), its state and counters go to the host in a
//   CAN_STATUS packet (on CAN_STATUS_REQ; reading clears the sticky flags). can_tx_o / can_rx_i go to a CAN
//   transceiver (TXD / RXD); can_rx_i is synchronised by two registers.
// * LEDs (active low): 0 heartbeat, 1 clock locked, 2 busy, 3 reset, 7..4 err[3:0] (err[4] XFSAT: STATUS only).
`default_nettype none
`timescale 1ns/1ps

module xem3010_top #(
    // scan_core task FIFO depth, a power of two in 2 .. 64.
    parameter TASK_DEPTH = 4,
    // scan_core result FIFO depth, a power of two in 2 .. 64.
    parameter RES_DEPTH  = 4,
    // scan_core pixel FIFO depth, a power of two in 2 .. 64.
    parameter PIX_DEPTH  = 16,
    // 1: de-skew DCM on the clock input; 0: IBUFG -> BUFG only (board_clk). 0 or 1.
    parameter USE_DCM    = 1,
    // FX2 EP6 packet size in 16-bit words, as the FX2 firmware sets it: 256 (512-byte high-speed bulk packets)
    // or 32 (full speed); a power of two in 2 .. 512 (the testbench uses small packets).
    parameter FX2_PKT_WORDS = 256
) (
    // Clock and reset.
    input  wire        clk1_i,            // 25 MHz from CY22393 output CLK1
    input  wire        button_n_i,        // push button, 0 = pressed = reset

    output wire [7:0]  led_n_o,           // LEDs, 0 = lit

    // Analog extension board (pin assignment assumed, see xem3010.ucf).
    output wire [13:0] dac_x_o,           // DAC x code (straight binary), IOB registers
    output wire [13:0] dac_y_o,           // DAC y code (straight binary), IOB registers
    output wire        dac_clk_o,         // DAC latch clock, both DACs (inverted core clock)
    input  wire [13:0] adc_d_i,           // ADC code (straight binary), IOB registers
    output wire        adc_clk_o,         // ADC encode clock (core clock phase)

    // Cypress FX2 slave FIFO bus.
    output wire        fx2_ifclk_o,       // IFCLK, externally sourced by the FPGA (core clock phase)
    inout  wire [15:0] fx2_fd_io,         // FD[15:0]
    output wire        fx2_slrd_n_o,      // SLRD#
    output wire        fx2_slwr_n_o,      // SLWR#
    output wire        fx2_sloe_n_o,      // SLOE#
    output wire [1:0]  fx2_fifoadr_o,     // FIFOADR[1:0]
    output wire        fx2_pktend_n_o,    // PKTEND#
    input  wire        fx2_flaga_i,       // FLAGA = EP2 empty flag, active low
    input  wire        fx2_flagb_i,       // FLAGB = EP6 full flag, active low
    output wire        hi_muxsel_o,       // XEM3010 host-bus mux select: held 0, as in Opal Kelly's designs

    // CAN transceiver (pins assumed, see xem3010.ucf).
    output wire        can_tx_o,          // TXD, 1 = recessive
    input  wire        can_rx_i           // RXD, 1 = recessive
);

`ifndef SYNTHESIS
    initial begin
        if (USE_DCM != 0 && USE_DCM != 1) begin
            $display("ERROR: xem3010_top: USE_DCM = %0d, legal 0 or 1", USE_DCM);
            $finish;
        end
        // TASK_DEPTH, RES_DEPTH and PIX_DEPTH are checked by scan_core, FX2_PKT_WORDS by fx2_phy.
    end
`endif

    // Register stages between the core and the DAC / ADC pins (one IOB register each way).
    localparam PIN_LATENCY = 2;

    // ---------------------------------------------------------------- clock and reset
    wire clk;          // 25 MHz, global
    wire locked;       // clock stable
    wire rst;          // synchronous to clk, active high

    board_clk #(
        .USE_DCM (USE_DCM)
    ) u_clk (
        .clk_pad_i (clk1_i),
        .dcm_rst_i (1'b0),
        .clk_o     (clk),
        .locked_o  (locked)
    );

    board_rst_sync #(
        .STAGES (4)
    ) u_rst (
        .clk_i  (clk),
        .arst_i (~button_n_i | ~locked),
        .rst_o  (rst)
    );

    board_clk_fwd #(.INVERT(1)) u_fwd_dac   (.clk_i(clk), .clk_pad_o(dac_clk_o));
    board_clk_fwd #(.INVERT(0)) u_fwd_adc   (.clk_i(clk), .clk_pad_o(adc_clk_o));
    board_clk_fwd #(.INVERT(0)) u_fwd_ifclk (.clk_i(clk), .clk_pad_o(fx2_ifclk_o));

    // ---------------------------------------------------------------- DAC / ADC pin registers
    wire [13:0] core_dac_x;
    wire [13:0] core_dac_y;
    reg  [13:0] dac_x_q;   // IOB output registers: the core's DAC code of the previous cycle
    reg  [13:0] dac_y_q;
    reg  [13:0] adc_q;     // IOB input register: the ADC pins at the previous edge

    always @(posedge clk) begin
        dac_x_q <= core_dac_x;
        dac_y_q <= core_dac_y;
        adc_q   <= adc_d_i;
    end

    assign dac_x_o = dac_x_q;
    assign dac_y_o = dac_y_q;

    // ---------------------------------------------------------------- host interface
    wire [15:0] fd_out;
    wire        fd_oe;

    assign fx2_fd_io = fd_oe ? fd_out : 16'bz;   // IOBUF per bit

    wire        rx_valid, rx_ready;
    wire [15:0] rx_data;
    wire        tx_valid, tx_ready;
    wire [15:0] tx_data;

    fx2_phy #(
        .RX_DEPTH    (16),
        .TX_DEPTH    (32),
        .PKT_WORDS   (FX2_PKT_WORDS),
        .PKTEND_IDLE (250),
        .BURST       (32)
    ) u_fx2 (
        .clk_i         (clk),
        .rst_i         (rst),
        .ep2_empty_n_i (fx2_flaga_i),
        .ep6_full_n_i  (fx2_flagb_i),
        .fd_i          (fx2_fd_io),
        .fd_o          (fd_out),
        .fd_oe_o       (fd_oe),
        .slrd_n_o      (fx2_slrd_n_o),
        .slwr_n_o      (fx2_slwr_n_o),
        .sloe_n_o      (fx2_sloe_n_o),
        .fifoadr_o     (fx2_fifoadr_o),
        .pktend_n_o    (fx2_pktend_n_o),
        .rx_valid_o    (rx_valid),
        .rx_ready_i    (rx_ready),
        .rx_data_o     (rx_data),
        .tx_valid_i    (tx_valid),
        .tx_ready_o    (tx_ready),
        .tx_data_i     (tx_data)
    );

    // ---------------------------------------------------------------- host packets and the core (board_core)
    wire        busy;
    wire [3:0]  err;         // sticky flags 3..0 (XFSAT, bit 4, is in STATUS only)
    wire [15:0] rx_err;      // host_rx: discarded header words (STATUS p6)
    wire        status_taken;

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
        .rx_err_o        (rx_err),
        .status_rx_err_i (rx_err),
        .can_valid_o     (can_valid),
        .can_ready_i     (can_ready),
        .can_id_o        (can_id),
        .can_dlc_o       (can_dlc),
        .can_data_o      (can_data),
        .status_can_o    (status_can),
        .status_taken_o  (status_taken),
        .can_state_i     (can_state),
        .can_tec_i       (can_tec),
        .can_rec_i       (can_rec),
        .can_q_level_i   (can_q_level),
        .can_flags_i     (can_flags),
        .can_mode_i      (can_mode),
        .can_txok_i      (can_txok),
        .can_rxok_i      (can_rxok),
        .can_ovf_i       (can_ovf),
        .can_rej_i       (can_rej),
        .can_arb_i       (can_arb),
        .can_bit_i       (can_bit),
        .can_ack_i       (can_ack),
        .can_stuff_i     (can_stuff),
        .can_form_i      (can_form),
        .can_crc_i       (can_crc),
        .can_busoff_i    (can_busoff)
    );

    // ---------------------------------------------------------------- CAN node (issue 13 part 5)
    wire        can_valid, can_ready, status_can;
    wire [10:0] can_id;
    wire [3:0]  can_dlc;
    wire [63:0] can_data;
    wire [1:0]  can_state;
    wire [8:0]  can_tec;
    wire [7:0]  can_rec;
    wire [3:0]  can_q_level;
    wire [2:0]  can_flags;
    wire [3:0]  can_mode;
    wire [15:0] can_txok, can_rxok;
    wire [7:0]  can_ovf, can_rej, can_arb, can_bit, can_ack, can_stuff, can_form, can_crc, can_busoff;
    reg  [1:0]  can_rx_s;   // RXD synchroniser (the transceiver is asynchronous to clk)
    initial can_rx_s = 2'b11;   // power-up (configuration) value: recessive

    always @(posedge clk) begin
        can_rx_s <= {can_rx_s[0], can_rx_i};
    end

    // The queue holds 8 frames (q_level 0 .. 8): a frame is offered until there is room, so q_we never overflows.
    assign can_ready = (can_q_level != 4'd8);

    can_tx u_can (
        .clk_i        (clk),
        .rst_i        (rst),
        .rx_i         (can_rx_s[1]),
        .cfg_we_i     (1'b0),
        .cfg_i        (17'd0),
        .q_we_i       (can_valid & can_ready),
        .q_id_i       (can_id),
        .q_dlc_i      (can_dlc),
        .q_data_i     (can_data),
        .flags_clr_i  (status_taken & status_can),
        .tx_o         (can_tx_o),
        .state_o      (can_state),
        .tec_o        (can_tec),
        .rec_o        (can_rec),
        .q_level_o    (can_q_level),
        .flags_o      (can_flags),
        .ovf_cnt_o    (can_ovf),
        .rej_cnt_o    (can_rej),
        .txok_cnt_o   (can_txok),
        .rxok_cnt_o   (can_rxok),
        .arb_cnt_o    (can_arb),
        .bit_cnt_o    (can_bit),
        .ack_cnt_o    (can_ack),
        .stuff_cnt_o  (can_stuff),
        .form_cnt_o   (can_form),
        .crc_cnt_o    (can_crc),
        .busoff_cnt_o (can_busoff),
        .mode_o       (can_mode)
    );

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
        led_q <= {err[3:0], rst, busy, locked, beat_q[23]};
    end

    assign led_n_o     = ~led_q;
    assign hi_muxsel_o = 1'b0;

endmodule

`default_nettype wire
