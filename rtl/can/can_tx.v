// CAN 2.0A position transmitter: bit timing, framing, stuffing, CRC-15, monitoring, error counters and states,
// transmit queue. The contract is rtl/CAN_SPEC.md (cited as "CAN_SPEC section N"); the golden model
// crates/can-bus/src/node.rs implements the same text and is compared with this module every cycle.
//
// Structure: one combinational block computes the whole next state (time quanta and bit timing, section 2;
// the protocol engine at the sample point, section 4; the driven bit at a new bit, section 5; the queue,
// section 3), one clocked block registers it.
`default_nettype none
`timescale 1ns/1ps

module can_tx (
    input  wire        clk_i,
    input  wire        rst_i,
    input  wire        rx_i,
    input  wire        cfg_we_i,
    input  wire [16:0] cfg_i,
    input  wire        q_we_i,
    input  wire [10:0] q_id_i,
    input  wire [3:0]  q_dlc_i,
    input  wire [63:0] q_data_i,
    input  wire        flags_clr_i,
    output wire        tx_o,
    output wire [1:0]  state_o,
    output wire [8:0]  tec_o,
    output wire [7:0]  rec_o,
    output wire [3:0]  q_level_o,
    output wire [2:0]  flags_o,
    output wire [7:0]  ovf_cnt_o,
    output wire [7:0]  rej_cnt_o,
    output wire [15:0] txok_cnt_o,
    output wire [15:0] rxok_cnt_o,
    output wire [7:0]  arb_cnt_o,
    output wire [7:0]  bit_cnt_o,
    output wire [7:0]  ack_cnt_o,
    output wire [7:0]  stuff_cnt_o,
    output wire [7:0]  form_cnt_o,
    output wire [7:0]  crc_cnt_o,
    output wire [7:0]  busoff_cnt_o,
    output wire [3:0]  mode_o
);
    // Modes (CAN_SPEC section 6, mode_o).
    localparam [3:0] M_INTEG = 4'd0, M_IDLE = 4'd1, M_FRAME = 4'd2, M_EFLAG = 4'd3, M_EWAIT = 4'd4,
                     M_EDELIM = 4'd5, M_INTERM = 4'd6, M_SUSPEND = 4'd7, M_BUSOFF = 4'd8;
    // Default timing (CAN_SPEC section 2): BRP 1, TSEG1 19, TSEG2 5, SJW 4, as {sjw-1, tseg2-1, tseg1-1, brp-1}.
    localparam [16:0] CFG_DEFAULT = {2'd3, 4'd4, 5'd18, 6'd0};
    localparam [14:0] CRC_POLY = 15'h4599;

    // ---------------------------------------------------------------- state
    reg [16:0] cfg;
    reg [5:0]  presc;
    reg [5:0]  pos;
    reg [2:0]  ext, shr;
    reg        sync_done, prev_rx, tx_q;
    reg [3:0]  mode;
    reg [4:0]  cnt;
    reg [6:0]  boc;
    reg        txing;
    reg [6:0]  idx;
    reg [2:0]  run;
    reg        last;
    reg [14:0] crc;
    reg        crc_ok, rtr, eflag_dom;
    reg [3:0]  dlc;
    reg [8:0]  tec;
    reg [7:0]  rec;
    reg [78:0] qmem [0:7];
    reg [2:0]  qwp, qrp;
    reg [3:0]  qlevel;
    reg [2:0]  flags;
    reg [7:0]  ovf_cnt, rej_cnt, arb_cnt, bit_cnt, ack_cnt, stuff_cnt, form_cnt, crc_cnt, busoff_cnt;
    reg [15:0] txok_cnt, rxok_cnt;

    // ---------------------------------------------------------------- configuration (section 2)
    wire [6:0] brp   = {1'b0, cfg[5:0]} + 7'd1;
    wire [6:0] tseg1 = {2'b0, cfg[10:6]} + 7'd1;
    wire [6:0] tseg2 = {3'b0, cfg[14:11]} + 7'd1;
    wire [6:0] sjw   = {5'b0, cfg[16:15]} + 7'd1;
    wire [6:0] n_tseg1 = {2'b0, cfg_i[10:6]} + 7'd1;
    wire [6:0] n_tseg2 = {3'b0, cfg_i[14:11]} + 7'd1;
    wire [6:0] n_sjw   = {5'b0, cfg_i[16:15]} + 7'd1;
    wire [6:0] n_bits  = 7'd1 + n_tseg1 + n_tseg2;
    wire cfg_legal = (n_bits >= 7'd8) && (n_bits <= 7'd25) && (n_tseg1 >= 7'd2) && (n_tseg2 >= 7'd2) &&
                     (n_sjw <= n_tseg2) && (n_sjw <= n_tseg1);
    wire [6:0] sp = 7'd1 + tseg1 + {4'b0, ext};
    wire [6:0] bl = 7'd1 + tseg1 + {4'b0, ext} + tseg2 - {4'b0, shr};

    // ---------------------------------------------------------------- queue head (section 3)
    wire [78:0] head = qmem[qrp];
    wire [10:0] h_id = head[78:68];
    wire [3:0]  h_dlc = head[67:64];
    wire [63:0] h_data = head[63:0];
    wire q_ne = (qlevel != 4'd0);
    wire passive = (tec > 9'd127) || (rec > 8'd127);

    // ---------------------------------------------------------------- frame geometry (section 3)
    // d_end = rtr ? 19 : 19 + 8 * min(dlc, 8), kept in a register loaded from the next rtr / dlc at every edge
    // they are loaded (so it always equals that function of rtr and dlc): the adder is off the critical path
    // (dlc -> d_end -> comparisons -> tx_q, make synth's depth estimate).
    reg  [6:0] d_end;
    // A transmitter's d: from the queue head's DLC (the queue holds DLC 0..8 only, min kept for safety).
    wire [6:0] d_tx = 7'd19 + {((h_dlc > 4'd8) ? 4'd8 : h_dlc), 3'b000};

    // Frame bit of the head at destuffed index k (transmitter), from the frame layout and the running CRC.
    function frame_bit;
        input [6:0] k;
        input [6:0] d;
        input [14:0] c;
        input [10:0] id;
        input [3:0] fdlc;
        input [63:0] data;
        // Bit indices in modular arithmetic of the index width: 11 - k, 18 - k = 2 - k (mod 4),
        // 82 - k = 18 - k (mod 64), d + 14 - k; each true value lies in the range of its index.
        begin
            if (k == 7'd0) frame_bit = 1'b0;
            else if (k <= 7'd11) frame_bit = id[4'd11 - k[3:0]];
            else if (k <= 7'd14) frame_bit = 1'b0;
            else if (k <= 7'd18) frame_bit = fdlc[2'd2 - k[1:0]];
            else if (k < d) frame_bit = data[6'd18 - k[5:0]];
            else if (k <= d + 7'd14) frame_bit = c[d[3:0] + 4'd14 - k[3:0]];
            else frame_bit = 1'b1;
        end
    endfunction

    function [7:0] sat8;
        input [7:0] v;
        begin
            sat8 = (v == 8'hff) ? v : v + 8'd1;
        end
    endfunction

    function [15:0] sat16;
        input [15:0] v;
        begin
            sat16 = (v == 16'hffff) ? v : v + 16'd1;
        end
    endfunction

    // ---------------------------------------------------------------- next state
    reg [5:0]  presc_n, pos_n;
    reg [2:0]  ext_n, shr_n;
    reg        sd_n, prev_n, tx_n;
    reg [3:0]  mode_n;
    reg [4:0]  cnt_n;
    reg [6:0]  boc_n;
    reg        txing_n;
    reg [6:0]  idx_n;
    reg [2:0]  run_n;
    reg        last_n;
    reg [14:0] crc_n;
    reg        crcok_n, rtr_n, efd_n;
    reg [3:0]  dlc_n;
    reg [8:0]  tec_n;
    reg [7:0]  rec_n;
    reg        pop, tick, sample, newbit, edge_seen, do_normal, b, t, take, err;
    reg        e_bit, e_ack, e_stuff, e_form, e_crc, e_arb, e_txok, e_rxok, e_busoff, start, start_tx;
    reg [6:0]  early;
    reg [3:0]  crc_ix;
    reg [8:0]  tec_tmp;

    always @* begin
        presc_n = presc; pos_n = pos; ext_n = ext; shr_n = shr; sd_n = sync_done; prev_n = prev_rx; tx_n = tx_q;
        mode_n = mode; cnt_n = cnt; boc_n = boc; txing_n = txing; idx_n = idx; run_n = run; last_n = last;
        crc_n = crc; crcok_n = crc_ok; rtr_n = rtr; dlc_n = dlc; efd_n = eflag_dom; tec_n = tec; rec_n = rec;
        pop = 1'b0; sample = 1'b0; newbit = 1'b0; do_normal = 1'b1; b = rx_i; t = 1'b1; take = 1'b0;
        err = 1'b0; e_bit = 1'b0; e_ack = 1'b0; e_stuff = 1'b0; e_form = 1'b0; e_crc = 1'b0; e_arb = 1'b0;
        e_txok = 1'b0; e_rxok = 1'b0; e_busoff = 1'b0; start = 1'b0; start_tx = 1'b0;
        early = 7'd0; tec_tmp = 9'd0; crc_ix = 4'd0;

        // Time quanta and bit timing (section 2).
        tick = ({1'b0, presc} == brp - 7'd1);
        presc_n = tick ? 6'd0 : presc + 6'd1;
        edge_seen = prev_rx & ~rx_i;
        if (tick) begin
            prev_n = rx_i;
            if (edge_seen && (mode == M_IDLE || mode == M_INTERM || mode == M_SUSPEND || mode == M_INTEG ||
                              mode == M_BUSOFF)) begin
                pos_n = 6'd1; ext_n = 3'd0; shr_n = 3'd0; sd_n = 1'b1; do_normal = 1'b0;
            end else if (edge_seen && !sync_done && pos != 6'd0) begin
                if ({1'b0, pos} < sp) begin
                    if (tx_q) begin
                        ext_n = ({1'b0, pos} < sjw) ? pos[2:0] : sjw[2:0];
                        sd_n = 1'b1; pos_n = pos + 6'd1; do_normal = 1'b0;
                    end
                end else begin
                    sd_n = 1'b1; do_normal = 1'b0;
                    early = bl - {1'b0, pos};
                    if (early <= sjw) newbit = 1'b1;
                    else begin
                        shr_n = sjw[2:0];
                        if ({1'b0, pos} + 7'd1 == bl - sjw) newbit = 1'b1;
                        else pos_n = pos + 6'd1;
                    end
                end
            end
            if (do_normal) begin
                if ({1'b0, pos} + 7'd1 == sp) begin sample = 1'b1; sd_n = 1'b0; end
                if ({1'b0, pos} + 7'd1 == bl) newbit = 1'b1;
                else pos_n = pos + 6'd1;
            end
        end

        // Protocol engine at the sample point (section 4).
        if (sample) begin
            case (mode)
                M_INTEG, M_BUSOFF: begin
                    if (b) begin
                        if (cnt == 5'd10) begin
                            cnt_n = 5'd0;
                            if (mode == M_INTEG) mode_n = M_IDLE;
                            else if (boc == 7'd127) begin
                                mode_n = M_IDLE; tec_n = 9'd0; rec_n = 8'd0; boc_n = 7'd0;
                            end else boc_n = boc + 7'd1;
                        end else cnt_n = cnt + 5'd1;
                    end else cnt_n = 5'd0;
                end
                M_IDLE: if (!b) begin start = 1'b1; start_tx = q_ne; end
                M_INTERM: begin
                    if (!b) begin
                        if (cnt == 5'd2) begin start = 1'b1; start_tx = q_ne && !(txing && passive); end
                        else begin mode_n = M_INTEG; cnt_n = 5'd0; end
                    end else if (cnt == 5'd2) begin
                        mode_n = (txing && passive) ? M_SUSPEND : M_IDLE; cnt_n = 5'd0;
                    end else cnt_n = cnt + 5'd1;
                end
                M_SUSPEND: begin
                    if (!b) begin start = 1'b1; start_tx = 1'b0; end
                    else if (cnt == 5'd7) begin mode_n = M_IDLE; cnt_n = 5'd0; end
                    else cnt_n = cnt + 5'd1;
                end
                M_EFLAG: begin
                    if (cnt == 5'd5) begin mode_n = M_EWAIT; cnt_n = 5'd0; end
                    else cnt_n = cnt + 5'd1;
                end
                M_EWAIT: begin
                    if (b) begin mode_n = M_EDELIM; cnt_n = 5'd1; end
                    else begin
                        cnt_n = (cnt == 5'd21) ? 5'd14 : cnt + 5'd1;
                        if (cnt == 5'd13 || cnt == 5'd21) begin
                            if (txing) begin
                                tec_tmp = tec + 9'd8;
                                tec_n = tec_tmp;
                                if (tec_tmp >= 9'd256) begin
                                    mode_n = M_BUSOFF; cnt_n = 5'd0; boc_n = 7'd0; txing_n = 1'b0; e_busoff = 1'b1;
                                end
                            end else rec_n = (rec > 8'd247) ? 8'd255 : rec + 8'd8;
                        end
                    end
                end
                M_EDELIM: begin
                    if (b) begin
                        if (cnt == 5'd7) begin mode_n = M_INTERM; cnt_n = 5'd0; end
                        else cnt_n = cnt + 5'd1;
                    end else begin mode_n = M_EWAIT; cnt_n = 5'd0; end
                end
                M_FRAME: begin
                    if (run == 3'd5 && idx <= d_end + 7'd15) begin
                        if (b == last) begin err = 1'b1; e_stuff = 1'b1; end
                        else begin run_n = 3'd1; last_n = b; end
                    end else begin
                        t = frame_bit(idx, d_end, crc, h_id, h_dlc, h_data);
                        if (txing && b != t) begin
                            if (idx >= 7'd1 && idx <= 7'd12 && t) begin
                                txing_n = 1'b0; e_arb = 1'b1; take = 1'b1;
                            end else if (idx == d_end + 7'd16) begin
                                take = 1'b1;   // t = 1, b = 0: acknowledged
                            end else begin err = 1'b1; e_bit = 1'b1; end
                        end else if (txing && idx == d_end + 7'd16) begin
                            err = 1'b1; e_ack = 1'b1;
                        end else if (!txing) begin
                            if (idx == 7'd13 && b) begin err = 1'b1; e_form = 1'b1; end
                            else if (idx == d_end + 7'd17 && !crc_ok) begin err = 1'b1; e_crc = 1'b1; end
                            else if (!b && (idx == d_end + 7'd15 || idx == d_end + 7'd17 ||
                                            (idx >= d_end + 7'd18 && idx <= d_end + 7'd23))) begin
                                err = 1'b1; e_form = 1'b1;
                            end else if (!b && idx == d_end + 7'd24) begin
                                mode_n = M_INTEG; cnt_n = 5'd0;
                            end else take = 1'b1;
                        end else take = 1'b1;
                    end
                    if (take) begin
                        if (idx < d_end) crc_n = {crc[13:0], 1'b0} ^ ((crc[14] ^ b) ? CRC_POLY : 15'd0);
                        if (idx == 7'd12) rtr_n = b;
                        if (idx >= 7'd15 && idx <= 7'd18) dlc_n = {dlc[2:0], b};
                        crc_ix = d_end[3:0] + 4'd14 - idx[3:0];
                        if (idx >= d_end && idx <= d_end + 7'd14 && b != crc[crc_ix]) crcok_n = 1'b0;
                        if (idx <= d_end + 7'd14) begin
                            if (b == last) run_n = run + 3'd1;
                            else begin run_n = 3'd1; last_n = b; end
                        end
                        idx_n = idx + 7'd1;
                        if (!txing_n && idx == d_end + 7'd23) begin
                            e_rxok = 1'b1;
                            if (rec > 8'd127) rec_n = 8'd119;
                            else if (rec != 8'd0) rec_n = rec - 8'd1;
                        end
                        if (idx == d_end + 7'd24) begin
                            mode_n = M_INTERM; cnt_n = 5'd0;
                            if (txing) begin
                                pop = 1'b1; e_txok = 1'b1;
                                if (tec != 9'd0) tec_n = tec - 9'd1;
                            end
                        end
                    end
                end
                default: begin mode_n = M_INTEG; cnt_n = 5'd0; end
            endcase

            if (start) begin
                mode_n = M_FRAME; idx_n = 7'd1; run_n = 3'd1; last_n = 1'b0; crc_n = 15'd0; crcok_n = 1'b1;
                rtr_n = 1'b0; dlc_n = 4'd0; txing_n = start_tx;
            end
            if (err) begin
                if (txing) begin
                    tec_tmp = (e_ack && passive) ? tec : tec + 9'd8;
                end else begin
                    tec_tmp = tec;
                    rec_n = sat8(rec);
                end
                tec_n = tec_tmp;
                if (tec_tmp >= 9'd256) begin
                    mode_n = M_BUSOFF; cnt_n = 5'd0; boc_n = 7'd0; txing_n = 1'b0; e_busoff = 1'b1;
                end else begin
                    mode_n = M_EFLAG; cnt_n = 5'd0;
                    efd_n = !((tec_tmp > 9'd127) || (rec_n > 8'd127));
                end
            end
        end

        // The driven bit at a new bit (section 5), from the state after this tick's sample (if any).
        if (newbit) begin
            pos_n = 6'd0; ext_n = 3'd0; shr_n = 3'd0;
            case (mode_n)
                M_EFLAG: tx_n = !efd_n;
                M_IDLE: tx_n = !q_ne;
                M_FRAME: begin
                    // The d of the next rtr / dlc (rtr_n ? 19 : 19 + 8 * min(dlc_n, 8)) where it matters, from shorter paths (timing, see d_end): a transmitter's
                    // received RTR / DLC equal the head's (RTR dominant, h_dlc <= 8) or a bit error has left
                    // M_FRAME, and d only matters from index 19 on; a receiver's differs from d_end only at a
                    // tick sampling index 12 or 15..18, where idx_n <= 19 < d + 16.
                    if (txing_n) begin
                        if (run_n == 3'd5 && idx_n <= d_tx + 7'd15) tx_n = !last_n;
                        else tx_n = frame_bit(idx_n, d_tx, crc_n, h_id, h_dlc, h_data);
                    end else tx_n = !(idx_n == d_end + 7'd16 && crcok_n);
                end
                default: tx_n = 1'b1;
            endcase
        end
    end

    // ---------------------------------------------------------------- registers
    wire q_push = q_we_i && (q_dlc_i <= 4'd8) && (qlevel != 4'd8);
    wire cfg_apply = cfg_we_i && cfg_legal;

    always @(posedge clk_i) begin
        if (rst_i) begin
            cfg <= CFG_DEFAULT;
            presc <= 6'd0; pos <= 6'd0; ext <= 3'd0; shr <= 3'd0; sync_done <= 1'b0; prev_rx <= 1'b1;
            tx_q <= 1'b1; mode <= M_INTEG; cnt <= 5'd0; boc <= 7'd0; txing <= 1'b0; idx <= 7'd0; run <= 3'd0;
            last <= 1'b0; crc <= 15'd0; crc_ok <= 1'b0; rtr <= 1'b0; eflag_dom <= 1'b0; dlc <= 4'd0;
            d_end <= 7'd19;
            tec <= 9'd0; rec <= 8'd0; qwp <= 3'd0; qrp <= 3'd0; qlevel <= 4'd0; flags <= 3'd0;
            ovf_cnt <= 8'd0; rej_cnt <= 8'd0; arb_cnt <= 8'd0; bit_cnt <= 8'd0; ack_cnt <= 8'd0;
            stuff_cnt <= 8'd0; form_cnt <= 8'd0; crc_cnt <= 8'd0; busoff_cnt <= 8'd0;
            txok_cnt <= 16'd0; rxok_cnt <= 16'd0;
        end else begin
            if (cfg_apply) begin
                cfg <= cfg_i;
                presc <= 6'd0; pos <= 6'd0; ext <= 3'd0; shr <= 3'd0; sync_done <= 1'b0; mode <= M_INTEG;
                cnt <= 5'd0; txing <= 1'b0; tx_q <= 1'b1;
            end else begin
                presc <= presc_n; pos <= pos_n; ext <= ext_n; shr <= shr_n; sync_done <= sd_n;
                prev_rx <= prev_n; tx_q <= tx_n; mode <= mode_n; cnt <= cnt_n; boc <= boc_n; txing <= txing_n;
                idx <= idx_n; run <= run_n; last <= last_n; crc <= crc_n; crc_ok <= crcok_n; rtr <= rtr_n;
                dlc <= dlc_n; eflag_dom <= efd_n; tec <= tec_n; rec <= rec_n;
                d_end <= rtr_n ? 7'd19 : (7'd19 + {((dlc_n > 4'd8) ? 4'd8 : dlc_n), 3'b000});
                if (e_arb) arb_cnt <= sat8(arb_cnt);
                if (e_bit) bit_cnt <= sat8(bit_cnt);
                if (e_ack) ack_cnt <= sat8(ack_cnt);
                if (e_stuff) stuff_cnt <= sat8(stuff_cnt);
                if (e_form) form_cnt <= sat8(form_cnt);
                if (e_crc) crc_cnt <= sat8(crc_cnt);
                if (e_busoff) busoff_cnt <= sat8(busoff_cnt);
                if (e_txok) txok_cnt <= sat16(txok_cnt);
                if (e_rxok) rxok_cnt <= sat16(rxok_cnt);
            end
            // Queue (section 3): pop on success, push when legal and not full (level before the edge).
            if (q_push) begin
                qmem[qwp] <= {q_id_i, q_dlc_i, q_data_i};
                qwp <= qwp + 3'd1;
            end
            if (pop && !cfg_apply) qrp <= qrp + 3'd1;
            qlevel <= qlevel + {3'b0, q_push} - {3'b0, pop && !cfg_apply};
            if ((cfg_we_i && !cfg_legal) && (q_we_i && q_dlc_i > 4'd8)) rej_cnt <= sat8(sat8(rej_cnt));
            else if ((cfg_we_i && !cfg_legal) || (q_we_i && q_dlc_i > 4'd8)) rej_cnt <= sat8(rej_cnt);
            if (q_we_i && q_dlc_i <= 4'd8 && qlevel == 4'd8) ovf_cnt <= sat8(ovf_cnt);
            flags <= (flags_clr_i ? 3'b000 : flags) |
                     {cfg_we_i && !cfg_legal, q_we_i && (q_dlc_i > 4'd8), q_we_i && (q_dlc_i <= 4'd8) && (qlevel == 4'd8)};
        end
    end

    // ---------------------------------------------------------------- outputs
    assign tx_o = tx_q;
    assign state_o = (mode == M_BUSOFF) ? 2'd2 : (passive ? 2'd1 : 2'd0);
    assign tec_o = tec;
    assign rec_o = rec;
    assign q_level_o = qlevel;
    assign flags_o = flags;
    assign ovf_cnt_o = ovf_cnt;
    assign rej_cnt_o = rej_cnt;
    assign txok_cnt_o = txok_cnt;
    assign rxok_cnt_o = rxok_cnt;
    assign arb_cnt_o = arb_cnt;
    assign bit_cnt_o = bit_cnt;
    assign ack_cnt_o = ack_cnt;
    assign stuff_cnt_o = stuff_cnt;
    assign form_cnt_o = form_cnt;
    assign crc_cnt_o = crc_cnt;
    assign busoff_cnt_o = busoff_cnt;
    assign mode_o = mode;
endmodule

`default_nettype wire
