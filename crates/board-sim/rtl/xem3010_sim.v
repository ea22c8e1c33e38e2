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
endmodule

`default_nettype wire
