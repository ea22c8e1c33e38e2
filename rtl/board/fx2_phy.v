// fx2_phy: FPGA side of the Cypress FX2 (CY7C68013A) slave-FIFO bus, 16-bit synchronous mode.
//
// Turns the FX2's two endpoint FIFOs into two 16-bit valid/ready word streams in the 25 MHz core clock domain:
// EP2 (bulk OUT, host -> FPGA) becomes rx_*, and tx_* becomes EP6 (bulk IN, FPGA -> host). The bus protocol and
// the framing of the words are documented in rtl/board/README.md; this module only moves words, losslessly in
// both directions (it never reads a word it has no room for and never writes into a full FX2 FIFO).
//
// Timing model (all pins of this module are registered in IOBs):
// * The FX2 runs its interface from IFCLK, which the top forwards from the core clock (same phase, FX2 firmware
//   IFCONFIG.IFCLKSRC = 0, external clock). FX2 edge E(k) is FPGA edge k plus the forwarding delay (~5 ns).
// * Control and data outputs are computed at FPGA rising edge k and launched by IOB registers on the falling
//   edge (k + 1/2), so they are stable from ~20 ns before to ~20 ns after FX2 edge E(k+1): the FX2 acts at E(k+1)
//   on what the logic decided at edge k.
// * FD is captured by IOB registers at rising edge k+1, just before E(k+1): the word the FX2 presents before
//   E(k+1) is the one a read at E(k+1) consumes.
// * The flags (EP2 empty, EP6 full) are used unregistered at edge k, where they show the FIFO state after
//   E(k-1): the effect of the transfer at E(k) (decided at edge k-1) is not yet visible. So a read is issued only
//   if none is issued for E(k) (likewise writes and PKTEND): with at most one transfer per two cycles, every read
//   finds a non-empty FIFO and every write a non-full one. Peak rate: 12.5 Mwords/s = 25 MB/s, one direction at
//   a time.
// * Direction changes: RD -> WR deasserts SLOE and selects EP6, then enables the FPGA drivers one cycle later;
//   WR -> RD releases the drivers and selects EP2, then asserts SLOE; no cycle with two drivers on FD.
// * IN packets are committed by the FX2 when PKT_WORDS words have been written (auto-commit); a shorter packet
//   is committed with PKTEND after PKTEND_IDLE cycles with nothing to send, so results reach the host promptly
//   while pixel streams still go out in full packets.
`default_nettype none
`timescale 1ns/1ps

module fx2_phy #(
    // Receive FIFO depth in words (host -> FPGA), a power of two in 4 .. 1024.
    parameter RX_DEPTH    = 16,
    // Transmit FIFO depth in words (FPGA -> host), a power of two in 4 .. 1024.
    parameter TX_DEPTH    = 32,
    // FX2 EP6 packet size in 16-bit words: 256 (512-byte high-speed bulk) or 32 (64-byte full-speed); a power of
    // two in 2 .. 512. Must match the FX2 firmware's EP6 AUTOIN length.
    parameter PKT_WORDS   = 256,
    // Idle cycles (nothing left to send) before a short IN packet is committed with PKTEND, 1 .. 65535
    // (250 = 10 us at 25 MHz).
    parameter PKTEND_IDLE = 250,
    // Transfers in one direction before the bus is turned around when the other direction is waiting, 1 .. 255.
    parameter BURST       = 32
) (
    input  wire        clk_i,             // 25 MHz core clock (also forwarded as IFCLK by the top)
    input  wire        rst_i,             // synchronous, active high

    // FX2 pins (the top adds the FD tristate buffers).
    input  wire        ep2_empty_n_i,     // FLAGA: 0 = EP2 OUT FIFO empty (unregistered, see timing model)
    input  wire        ep6_full_n_i,      // FLAGB: 0 = EP6 IN FIFO full (unregistered, see timing model)
    input  wire [15:0] fd_i,              // FD bus as read at the pins
    output wire [15:0] fd_o,              // FD bus driven value (IOB register, falling edge)
    output wire        fd_oe_o,           // FD driver enable, 1 = FPGA drives (falling-edge register)
    output wire        slrd_n_o,          // SLRD#, read strobe
    output wire        slwr_n_o,          // SLWR#, write strobe
    output wire        sloe_n_o,          // SLOE#, FX2 drives FD
    output wire [1:0]  fifoadr_o,         // FIFOADR[1:0]: 2'b00 = EP2, 2'b10 = EP6
    output wire        pktend_n_o,        // PKTEND#, commit a short IN packet

    // Word streams, core clock domain.
    output wire        rx_valid_o,        // a word from the host is available
    input  wire        rx_ready_i,        // consumer takes rx_data_o at this edge
    output wire [15:0] rx_data_o,
    input  wire        tx_valid_i,        // a word for the host is offered
    output wire        tx_ready_o,        // tx_data_i is taken at this edge
    input  wire [15:0] tx_data_i
);

