// uart_phy: the ULX3S host link, the FT231X USB-UART, carrying the same 16-bit word streams as fx2_phy.
//
// Turns the UART lines of the board's FTDI FT231X into two 16-bit valid/ready word streams in the 25 MHz core
// clock domain, so that host_rx / host_tx (rtl/board) and their packet protocol (rtl/board/README.md) are used
// unchanged: rx_* carries the host's words, tx_* the FPGA's. Details: rtl/board_ecp5/README.md.
// * Framing: 8 data bits, no parity, 1 stop bit, LSB first, CLKS_PER_BIT clock cycles per bit (25 = 1 Mbaud at
//   25 MHz: an exact FT231X rate). A word is two bytes, low byte first (the byte order of the FX2 link).
// * Host -> FPGA has no hardware flow control on the ULX3S (the FT231X's CTS# goes to a JTAG ball, not to a user
//   pin): received words go into an RX_DEPTH-word FIFO; a word that finds it full is dropped and counted in
//   lost_o, never silently. The host keeps its outstanding words below RX_DEPTH (README: the pacing rule).
// * A byte with a bad stop bit is dropped, clears a pending low byte and is counted (lost_o), except a break
//   (all-zero byte, stop bit 0) at a word boundary: the host sends a break to re-align the byte pairing, e.g.
//   after an odd byte. After a bad stop bit the receiver waits for the line to go idle (high) again.
// * FPGA -> host: a word is taken from tx_* only while cts_n_i = 0 (the FT231X's RTS# output: 0 = its receive
//   buffer has room, under RTS/CTS flow control; host software that does not use flow control holds RTS
//   asserted), and then sent as two back-to-back bytes.
// rxd_i and cts_n_i are asynchronous: each goes through a two-flip-flop synchroniser.
`default_nettype none
`timescale 1ns/1ps

module uart_phy #(
    // Clock cycles per UART bit, 4 .. 65535 (25: 1 Mbaud at 25 MHz).
    parameter CLKS_PER_BIT = 25,
    // Receive FIFO depth in words, a power of two in 4 .. 1024.
    parameter RX_DEPTH     = 64
) (
    input  wire        clk_i,
    input  wire        rst_i,          // synchronous, active high

    // UART pins (asynchronous inputs).
    input  wire        rxd_i,          // from the FT231X TXD, idle high
    output wire        txd_o,          // to the FT231X RXD, idle high, registered
    input  wire        cts_n_i,        // FT231X RTS#: 0 = the host side accepts data

    // Word streams, core clock domain.
    output wire        rx_valid_o,
    input  wire        rx_ready_i,
    output wire [15:0] rx_data_o,
    input  wire        tx_valid_i,
    output wire        tx_ready_o,
    input  wire [15:0] tx_data_i,

    output wire [15:0] lost_o          // received words lost (FIFO full, bad stop bit), saturating at 65535
);

