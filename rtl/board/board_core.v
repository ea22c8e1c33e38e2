// board_core: the part both board tops share (review finding D1): the host packet decoder host_rx, the scan
// core scan_core and the packet encoder host_tx, wired as rtl/board/README.md ("Word protocol") describes.
// Used by xem3010_top (FX2 slave FIFO, CAN node) and rtl/board_ecp5/ulx3s_top (UART, no CAN node); the tops
// keep what differs: the PHY of the host link, clocking, reset, the pin registers, the CAN node, the LEDs.
//
// * Word streams: rx_* (host -> FPGA words, valid/ready) from the PHY, tx_* (FPGA -> host words) to it.
// * STATUS p6: status_rx_err_i, what the top reports as lost host words (xem3010: rx_err_o itself, the words
//   host_rx discarded; ulx3s: that plus the words its UART lost).
// * CAN: host_rx's decoded CAN_FRAME (can_*_o, held until can_ready_i) and the CAN node snapshot that host_tx
//   sends for a CAN_STATUS_REQ (can_*_i; a top without a node ties them to 0). status_taken_o pulses at the
//   edge a STATUS or CAN_STATUS request is taken; status_can_o tells which (the node's sticky-flag clear).
// * The result record carries the refinement fields (SPEC.md section 14) to host_tx: the RESULT packet holds
//   them, so synthesis keeps the refinement unit.
`default_nettype none
`timescale 1ns/1ps

