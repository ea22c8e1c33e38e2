// xem3010_sim: simulation-only wrapper of the XEM3010 board top for the Rust binding (crates/board-sim).
//
// The top's FX2 data bus FD[15:0] is an inout (IOBUF per bit). A Verilated top-level inout is one variable that
// both sides would write, so this wrapper resolves the bus inside the model: the FX2 side drives it with
// fx2_fd_i while SLOE# is low (the FX2's output enable, as fx2_model.v's `fx2_drives = ~sloe_n`, here without
// the 5 ns), and the FPGA's own drive and output enable (xem3010_top's fd_out / fd_oe, read hierarchically) come
// out as plain outputs, so that the Rust FX2 model can capture written words and check for contention. Everything else is the top's own ports, unchanged.
// Clocking needs no sim path here: without `XEM3010_PRIMS, board_clk is its behavioural bypass (clk = clk1_i,
// locked = 1), exactly as under Icarus.
`default_nettype none
`timescale 1ns/1ps

module xem3010_sim #(
    parameter FX2_PKT_WORDS = 256   // as xem3010_top
) (
    // ---- boardls: the ports of u_top.u_bc.u_core (scan_core) for the lockstep check (board_sim::Board::core_ports).
    // core_<input>_i: the input as the core sampled it at the last edge; core_<output>_o: the output after it.
    // The set must equal scan-iface INPUT_PORTS / OUTPUT_PORTS (test core_ports_cover_every_scan_core_port).
    output reg         core_rst_i,
    output reg         core_task_valid_i,
    output reg  [27:0] core_task_x_i,
    output reg  [27:0] core_task_y_i,
    output reg  [27:0] core_task_dx_i,
    output reg  [27:0] core_task_dy_i,
    output reg  [14:0] core_task_n_i,
    output reg  [3:0]  core_task_avg_i,
    output reg  [15:0] core_task_settle_i,
    output reg  [13:0] core_task_thresh_i,
    output reg  [7:0]  core_task_id_i,
    output reg  [1:0]  core_task_mode_i,
    output reg         core_task_cont_i,
    output reg         core_reg_we_i,
    output reg  [3:0]  core_reg_addr_i,
    output reg  [31:0] core_reg_wdata_i,
    output reg  [13:0] core_adc_i,
    output reg         core_res_ready_i,
    output reg         core_pix_ready_i,
    output wire        core_task_ready_o,
    output wire [13:0] core_dac_x_o,
    output wire [13:0] core_dac_y_o,
    output wire        core_res_valid_o,
    output wire [7:0]  core_res_id_o,
    output wire [47:0] core_res_sw_o,
    output wire [31:0] core_res_sv_o,
    output wire [13:0] core_res_pmin_o,
    output wire [13:0] core_res_pmax_o,
    output wire [14:0] core_res_count_o,
    output wire [14:0] core_res_nabove_o,
    output wire [3:0]  core_res_flags_o,
    output wire        core_pix_valid_o,
    output wire [13:0] core_pix_value_o,
    output wire [13:0] core_pix_index_o,
    output wire [7:0]  core_pix_id_o,
    output wire        core_pix_last_o,
    output wire        core_busy_o,
    output wire [4:0]  core_err_o,
    output wire [15:0] core_cnt_sat_o,
    output wire [15:0] core_cnt_pixdrop_o,
    output wire [15:0] core_cnt_badtask_o,
    output wire [15:0] core_cnt_cfgerr_o,
    output wire [15:0] core_cnt_xfsat_o,
    output wire [5:0]  core_delay_o,
    output wire        core_res_rok_o,
    output wire [4:0]  core_res_rk_o,
    output wire [27:0] core_res_rp_o,
    output wire [39:0] core_res_rf_o,
    output wire [39:0] core_res_rg_o,
    // ---- end boardls ports
    input  wire        clk1_i,
    input  wire        button_n_i,
    output wire [7:0]  led_n_o,
    output wire [13:0] dac_x_o,
    output wire [13:0] dac_y_o,
    output wire        dac_clk_o,
    input  wire [13:0] adc_d_i,
    output wire        adc_clk_o,
    output wire        fx2_ifclk_o,
    input  wire [15:0] fx2_fd_i,       // FD as the FX2 drives it (while SLOE# is low)
    output wire [15:0] fpga_fd_o,      // FD as the FPGA drives it
    output wire        fpga_fd_oe_o,   // 1: the FPGA drives FD
    output wire [15:0] fd_bus_o,       // the resolved bus (what both sides see)
    output wire        fx2_slrd_n_o,
    output wire        fx2_slwr_n_o,
    output wire        fx2_sloe_n_o,
    output wire [1:0]  fx2_fifoadr_o,
    output wire        fx2_pktend_n_o,
    input  wire        fx2_flaga_i,
    input  wire        fx2_flagb_i,
    output wire        hi_muxsel_o,
    output wire        can_tx_o,       // CAN transceiver TXD / RXD (the bus model is the caller's)
    input  wire        can_rx_i
);
    wire [15:0] fd;
    assign fd = ~fx2_sloe_n_o ? fx2_fd_i : 16'bz;

    xem3010_top #(
        .FX2_PKT_WORDS (FX2_PKT_WORDS)
    ) u_top (
        .clk1_i         (clk1_i),
        .button_n_i     (button_n_i),
        .led_n_o        (led_n_o),
        .dac_x_o        (dac_x_o),
        .dac_y_o        (dac_y_o),
        .dac_clk_o      (dac_clk_o),
        .adc_d_i        (adc_d_i),
        .adc_clk_o      (adc_clk_o),
        .fx2_ifclk_o    (fx2_ifclk_o),
        .fx2_fd_io      (fd),
        .fx2_slrd_n_o   (fx2_slrd_n_o),
        .fx2_slwr_n_o   (fx2_slwr_n_o),
        .fx2_sloe_n_o   (fx2_sloe_n_o),
        .fx2_fifoadr_o  (fx2_fifoadr_o),
        .fx2_pktend_n_o (fx2_pktend_n_o),
        .fx2_flaga_i    (fx2_flaga_i),
        .fx2_flagb_i    (fx2_flagb_i),
        .hi_muxsel_o    (hi_muxsel_o),
        .can_tx_o       (can_tx_o),
        .can_rx_i       (can_rx_i)
    );

    assign fpga_fd_o    = u_top.fd_out;
    assign fpga_fd_oe_o = u_top.fd_oe;
    assign fd_bus_o     = fd;

    // ---- boardls: scan_core ports, read hierarchically (as fd_out). The inputs are registered on the core's
    // own clock: a nonblocking sample at the edge holds exactly the value the core sampled there, whatever
    // drives it in the top (registers or logic on other registers). The outputs are the core's, after the edge.
    wire core_clk = u_top.clk;
    always @(posedge core_clk) begin
        core_rst_i <= u_top.u_bc.u_core.rst_i;
        core_task_valid_i <= u_top.u_bc.u_core.task_valid_i;
        core_task_x_i <= u_top.u_bc.u_core.task_x_i;
        core_task_y_i <= u_top.u_bc.u_core.task_y_i;
        core_task_dx_i <= u_top.u_bc.u_core.task_dx_i;
        core_task_dy_i <= u_top.u_bc.u_core.task_dy_i;
        core_task_n_i <= u_top.u_bc.u_core.task_n_i;
        core_task_avg_i <= u_top.u_bc.u_core.task_avg_i;
        core_task_settle_i <= u_top.u_bc.u_core.task_settle_i;
        core_task_thresh_i <= u_top.u_bc.u_core.task_thresh_i;
        core_task_id_i <= u_top.u_bc.u_core.task_id_i;
        core_task_mode_i <= u_top.u_bc.u_core.task_mode_i;
        core_task_cont_i <= u_top.u_bc.u_core.task_cont_i;
        core_reg_we_i <= u_top.u_bc.u_core.reg_we_i;
        core_reg_addr_i <= u_top.u_bc.u_core.reg_addr_i;
        core_reg_wdata_i <= u_top.u_bc.u_core.reg_wdata_i;
        core_adc_i <= u_top.u_bc.u_core.adc_i;
        core_res_ready_i <= u_top.u_bc.u_core.res_ready_i;
        core_pix_ready_i <= u_top.u_bc.u_core.pix_ready_i;
    end
    assign core_task_ready_o = u_top.u_bc.u_core.task_ready_o;
    assign core_dac_x_o = u_top.u_bc.u_core.dac_x_o;
    assign core_dac_y_o = u_top.u_bc.u_core.dac_y_o;
    assign core_res_valid_o = u_top.u_bc.u_core.res_valid_o;
    assign core_res_id_o = u_top.u_bc.u_core.res_id_o;
    assign core_res_sw_o = u_top.u_bc.u_core.res_sw_o;
    assign core_res_sv_o = u_top.u_bc.u_core.res_sv_o;
    assign core_res_pmin_o = u_top.u_bc.u_core.res_pmin_o;
    assign core_res_pmax_o = u_top.u_bc.u_core.res_pmax_o;
    assign core_res_count_o = u_top.u_bc.u_core.res_count_o;
    assign core_res_nabove_o = u_top.u_bc.u_core.res_nabove_o;
    assign core_res_flags_o = u_top.u_bc.u_core.res_flags_o;
    assign core_pix_valid_o = u_top.u_bc.u_core.pix_valid_o;
    assign core_pix_value_o = u_top.u_bc.u_core.pix_value_o;
    assign core_pix_index_o = u_top.u_bc.u_core.pix_index_o;
    assign core_pix_id_o = u_top.u_bc.u_core.pix_id_o;
    assign core_pix_last_o = u_top.u_bc.u_core.pix_last_o;
    assign core_busy_o = u_top.u_bc.u_core.busy_o;
    assign core_err_o = u_top.u_bc.u_core.err_o;
    assign core_cnt_sat_o = u_top.u_bc.u_core.cnt_sat_o;
    assign core_cnt_pixdrop_o = u_top.u_bc.u_core.cnt_pixdrop_o;
    assign core_cnt_badtask_o = u_top.u_bc.u_core.cnt_badtask_o;
    assign core_cnt_cfgerr_o = u_top.u_bc.u_core.cnt_cfgerr_o;
    assign core_cnt_xfsat_o = u_top.u_bc.u_core.cnt_xfsat_o;
    assign core_delay_o = u_top.u_bc.u_core.delay_o;
    assign core_res_rok_o = u_top.u_bc.u_core.res_rok_o;
    assign core_res_rk_o = u_top.u_bc.u_core.res_rk_o;
    assign core_res_rp_o = u_top.u_bc.u_core.res_rp_o;
    assign core_res_rf_o = u_top.u_bc.u_core.res_rf_o;
    assign core_res_rg_o = u_top.u_bc.u_core.res_rg_o;
    // ---- end boardls
endmodule

`default_nettype wire
