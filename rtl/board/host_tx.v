// host_tx: FPGA -> host packet encoder of the board's word-serial protocol (rtl/board/README.md).
//
// Serialises the scan_core result records, pixels and, on request, a status snapshot into 16-bit words for the
// FX2 transmit stream. One packet at a time, never interleaved: at a packet boundary a pending status request
// goes first, then a result record, then a pixel. A record is popped from the core FIFO when it is copied into
// the output shift register; words leave only when the transmit stream is ready, so when the host does not read,
// the core's result FIFO fills and its credit rule stops TRACK tasks (nothing lost); the pixel FIFO overflows by
// the core's own rule (a counted, flagged PIXDROP event, SPEC.md section 6).
//
// Header word: [15:12] 4'hA, [11:8] type, [7:0] tag. RESULT (type 1, tag = task id, 20 payload words: the CoG
// fields, the refinement fields of SPEC.md section 14, then a check word = XOR of header[11:0] and the 19
// payload words before it: the sync nibble is left out so that the check word looks no more like a header
// than any other payload word),
// PIXEL (type 2, tag = task id, 2 words), STATUS (type 3, tag = reply sequence number, 8 words), CAN_STATUS
// (type 4, tag = reply sequence number, shared with STATUS, 9 words: the CAN node's state and counters).
// The check word is accumulated as the words leave (16 flip-flops), not computed from the record at once.
`default_nettype none
`timescale 1ns/1ps

module host_tx #(
    // Register-path latency added by the board top between the core and the DAC / ADC pins, reported in STATUS so
    // that the firmware can add it to the beam delay D, 0 .. 255.
    parameter PIN_LATENCY = 2
) (
    input  wire        clk_i,
    input  wire        rst_i,            // synchronous, active high

    // Result records (scan_core FWFT result FIFO head).
    input  wire        res_valid_i,
    output wire        res_ready_o,
    input  wire [7:0]  res_id_i,
    input  wire [47:0] res_sw_i,
    input  wire [31:0] res_sv_i,
    input  wire [13:0] res_pmin_i,
    input  wire [13:0] res_pmax_i,
    input  wire [14:0] res_count_i,
    input  wire [14:0] res_nabove_i,
    input  wire [3:0]  res_flags_i,      // SPEC.md section 6 flags, bit 3 XFSAT (section 12)
    input  wire        res_rok_i,        // refinement fields, SPEC.md section 14 (0 on a record not refined)
    input  wire [4:0]  res_rk_i,
    input  wire [27:0] res_rp_i,
    input  wire [39:0] res_rf_i,
    input  wire [39:0] res_rg_i,

    // Pixels (scan_core FWFT pixel FIFO head).
    input  wire        pix_valid_i,
    output wire        pix_ready_o,
    input  wire [13:0] pix_value_i,
    input  wire [13:0] pix_index_i,
    input  wire [7:0]  pix_id_i,
    input  wire        pix_last_i,

    // Status snapshot sources.
    input  wire        status_req_i,     // host_rx asks for a STATUS packet (held until status_ack_o)
    output wire        status_ack_o,     // the request is taken at this edge
    input  wire        busy_i,
    input  wire [4:0]  err_i,            // sticky flags, bit 4 XFSAT (SPEC.md section 12)
    input  wire [15:0] cnt_sat_i,
    input  wire [15:0] cnt_pixdrop_i,
    input  wire [15:0] cnt_badtask_i,
    input  wire [15:0] cnt_cfgerr_i,
    input  wire [15:0] cnt_xfsat_i,
    input  wire [5:0]  delay_i,
    input  wire [15:0] rx_err_i,         // host_rx bad-header counter

    // CAN node snapshot (rtl/CAN_SPEC.md section 6), sent instead of STATUS when status_can_i.
    input  wire        status_can_i,     // the pending request is a CAN_STATUS_REQ
    input  wire [1:0]  can_state_i,
    input  wire [8:0]  can_tec_i,
    input  wire [7:0]  can_rec_i,
    input  wire [3:0]  can_q_level_i,
    input  wire [2:0]  can_flags_i,
    input  wire [3:0]  can_mode_i,
    input  wire [15:0] can_txok_i,
    input  wire [15:0] can_rxok_i,
    input  wire [7:0]  can_ovf_i,
    input  wire [7:0]  can_rej_i,
    input  wire [7:0]  can_arb_i,
    input  wire [7:0]  can_bit_i,
    input  wire [7:0]  can_ack_i,
    input  wire [7:0]  can_stuff_i,
    input  wire [7:0]  can_form_i,
    input  wire [7:0]  can_crc_i,
    input  wire [7:0]  can_busoff_i,

    // Word stream to the FX2 PHY.
    output wire        tx_valid_o,
    input  wire        tx_ready_i,
    output wire [15:0] tx_data_o
);

