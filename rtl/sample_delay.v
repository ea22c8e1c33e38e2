// sample_delay: the beam-delay line that pairs each sample tag with its ADC code (SPEC.md section 6).
//
// The tag shown after edge e must reach the collector at edge e+1+D (D = delay_i, 0 .. 63). Every edge the
// current tag is written into a 64-entry circular buffer at wr_q; at edge g the buffer entry written at edge g-D,
// i.e. at address wr_q - D, is the tag shown after edge g-D-1. D = 0 bypasses the buffer. The buffer is a
// distributed-RAM style memory with one write and one asynchronous read port: much cheaper to simulate than a
// 64-stage shift register.
//
// D only changes while nothing is in flight, but the buffer still holds tags written before the change, which
// the new read distance could hand out a second time. age_q counts the edges since the last accepted DELAY
// write (saturating at 63); an entry is trusted only if it was written after that write, i.e. age_q >= D.
//
// SPEC.md (version 1.3) sections implemented here: 6 (beam delay: the sample shown after edge e pairs with
// adc_i before edge e+1+D), 8 (DELAY accepted only while not busy, so D is constant while anything is in
// flight), 12 ("shown" is on the DAC, 3 edges after held), 10 (diagram 2).
`default_nettype none
`timescale 1ns/1ps

module sample_delay #(
    // Tag payload width in bits (besides the valid bit), 1 .. 256.
    parameter WIDTH = 8
) (
    input  wire             clk_i,
    input  wire             rst_i,      // synchronous, active high
    input  wire [5:0]       delay_i,    // beam delay D (register value, constant while samples are in flight)
    input  wire             delay_wr_i, // a DELAY write is accepted at this edge
    input  wire             valid_i,    // a sample is shown now
    input  wire [WIDTH-1:0] data_i,     // its tag
    output wire             valid_o,    // the sample shown D+1 edges ago (its ADC code is adc_i now)
    output wire [WIDTH-1:0] data_o      // its tag
);

`ifndef SYNTHESIS
    /* verilator coverage_off */
    initial begin
        if (WIDTH < 1 || WIDTH > 256) begin
            $display("ERROR: sample_delay: WIDTH = %0d, legal 1..256", WIDTH);
            $finish;
        end
    end
    /* verilator coverage_on */
`endif

    reg [WIDTH:0] mem_q [0:63];   // {valid, tag}, no reset
    reg [5:0]     wr_q, wr_d;     // write address
    reg [5:0]     age_q, age_d;   // edges since the last accepted DELAY write, saturating at 63

    wire [5:0]     rd  = wr_q - delay_i;
    wire [WIDTH:0] ent = (delay_i == 6'd0) ? {valid_i, data_i} : mem_q[rd];

    assign valid_o = ent[WIDTH] & (age_q >= delay_i);
    assign data_o  = ent[WIDTH-1:0];

    always @* begin
        wr_d  = wr_q + 6'd1;
        age_d = age_q;
        if (delay_wr_i) begin
            age_d = 6'd0;
        end else if (age_q != 6'd63) begin
            age_d = age_q + 6'd1;
        end
    end

    always @(posedge clk_i) begin
        if (rst_i) begin
            wr_q  <= 6'd0;
            age_q <= 6'd0;
        end else begin
            wr_q  <= wr_d;
            age_q <= age_d;
        end
    end

    // Buffer write port: written every edge.
    always @(posedge clk_i) begin
        mem_q[wr_q] <= {valid_i, data_i};
    end

endmodule

`default_nettype wire
