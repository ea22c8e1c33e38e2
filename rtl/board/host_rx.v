// host_rx: host -> FPGA packet decoder of the board's word-serial protocol (rtl/board/README.md).
//
// Consumes 16-bit words from the FX2 receive stream, checks each packet header and assembles the payload into a
// scan_core task (TASK), a register write (REG_WRITE) or a status request (STATUS_REQ). While a decoded packet
// waits to be taken (the core's task FIFO is full, or a status reply is still pending) no further word is
// consumed, so backpressure reaches the host through the FX2 FIFO; nothing is dropped. A word that is not a
// valid header where a header is expected is discarded and counted (err_cnt_o); decoding resumes at the next
// valid header.
//
// Header word: [15:12] 4'hA, [11:8] opcode, [7:0] payload length in words (must match the opcode).
// TASK (op 1, 12 payload words), REG_WRITE (op 2, 3 words), STATUS_REQ (op 3, 0 words), NOP (op 0, 0 words),
// CAN_FRAME (op 4, 5 words: a frame for the CAN node's transmit queue, held until the queue has room) and
// CAN_STATUS_REQ (op 5, 0 words: like STATUS_REQ, answered with a CAN_STATUS packet).
`default_nettype none
`timescale 1ns/1ps

module host_rx (
    input  wire        clk_i,
    input  wire        rst_i,            // synchronous, active high

    // Word stream from the FX2 PHY.
    input  wire        rx_valid_i,
    output wire        rx_ready_o,
    input  wire [15:0] rx_data_i,

    // Task stream to scan_core (fields stable while task_valid_o).
    output wire        task_valid_o,
    input  wire        task_ready_i,
    output wire [27:0] task_x_o,         // 14.14 unsigned
    output wire [27:0] task_y_o,         // 14.14 unsigned
    output wire [27:0] task_dx_o,        // 14.14 signed
    output wire [27:0] task_dy_o,        // 14.14 signed
    output wire [14:0] task_n_o,
    output wire [3:0]  task_avg_o,
    output wire [15:0] task_settle_o,
    output wire [13:0] task_thresh_o,
    output wire [7:0]  task_id_o,
    output wire [1:0]  task_mode_o,
    output wire        task_cont_o,

    // Register write to scan_core (one-cycle strobe).
    output wire        reg_we_o,
    output wire [3:0]  reg_addr_o,
    output wire [31:0] reg_wdata_o,

    // Status request to host_tx (held until acknowledged).
    output wire        status_req_o,
    input  wire        status_ack_i,     // host_tx takes the request at this edge

    output wire [15:0] err_cnt_o,        // discarded words (bad headers), saturating at 65535

    // CAN_FRAME / CAN_STATUS_REQ (rtl/CAN_SPEC.md queue port; fields stable while can_valid_o).
    output wire        can_valid_o,      // a frame is offered to the CAN transmit queue
    input  wire        can_ready_i,      // the queue takes it at this edge (it has room)
    output wire [10:0] can_id_o,
    output wire [3:0]  can_dlc_o,
    output wire [63:0] can_data_o,       // byte 0 in [63:56]
    output wire        status_can_o      // with status_req_o: the request is a CAN_STATUS_REQ
);

    localparam [3:0] MAGIC      = 4'hA;
    localparam [3:0] OP_NOP     = 4'h0;
    localparam [3:0] OP_TASK    = 4'h1;
    localparam [3:0] OP_REG     = 4'h2;
    localparam [3:0] OP_STATUS  = 4'h3;
    localparam [3:0] OP_CAN     = 4'h4;
    localparam [3:0] OP_CANST   = 4'h5;
    localparam [7:0] LEN_CAN    = 8'd5;
    localparam [7:0] LEN_TASK   = 8'd12;
    localparam [7:0] LEN_REG    = 8'd3;
    localparam [7:0] LEN_NONE   = 8'd0;

    localparam [2:0] ST_HDR     = 3'd0;   // waiting for a header word
    localparam [2:0] ST_PAY     = 3'd1;   // collecting payload words
    localparam [2:0] ST_TASK    = 3'd2;   // a task is offered to the core
    localparam [2:0] ST_STATUS  = 3'd3;   // a status request is offered to host_tx
    localparam [2:0] ST_CAN     = 3'd4;   // a CAN frame is offered to the CAN transmit queue

    localparam [3:0]  CNT_ONE   = 4'd1;
    localparam [15:0] ERR_ONE   = 16'd1;

    reg [2:0]   state_q, state_d;   // ST_*
    reg [3:0]   op_q,    op_d;      // opcode of the packet being collected (OP_TASK, OP_REG, OP_CAN), or of the
                                    // status request in ST_STATUS (OP_STATUS, OP_CANST)
    reg [3:0]   left_q,  left_d;    // payload words still to come, 1 .. 12 in ST_PAY
    reg [191:0] pay_q,   pay_d;     // payload shift register, first word ends up in [191:176] (TASK)
    reg         we_q,    we_d;      // register write strobe
    reg [15:0]  err_q,   err_d;     // bad header counter, saturating

    wire        take   = rx_valid_i & rx_ready_o;
    wire [3:0]  h_mag  = rx_data_i[15:12];
    wire [3:0]  h_op   = rx_data_i[11:8];
    wire [7:0]  h_len  = rx_data_i[7:0];

    assign rx_ready_o = (state_q == ST_HDR) || (state_q == ST_PAY);

    always @* begin
        state_d = state_q;
        op_d    = op_q;
        left_d  = left_q;
        pay_d   = pay_q;
        we_d    = 1'b0;
        err_d   = err_q;

        case (state_q)
            ST_HDR: begin
                if (take) begin
                    if (h_mag == MAGIC && h_op == OP_TASK && h_len == LEN_TASK) begin
                        state_d = ST_PAY;
                        op_d    = OP_TASK;
                        left_d  = LEN_TASK[3:0];
                    end else if (h_mag == MAGIC && h_op == OP_REG && h_len == LEN_REG) begin
                        state_d = ST_PAY;
                        op_d    = OP_REG;
                        left_d  = LEN_REG[3:0];
                    end else if (h_mag == MAGIC && h_op == OP_STATUS && h_len == LEN_NONE) begin
                        state_d = ST_STATUS;
                        op_d    = OP_STATUS;
                    end else if (h_mag == MAGIC && h_op == OP_CAN && h_len == LEN_CAN) begin
                        state_d = ST_PAY;
                        op_d    = OP_CAN;
                        left_d  = LEN_CAN[3:0];
                    end else if (h_mag == MAGIC && h_op == OP_CANST && h_len == LEN_NONE) begin
                        state_d = ST_STATUS;
                        op_d    = OP_CANST;
                    end else if (h_mag == MAGIC && h_op == OP_NOP && h_len == LEN_NONE) begin
                        state_d = ST_HDR;
                    end else if (err_q != 16'hFFFF) begin
                        err_d = err_q + ERR_ONE;
                    end
                end
            end
            ST_PAY: begin
                if (take) begin
                    pay_d  = {pay_q[175:0], rx_data_i};
                    left_d = left_q - CNT_ONE;
                    if (left_q == CNT_ONE) begin
                        if (op_q == OP_TASK) begin
                            state_d = ST_TASK;
                        end else if (op_q == OP_CAN) begin
                            state_d = ST_CAN;
                        end else begin
                            state_d = ST_HDR;
                            we_d    = 1'b1;
                        end
                    end
                end
            end
            ST_TASK: begin
                if (task_ready_i) begin
                    state_d = ST_HDR;
                end
            end
            ST_STATUS: begin
                if (status_ack_i) begin
                    state_d = ST_HDR;
                end
            end
            ST_CAN: begin
                if (can_ready_i) begin
                    state_d = ST_HDR;
                end
            end
            default: begin
                state_d = ST_HDR;
            end
        endcase
    end

    always @(posedge clk_i) begin
        if (rst_i) begin
            state_q <= ST_HDR;
            op_q    <= OP_NOP;
            left_q  <= 4'd0;
            we_q    <= 1'b0;
            err_q   <= 16'd0;
        end else begin
            state_q <= state_d;
            op_q    <= op_d;
            left_q  <= left_d;
            we_q    <= we_d;
            err_q   <= err_d;
        end
    end

    // Payload: data only, no reset.
    always @(posedge clk_i) begin
        pay_q <= pay_d;
    end

    // TASK payload, word p0 first (p0 = pay_q[191:176] ... p11 = pay_q[15:0]); bits marked "ign" are ignored.
    //   p0  = {ign[3:0], x[27:16]}     p1 = x[15:0]
    //   p2  = {ign[3:0], y[27:16]}     p3 = y[15:0]
    //   p4  = {ign[3:0], dx[27:16]}    p5 = dx[15:0]
    //   p6  = {ign[3:0], dy[27:16]}    p7 = dy[15:0]
    //   p8  = {ign, n[14:0]}           p9 = settle[15:0]
    //   p10 = {ign[1:0], thresh[13:0]}
    //   p11 = {id[7:0], avg[3:0], ign, cont, mode[1:0]}
    assign task_valid_o  = (state_q == ST_TASK);
    assign task_x_o      = pay_q[187:160];
    assign task_y_o      = pay_q[155:128];
    assign task_dx_o     = pay_q[123:96];
    assign task_dy_o     = pay_q[91:64];
    assign task_n_o      = pay_q[62:48];
    assign task_settle_o = pay_q[47:32];
    assign task_thresh_o = pay_q[29:16];
    assign task_id_o     = pay_q[15:8];
    assign task_avg_o    = pay_q[7:4];
    assign task_cont_o   = pay_q[2];
    assign task_mode_o   = pay_q[1:0];

    // REG_WRITE payload: p0 = {ign[11:0], addr[3:0]}, p1 = wdata[31:16], p2 = wdata[15:0] (in pay_q[47:0]).
    assign reg_we_o      = we_q;
    assign reg_addr_o    = pay_q[35:32];
    assign reg_wdata_o   = pay_q[31:0];

    assign status_req_o  = (state_q == ST_STATUS);
    assign err_cnt_o     = err_q;

    // CAN_FRAME payload (in pay_q[79:0]): p0 = {ign, dlc[3:0], id[10:0]}, p1..p4 = data[63:0], most significant
    // word first (byte 0 of the frame in p1[15:8]). A DLC above 8 reaches the node, which refuses and counts it.
    assign can_valid_o   = (state_q == ST_CAN);
    assign can_id_o      = pay_q[74:64];
    assign can_dlc_o     = pay_q[78:75];
    assign can_data_o    = pay_q[63:0];
    assign status_can_o  = (op_q == OP_CANST);

    // Payload bits no field uses (TASK; REG_WRITE reuses pay_q[47:0]): documented as ignored, "send 0".
    wire unused_ign = &{1'b0, pay_q[191:188], pay_q[159:156], pay_q[127:124], pay_q[95:92], pay_q[63],
                        pay_q[3]};

endmodule

`default_nettype wire
