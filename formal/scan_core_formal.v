// Formal harness of the whole scan_core (read by tools/formal.sh with `read -formal`): every input free, reset
// in the first cycle, FIFO depths set by tools/formal.sh (2 by default, so that credits and FIFOs fill within a
// few cycles). Checked: every SCAN_INV_CHECKS block of rtl/*.v -- the result credit (a record never finds the
// result FIFO full; the credit counter within 0 .. RES_DEPTH, no wrap either way), the lines-in-flight
// counter, each FIFO's occupancy and pointers, the position steps and the pixel / s_v / s_w accumulators
// never wrapping.
`default_nettype none

module scan_core_formal #(
    parameter TASK_DEPTH = 2,
    parameter RES_DEPTH  = 2,
    parameter PIX_DEPTH  = 2
) (
    input wire        clk_i,
    input wire        rst_i,
    input wire        task_valid_i,
    input wire [27:0] task_x_i,
    input wire [27:0] task_y_i,
    input wire [27:0] task_dx_i,
    input wire [27:0] task_dy_i,
    input wire [14:0] task_n_i,
    input wire [3:0]  task_avg_i,
    input wire [15:0] task_settle_i,
    input wire [13:0] task_thresh_i,
    input wire [7:0]  task_id_i,
    input wire [1:0]  task_mode_i,
    input wire        task_cont_i,
    input wire        reg_we_i,
    input wire [3:0]  reg_addr_i,
    input wire [31:0] reg_wdata_i,
    input wire [13:0] adc_i,
    input wire        res_ready_i,
    input wire        pix_ready_i
);
    wire        task_ready_o, res_valid_o, pix_valid_o, pix_last_o, busy_o;
    wire [13:0] dac_x_o, dac_y_o, res_pmin_o, res_pmax_o, pix_value_o, pix_index_o;
    wire [7:0]  res_id_o, pix_id_o;
    wire [47:0] res_sw_o;
    wire [31:0] res_sv_o;
    wire [14:0] res_count_o, res_nabove_o;
    wire [3:0]  res_flags_o;
    wire [4:0]  err_o;
    wire [15:0] cnt_sat_o, cnt_pixdrop_o, cnt_badtask_o, cnt_cfgerr_o, cnt_xfsat_o;
    wire [5:0]  delay_o;

    scan_core #(.TASK_DEPTH(TASK_DEPTH), .RES_DEPTH(RES_DEPTH), .PIX_DEPTH(PIX_DEPTH)) dut (
        .clk_i(clk_i), .rst_i(rst_i), .task_valid_i(task_valid_i), .task_ready_o(task_ready_o),
        .task_x_i(task_x_i), .task_y_i(task_y_i), .task_dx_i(task_dx_i), .task_dy_i(task_dy_i),
        .task_n_i(task_n_i), .task_avg_i(task_avg_i), .task_settle_i(task_settle_i),
        .task_thresh_i(task_thresh_i), .task_id_i(task_id_i), .task_mode_i(task_mode_i),
        .task_cont_i(task_cont_i), .reg_we_i(reg_we_i), .reg_addr_i(reg_addr_i), .reg_wdata_i(reg_wdata_i),
        .adc_i(adc_i), .dac_x_o(dac_x_o), .dac_y_o(dac_y_o), .res_valid_o(res_valid_o),
        .res_ready_i(res_ready_i), .res_id_o(res_id_o), .res_sw_o(res_sw_o), .res_sv_o(res_sv_o),
        .res_pmin_o(res_pmin_o), .res_pmax_o(res_pmax_o), .res_count_o(res_count_o),
        .res_nabove_o(res_nabove_o), .res_flags_o(res_flags_o), .pix_valid_o(pix_valid_o),
        .pix_ready_i(pix_ready_i), .pix_value_o(pix_value_o), .pix_index_o(pix_index_o),
        .pix_id_o(pix_id_o), .pix_last_o(pix_last_o), .busy_o(busy_o), .err_o(err_o),
        .cnt_sat_o(cnt_sat_o), .cnt_pixdrop_o(cnt_pixdrop_o), .cnt_badtask_o(cnt_badtask_o),
        .cnt_cfgerr_o(cnt_cfgerr_o), .cnt_xfsat_o(cnt_xfsat_o), .delay_o(delay_o)
    );

    reg init = 1'b1;
    always @(posedge clk_i) init <= 1'b0;
    always @* if (init) assume (rst_i);
endmodule

`default_nettype wire
