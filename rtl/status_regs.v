// status_regs: register file, sticky error flags and saturating error counters (SPEC.md sections 7 and 8).
//
// Registers (written with reg_we_i at an edge):
//   0x0 DELAY     wdata[5:0]: beam delay D; accepted iff busy_i (busy_o before the edge) is 0 and wdata < 64.
//   0x1 ERR_CLEAR wdata[4:0]: clear each flag whose bit is set (SAT, PIXDROP, BADTASK, CFGERR, XFSAT) and its
//                 counter; wdata[31:5] must be 0.
//   0x2..0xA      beam transform registers: taken by beam_xform, which says so on xf_ok_i.
//   0xB..0xF      reserved.
// A refused write changes nothing and is a CFGERR event. Flags: bit 0 SAT, 1 PIXDROP, 2 BADTASK, 3 CFGERR,
// 4 XFSAT. A clear and an event of the same kind at the same edge: the clear applies first (flag 1, counter 1
// after it).
//
// SPEC.md (version 1.3) sections implemented here: 7 (five sticky flags, saturating counters), 8 (DELAY and
// ERR_CLEAR rules on the whole 32-bit wdata, reserved addresses, a refused write is one CFGERR), 12 (XFSAT flag
// and counter; transform writes are accepted by beam_xform), 1 and 9 (reset wins, reset state).
`default_nettype none
`timescale 1ns/1ps

module status_regs (
    input  wire        clk_i,
    input  wire        rst_i,           // synchronous, active high: D = 0, flags and counters 0
    input  wire        reg_we_i,
    input  wire [3:0]  reg_addr_i,
    input  wire [31:0] reg_wdata_i,
    input  wire        busy_i,          // busy_o as it was before this edge
    input  wire        sat_ev_i,        // SAT event at this edge
    input  wire        pixdrop_ev_i,    // PIXDROP event at this edge
    input  wire        badtask_ev_i,    // BADTASK event at this edge
    input  wire        xfsat_ev_i,      // XFSAT event at this edge
    input  wire        xf_ok_i,         // the write at this edge is accepted by a beam transform register
    output wire [4:0]  err_o,
    output wire [15:0] cnt_sat_o,
    output wire [15:0] cnt_pixdrop_o,
    output wire [15:0] cnt_badtask_o,
    output wire [15:0] cnt_cfgerr_o,
    output wire [15:0] cnt_xfsat_o,
    output wire [5:0]  delay_o,         // beam delay D, 0 .. 63
    output wire        delay_wr_o       // a DELAY write is accepted at this edge
);

    localparam [3:0] ADDR_DELAY     = 4'h0;
    localparam [3:0] ADDR_ERR_CLEAR = 4'h1;

    reg [5:0]  delay_q;
    reg [4:0]  err_q;
    reg [15:0] csat_q;
    reg [15:0] cdrop_q;
    reg [15:0] cbad_q;
    reg [15:0] ccfg_q;
    reg [15:0] cxf_q;

    // Counter after an optional clear and an optional event, saturating at 65535.
    function [15:0] cnt_next;
        input [15:0] q;
        input        clr;
        input        ev;
        reg   [15:0] c;
        begin
            c = clr ? 16'd0 : q;
            if (ev && c != 16'hFFFF) begin
                c = c + 16'd1;
            end
            cnt_next = c;
        end
    endfunction

    wire       delay_ok = reg_we_i & (reg_addr_i == ADDR_DELAY) & ~busy_i & (reg_wdata_i[31:6] == 26'd0);
    wire       clr_ok   = reg_we_i & (reg_addr_i == ADDR_ERR_CLEAR) & (reg_wdata_i[31:5] == 27'd0);
    wire       cfg_ev   = reg_we_i & ~delay_ok & ~clr_ok & ~xf_ok_i;
    wire [4:0] clr      = clr_ok ? reg_wdata_i[4:0] : 5'd0;
    wire [4:0] ev       = {xfsat_ev_i, cfg_ev, badtask_ev_i, pixdrop_ev_i, sat_ev_i};

    // The next state is computed in the clocked block, and only at an edge with a write, a clear or an event
    // (otherwise every register holds): the same registers as separate next-state logic, evaluated once per
    // edge by a simulator instead of whenever an input changes.
    always @(posedge clk_i) begin
        if (rst_i) begin
            delay_q <= 6'd0;
            err_q   <= 5'd0;
            csat_q  <= 16'd0;
            cdrop_q <= 16'd0;
            cbad_q  <= 16'd0;
            ccfg_q  <= 16'd0;
            cxf_q   <= 16'd0;
        end else begin
            if (delay_ok)
                delay_q <= reg_wdata_i[5:0];
            if ((clr | ev) != 5'd0) begin
                err_q   <= (err_q & ~clr) | ev;
                csat_q  <= cnt_next(csat_q,  clr[0], ev[0]);
                cdrop_q <= cnt_next(cdrop_q, clr[1], ev[1]);
                cbad_q  <= cnt_next(cbad_q,  clr[2], ev[2]);
                ccfg_q  <= cnt_next(ccfg_q,  clr[3], ev[3]);
                cxf_q   <= cnt_next(cxf_q,   clr[4], ev[4]);
            end
        end
    end

    assign err_o         = err_q;
    assign cnt_sat_o     = csat_q;
    assign cnt_pixdrop_o = cdrop_q;
    assign cnt_badtask_o = cbad_q;
    assign cnt_cfgerr_o  = ccfg_q;
    assign cnt_xfsat_o   = cxf_q;
    assign delay_o       = delay_q;
    assign delay_wr_o    = delay_ok;

endmodule

`default_nettype wire
