// beam_xform: the beam transform between the position registers and the DAC pins (SPEC.md section 12).
//
//   q     = trunc_3(p - c)                          p, c: 14.14 unsigned; q: signed 15.3 (18 bits)
//   u     = m00*qx + m01*qy,  v = m10*qx + m11*qy   m..: signed 2.16 (18 bits); one 18x18 multiply per product
//   dac_x = sat14(ox + floor(u / 2^19)),  dac_y = sat14(oy + floor(v / 2^19))     o.: signed 16-bit integer
//
// Pipeline, latency 3 (the DAC after edge e is the transform of the position register after edge e-3, with the
// coefficient set that was active after edge e-3):
//   edge e-2 : stage 1 - q = (p - c) >>> 11, with c of the active set.
//   edge e-1 : stage 2 - s = floor((m*q + m*q + o*2^19) / 2^19) = o + floor(u / 2^19), 18-bit signed (exact:
//                        |u| <= 2^35 and |o| < 2^15, so the 37-bit sum and s in -98304 .. 98303 never wrap).
//   edge e   : stage 3 - dac = clamp of s to 0 .. 16383; clamped in either axis: XFSAT event at this edge.
// A sample tag (payload TAG_W bits plus a valid bit) travels alongside, so that the tag leaving stage 3 belongs
// to the sample on the DAC now, and xfsat_o says whether that sample's code is clamped.
//
// Registers (SPEC.md section 12; a write is accepted iff its data pass the rule of its address, busy or not):
//   0x2..0x5 XF_M00 / M01 / M10 / M11  wdata[17:0], signed 2.16; wdata must be the sign extension of it
//   0x6, 0x7 XF_CX / XF_CY             wdata[27:0], 14.14 unsigned; wdata < 2^28
//   0x8, 0x9 XF_OX / XF_OY             wdata[15:0], signed; wdata must be the sign extension of it
//   0xA      XF_COMMIT                 wdata == 1: the shadow set becomes the active set at this edge
// reg_ok_o tells status_regs that the write of this edge is taken here (any other write there is a CFGERR).
//
// Active set. The centre (read by stage 1) is copied from the shadow registers at the commit edge. The matrix
// and the offsets are read one edge later in the pipeline (stage 2 works on the q formed one edge earlier), so
// their active copies are loaded one edge after the commit, again from the shadow registers: there is one
// register write port, and the commit edge's write is the commit itself, so the shadow registers after the
// commit edge hold exactly the committed values. Stage 2 therefore always sees the set that stage 1 saw: the
// set is never half-applied, and a commit at edge k switches the DAC between edges k+2 and k+3.
//
// Reset: shadow and active sets are the identity (m00 = m11 = 1.0, the rest 0) and the pipeline holds position
// 0 transformed by it, so the DAC shows 0.
//
// SPEC.md (version 1.3) sections implemented here: 12 (datapath, exact sums, saturation and the XFSAT event on
// every edge a clamped code is on the DAC, latency 3, the write rules on all 32 wdata bits, commit timing),
// 1 (a reset edge ignores register writes), 9 (reset state), 10 (diagram 5).
`default_nettype none
`timescale 1ns/1ps

module beam_xform #(
    // Width in bits of the sample tag carried alongside the positions, 1 .. 256.
    parameter TAG_W = 8
) (
    input  wire             clk_i,
    input  wire             rst_i,          // synchronous, active high: identity, DAC 0, no tags in flight

    // Register write port (shared with status_regs).
    input  wire             reg_we_i,
    input  wire [3:0]       reg_addr_i,
    input  wire [31:0]      reg_wdata_i,
    output wire             reg_ok_o,       // the write at this edge is accepted by a transform register

    // Position registers of the beam engine and the tag of the sample they hold (tag_valid_i: a sample).
    input  wire [27:0]      pos_x_i,        // 14.14 unsigned
    input  wire [27:0]      pos_y_i,        // 14.14 unsigned
    input  wire             tag_valid_i,
    input  wire [TAG_W-1:0] tag_i,

    // DAC codes, and the tag of the sample they show (3 edges behind the inputs).
    output wire [13:0]      dac_x_o,
    output wire [13:0]      dac_y_o,
    output wire             xfsat_o,        // the codes on the DAC now are clamped (x or y)
    output wire             xfsat_ev_o,     // XFSAT event at this edge: the codes after it are clamped
    output wire             tag_valid_o,
    output wire [TAG_W-1:0] tag_o
);

