// sync_fifo: single-clock first-word-fall-through FIFO.
//
// Used by scan_core for the task, result and pixel streams. The head entry is visible on data_o while valid_o is
// 1 (valid_o = occupancy > 0); pop_i removes it at the edge. A push is performed only if the FIFO is not full
// before the edge: a pop at the same edge does not make room (SPEC.md sections 4 and 6). Push and pop at the same
// edge are both performed. The storage has no reset (it maps to distributed RAM); only pointers and the
// occupancy are reset.
//
// SPEC.md (version 1.3) sections implemented here: 3 (depths, powers of two in 2..64), 4 (task FIFO, task_ready_o
// = occupancy < TASK_DEPTH), 6 (FWFT result and pixel FIFOs; a pop does not make room for a push at the same
// edge), 9 (empty after reset).
`default_nettype none
`timescale 1ns/1ps

module sync_fifo #(
    // Entry width in bits, 1 .. 1024.
    parameter WIDTH      = 8,
    // Number of entries, a power of two in 2 .. 1024.
    parameter DEPTH      = 4,
    // 1: data_o is forced to 0 while the FIFO is empty; 0: data_o is don't-care while empty (saves the masking
    // logic where no one looks at an empty head). 0 or 1.
    parameter ZERO_EMPTY = 1
) (
    input  wire             clk_i,
    input  wire             rst_i,    // synchronous, active high: empties the FIFO
    input  wire             push_i,   // push data_i at this edge (ignored while full_o)
    input  wire [WIDTH-1:0] data_i,
    input  wire             pop_i,    // remove the head at this edge (ignored while !valid_o)
    output wire [WIDTH-1:0] data_o,   // head entry
    output wire             valid_o,  // occupancy > 0
    output wire             full_o    // occupancy == DEPTH
);

    localparam AW = (DEPTH > 1) ? $clog2(DEPTH) : 1;   // pointer width
    localparam [AW-1:0] PTR_ONE  = 1;
    localparam [AW:0]   CNT_ONE  = 1;
    localparam [AW:0]   CNT_FULL = {1'b1, {AW{1'b0}}};   // DEPTH (a power of two), width-exact

`ifndef SYNTHESIS
    /* verilator coverage_off */
    initial begin
        if (WIDTH < 1 || WIDTH > 1024) begin
            $display("ERROR: sync_fifo: WIDTH = %0d, legal 1..1024", WIDTH);
            $finish;
        end
        if (DEPTH < 2 || DEPTH > 1024 || (DEPTH & (DEPTH - 1)) != 0) begin
            $display("ERROR: sync_fifo: DEPTH = %0d, legal: a power of two in 2..1024", DEPTH);
            $finish;
        end
        if (ZERO_EMPTY != 0 && ZERO_EMPTY != 1) begin
            $display("ERROR: sync_fifo: ZERO_EMPTY = %0d, legal 0 or 1", ZERO_EMPTY);
            $finish;
        end
    end
    /* verilator coverage_on */
`endif

    // Storage, no reset. The FIFOs of this design are shallow (<= 64 entries): distributed RAM, not block RAM.
    (* ram_style = "distributed" *)
    reg [WIDTH-1:0] mem_q [0:DEPTH-1];
    reg [AW-1:0]    wr_q, wr_d;          // write pointer
    reg [AW-1:0]    rd_q, rd_d;          // read pointer (head)
    reg [AW:0]      cnt_q, cnt_d;        // occupancy 0 .. DEPTH

    assign valid_o = (cnt_q != {(AW + 1){1'b0}});
    assign full_o  = (cnt_q == CNT_FULL);

    wire do_push = push_i & ~full_o;
    wire do_pop  = pop_i & valid_o;

    assign data_o = ((ZERO_EMPTY != 0) && !valid_o) ? {WIDTH{1'b0}} : mem_q[rd_q];

    always @* begin
        wr_d  = wr_q;
        rd_d  = rd_q;
        cnt_d = cnt_q;
        if (do_push) begin
            wr_d = wr_q + PTR_ONE;
        end
        if (do_pop) begin
            rd_d = rd_q + PTR_ONE;
        end
        case ({do_push, do_pop})
            2'b10:   cnt_d = cnt_q + CNT_ONE;
            2'b01:   cnt_d = cnt_q - CNT_ONE;
            default: cnt_d = cnt_q;
        endcase
    end

    always @(posedge clk_i) begin
        if (rst_i) begin
            wr_q  <= {AW{1'b0}};
            rd_q  <= {AW{1'b0}};
            cnt_q <= {(AW + 1){1'b0}};
        end else begin
            wr_q  <= wr_d;
            rd_q  <= rd_d;
            cnt_q <= cnt_d;
        end
    end

`ifdef FORMAL
    `define SCAN_INV_CHECKS
`elsif SYNTHESIS
`else
    `define SCAN_INV_CHECKS
`endif
    // Not part of the design's coverage (rtl_coverage): checks, never true in a correct run.
    /* verilator coverage_off */
`ifdef SCAN_INV_CHECKS
    // Invariant checks (not synthesized): the occupancy stays within 0 .. DEPTH and agrees with the pointers
    // (write - read = occupancy modulo DEPTH). Simulation: "SCAN_ASSERT fifo <instance>: ..." and $stop;
    // formal/ proves the same expressions.
    wire [AW-1:0] ptr_diff   = wr_q - rd_q;
    wire          inv_range  = (cnt_q <= CNT_FULL);
    wire          inv_ptrs   = (ptr_diff == cnt_q[AW-1:0]);
`endif
`ifndef SYNTHESIS
    always @(posedge clk_i) begin
        if (!rst_i && (!inv_range || !inv_ptrs)) begin
            $display("SCAN_ASSERT fifo %m: occupancy %0d of %0d, write pointer %0d, read pointer %0d at %0t",
                     cnt_q, DEPTH, wr_q, rd_q, $time);
            $stop;
        end
    end
`endif
    /* verilator coverage_on */
`ifdef FORMAL
    always @(posedge clk_i) begin
        if (!rst_i) begin
            assert (inv_range);
            assert (inv_ptrs);
        end
    end
`endif

    // Storage write port (no reset; a push during reset is harmless since the pointers are reset).
    always @(posedge clk_i) begin
        if (do_push) begin
            mem_q[wr_q] <= data_i;
        end
    end

endmodule

`default_nettype wire
