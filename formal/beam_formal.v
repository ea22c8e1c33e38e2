// Formal harness of beam_engine (read by tools/formal.sh with `read -formal`): every input free (any task, any
// credit), reset in the first cycle. Proved: the SCAN_INV_CHECKS block of rtl/beam_engine.v, a position step
// never wraps the 28-bit 14.14 accumulators (it moves in the increment's direction and is the exact sum unless
// that leaves 0 .. 2^28-1, where it saturates).
`default_nettype none

module beam_formal (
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
    input wire        credit_ok_i
);
    wire        task_pop_o, line_start_o, track_start_o, badtask_o, sat_o, idle_o;
    wire [27:0] pos_x_o, pos_y_o;
    wire        tag_valid_o, tag_pfirst_o, tag_plast_o, tag_llast_o, tag_sat_o;
    wire [13:0] tag_idx_o, tag_thresh_o;
    wire [3:0]  tag_avg_o;
    wire [7:0]  tag_id_o;
    wire [1:0]  tag_mode_o;

    beam_engine dut (
        .clk_i(clk_i), .rst_i(rst_i), .task_valid_i(task_valid_i), .task_x_i(task_x_i), .task_y_i(task_y_i),
        .task_dx_i(task_dx_i), .task_dy_i(task_dy_i), .task_n_i(task_n_i), .task_avg_i(task_avg_i),
        .task_settle_i(task_settle_i), .task_thresh_i(task_thresh_i), .task_id_i(task_id_i),
        .task_mode_i(task_mode_i), .task_cont_i(task_cont_i), .credit_ok_i(credit_ok_i),
        .task_pop_o(task_pop_o), .line_start_o(line_start_o), .track_start_o(track_start_o),
        .badtask_o(badtask_o), .sat_o(sat_o), .idle_o(idle_o), .pos_x_o(pos_x_o), .pos_y_o(pos_y_o),
        .tag_valid_o(tag_valid_o), .tag_pfirst_o(tag_pfirst_o), .tag_plast_o(tag_plast_o),
        .tag_llast_o(tag_llast_o), .tag_sat_o(tag_sat_o), .tag_idx_o(tag_idx_o), .tag_avg_o(tag_avg_o),
        .tag_thresh_o(tag_thresh_o), .tag_id_o(tag_id_o), .tag_mode_o(tag_mode_o)
    );

    reg init = 1'b1;
    always @(posedge clk_i) init <= 1'b0;
    always @* if (init) assume (rst_i);

    // A track line starts only with a credit (SPEC section 6): the engine side of the credit invariant.
    always @* if (!init && !rst_i) assert (!track_start_o || credit_ok_i);
endmodule

`default_nettype wire