`ifndef SYNTHESIS
    initial begin
        if (CLKS_PER_BIT < 4 || CLKS_PER_BIT > 65535) begin
            $display("ERROR: uart_phy: CLKS_PER_BIT = %0d, legal 4..65535", CLKS_PER_BIT);
            $finish;
        end
        if (RX_DEPTH < 4 || RX_DEPTH > 1024 || (RX_DEPTH & (RX_DEPTH - 1)) != 0) begin
            $display("ERROR: uart_phy: RX_DEPTH = %0d, legal: a power of two in 4..1024", RX_DEPTH);
            $finish;
        end
    end
`endif

    localparam [15:0] BIT_LAST  = CLKS_PER_BIT - 1;         // baud counter reload
    localparam [15:0] HALF_LAST = CLKS_PER_BIT / 2 - 1;     // start bit: to its middle

    // ---------------------------------------------------------------- synchronisers
    // Power-up (configuration) values in an initial block, not on the declarations (Verilator >= 5.04x flags a
    // declaration initialiser of a register an always block writes: PROCASSINIT; ARCHITECTURE.md, rtl/board).
    reg [1:0] rxd_s;
    reg [1:0] cts_s;
    initial begin
        rxd_s = 2'b11;    // idle (high)
        cts_s = 2'b11;    // "host not ready"
    end
    always @(posedge clk_i) begin
        rxd_s <= {rxd_s[0], rxd_i};
        cts_s <= {cts_s[0], cts_n_i};
    end
    wire rxd = rxd_s[1];
    wire cts_n = cts_s[1];

    // ---------------------------------------------------------------- receiver
    localparam [1:0] R_IDLE = 2'd0, R_START = 2'd1, R_DATA = 2'd2, R_WAIT = 2'd3;
    reg [1:0]  rstate_q;           // receiver state
    reg [15:0] rcnt_q;          // baud counter, counts down
    reg [2:0]  rbit_q;          // data bit index
    reg [7:0]  rsh_q;           // data shift register, LSB first
    reg        rstop_q;         // 1: the next sample is the stop bit
    reg [7:0]  lo_q;            // pending low byte of a word
    reg        have_lo_q;       // lo_q holds the low byte of the word being received
    reg [15:0] lost_q;

    wire       fifo_full;
    wire       sample   = (rstate_q == R_DATA) && (rcnt_q == 16'd0) && rstop_q;   // middle of the stop bit
    wire       stop_ok  = sample & rxd;
    wire       stop_bad = sample & ~rxd;
    wire       push     = stop_ok & have_lo_q & ~fifo_full;            // a complete word for the FIFO
    wire       lose     = (stop_ok & have_lo_q & fifo_full) |          // FIFO full: the word is dropped
                          (stop_bad & (have_lo_q | (rsh_q != 8'd0)));  // framing error (not a clean break)
    wire [15:0] word    = {rsh_q, lo_q};

    always @(posedge clk_i) begin
        if (rst_i) begin
            rstate_q     <= R_IDLE;
            rcnt_q    <= 16'd0;
            rbit_q    <= 3'd0;
            rsh_q     <= 8'd0;
            rstop_q   <= 1'b0;
            lo_q      <= 8'd0;
            have_lo_q <= 1'b0;
        end else begin
            case (rstate_q)
                R_IDLE: begin
                    if (!rxd) begin                  // falling edge: a start bit begins
                        rstate_q  <= R_START;
                        rcnt_q <= HALF_LAST;
                    end
                end
                R_START: begin
                    if (rcnt_q != 16'd0) begin
                        rcnt_q <= rcnt_q - 16'd1;
                    end else if (rxd) begin           // mid start bit high again: a glitch
                        rstate_q <= R_IDLE;
                    end else begin
                        rstate_q   <= R_DATA;
                        rcnt_q  <= BIT_LAST;
                        rbit_q  <= 3'd0;
                        rstop_q <= 1'b0;
                    end
                end
                R_DATA: begin
                    if (rcnt_q != 16'd0) begin
                        rcnt_q <= rcnt_q - 16'd1;
                    end else if (!rstop_q) begin       // middle of data bit rbit_q
                        rsh_q   <= {rxd, rsh_q[7:1]};
                        rcnt_q  <= BIT_LAST;
                        rbit_q  <= rbit_q + 3'd1;
                        rstop_q <= (rbit_q == 3'd7);
                    end else if (rxd) begin            // good stop bit: a byte
                        rstate_q <= R_IDLE;
                        if (!have_lo_q) begin
                            lo_q      <= rsh_q;
                            have_lo_q <= 1'b1;
                        end else begin
                            have_lo_q <= 1'b0;                 // the word goes to the FIFO (push) or is lost
                        end
                    end else begin                     // bad stop bit: framing error or break
                        rstate_q     <= R_WAIT;
                        have_lo_q <= 1'b0;
                    end
                end
                default: begin                         // R_WAIT: until the line is idle again
                    if (rxd) begin
                        rstate_q <= R_IDLE;
                    end
                end
            endcase
        end
        if (rst_i) begin
            lost_q <= 16'd0;
        end else if (lose && lost_q != 16'hFFFF) begin
            lost_q <= lost_q + 16'd1;
        end
    end

    assign lost_o = lost_q;

    sync_fifo #(
        .WIDTH      (16),
        .DEPTH      (RX_DEPTH),
        .ZERO_EMPTY (0)
    ) u_rx_fifo (
        .clk_i   (clk_i),
        .rst_i   (rst_i),
        .push_i  (push),
        .data_i  (word),
        .pop_i   (rx_ready_i),
        .data_o  (rx_data_o),
        .valid_o (rx_valid_o),
        .full_o  (fifo_full)
    );

    // ---------------------------------------------------------------- transmitter
    // One word = two frames, sent back to back: {stop, hi, start, stop, lo, start}, 20 bits, LSB first.
    reg [19:0] tsh_q;           // frame shift register, bit 0 is on the line
    reg [4:0]  tleft_q;         // bits still to send, 0 = idle
    reg [15:0] tcnt_q;          // baud counter, counts down
    reg        txd_q;

    assign tx_ready_o = (tleft_q == 5'd0) & ~cts_n & ~rst_i;

    always @(posedge clk_i) begin
        if (rst_i) begin
            tsh_q   <= 20'hFFFFF;
            tleft_q <= 5'd0;
            tcnt_q  <= 16'd0;
            txd_q   <= 1'b1;
        end else if (tleft_q == 5'd0) begin
            txd_q <= 1'b1;
            if (tx_valid_i && tx_ready_o) begin
                tsh_q   <= {1'b1, tx_data_i[15:8], 1'b0, 1'b1, tx_data_i[7:0], 1'b0};
                tleft_q <= 5'd20;
                tcnt_q  <= 16'd0;
            end
        end else if (tcnt_q == 16'd0) begin        // next bit onto the line
            txd_q   <= tsh_q[0];
            tsh_q   <= {1'b1, tsh_q[19:1]};
            tcnt_q  <= BIT_LAST;
        end else begin
            tcnt_q <= tcnt_q - 16'd1;
            if (tcnt_q == 16'd1) begin
                tleft_q <= tleft_q - 5'd1;         // the bit on the line has had its full time
            end
        end
    end

    assign txd_o = txd_q;

endmodule

`default_nettype wire
