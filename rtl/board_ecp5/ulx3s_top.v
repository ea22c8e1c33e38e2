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
//   XEM3010's word protocol unchanged (host_rx / host_tx from rtl/board). STATUS p6 counts the words host_rx
//   discarded plus the words the UART lost (receive FIFO overrun, framing errors), saturating.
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

    wire        task_valid, task_ready;
    wire [27:0] task_x, task_y, task_dx, task_dy;
    wire [14:0] task_n;
    wire [3:0]  task_avg;
    wire [15:0] task_settle;
    wire [13:0] task_thresh;
    wire [7:0]  task_id;
    wire [1:0]  task_mode;
    wire        task_cont;
    wire        reg_we;
    wire [3:0]  reg_addr;
    wire [31:0] reg_wdata;
    wire        status_req, status_ack;
    wire [15:0] host_rx_err;   // host_rx: discarded header words

    host_rx u_host_rx (
        .clk_i         (clk),
        .rst_i         (rst),
        .rx_valid_i    (rx_valid),
        .rx_ready_o    (rx_ready),
        .rx_data_i     (rx_data),
        .task_valid_o  (task_valid),
        .task_ready_i  (task_ready),
        .task_x_o      (task_x),
        .task_y_o      (task_y),
        .task_dx_o     (task_dx),
        .task_dy_o     (task_dy),
        .task_n_o      (task_n),
        .task_avg_o    (task_avg),
        .task_settle_o (task_settle),
        .task_thresh_o (task_thresh),
        .task_id_o     (task_id),
        .task_mode_o   (task_mode),
        .task_cont_o   (task_cont),
        .reg_we_o      (reg_we),
        .reg_addr_o    (reg_addr),
        .reg_wdata_o   (reg_wdata),
        .status_req_o  (status_req),
        .status_ack_i  (status_ack),
        .err_cnt_o     (host_rx_err),
        .can_valid_o   (can_valid),
        .can_ready_i   (1'b1),
        .can_id_o      (can_id),
        .can_dlc_o     (can_dlc),
        .can_data_o    (can_data),
        .status_can_o  (status_can)
    );

    // No CAN node on this board (issue 13 part 5 puts it on the XEM3010 only): a CAN_FRAME packet is consumed
    // and dropped, a CAN_STATUS_REQ is answered with an all-zero CAN_STATUS packet (txok 0: nothing was sent).
    wire        can_valid, status_can;
    wire [10:0] can_id;
    wire [3:0]  can_dlc;
    wire [63:0] can_data;
    wire        unused_can = &{1'b0, can_valid, can_id, can_dlc, can_data};

    // ---------------------------------------------------------------- scan core
    wire        res_valid, res_ready;
    wire [7:0]  res_id;
    wire [47:0] res_sw;
    wire [31:0] res_sv;
    wire [13:0] res_pmin, res_pmax;
    wire [14:0] res_count, res_nabove;
    wire [3:0]  res_flags;
    wire        pix_valid, pix_ready;
    wire [13:0] pix_value, pix_index;
    wire [7:0]  pix_id;
    wire        pix_last;
    wire        busy;
    wire [4:0]  err;         // err[4]: XFSAT (SPEC.md section 12)
    wire [15:0] cnt_sat, cnt_pixdrop, cnt_badtask, cnt_cfgerr, cnt_xfsat;
    wire [5:0]  delay;

    wire        unused_res_rok;
    wire [4:0]  unused_res_rk;
    wire [27:0] unused_res_rp;
    wire [39:0] unused_res_rf, unused_res_rg;

    scan_core #(
        .TASK_DEPTH (TASK_DEPTH),
        .RES_DEPTH  (RES_DEPTH),
        .PIX_DEPTH  (PIX_DEPTH)
    ) u_core (
        .clk_i         (clk),
        .rst_i         (rst),
        .task_valid_i  (task_valid),
        .task_ready_o  (task_ready),
        .task_x_i      (task_x),
        .task_y_i      (task_y),
        .task_dx_i     (task_dx),
        .task_dy_i     (task_dy),
        .task_n_i      (task_n),
        .task_avg_i    (task_avg),
        .task_settle_i (task_settle),
        .task_thresh_i (task_thresh),
        .task_id_i     (task_id),
        .task_mode_i   (task_mode),
        .task_cont_i   (task_cont),
        .reg_we_i      (reg_we),
        .reg_addr_i    (reg_addr),
        .reg_wdata_i   (reg_wdata),
        .adc_i         (adc_q),
        .dac_x_o       (core_dac_x),
        .dac_y_o       (core_dac_y),
        .res_valid_o   (res_valid),
        .res_ready_i   (res_ready),
        .res_id_o      (res_id),
        .res_sw_o      (res_sw),
        .res_sv_o      (res_sv),
        .res_pmin_o    (res_pmin),
        .res_pmax_o    (res_pmax),
        .res_count_o   (res_count),
        .res_nabove_o  (res_nabove),
        .res_flags_o   (res_flags),
        // Refinement fields (SPEC section 14): not yet carried by the host protocol.
        .res_rok_o     (unused_res_rok),
        .res_rk_o      (unused_res_rk),
        .res_rp_o      (unused_res_rp),
        .res_rf_o      (unused_res_rf),
        .res_rg_o      (unused_res_rg),
        .pix_valid_o   (pix_valid),
        .pix_ready_i   (pix_ready),
        .pix_value_o   (pix_value),
        .pix_index_o   (pix_index),
        .pix_id_o      (pix_id),
        .pix_last_o    (pix_last),
        .busy_o        (busy),
        .err_o         (err),
        .cnt_sat_o     (cnt_sat),
        .cnt_pixdrop_o (cnt_pixdrop),
        .cnt_badtask_o (cnt_badtask),
        .cnt_cfgerr_o  (cnt_cfgerr),
        .cnt_xfsat_o   (cnt_xfsat),
        .delay_o       (delay)
    );

    host_tx #(
        .PIN_LATENCY (PIN_LATENCY)
    ) u_host_tx (
        .clk_i         (clk),
        .rst_i         (rst),
        .res_valid_i   (res_valid),
        .res_ready_o   (res_ready),
        .res_id_i      (res_id),
        .res_sw_i      (res_sw),
        .res_sv_i      (res_sv),
        .res_pmin_i    (res_pmin),
        .res_pmax_i    (res_pmax),
        .res_count_i   (res_count),
        .res_nabove_i  (res_nabove),
        .res_flags_i   (res_flags),
        .pix_valid_i   (pix_valid),
        .pix_ready_o   (pix_ready),
        .pix_value_i   (pix_value),
        .pix_index_i   (pix_index),
        .pix_id_i      (pix_id),
        .pix_last_i    (pix_last),
        .status_req_i  (status_req),
        .status_ack_o  (status_ack),
        .busy_i        (busy),
        .err_i         (err),
        .cnt_sat_i     (cnt_sat),
        .cnt_pixdrop_i (cnt_pixdrop),
        .cnt_badtask_i (cnt_badtask),
        .cnt_cfgerr_i  (cnt_cfgerr),
        .cnt_xfsat_i   (cnt_xfsat),
        .delay_i       (delay),
        .rx_err_i      (link_err_q),
        .status_can_i  (status_can),
        .can_state_i   (2'd0),
        .can_tec_i     (9'd0),
        .can_rec_i     (8'd0),
        .can_q_level_i (4'd0),
        .can_flags_i   (3'd0),
        .can_mode_i    (4'd0),
        .can_txok_i    (16'd0),
        .can_rxok_i    (16'd0),
        .can_ovf_i     (8'd0),
        .can_rej_i     (8'd0),
        .can_arb_i     (8'd0),
        .can_bit_i     (8'd0),
        .can_ack_i     (8'd0),
        .can_stuff_i   (8'd0),
        .can_form_i    (8'd0),
        .can_crc_i     (8'd0),
        .can_busoff_i  (8'd0),
        .tx_valid_o    (tx_valid),
        .tx_ready_i    (tx_ready),
        .tx_data_o     (tx_data)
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
