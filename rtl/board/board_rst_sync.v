// board_rst_sync: reset synchroniser of the board top.
//
// Any reset source (the push button, the DCM not locked) asserts rst_o asynchronously, so the design is held in
// reset even while the clock is not yet running; rst_o is released synchronously, STAGES clock edges after the
// last source went away, so that every register sees the same release edge and the scan core (which has a
// synchronous reset) sees at least STAGES edges with its reset asserted. The chain powers up asserted (register
// initial values, loaded by the FPGA configuration), so the core is reset after configuration without a button.
`default_nettype none
`timescale 1ns/1ps

module board_rst_sync #(
    // Number of synchroniser flip-flops, 2 .. 16 (2 is the minimum for metastability, more stretches the reset).
    parameter STAGES = 4
) (
    input  wire clk_i,    // clock of the reset domain
    input  wire arst_i,   // asynchronous reset request, active high (OR of all sources)
    output wire rst_o     // reset, asserted asynchronously, released synchronously to clk_i, active high
);

`ifndef SYNTHESIS
    initial begin
        if (STAGES < 2 || STAGES > 16) begin
            $display("ERROR: board_rst_sync: STAGES = %0d, legal 2..16", STAGES);
            $finish;
        end
    end
`endif

    // Shift chain; all ones = in reset. Power-up value all ones (FPGA configuration loads it), set in an initial
    // block rather than on the declaration: the same meaning in Verilog-2005, but Verilator >= 5.04x flags the
    // declaration form (PROCASSINIT) as a possibly mistaken reset; here it is the configuration value that holds
    // the core in reset before the clock runs, which the asynchronous reset below cannot replace.
    reg  [STAGES-1:0] sync_q;
    initial sync_q = {STAGES{1'b1}};
    wire [STAGES-1:0] sync_d = {sync_q[STAGES-2:0], 1'b0};   // shift a 0 (released) in

    always @(posedge clk_i or posedge arst_i) begin
        if (arst_i) begin
            sync_q <= {STAGES{1'b1}};
        end else begin
            sync_q <= sync_d;
        end
    end

    assign rst_o = sync_q[STAGES-1];

endmodule

`default_nettype wire
