// cog_unit: pixel averaging, pixel stream and the per-line centre-of-gravity record (SPEC.md section 6).
//
// Input: the delayed sample tag and the ADC code paired with it at this edge. Pipeline, for a pixel whose last
// sample is captured at edge f (the pixel's completion edge):
//   edge f   : sample stage  - the ADC code is added to the pixel sum (acc_q); RAIL / SAT / XFSAT flags
//                              collected.
//   edge f+1 : stage 1       - p = sum >> log2(A); pixel pushed into the pixel FIFO (IMAGE) or dropped if the
//                              FIFO is full; t(p) = p - T if p >= T else 0; p > T.
//   edge f+2 : stage 2       - registered product i * t(p) (14 x 14 bits, one MULT18X18).
//   edge f+3 : stage 3       - line accumulators s_w, s_v, p_min, p_max, n_above, flags.
//   edge f+4 : (outside)     - the record of a finished TRACK line is pushed into the result FIFO; the line is
//                              complete (line_done_o is 1 before this edge).
// Lines may follow each other with no gap: every accumulator restarts on the first sample / first pixel.
//
// SPEC.md (version 1.3) sections implemented here: 6 (averaging p_i = floor(sum / A), the per-line record:
// s_w < 2^41, s_v, pmin / pmax of the averaged pixels, nabove, flags SAT / PIXDROP / RAIL over every captured
// code / XFSAT; the pixel push at f+1 judged on the occupancy before the edge; the record at f+4; line
// completion), 12 (XFSAT record flag only for samples), 10 (diagrams 1 to 3).
`default_nettype none
`timescale 1ns/1ps

