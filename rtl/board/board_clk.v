// board_clk: 25 MHz sample clock of the XEM3010 board top, and its lock indication.
//
// Clock source: the XEM3010's Cypress CY22393 PLL drives the FPGA clock pin "clk1" (a global clock input). The
// PLL is programmed to 25.000 MHz on that output (for instance from the board's 48 MHz reference with
// P/Q = 25/3 -> VCO 400 MHz, post divider 16; the FX2 firmware loads the configuration at power-up). The sample
// clock is taken directly from that PLL output: no frequency synthesis in the FPGA.
//
// With `XEM3010_PRIMS defined (the synthesis flow, tools/synth.ys) the pin goes IBUFG -> DCM (CLK0, 1x feedback
// through the BUFG) -> BUFG. The DCM is used as a de-skew DLL only (1:1, no phase shift): it removes the
// global-buffer insertion delay so that the IOB registers of the DAC, ADC and FX2 pins switch and sample in a
// known relation to the clock at the pin, which is what the OFFSET constraints of xem3010.ucf describe, and its
// LOCKED output holds the design in reset until the clock is stable. 25 MHz is inside the Spartan-3 DLL
// low-frequency range (CLKIN >= 18 MHz, DS099). Set USE_DCM = 0 to go IBUFG -> BUFG without a DCM (locked_o is
// then 1; OFFSET figures worsen by the BUFG insertion delay, a few ns).
//
// Without `XEM3010_PRIMS (Verilator lint, Icarus simulation) the module is a bypass: clk_o = clk_pad_i and
// locked_o = 1. The primitives are never seen by those tools.
`default_nettype none
`timescale 1ns/1ps

module board_clk #(
    // 1: de-skew DCM between the pin and the global buffer; 0: pin -> IBUFG -> BUFG. 0 or 1.
    parameter USE_DCM = 1
) (
    input  wire clk_pad_i,   // 25 MHz from the CY22393 PLL output CLK1 (pin)
    input  wire dcm_rst_i,   // asynchronous DCM reset, active high (tie 0 unless the input clock can stop)
    output wire clk_o,       // 25 MHz global clock for all logic
    output wire locked_o     // 1: clk_o is stable (DCM locked); asynchronous to clk_o
);

`ifndef SYNTHESIS
    initial begin
        if (USE_DCM != 0 && USE_DCM != 1) begin
            $display("ERROR: board_clk: USE_DCM = %0d, legal 0 or 1", USE_DCM);
            $finish;
        end
    end
`endif

`ifdef XEM3010_PRIMS
    wire clk_ibufg;   // pin through the dedicated global-clock input buffer

    IBUFG u_ibufg (
        .I (clk_pad_i),
        .O (clk_ibufg)
    );

    generate
        if (USE_DCM != 0) begin : g_dcm
            wire clk0;   // DCM 1x output, before the global buffer

            DCM #(
                .CLKIN_PERIOD          (40.0),       // ns, 25 MHz
                .CLK_FEEDBACK          ("1X"),
                .CLKIN_DIVIDE_BY_2     ("FALSE"),
                .CLKOUT_PHASE_SHIFT    ("NONE"),
                .PHASE_SHIFT           (0),
                .DESKEW_ADJUST         ("SYSTEM_SYNCHRONOUS"),
                .DLL_FREQUENCY_MODE    ("LOW"),
                .DFS_FREQUENCY_MODE    ("LOW"),
                .DUTY_CYCLE_CORRECTION ("TRUE"),
                .STARTUP_WAIT          ("FALSE")
            ) u_dcm (
                .CLKIN    (clk_ibufg),
                .CLKFB    (clk_o),
                .RST      (dcm_rst_i),
                .DSSEN    (1'b0),
                .PSCLK    (1'b0),
                .PSEN     (1'b0),
                .PSINCDEC (1'b0),
                .CLK0     (clk0),
                .CLK90    (),
                .CLK180   (),
                .CLK270   (),
                .CLK2X    (),
                .CLK2X180 (),
                .CLKDV    (),
                .CLKFX    (),
                .CLKFX180 (),
                .LOCKED   (locked_o),
                .PSDONE   (),
                .STATUS   ()
            );

            BUFG u_bufg (
                .I (clk0),
                .O (clk_o)
            );
        end else begin : g_nodcm
            BUFG u_bufg (
                .I (clk_ibufg),
                .O (clk_o)
            );
            assign locked_o = 1'b1;
        end
    endgenerate
`else
    // Simulation / lint bypass: the pin is the clock, always "locked". dcm_rst_i has no function here.
    assign clk_o    = clk_pad_i;
    assign locked_o = 1'b1;
    wire unused_ok = dcm_rst_i;
`endif

endmodule

`default_nettype wire
