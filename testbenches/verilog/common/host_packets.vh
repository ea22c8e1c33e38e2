// host_packets.vh: the host side of the board packet protocol (rtl/board/README.md, "Word protocol"), shared by
// the board testbenches tb_xem3010 (FX2) and tb_ulx3s (UART): packet encoders, the FPGA -> host packet decoder
// with its record store, and wait_for. `include'd inside the testbench module, which defines first:
//   task send_word(input [15:0] w)   one host -> FPGA word on that board's link
//   wire hp_clk                      the clock wait_for counts
//   integer fails                    the testbench's failure count
//   localparam HP_NRES, HP_NPIX      decoded results / pixels kept; record n is stored at index n % HP_N*
//                                    (a ring when the test does not need them all)

    // ------------------------------------------------------------------------------------------ host -> FPGA
    task send_task(input [27:0] x, input [27:0] y, input [27:0] dx, input [27:0] dy, input [14:0] n,
                   input [3:0] avg, input [15:0] settle, input [13:0] thr, input [7:0] id, input [1:0] mode,
                   input cont);
        begin
            send_word(16'hA10C);
            send_word({4'h0, x[27:16]});  send_word(x[15:0]);
            send_word({4'h0, y[27:16]});  send_word(y[15:0]);
            send_word({{4{dx[27]}}, dx[27:16]}); send_word(dx[15:0]);
            send_word({{4{dy[27]}}, dy[27:16]}); send_word(dy[15:0]);
            send_word({1'b0, n});
            send_word(settle);
            send_word({2'b00, thr});
            send_word({id, avg, 1'b0, cont, mode});
        end
    endtask

    task send_reg(input [3:0] addr, input [31:0] data);
        begin
            send_word(16'hA203);
            send_word({12'h000, addr});
            send_word(data[31:16]);
            send_word(data[15:0]);
        end
    endtask

    task send_status_req;
        send_word(16'hA300);
    endtask

    task send_can(input [10:0] id, input [3:0] dlc, input [63:0] data);
        begin
            send_word(16'hA405);
            send_word({1'b0, dlc, id});
            send_word(data[63:48]); send_word(data[47:32]); send_word(data[31:16]); send_word(data[15:0]);
        end
    endtask

    task send_can_status_req;
        send_word(16'hA500);
    endtask

    // ------------------------------------------------------------------------------------------ FPGA -> host
    reg  [15:0] pkt [0:20];   // longest packet: RESULT, 21 words
    integer     plen = 0, pneed = 0;
    integer     n_res = 0, n_pix = 0, n_stat = 0, n_cstat = 0, n_bad = 0;
    reg  [7:0]  r_id [0:HP_NRES-1];
    reg  [47:0] r_sw [0:HP_NRES-1];
    reg  [31:0] r_sv [0:HP_NRES-1];
    reg  [13:0] r_pmin [0:HP_NRES-1], r_pmax [0:HP_NRES-1];
    reg  [14:0] r_count [0:HP_NRES-1], r_nabove [0:HP_NRES-1];
    reg  [3:0]  r_flags [0:HP_NRES-1];
    reg         r_rok [0:HP_NRES-1];     // refinement fields (SPEC.md section 14), RESULT p10 .. p18
    reg  [4:0]  r_rk [0:HP_NRES-1];
    reg  [27:0] r_rp [0:HP_NRES-1];
    reg  [39:0] r_rf [0:HP_NRES-1], r_rg [0:HP_NRES-1];
    integer     n_chk_bad = 0;           // RESULT packets whose check word p19 is not the XOR of header[11:0], p0 .. p18
    integer     n_rsv_bad = 0;           // RESULT packets with a bit documented as 0 set
    reg  [15:0] hp_x;
    reg  [7:0]  p_id [0:HP_NPIX-1];
    reg  [13:0] p_index [0:HP_NPIX-1], p_value [0:HP_NPIX-1];
    reg         p_last [0:HP_NPIX-1];
    reg  [15:0] s_word [0:8];            // last STATUS packet, header included
    reg  [15:0] c_word [0:9];            // last CAN_STATUS packet, header included

    task take_word(input [15:0] w);
        integer k;
        begin
            if (plen == 0) begin
                if (w[15:12] != 4'hA) begin
                    n_bad = n_bad + 1;
                    $display("%t FAIL: bad header word %h from the FPGA", $time, w);
                    fails = fails + 1;
                end else begin
                    case (w[11:8])
                        4'h1: pneed = 21;
                        4'h2: pneed = 3;
                        4'h3: pneed = 9;
                        4'h4: pneed = 10;
                        default: begin
                            pneed = 0;
                            n_bad = n_bad + 1;
                            fails = fails + 1;
                            $display("%t FAIL: unknown packet type %h", $time, w);
                        end
                    endcase
                    if (pneed != 0) begin
                        pkt[0] = w;
                        plen = 1;
                    end
                end
            end else begin
                pkt[plen] = w;
                plen = plen + 1;
            end
            if (plen != 0 && plen == pneed) begin
                plen = 0;
                case (pkt[0][11:8])
                    4'h1: begin
                        r_id[n_res % HP_NRES]     = pkt[0][7:0];
                        r_flags[n_res % HP_NRES]  = pkt[1][3:0];
                        r_sw[n_res % HP_NRES]     = {pkt[2], pkt[3], pkt[4]};
                        r_sv[n_res % HP_NRES]     = {pkt[5], pkt[6]};
                        r_pmin[n_res % HP_NRES]   = pkt[7][13:0];
                        r_pmax[n_res % HP_NRES]   = pkt[8][13:0];
                        r_count[n_res % HP_NRES]  = pkt[9][14:0];
                        r_nabove[n_res % HP_NRES] = pkt[10][14:0];
                        r_rok[n_res % HP_NRES]    = pkt[11][15];
                        r_rk[n_res % HP_NRES]     = pkt[11][4:0];
                        r_rp[n_res % HP_NRES]     = {pkt[12][11:0], pkt[13]};
                        r_rf[n_res % HP_NRES]     = {pkt[14][7:0], pkt[15], pkt[16]};
                        r_rg[n_res % HP_NRES]     = {pkt[17][7:0], pkt[18], pkt[19]};
                        hp_x = 16'hA000;   // the check word covers header[11:0] and p0 .. p18
                        for (k = 0; k < 20; k = k + 1) hp_x = hp_x ^ pkt[k];
                        if (hp_x != pkt[20]) begin
                            n_chk_bad = n_chk_bad + 1;
                            fails = fails + 1;
                            $display("%t FAIL: RESULT check word %h, XOR of header[11:0], p0..p18 is %h", $time, pkt[20], hp_x);
                        end
                        if (pkt[1][15:4] != 0 || pkt[7][15:14] != 0 || pkt[8][15:14] != 0 || pkt[9][15] ||
                            pkt[10][15] || pkt[11][14:5] != 0 || pkt[12][15:12] != 0 || pkt[14][15:8] != 0 ||
                            pkt[17][15:8] != 0) begin
                            n_rsv_bad = n_rsv_bad + 1;
                            fails = fails + 1;
                            $display("%t FAIL: RESULT with a reserved bit set", $time);
                        end
                        n_res = n_res + 1;
                    end
                    4'h2: begin
                        p_id[n_pix % HP_NPIX]    = pkt[0][7:0];
                        p_last[n_pix % HP_NPIX]  = pkt[1][15];
                        p_index[n_pix % HP_NPIX] = pkt[1][13:0];
                        p_value[n_pix % HP_NPIX] = pkt[2][13:0];
                        n_pix = n_pix + 1;
                    end
                    4'h4: begin
                        for (k = 0; k < 10; k = k + 1) c_word[k] = pkt[k];
                        n_cstat = n_cstat + 1;
                    end
                    default: begin
                        for (k = 0; k < 9; k = k + 1) s_word[k] = pkt[k];
                        n_stat = n_stat + 1;
                    end
                endcase
            end
        end
    endtask

    // Wait until `count` results (what 0), pixels (1), STATUS (2) or CAN_STATUS (3) packets are in; a FAIL after
    // max_cycles of hp_clk.
    task wait_for(input integer what, input integer count, input integer max_cycles);
        integer c;
        begin
            c = 0;
            while (((what == 0) ? n_res : (what == 1) ? n_pix : (what == 2) ? n_stat : n_cstat) < count &&
                   c < max_cycles) begin
                @(posedge hp_clk);
                c = c + 1;
            end
            if (c >= max_cycles) begin
                fails = fails + 1;
                $display("%t FAIL: timeout waiting for %0d %0s", $time, count,
                         (what == 0) ? "results" : (what == 1) ? "pixels" :
                         (what == 2) ? "status packets" : "CAN status packets");
            end
        end
    endtask