module cog_unit (
    input  wire        clk_i,
    input  wire        rst_i,          // synchronous, active high

    // Delayed sample tag and its ADC code.
    input  wire        valid_i,        // a sample's ADC code is captured at this edge
    input  wire        pfirst_i,       // first sample of its pixel
    input  wire        plast_i,        // last sample of its pixel: the pixel completes at this edge
    input  wire        llast_i,        // the pixel is the last one of its line
    input  wire        sat_i,          // the sample's position saturated
    input  wire        xfsat_i,        // the sample's DAC code was clamped by the beam transform
    input  wire [13:0] idx_i,          // pixel index i
    input  wire [3:0]  avg_i,          // log2 A, 0 .. 14
    input  wire [13:0] thresh_i,       // threshold T
    input  wire [7:0]  id_i,           // line id
    input  wire [1:0]  mode_i,         // bit 0 TRACK, bit 1 IMAGE
    input  wire [13:0] adc_i,          // ADC code, 14-bit unsigned

    // Pixel stream (push at this edge).
    input  wire        pix_full_i,     // the pixel FIFO is full before this edge
    output wire        pix_push_o,     // push the pixel
    output wire [13:0] pix_value_o,    // p_i
    output wire [13:0] pix_index_o,    // i
    output wire [7:0]  pix_id_o,       // line id
    output wire        pix_last_o,     // i == N-1
    output wire        pixdrop_o,      // an IMAGE pixel is dropped at this edge (PIXDROP event)

    // The pixel completed at the last edge, for the refinement unit (any mode; value and index as above).
    output wire        px_valid_o,
    output wire        px_track_o,     // its line has TRACK set
    output wire [3:0]  px_avg_o,       // log2 A of its line

    // Line record (registered; pushed into the result FIFO at the next edge while rec_push_o).
    output wire        rec_push_o,     // a TRACK line's record is final
    output wire [7:0]  rec_id_o,
    output wire [40:0] rec_sw_o,       // sum i * t(p_i), integer
    output wire [27:0] rec_sv_o,       // sum t(p_i), integer
    output wire [13:0] rec_pmin_o,
    output wire [13:0] rec_pmax_o,
    output wire [14:0] rec_count_o,    // N
    output wire [14:0] rec_nabove_o,   // number of p_i > T
    output wire [3:0]  rec_flags_o,    // bit 0 SAT, bit 1 PIXDROP, bit 2 RAIL, bit 3 XFSAT
    output wire        line_done_o     // a line (any mode) is complete at the next edge
);

    localparam [13:0] ADC_MAX = 14'h3FFF;

    // ---- sample stage ----
    reg [27:0] acc_q;              // sum of the pixel's ADC codes, 28-bit unsigned integer (up to 2^14 codes)
    reg [2:0]  pfl_q;              // pixel flags so far: {XFSAT, RAIL, SAT}
    reg        pdone_q;            // a pixel completed at the last edge
    reg [13:0] s_idx_q;            // its index
    reg        s_last_q;           // it is the line's last pixel
    reg [3:0]  s_avg_q;            // log2 A
    reg [13:0] s_thr_q;            // threshold T
    reg [7:0]  s_id_q;             // line id
    reg [1:0]  s_mode_q;           // line mode

    // ---- stage 1 ----
    reg        v1_q;               // stage holds a pixel
    reg [13:0] p1_q;               // pixel value p
    reg [13:0] t1_q;               // t(p)
    reg        ab1_q;              // p > T
    reg [13:0] idx1_q;
    reg        last1_q;
    reg [7:0]  id1_q;
    reg        trk1_q;             // TRACK
    reg [3:0]  fl1_q;              // {XFSAT, RAIL, PIXDROP, SAT}

    // ---- stage 2 ----
    reg        v2_q;
    reg [27:0] m2_q;               // i * t(p), 28-bit unsigned integer
    reg [13:0] p2_q;
    reg [13:0] t2_q;
    reg        ab2_q;
    reg [13:0] idx2_q;
    reg        last2_q;
    reg [7:0]  id2_q;
    reg        trk2_q;
    reg [3:0]  fl2_q;

    // ---- stage 3: line accumulators ----
    reg [40:0] sw_q;               // s_w, 41-bit unsigned integer (< 2^41, section 6)
    reg [27:0] sv_q;               // s_v, 28-bit unsigned integer (< 2^28)
    reg [13:0] pmin_q;
    reg [13:0] pmax_q;
    reg [14:0] nab_q;              // n_above, 0 .. 16384
    reg [3:0]  lfl_q;              // line flags {XFSAT, RAIL, PIXDROP, SAT}
    reg [7:0]  rid_q;              // line id
    reg [14:0] cnt_q;              // index + 1 of the latest pixel: N after the last one
    reg        rpush_q;            // a TRACK line's record is final
    reg        ldone_q;            // a line's last pixel went through stage 3

    // Stage-1 combinational values.
    wire [13:0] p     = acc_q[{1'b0, s_avg_q} +: 14];   // floor(sum / A)
    wire        image = pdone_q & s_mode_q[1];
    assign pix_push_o  = image & ~pix_full_i;
    assign pixdrop_o   = image & pix_full_i;
    assign pix_value_o = p;
    assign pix_index_o = s_idx_q;
    assign pix_id_o    = s_id_q;
    assign pix_last_o  = s_last_q;
    assign px_valid_o  = pdone_q;
    assign px_track_o  = s_mode_q[0];
    assign px_avg_o    = s_avg_q;

    wire rail   = (adc_i == 14'd0) | (adc_i == ADC_MAX);
    wire first2 = (idx2_q == 14'd0);

    // Next state in the clocked blocks, each stage loaded only when it takes a sample / pixel (and holding
    // otherwise), as separate next-state logic with hold defaults would do: a simulator evaluates it once per
    // edge and skips the idle stages.
    // Valid bits: reset.
    always @(posedge clk_i) begin
        if (rst_i) begin
            pdone_q <= 1'b0;
            v1_q    <= 1'b0;
            v2_q    <= 1'b0;
            rpush_q <= 1'b0;
            ldone_q <= 1'b0;
        end else begin
            pdone_q <= valid_i & plast_i;
            v1_q    <= pdone_q;
            v2_q    <= v1_q;
            rpush_q <= v2_q & last2_q & trk2_q;
            ldone_q <= v2_q & last2_q;
        end
    end

    // Datapath: only read under the valid bits above (or restarted by a first sample / first pixel).
    always @(posedge clk_i) begin
        // sample stage
        if (valid_i) begin
            acc_q <= (pfirst_i ? 28'd0 : acc_q) + {14'd0, adc_i};
            pfl_q <= (pfirst_i ? 3'b000 : pfl_q) | {xfsat_i, rail, sat_i};
            if (plast_i) begin
                s_idx_q  <= idx_i;
                s_last_q <= llast_i;
                s_avg_q  <= avg_i;
                s_thr_q  <= thresh_i;
                s_id_q   <= id_i;
                s_mode_q <= mode_i;
            end
        end

        // stage 1
        if (pdone_q) begin
            p1_q    <= p;
            t1_q    <= (p >= s_thr_q) ? (p - s_thr_q) : 14'd0;
            ab1_q   <= (p > s_thr_q);
            idx1_q  <= s_idx_q;
            last1_q <= s_last_q;
            id1_q   <= s_id_q;
            trk1_q  <= s_mode_q[0];
            fl1_q   <= {pfl_q[2], pfl_q[1], pixdrop_o, pfl_q[0]};
        end

        // stage 2
        if (v1_q) begin
            m2_q    <= {14'd0, idx1_q} * {14'd0, t1_q};
            p2_q    <= p1_q;
            t2_q    <= t1_q;
            ab2_q   <= ab1_q;
            idx2_q  <= idx1_q;
            last2_q <= last1_q;
            id2_q   <= id1_q;
            trk2_q  <= trk1_q;
            fl2_q   <= fl1_q;
        end

        // stage 3
        if (v2_q) begin
            sw_q   <= (first2 ? 41'd0 : sw_q) + {13'd0, m2_q};
            sv_q   <= (first2 ? 28'd0 : sv_q) + {14'd0, t2_q};
            pmin_q <= (first2 || p2_q < pmin_q) ? p2_q : pmin_q;
            pmax_q <= (first2 || p2_q > pmax_q) ? p2_q : pmax_q;
            nab_q  <= (first2 ? 15'd0 : nab_q) + {14'd0, ab2_q};
            lfl_q  <= (first2 ? 4'b0000 : lfl_q) | fl2_q;
            rid_q  <= id2_q;
            cnt_q  <= {1'b0, idx2_q} + 15'd1;
        end
    end

    assign rec_push_o   = rpush_q;
    assign rec_id_o     = rid_q;
    assign rec_sw_o     = sw_q;
    assign rec_sv_o     = sv_q;
    assign rec_pmin_o   = pmin_q;
    assign rec_pmax_o   = pmax_q;
    assign rec_count_o  = cnt_q;
    assign rec_nabove_o = nab_q;
    assign rec_flags_o  = lfl_q;
    assign line_done_o  = ldone_q;

`ifdef FORMAL
    `define SCAN_INV_CHECKS
`elsif SYNTHESIS
`else
    `define SCAN_INV_CHECKS
`endif
    // Not part of the design's coverage (rtl_coverage): checks, never true in a correct run.
    /* verilator coverage_off */
`ifdef SCAN_INV_CHECKS
    // Invariant checks (not synthesized): the accumulators never wrap (SPEC section 6: a pixel sums at most
    // 2^14 codes of 14 bits, a line at most 16384 pixels, so s_v < 2^28 and s_w < 2^41). Simulation:
    // "SCAN_ASSERT accu <instance>: ..." and $stop; formal/ checks the same expressions.
    // Carry out of each accumulator's add (the sums themselves are the datapath's; unused_* keeps lint quiet).
    wire        acc_carry, sv_carry, sw_carry;
    wire [27:0] unused_acc_sum, unused_sv_sum;
    wire [40:0] unused_sw_sum;
    assign {acc_carry, unused_acc_sum} = {1'b0, (pfirst_i ? 28'd0 : acc_q)} + {15'd0, adc_i};
    assign {sv_carry, unused_sv_sum}   = {1'b0, (first2 ? 28'd0 : sv_q)} + {15'd0, t2_q};
    assign {sw_carry, unused_sw_sum}   = {1'b0, (first2 ? 41'd0 : sw_q)} + {14'd0, m2_q};
    wire inv_acc_nowrap = !(valid_i && acc_carry);
    wire inv_sv_nowrap  = !(v2_q && sv_carry);
    wire inv_sw_nowrap  = !(v2_q && sw_carry);
`endif
`ifndef SYNTHESIS
    always @(posedge clk_i) begin
        if (!rst_i && (!inv_acc_nowrap || !inv_sv_nowrap || !inv_sw_nowrap)) begin
            $display("SCAN_ASSERT accu %m: accumulator wraps (pixel %b, s_v %b, s_w %b) at %0t",
                     !inv_acc_nowrap, !inv_sv_nowrap, !inv_sw_nowrap, $time);
            $stop;
        end
    end
`endif
    /* verilator coverage_on */
`ifdef FORMAL
    always @(posedge clk_i) begin
        if (!rst_i) begin
            assert (inv_acc_nowrap);
            assert (inv_sv_nowrap);
            assert (inv_sw_nowrap);
        end
    end
`endif

endmodule

`default_nettype wire