`ifndef SYNTHESIS
    initial begin
        if (RX_DEPTH < 4 || RX_DEPTH > 1024 || (RX_DEPTH & (RX_DEPTH - 1)) != 0) begin
            $display("ERROR: fx2_phy: RX_DEPTH = %0d, legal: a power of two in 4..1024", RX_DEPTH);
            $finish;
        end
        if (TX_DEPTH < 4 || TX_DEPTH > 1024 || (TX_DEPTH & (TX_DEPTH - 1)) != 0) begin
            $display("ERROR: fx2_phy: TX_DEPTH = %0d, legal: a power of two in 4..1024", TX_DEPTH);
            $finish;
        end
        if (PKT_WORDS < 2 || PKT_WORDS > 512 || (PKT_WORDS & (PKT_WORDS - 1)) != 0) begin
            $display("ERROR: fx2_phy: PKT_WORDS = %0d, legal: a power of two in 2..512", PKT_WORDS);
            $finish;
        end
        if (PKTEND_IDLE < 1 || PKTEND_IDLE > 65535) begin
            $display("ERROR: fx2_phy: PKTEND_IDLE = %0d, legal 1..65535", PKTEND_IDLE);
            $finish;
        end
        if (BURST < 1 || BURST > 255) begin
            $display("ERROR: fx2_phy: BURST = %0d, legal 1..255", BURST);
            $finish;
        end
    end
`endif

    localparam CW = $clog2(RX_DEPTH) + 1;           // width of the receive credit counter, 0 .. RX_DEPTH
    localparam PW = (PKT_WORDS > 2) ? $clog2(PKT_WORDS) : 1;   // width of the word-in-packet counter

    localparam [CW-1:0] CRED_FULL   = RX_DEPTH;
    localparam [CW-1:0] CRED_ONE    = 1;
    localparam [PW-1:0] PKT_ONE     = 1;
    localparam integer  PKT_LAST_I  = PKT_WORDS - 1;
    localparam [PW-1:0] PKT_LAST    = PKT_LAST_I[PW-1:0];
    localparam [15:0]   IDLE_LIMIT  = PKTEND_IDLE;
    localparam [15:0]   IDLE_ONE    = 16'd1;
    localparam [7:0]    BURST_LIMIT = BURST;
    localparam [7:0]    BURST_ONE   = 8'd1;

    localparam [1:0]    ADR_EP2 = 2'b00;             // FIFOADR of the OUT endpoint (host -> FPGA)
    localparam [1:0]    ADR_EP6 = 2'b10;             // FIFOADR of the IN endpoint (FPGA -> host)

    // Bus direction state.
    localparam [2:0] ST_RD     = 3'd0;   // SLOE asserted, EP2 selected, reads may be issued
    localparam [2:0] ST_RD2WR  = 3'd1;   // SLOE released, EP6 selected; FPGA drivers switch on at this edge
    localparam [2:0] ST_WR     = 3'd2;   // FPGA drives FD, EP6 selected, writes / PKTEND may be issued
    localparam [2:0] ST_WR2RD1 = 3'd3;   // FPGA drivers off, EP2 selected
    localparam [2:0] ST_WR2RD2 = 3'd4;   // SLOE asserted; FD settles

    // ---------------------------------------------------------------------------------------------------------
    // FIFOs: receive (filled from FD, drained by rx_*) and transmit (filled by tx_*, drained onto FD).

    wire        rxf_push;        // a word read from the FX2 is in fd_in_q
    wire        rxf_valid;
    wire        rxf_pop = rxf_valid & rx_ready_i;
    wire        rxf_full_unused;

    wire        txf_valid;       // a word waits for the FX2
    wire [15:0] txf_data;        // head word
    wire        txf_full;
    reg         txf_pop;         // the head word is launched at this edge

    assign rx_valid_o = rxf_valid;
    assign tx_ready_o = ~txf_full;

    reg [15:0] fd_in_q;          // FD captured at the rising edge (IOB input register)
    reg        rd_d1_q;          // a read was issued at the previous edge: fd_in_q holds the word it consumed

    sync_fifo #(
        .WIDTH      (16),
        .DEPTH      (RX_DEPTH),
        .ZERO_EMPTY (0)
    ) u_rx_fifo (
        .clk_i   (clk_i),
        .rst_i   (rst_i),
        .push_i  (rxf_push),
        .data_i  (fd_in_q),
        .pop_i   (rxf_pop),
        .data_o  (rx_data_o),
        .valid_o (rxf_valid),
        .full_o  (rxf_full_unused)
    );

    sync_fifo #(
        .WIDTH      (16),
        .DEPTH      (TX_DEPTH),
        .ZERO_EMPTY (0)
    ) u_tx_fifo (
        .clk_i   (clk_i),
        .rst_i   (rst_i),
        .push_i  (tx_valid_i),
        .data_i  (tx_data_i),
        .pop_i   (txf_pop),
        .data_o  (txf_data),
        .valid_o (txf_valid),
        .full_o  (txf_full)
    );

    assign rxf_push = rd_d1_q;

    // ---------------------------------------------------------------------------------------------------------
    // Bus control (rising edge). The *_q here are the decisions; the pins follow half a cycle later.

    reg [2:0]    state_q,  state_d;     // ST_*
    reg          rd_q,     rd_d;        // read issued: the FX2 acts at the next FX2 edge
    reg          wr_q,     wr_d;        // write issued (wdata_q is the word)
    reg          pe_q,     pe_d;        // PKTEND issued
    reg [15:0]   wdata_q,  wdata_d;     // word to drive on FD
    reg          oe_q,     oe_d;        // FPGA drives FD
    reg          sloe_q,   sloe_d;      // SLOE asserted (FX2 drives FD)
    reg [1:0]    adr_q,    adr_d;       // FIFOADR
    reg [CW-1:0] cred_q,   cred_d;      // receive FIFO slots not yet claimed by an issued read, 0 .. RX_DEPTH
    reg [PW-1:0] pkt_q,    pkt_d;       // words written into the current (uncommitted) IN packet, mod PKT_WORDS
    reg          pend_q,   pend_d;      // the current IN packet holds words not yet committed
    reg [15:0]   idle_q,   idle_d;      // cycles without a write while words are uncommitted, saturating
    reg [7:0]    burst_q,  burst_d;     // transfers since the last direction change, saturating

    wire rx_want  = ep2_empty_n_i & (cred_q != {CW{1'b0}});   // the host has words and there is room for one
    wire pe_due   = pend_q & ~txf_valid & (idle_q >= IDLE_LIMIT);
    wire tx_want  = (txf_valid & ep6_full_n_i) | pe_due;
    wire burst_up = (burst_q >= BURST_LIMIT);                 // this direction has had its turn
    wire rx_take  = rxf_pop;                                  // a receive slot is freed at this edge

    always @* begin
        state_d = state_q;
        rd_d    = 1'b0;
        wr_d    = 1'b0;
        pe_d    = 1'b0;
        wdata_d = wdata_q;
        oe_d    = oe_q;
        sloe_d  = sloe_q;
        adr_d   = adr_q;
        pkt_d   = pkt_q;
        pend_d  = pend_q;
        burst_d = burst_q;
        txf_pop = 1'b0;

        case (state_q)
            ST_RD: begin
                if (tx_want && (!rx_want || burst_up)) begin
                    state_d = ST_RD2WR;
                    sloe_d  = 1'b0;
                    adr_d   = ADR_EP6;
                    burst_d = 8'd0;
                end else if (rx_want && !rd_q) begin
                    rd_d = 1'b1;
                    if (!burst_up) begin
                        burst_d = burst_q + BURST_ONE;
                    end
                end
            end
            ST_RD2WR: begin
                oe_d    = 1'b1;
                state_d = ST_WR;
            end
            ST_WR: begin
                if (rx_want && (!tx_want || burst_up)) begin
                    state_d = ST_WR2RD1;
                    oe_d    = 1'b0;
                    adr_d   = ADR_EP2;
                    burst_d = 8'd0;
                end else if (!wr_q && !pe_q && ep6_full_n_i) begin
                    if (txf_valid) begin
                        wr_d    = 1'b1;
                        wdata_d = txf_data;
                        txf_pop = 1'b1;
                        pkt_d   = pkt_q + PKT_ONE;
                        // The FX2 commits the packet itself when its last word is written.
                        pend_d  = (pkt_q != PKT_LAST);
                        if (!burst_up) begin
                            burst_d = burst_q + BURST_ONE;
                        end
                    end else if (pe_due) begin
                        pe_d   = 1'b1;
                        pkt_d  = {PW{1'b0}};
                        pend_d = 1'b0;
                    end
                end
            end
            ST_WR2RD1: begin
                sloe_d  = 1'b1;
                state_d = ST_WR2RD2;
            end
            ST_WR2RD2: begin
                state_d = ST_RD;
            end
            default: begin
                // Unreachable encodings: return to the reset state.
                state_d = ST_RD;
                oe_d    = 1'b0;
                sloe_d  = 1'b1;
                adr_d   = ADR_EP2;
            end
        endcase

        // Receive credits: one claimed per issued read, one returned per word the consumer takes.
        case ({rd_d, rx_take})
            2'b10:   cred_d = cred_q - CRED_ONE;
            2'b01:   cred_d = cred_q + CRED_ONE;
            default: cred_d = cred_q;
        endcase

        // Idle timer for PKTEND: restarts on every write, runs while uncommitted words wait.
        if (wr_d || !pend_d) begin
            idle_d = 16'd0;
        end else if (idle_q != 16'hFFFF) begin
            idle_d = idle_q + IDLE_ONE;
        end else begin
            idle_d = idle_q;
        end
    end

    always @(posedge clk_i) begin
        if (rst_i) begin
            state_q <= ST_RD;
            rd_q    <= 1'b0;
            wr_q    <= 1'b0;
            pe_q    <= 1'b0;
            oe_q    <= 1'b0;
            sloe_q  <= 1'b1;
            adr_q   <= ADR_EP2;
            cred_q  <= CRED_FULL;
            pkt_q   <= {PW{1'b0}};
            pend_q  <= 1'b0;
            idle_q  <= 16'd0;
            burst_q <= 8'd0;
            rd_d1_q <= 1'b0;
        end else begin
            state_q <= state_d;
            rd_q    <= rd_d;
            wr_q    <= wr_d;
            pe_q    <= pe_d;
            oe_q    <= oe_d;
            sloe_q  <= sloe_d;
            adr_q   <= adr_d;
            cred_q  <= cred_d;
            pkt_q   <= pkt_d;
            pend_q  <= pend_d;
            idle_q  <= idle_d;
            burst_q <= burst_d;
            rd_d1_q <= rd_q;
        end
    end

    // Data path registers (no reset).
    always @(posedge clk_i) begin
        wdata_q <= wdata_d;
        fd_in_q <= fd_i;     // IOB input register
    end

    // ---------------------------------------------------------------------------------------------------------
    // Pin registers, falling edge (IOB output registers). Power-up values are the idle levels. The FD driver
    // enable is a single register in the fabric, not one per IOB: synthesis would merge sixteen equal registers
    // anyway, and its timing is not critical (it switches one idle cycle before SLOE or the first SLWR, see the
    // direction-change rules above; xem3010.ucf gives it a relaxed OFFSET OUT).

    reg        slrd_n_q;
    reg        slwr_n_q;
    reg        pktend_n_q;
    reg        sloe_n_q;
    reg [1:0]  fifoadr_q;
    reg [15:0] fd_out_q;
    reg        fd_oe_q;

    // Power-up (configuration) values, in an initial block rather than on the declarations: they are what the
    // FX2 sees from configuration until the first falling clock edge (the clock may not run yet: DCM not
    // locked), so no reset could replace them. Verilog-2005 gives both forms the same meaning; Verilator >= 5.04x
    // flags the declaration form (PROCASSINIT) as a possible mistaken reset, the explicit block states the intent.
    initial begin
        slrd_n_q   = 1'b1;
        slwr_n_q   = 1'b1;
        pktend_n_q = 1'b1;
        sloe_n_q   = 1'b0;
        fifoadr_q  = ADR_EP2;
        fd_out_q   = 16'h0000;
        fd_oe_q    = 1'b0;
    end

    always @(negedge clk_i) begin
        slrd_n_q   <= ~rd_q;
        slwr_n_q   <= ~wr_q;
        pktend_n_q <= ~pe_q;
        sloe_n_q   <= ~sloe_q;
        fifoadr_q  <= adr_q;
        fd_out_q   <= wdata_q;
        fd_oe_q    <= oe_q;
    end

    assign slrd_n_o   = slrd_n_q;
    assign slwr_n_o   = slwr_n_q;
    assign pktend_n_o = pktend_n_q;
    assign sloe_n_o   = sloe_n_q;
    assign fifoadr_o  = fifoadr_q;
    assign fd_o       = fd_out_q;
    assign fd_oe_o    = fd_oe_q;

endmodule

`default_nettype wire