`ifndef SYNTHESIS
    /* verilator coverage_off */
    initial begin
        if (TAG_W < 1 || TAG_W > 256) begin
            $display("ERROR: beam_xform: TAG_W = %0d, legal 1..256", TAG_W);
            $finish;
        end
    end
    /* verilator coverage_on */
`endif

    localparam [3:0]  ADDR_M00    = 4'h2;
    localparam [3:0]  ADDR_M01    = 4'h3;
    localparam [3:0]  ADDR_M10    = 4'h4;
    localparam [3:0]  ADDR_M11    = 4'h5;
    localparam [3:0]  ADDR_CX     = 4'h6;
    localparam [3:0]  ADDR_CY     = 4'h7;
    localparam [3:0]  ADDR_OX     = 4'h8;
    localparam [3:0]  ADDR_OY     = 4'h9;
    localparam [3:0]  ADDR_COMMIT = 4'hA;

    localparam [17:0] M_ONE   = 18'h10000;   // 1.0 in signed 2.16
    localparam [13:0] DAC_MAX = 14'h3FFF;

    // ---------------------------------------------------------------- register writes
    wire m_ok   = (reg_wdata_i[31:17] == 15'h0000) | (reg_wdata_i[31:17] == 15'h7FFF);     // sext of [17:0]
    wire c_ok   = (reg_wdata_i[31:28] == 4'h0);                                            // < 2^28
    wire o_ok   = (reg_wdata_i[31:15] == 17'h00000) | (reg_wdata_i[31:15] == 17'h1FFFF);   // sext of [15:0]
    wire cmt_ok = (reg_wdata_i == 32'd1);

    reg addr_ok;   // the write data pass the rule of their address (0x2 .. 0xA)
    always @* begin
        case (reg_addr_i)
            ADDR_M00, ADDR_M01, ADDR_M10, ADDR_M11: addr_ok = m_ok;
            ADDR_CX, ADDR_CY:                       addr_ok = c_ok;
            ADDR_OX, ADDR_OY:                       addr_ok = o_ok;
            ADDR_COMMIT:                            addr_ok = cmt_ok;
            default:                                addr_ok = 1'b0;
        endcase
    end

    wire wr     = reg_we_i & addr_ok;
    wire commit = wr & (reg_addr_i == ADDR_COMMIT);
    assign reg_ok_o = wr;

    // Shadow set (written by the host, invisible until a commit).
    reg [17:0] sh_m00_q;   // signed 2.16
    reg [17:0] sh_m01_q;
    reg [17:0] sh_m10_q;
    reg [17:0] sh_m11_q;
    reg [27:0] sh_cx_q;    // 14.14 unsigned
    reg [27:0] sh_cy_q;
    reg [15:0] sh_ox_q;    // signed integer, DAC LSB
    reg [15:0] sh_oy_q;

    // Active set: centre as of the commit edge, matrix and offsets one edge later (see the header).
    reg [27:0] cx_q;       // 14.14 unsigned
    reg [27:0] cy_q;
    reg        cmt_q;      // a commit was accepted at the last edge
    reg [17:0] m00_q;      // signed 2.16
    reg [17:0] m01_q;
    reg [17:0] m10_q;
    reg [17:0] m11_q;
    reg [15:0] ox_q;       // signed integer
    reg [15:0] oy_q;

    // The next state is computed here, at the edges with an accepted write or a commit (every register holds
    // otherwise): a simulator evaluates it once per edge, not whenever an input changes.
    always @(posedge clk_i) begin
        if (rst_i) begin
            sh_m00_q <= M_ONE;
            sh_m01_q <= 18'd0;
            sh_m10_q <= 18'd0;
            sh_m11_q <= M_ONE;
            sh_cx_q  <= 28'd0;
            sh_cy_q  <= 28'd0;
            sh_ox_q  <= 16'd0;
            sh_oy_q  <= 16'd0;
            cx_q     <= 28'd0;
            cy_q     <= 28'd0;
            cmt_q    <= 1'b0;
            m00_q    <= M_ONE;
            m01_q    <= 18'd0;
            m10_q    <= 18'd0;
            m11_q    <= M_ONE;
            ox_q     <= 16'd0;
            oy_q     <= 16'd0;
        end else begin
            if (wr) begin
                case (reg_addr_i)
                    ADDR_M00: sh_m00_q <= reg_wdata_i[17:0];
                    ADDR_M01: sh_m01_q <= reg_wdata_i[17:0];
                    ADDR_M10: sh_m10_q <= reg_wdata_i[17:0];
                    ADDR_M11: sh_m11_q <= reg_wdata_i[17:0];
                    ADDR_CX:  sh_cx_q  <= reg_wdata_i[27:0];
                    ADDR_CY:  sh_cy_q  <= reg_wdata_i[27:0];
                    ADDR_OX:  sh_ox_q  <= reg_wdata_i[15:0];
                    ADDR_OY:  sh_oy_q  <= reg_wdata_i[15:0];
                    default: ;   // XF_COMMIT changes no shadow register
                endcase
            end
            if (commit) begin
                cx_q <= sh_cx_q;
                cy_q <= sh_cy_q;
            end
            cmt_q <= commit;
            if (cmt_q) begin
                m00_q <= sh_m00_q;
                m01_q <= sh_m01_q;
                m10_q <= sh_m10_q;
                m11_q <= sh_m11_q;
                ox_q  <= sh_ox_q;
                oy_q  <= sh_oy_q;
            end
        end
    end

    // ---------------------------------------------------------------- stage 1: q = trunc_3(p - c)
    // p - c is exact in 29-bit two's complement (|p - c| < 2^28 raw); dropping its 11 low bits is the arithmetic
    // shift that truncates toward minus infinity to 2^-3 LSB.
    wire [28:0] dx   = {1'b0, pos_x_i} - {1'b0, cx_q};   // signed 15.14
    wire [28:0] dy   = {1'b0, pos_y_i} - {1'b0, cy_q};
    wire [17:0] qx_d = dx[28:11];
    wire [17:0] qy_d = dy[28:11];
    reg  [17:0] qx_q;                                    // signed 15.3
    reg  [17:0] qy_q;

    // ---------------------------------------------------------------- stage 2: s = o + floor(u / 2^19)
    // Four signed 18x18 products (one MULT18X18 each), signed 17.19; the offset enters at weight 2^19 so that a
    // single 37-bit sum per axis carries it (o is an integer: floor(u / 2^19) + o = floor((u + o 2^19) / 2^19)).
    wire signed [35:0] p00 = $signed(m00_q) * $signed(qx_q);
    wire signed [35:0] p01 = $signed(m01_q) * $signed(qy_q);
    wire signed [35:0] p10 = $signed(m10_q) * $signed(qx_q);
    wire signed [35:0] p11 = $signed(m11_q) * $signed(qy_q);
    wire [36:0] sum_u = {p00[35], p00} + {p01[35], p01} + {{2{ox_q[15]}}, ox_q, 19'd0};   // signed 18.19
    wire [36:0] sum_v = {p10[35], p10} + {p11[35], p11} + {{2{oy_q[15]}}, oy_q, 19'd0};
    wire [17:0] sx_d  = sum_u[36:19];
    wire [17:0] sy_d  = sum_v[36:19];
    reg  [17:0] sx_q;                                    // signed integer, -98304 .. 98303
    reg  [17:0] sy_q;

    // The fraction of p - c below 2^-3 (trunc_3) and the 19 fraction bits of the sums (floor) are dropped by
    // design: named unused_* so that lint knows.
    wire [59:0] unused_frac = {dx[10:0], dy[10:0], sum_u[18:0], sum_v[18:0]};

    // ---------------------------------------------------------------- stage 3: sat14
    wire        lo_x  = sx_q[17];                           // below 0
    wire        lo_y  = sy_q[17];
    wire        hi_x  = ~sx_q[17] & (sx_q[16:14] != 3'd0);   // above 16383
    wire        hi_y  = ~sy_q[17] & (sy_q[16:14] != 3'd0);
    wire [13:0] dac_x_d = lo_x ? 14'd0 : (hi_x ? DAC_MAX : sx_q[13:0]);
    wire [13:0] dac_y_d = lo_y ? 14'd0 : (hi_y ? DAC_MAX : sy_q[13:0]);
    wire        xfsat_d = lo_x | hi_x | lo_y | hi_y;
    reg  [13:0] dac_x_q;
    reg  [13:0] dac_y_q;
    reg         xfsat_q;

    always @(posedge clk_i) begin
        if (rst_i) begin
            qx_q    <= 18'd0;
            qy_q    <= 18'd0;
            sx_q    <= 18'd0;
            sy_q    <= 18'd0;
            dac_x_q <= 14'd0;
            dac_y_q <= 14'd0;
            xfsat_q <= 1'b0;
        end else begin
            qx_q    <= qx_d;
            qy_q    <= qy_d;
            sx_q    <= sx_d;
            sy_q    <= sy_d;
            dac_x_q <= dac_x_d;
            dac_y_q <= dac_y_d;
            xfsat_q <= xfsat_d;
        end
    end

    assign dac_x_o    = dac_x_q;
    assign dac_y_o    = dac_y_q;
    assign xfsat_o    = xfsat_q;
    assign xfsat_ev_o = xfsat_d;

    // ---------------------------------------------------------------- sample tags, 3 edges
    reg [2:0]       tv_q;   // valid bits of stages 1 .. 3
    reg [TAG_W-1:0] t1_q;   // payload, no reset (read only under its valid bit)
    reg [TAG_W-1:0] t2_q;
    reg [TAG_W-1:0] t3_q;

    always @(posedge clk_i) begin
        if (rst_i) begin
            tv_q <= 3'b000;
        end else begin
            tv_q <= {tv_q[1:0], tag_valid_i};
        end
    end

    always @(posedge clk_i) begin
        t1_q <= tag_i;
        t2_q <= t1_q;
        t3_q <= t2_q;
    end

    assign tag_valid_o = tv_q[2];
    assign tag_o       = t3_q;

endmodule

`default_nettype wire