module board_core #(
    // scan_core task FIFO depth, a power of two in 2 .. 64 (checked by scan_core).
    parameter TASK_DEPTH  = 4,
    // scan_core result FIFO depth, a power of two in 2 .. 64.
    parameter RES_DEPTH   = 4,
    // scan_core pixel FIFO depth, a power of two in 2 .. 64.
    parameter PIX_DEPTH   = 16,
    // Register stages between the core and the DAC / ADC pins in the top, 0 .. 255 (STATUS p7, host_tx).
    parameter PIN_LATENCY = 2
) (
    input  wire        clk_i,
    input  wire        rst_i,            // synchronous, active high

    // Host link word streams (the top's PHY).
    input  wire        rx_valid_i,
    output wire        rx_ready_o,
    input  wire [15:0] rx_data_i,
    output wire        tx_valid_o,
    input  wire        tx_ready_i,
    output wire [15:0] tx_data_o,

    // Converters, through the top's pin registers.
    input  wire [13:0] adc_i,
    output wire [13:0] dac_x_o,
    output wire [13:0] dac_y_o,

    // Core state for the top (LEDs): busy, sticky flags 3..0 (SAT, PIXDROP, BADTASK, CFGERR; XFSAT, bit 4,
    // is shown in STATUS only).
    output wire        busy_o,
    output wire [3:0]  err_o,

    // Lost host words: host_rx's bad-header count out, STATUS p6 in.
    output wire [15:0] rx_err_o,
    input  wire [15:0] status_rx_err_i,

    // CAN frames from the host and the CAN node snapshot for CAN_STATUS.
    output wire        can_valid_o,
    input  wire        can_ready_i,
    output wire [10:0] can_id_o,
    output wire [3:0]  can_dlc_o,
    output wire [63:0] can_data_o,
    output wire        status_can_o,
    output wire        status_taken_o,
    input  wire [1:0]  can_state_i,
    input  wire [8:0]  can_tec_i,
    input  wire [7:0]  can_rec_i,
    input  wire [3:0]  can_q_level_i,
    input  wire [2:0]  can_flags_i,
    input  wire [3:0]  can_mode_i,
    input  wire [15:0] can_txok_i,
    input  wire [15:0] can_rxok_i,
    input  wire [7:0]  can_ovf_i,
    input  wire [7:0]  can_rej_i,
    input  wire [7:0]  can_arb_i,
    input  wire [7:0]  can_bit_i,
    input  wire [7:0]  can_ack_i,
    input  wire [7:0]  can_stuff_i,
    input  wire [7:0]  can_form_i,
    input  wire [7:0]  can_crc_i,
    input  wire [7:0]  can_busoff_i
);

    // ---------------------------------------------------------------- host -> FPGA packets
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

    host_rx u_host_rx (
        .clk_i         (clk_i),
        .rst_i         (rst_i),
        .rx_valid_i    (rx_valid_i),
        .rx_ready_o    (rx_ready_o),
        .rx_data_i     (rx_data_i),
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
        .err_cnt_o     (rx_err_o),
        .can_valid_o   (can_valid_o),
        .can_ready_i   (can_ready_i),
        .can_id_o      (can_id_o),
        .can_dlc_o     (can_dlc_o),
        .can_data_o    (can_data_o),
        .status_can_o  (status_can_o)
    );

    assign status_taken_o = status_req & status_ack;

    // ---------------------------------------------------------------- scan core
    wire        res_valid, res_ready;
    wire [7:0]  res_id;
    wire [47:0] res_sw;
    wire [31:0] res_sv;
    wire [13:0] res_pmin, res_pmax;
    wire [14:0] res_count, res_nabove;
    wire [3:0]  res_flags;
    wire        res_rok;
    wire [4:0]  res_rk;
    wire [27:0] res_rp;
    wire [39:0] res_rf, res_rg;
    wire        pix_valid, pix_ready;
    wire [13:0] pix_value, pix_index;
    wire [7:0]  pix_id;
    wire        pix_last;
    wire [4:0]  err;         // err[4]: XFSAT (SPEC.md section 12)
    wire [15:0] cnt_sat, cnt_pixdrop, cnt_badtask, cnt_cfgerr, cnt_xfsat;
    wire [5:0]  delay;

    assign err_o = err[3:0];

    scan_core #(
        .TASK_DEPTH (TASK_DEPTH),
        .RES_DEPTH  (RES_DEPTH),
        .PIX_DEPTH  (PIX_DEPTH)
    ) u_core (
        .clk_i         (clk_i),
        .rst_i         (rst_i),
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
        .adc_i         (adc_i),
        .dac_x_o       (dac_x_o),
        .dac_y_o       (dac_y_o),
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
        .res_rok_o     (res_rok),
        .res_rk_o      (res_rk),
        .res_rp_o      (res_rp),
        .res_rf_o      (res_rf),
        .res_rg_o      (res_rg),
        .pix_valid_o   (pix_valid),
        .pix_ready_i   (pix_ready),
        .pix_value_o   (pix_value),
        .pix_index_o   (pix_index),
        .pix_id_o      (pix_id),
        .pix_last_o    (pix_last),
        .busy_o        (busy_o),
        .err_o         (err),
        .cnt_sat_o     (cnt_sat),
        .cnt_pixdrop_o (cnt_pixdrop),
        .cnt_badtask_o (cnt_badtask),
        .cnt_cfgerr_o  (cnt_cfgerr),
        .cnt_xfsat_o   (cnt_xfsat),
        .delay_o       (delay)
    );

    // ---------------------------------------------------------------- FPGA -> host packets
    host_tx #(
        .PIN_LATENCY (PIN_LATENCY)
    ) u_host_tx (
        .clk_i         (clk_i),
        .rst_i         (rst_i),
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
        .res_rok_i     (res_rok),
        .res_rk_i      (res_rk),
        .res_rp_i      (res_rp),
        .res_rf_i      (res_rf),
        .res_rg_i      (res_rg),
        .pix_valid_i   (pix_valid),
        .pix_ready_o   (pix_ready),
        .pix_value_i   (pix_value),
        .pix_index_i   (pix_index),
        .pix_id_i      (pix_id),
        .pix_last_i    (pix_last),
        .status_req_i  (status_req),
        .status_ack_o  (status_ack),
        .busy_i        (busy_o),
        .err_i         (err),
        .cnt_sat_i     (cnt_sat),
        .cnt_pixdrop_i (cnt_pixdrop),
        .cnt_badtask_i (cnt_badtask),
        .cnt_cfgerr_i  (cnt_cfgerr),
        .cnt_xfsat_i   (cnt_xfsat),
        .delay_i       (delay),
        .rx_err_i      (status_rx_err_i),
        .status_can_i  (status_can_o),
        .can_state_i   (can_state_i),
        .can_tec_i     (can_tec_i),
        .can_rec_i     (can_rec_i),
        .can_q_level_i (can_q_level_i),
        .can_flags_i   (can_flags_i),
        .can_mode_i    (can_mode_i),
        .can_txok_i    (can_txok_i),
        .can_rxok_i    (can_rxok_i),
        .can_ovf_i     (can_ovf_i),
        .can_rej_i     (can_rej_i),
        .can_arb_i     (can_arb_i),
        .can_bit_i     (can_bit_i),
        .can_ack_i     (can_ack_i),
        .can_stuff_i   (can_stuff_i),
        .can_form_i    (can_form_i),
        .can_crc_i     (can_crc_i),
        .can_busoff_i  (can_busoff_i),
        .tx_valid_o    (tx_valid_o),
        .tx_ready_i    (tx_ready_i),
        .tx_data_o     (tx_data_o)
    );

endmodule

`default_nettype wire