`ifndef SYNTHESIS
    initial begin
        if (PIN_LATENCY < 0 || PIN_LATENCY > 255) begin
            $display("ERROR: host_tx: PIN_LATENCY = %0d, legal 0..255", PIN_LATENCY);
            $finish;
        end
    end
`endif

    localparam [3:0] MAGIC      = 4'hA;
    localparam [3:0] TY_RESULT  = 4'h1;
    localparam [3:0] TY_PIXEL   = 4'h2;
    localparam [3:0] TY_STATUS  = 4'h3;
    localparam [3:0] TY_CANST   = 4'h4;
    localparam [4:0] WORDS_RES  = 5'd21;   // header + 19 + check word
    localparam [4:0] WORDS_PIX  = 5'd3;    // header + 2
    localparam [4:0] WORDS_STAT = 5'd9;    // header + 8
    localparam [4:0] WORDS_CAN  = 5'd10;   // header + 9
    localparam [7:0] PROTO_VERSION = 8'd2;
    localparam [7:0] PIN_LAT    = PIN_LATENCY;

    localparam [4:0] CNT_ONE    = 5'd1;
    localparam [4:0] CNT_TWO    = 5'd2;
    localparam [7:0] SEQ_ONE    = 8'd1;

    reg         send_q, send_d;     // a packet is being sent
    reg [4:0]   left_q, left_d;     // words still to send, 1 .. 21 while send_q
    reg [319:0] sr_q,   sr_d;       // packet shift register, next word in [319:304]
    reg [7:0]   seq_q,  seq_d;      // STATUS sequence number
    reg         chk_q,  chk_d;      // the packet ends with a check word (RESULT)
    reg [15:0]  acc_q,  acc_d;      // XOR of the packet's words sent so far
    wire [15:0] acc_next = acc_q ^ sr_q[319:304];   // ... including the word leaving now

    wire pick_status = !send_q && status_req_i;
    wire pick_res    = !send_q && !status_req_i && res_valid_i;
    wire pick_pix    = !send_q && !status_req_i && !res_valid_i && pix_valid_i;

    assign status_ack_o = pick_status;
    assign res_ready_o  = pick_res;
    assign pix_ready_o  = pick_pix;

    assign tx_valid_o = send_q;
    assign tx_data_o  = sr_q[319:304];

    always @* begin
        send_d = send_q;
        left_d = left_q;
        sr_d   = sr_q;
        seq_d  = seq_q;
        chk_d  = chk_q;
        acc_d  = acc_q;
        if (send_q) begin
            if (tx_ready_i) begin
                sr_d   = {sr_q[303:0], 16'h0000};
                left_d = left_q - CNT_ONE;
                send_d = (left_q != CNT_ONE);
                acc_d  = acc_next;
                // The word after this one is the check word: the XOR of header[11:0] and every payload word.
                if (chk_q && left_q == CNT_TWO) begin
                    sr_d[319:304] = acc_next;
                end
            end
        end else if (pick_status && status_can_i) begin
            send_d = 1'b1;
            left_d = WORDS_CAN;
            seq_d  = seq_q + SEQ_ONE;
            chk_d  = 1'b0;
            acc_d  = 16'h0000;
            sr_d   = {MAGIC, TY_CANST, seq_q,
                      can_state_i, 1'b0, can_tec_i, can_q_level_i,
                      can_rec_i, 1'b0, can_flags_i, can_mode_i,
                      can_txok_i,
                      can_rxok_i,
                      can_ovf_i, can_rej_i,
                      can_arb_i, can_bit_i,
                      can_ack_i, can_stuff_i,
                      can_form_i, can_crc_i,
                      can_busoff_i, 8'h00,
                      160'h0};
        end else if (pick_status) begin
            send_d = 1'b1;
            left_d = WORDS_STAT;
            seq_d  = seq_q + SEQ_ONE;
            chk_d  = 1'b0;
            acc_d  = 16'h0000;
            sr_d   = {MAGIC, TY_STATUS, seq_q,
                      busy_i, 2'b00, err_i, 2'b00, delay_i,
                      cnt_sat_i, cnt_pixdrop_i, cnt_badtask_i, cnt_cfgerr_i, cnt_xfsat_i,
                      rx_err_i,
                      PIN_LAT, PROTO_VERSION,
                      176'h0};
        end else if (pick_res) begin
            send_d = 1'b1;
            left_d = WORDS_RES;
            chk_d  = 1'b1;
            acc_d  = {MAGIC, 12'h000};   // cancels the header's sync nibble: the check word covers header[11:0]
            sr_d   = {MAGIC, TY_RESULT, res_id_i,
                      12'h000, res_flags_i,
                      res_sw_i,
                      res_sv_i,
                      2'b00, res_pmin_i,
                      2'b00, res_pmax_i,
                      1'b0, res_count_i,
                      1'b0, res_nabove_i,
                      res_rok_i, 10'h000, res_rk_i,
                      4'h0, res_rp_i,
                      8'h00, res_rf_i,
                      8'h00, res_rg_i};
        end else if (pick_pix) begin
            send_d = 1'b1;
            left_d = WORDS_PIX;
            chk_d  = 1'b0;
            acc_d  = 16'h0000;
            sr_d   = {MAGIC, TY_PIXEL, pix_id_i,
                      pix_last_i, 1'b0, pix_index_i,
                      2'b00, pix_value_i,
                      272'h0};
        end
    end

    always @(posedge clk_i) begin
        if (rst_i) begin
            send_q <= 1'b0;
            left_q <= 5'd0;
            seq_q  <= 8'd0;
            chk_q  <= 1'b0;
        end else begin
            send_q <= send_d;
            left_q <= left_d;
            seq_q  <= seq_d;
            chk_q  <= chk_d;
        end
    end

    // Shift register and check accumulator: data only, no reset (both are loaded with every packet).
    always @(posedge clk_i) begin
        sr_q  <= sr_d;
        acc_q <= acc_d;
    end

endmodule

`default_nettype wire
