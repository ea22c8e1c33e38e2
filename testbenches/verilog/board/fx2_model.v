// fx2_model: behavioural model of the Cypress FX2 slave FIFOs as xem3010_top uses them (testbench only).
//
// EP2 (OUT, host -> FPGA) and EP6 (IN, FPGA -> host) as word arrays that the testbench fills and drains through
// hierarchical references (ep2_push; ep6_can_read / ep6_read). Synchronous slave-FIFO behaviour on the rising
// edge of the externally sourced IFCLK; FD and the flags change FX2_DELAY ns after the edge (IFCLK -> data /
// flag delay). EP6 is NBUF packet buffers of PKT_WORDS words: the host sees only committed packets (a buffer
// filled to PKT_WORDS words, or ended by PKTEND), and the FIFO is full when no buffer is free for the next word.
// Every protocol violation the FPGA could commit is counted in `errors` with a message: read of an empty or
// unselected FIFO, write into a full one, SLRD and SLWR together, PKTEND on the wrong FIFO or with nothing to
// commit (zero-length packet), two drivers on FD, unknown (x) values written, unknown FIFOADR under a strobe.
`timescale 1ns/1ps

module fx2_model #(
    parameter PKT_WORDS = 8,    // EP6 packet (buffer) size in words
    parameter NBUF      = 2,    // EP6 buffers
    parameter FX2_DELAY = 8     // ns from IFCLK to FD / flag changes
) (
    input  wire        ifclk,
    inout  wire [15:0] fd,
    input  wire        slrd_n,
    input  wire        slwr_n,
    input  wire        sloe_n,
    input  wire [1:0]  fifoadr,
    input  wire        pktend_n,
    input  wire        fpga_drives,   // the FPGA's FD output enable (for the contention check)
    output reg         flaga,         // EP2 empty, active low
    output reg         flagb          // EP6 full, active low
);
    reg [15:0] ep2 [0:65535];
    reg [15:0] ep6 [0:65535];
    integer ep2_wr = 0, ep2_rd = 0;   // EP2 contents: ep2[ep2_rd .. ep2_wr-1]
    integer ep6_wr = 0, ep6_rd = 0;   // EP6 contents: ep6[ep6_rd .. ep6_wr-1]
    integer ep6_commit = 0;           // words before this index are committed (visible to the host)
    integer cq [0:65535];             // end index of each committed packet
    integer cq_head = 0, cq_tail = 0; // committed packets not yet fully read: cq[cq_head .. cq_tail-1]
    integer errors = 0, commits = 0, reads = 0, writes = 0;

    function ep6_full(input dummy);
        ep6_full = (ep6_wr == ep6_commit) && (cq_tail - cq_head >= NBUF);
    endfunction

    function ep6_can_read(input dummy);
        ep6_can_read = (ep6_rd < ep6_commit);
    endfunction

    task ep6_read(output [15:0] w);
        begin
            w = ep6[ep6_rd];
            ep6_rd = ep6_rd + 1;
            if (cq_head < cq_tail && ep6_rd == cq[cq_head]) begin
                cq_head = cq_head + 1;   // buffer free again
            end
        end
    endtask

    task commit;
        begin
            cq[cq_tail] = ep6_wr;
            cq_tail = cq_tail + 1;
            ep6_commit = ep6_wr;
        end
    endtask

    reg  [15:0] fd_q = 16'h0000;
    wire        fx2_drives;
    assign #5 fx2_drives = ~sloe_n;      // SLOE -> FD driver, ~tOEon
    assign fd = fx2_drives ? fd_q : 16'bz;

    initial begin
        flaga = 1'b0;
        flagb = 1'b1;
    end

    task ep2_push(input [15:0] w);
        begin
            ep2[ep2_wr] = w;
            ep2_wr = ep2_wr + 1;
        end
    endtask

    always @(posedge ifclk) begin
        // FIFOADR must be a known level under an active strobe: an x/z FIFOADR (e.g. an undriven pin) selects no
        // endpoint, and `!=` against x is never true, so the comparisons below use `!==`. (Unknown strobe levels
        // are the testbench's check: the pins are legitimately x before the FPGA's reset reaches them.)
        if ((slrd_n === 1'b0 || slwr_n === 1'b0 || pktend_n === 1'b0) && ^fifoadr === 1'bx) begin
            errors = errors + 1;
            $display("%t fx2_model: ERROR strobe with unknown FIFOADR=%b", $time, fifoadr);
        end
        if (!slrd_n && !slwr_n) begin
            errors = errors + 1;
            $display("%t fx2_model: ERROR SLRD and SLWR asserted together", $time);
        end
        if (!slrd_n) begin
            if (fifoadr !== 2'b00 || sloe_n !== 1'b0) begin
                errors = errors + 1;
                $display("%t fx2_model: ERROR read with FIFOADR=%b SLOE#=%b", $time, fifoadr, sloe_n);
            end else if (ep2_rd == ep2_wr) begin
                errors = errors + 1;
                $display("%t fx2_model: ERROR read of an empty EP2", $time);
            end else begin
                ep2_rd = ep2_rd + 1;
                reads = reads + 1;
            end
        end
        if (!slwr_n) begin
            if (fifoadr !== 2'b10) begin
                errors = errors + 1;
                $display("%t fx2_model: ERROR write with FIFOADR=%b", $time, fifoadr);
            end else if (ep6_full(1'b0)) begin
                errors = errors + 1;
                $display("%t fx2_model: ERROR write into a full EP6 (word lost)", $time);
            end else if (^fd === 1'bx) begin
                errors = errors + 1;
                $display("%t fx2_model: ERROR write of an unknown value %h", $time, fd);
            end else begin
                ep6[ep6_wr] = fd;
                ep6_wr = ep6_wr + 1;
                writes = writes + 1;
                if (ep6_wr - ep6_commit == PKT_WORDS) begin
                    commit;   // auto-commit of a full packet
                end
            end
        end
        if (!pktend_n) begin
            if (fifoadr !== 2'b10) begin
                errors = errors + 1;
                $display("%t fx2_model: ERROR PKTEND with FIFOADR=%b", $time, fifoadr);
            end else if (ep6_wr == ep6_commit) begin
                errors = errors + 1;
                $display("%t fx2_model: ERROR PKTEND with nothing to commit (zero-length packet)", $time);
            end else begin
                commit;
                commits = commits + 1;
            end
        end
        if (fx2_drives && fpga_drives) begin
            errors = errors + 1;
            $display("%t fx2_model: ERROR FD driven by the FX2 and the FPGA", $time);
        end
        // Outputs after the IFCLK -> data / flag delay (state as of this edge, including host activity).
        #(FX2_DELAY);
        fd_q  <= ep2[ep2_rd];
        flaga <= (ep2_wr != ep2_rd);
        flagb <= ~ep6_full(1'b0);
    end
endmodule
