// ecp5_clk_fwd: forwards the 25 MHz clock to an output pin of the ULX3S top (DAC latch clock, ADC encode clock).
//
// A clock should leave the FPGA from an I/O register, not through a LUT: with `ULX3S_PRIMS defined (the ECP5
// synthesis flow, tools/ecp5_flow.sh) the pin is driven by the ECP5 I/O-logic DDR output register ODDRX1F
// (Lattice FPGA-TN-02035, ECP5 high-speed I/O), D0 after the rising edge, D1 after the falling edge, so the pin is a
// copy of the clock (INVERT = 0) or its complement (INVERT = 1) with the clock-to-out delay of the I/O logic.
// ODDRX1F is a board-level primitive: it is used here only, never in the core. Without `ULX3S_PRIMS (Verilator
// lint, Icarus simulation) the pin is modelled behaviourally as in rtl/board/board_clk_fwd.v.
`default_nettype none
`timescale 1ns/1ps

module ecp5_clk_fwd #(
    // 0: pin = clock (rises with clk_i); 1: pin = inverted clock (rises at the falling edge of clk_i). 0 or 1.
    parameter INVERT = 0
) (
    input  wire clk_i,     // global clock
    output wire clk_pad_o  // forwarded clock, pin (runs during reset too)
);

`ifndef SYNTHESIS
    initial begin
        if (INVERT != 0 && INVERT != 1) begin
            $display("ERROR: ecp5_clk_fwd: INVERT = %0d, legal 0 or 1", INVERT);
            $finish;
        end
    end
`endif

    localparam D_RISE = (INVERT != 0) ? 1'b0 : 1'b1;   // value driven from the rising edge
    localparam D_FALL = (INVERT != 0) ? 1'b1 : 1'b0;   // value driven from the falling edge

`ifdef ULX3S_PRIMS
    ODDRX1F u_oddr (
        .SCLK (clk_i),
        .RST  (1'b0),
        .D0   (D_RISE),
        .D1   (D_FALL),
        .Q    (clk_pad_o)
    );
`else
    // Behavioural model of the DDR register (without its clock-to-out delay).
    assign clk_pad_o = (clk_i & D_RISE) | (~clk_i & D_FALL);
`endif

endmodule

`default_nettype wire
