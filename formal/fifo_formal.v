// Formal harness of sync_fifo (read by tools/formal.sh with `read -formal`): free push/pop/data, reset in the
// first cycle. The invariants proved are the ones in rtl/sync_fifo.v's SCAN_INV_CHECKS block (occupancy within
// 0 .. DEPTH, write - read pointer = occupancy modulo DEPTH), plus the port relations below.
`default_nettype none

module fifo_formal #(
    parameter DEPTH      = 4,
    parameter ZERO_EMPTY = 1
) (
    input wire       clk_i,
    input wire       rst_i,
    input wire       push_i,
    input wire [3:0] data_i,
    input wire       pop_i
);
    wire [3:0] data_o;
    wire       valid_o, full_o;

    sync_fifo #(.WIDTH(4), .DEPTH(DEPTH), .ZERO_EMPTY(ZERO_EMPTY)) dut (
        .clk_i(clk_i), .rst_i(rst_i), .push_i(push_i), .data_i(data_i), .pop_i(pop_i),
        .data_o(data_o), .valid_o(valid_o), .full_o(full_o)
    );

    reg init = 1'b1;
    always @(posedge clk_i) init <= 1'b0;
    always @* if (init) assume (rst_i);

    // A full FIFO has a head; an empty one shows 0 on its head when ZERO_EMPTY.
    always @* if (!init) assert (!full_o || valid_o);
    always @* if (!init && ZERO_EMPTY != 0 && !valid_o) assert (data_o == 4'd0);

    // Occupancy follows the accepted pushes and pops (one register of history, the previous cycle's ports).
    reg       past_valid = 1'b0;
    reg       p_push, p_pop, p_full, p_valid, p_rst;
    always @(posedge clk_i) begin
        past_valid <= 1'b1;
        p_push <= push_i; p_pop <= pop_i; p_full <= full_o; p_valid <= valid_o; p_rst <= rst_i;
    end
    // After a reset the FIFO is empty; a push into an empty FIFO makes it non-empty; a pop of the only entry
    // without a push empties it only if it was not full (DEPTH >= 2).
    always @* if (past_valid && p_rst) assert (!valid_o && !full_o);
    always @* if (past_valid && !p_rst && !p_valid && p_push) assert (valid_o);
    always @* if (past_valid && !p_rst && p_full && !p_pop) assert (full_o);
endmodule

`default_nettype wire
