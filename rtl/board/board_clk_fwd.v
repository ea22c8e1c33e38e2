// board_clk_fwd: forwards the 25 MHz clock to an output pin (DAC clock, ADC encode clock, FX2 IFCLK).
//
// A clock must not leave the FPGA through fabric routing: with `XEM3010_PRIMS defined (synthesis) the pin is
// driven by the IOB's DDR output register OFDDRRSE (a library macro: DDR register + OBUF), D0 on the rising edge,
// D1 on the falling edge, so the pin is a copy of the clock (INVERT = 0) or its complement (INVERT = 1) with the
// IOB clock-to-out delay of any other registered output. Without `XEM3010_PRIMS (lint, simulation) the pin is
// modelled as clk_i XOR INVERT.
`default_nettype none
`timescale 1ns/1ps

module board_clk_fwd #(
    // 0: pin = clock (rises with clk_i); 1: pin = inverted clock (rises at the falling edge of clk_i). 0 or 1.
    parameter INVERT = 0
) (
    input  wire clk_i,     // global clock
    output wire clk_pad_o  // forwarded clock, pin (runs also during reset: the DACs, the ADC and the FX2 FIFOs
                           // want a continuous clock)
);

`ifndef SYNTHESIS
    initial begin
        if (INVERT != 0 && INVERT != 1) begin
            $display("ERROR: board_clk_fwd: INVERT = %0d, legal 0 or 1", INVERT);
            $finish;
        end
    end
`endif

    localparam D_RISE = (INVERT != 0) ? 1'b0 : 1'b1;   // value driven from the rising edge
    localparam D_FALL = (INVERT != 0) ? 1'b1 : 1'b0;   // value driven from the falling edge

`ifdef XEM3010_PRIMS
    OFDDRRSE u_oddr (
        .Q  (clk_pad_o),
        .C0 (clk_i),
        .C1 (~clk_i),
        .CE (1'b1),
        .D0 (D_RISE),
        .D1 (D_FALL),
        .R  (1'b0),
        .S  (1'b0)
    );
`else
    // Behavioural model of the DDR register (without its clock-to-out delay): D_RISE while the clock is high,
    // D_FALL while it is low.
    assign clk_pad_o = (clk_i & D_RISE) | (~clk_i & D_FALL);
`endif

endmodule

`default_nettype wire
