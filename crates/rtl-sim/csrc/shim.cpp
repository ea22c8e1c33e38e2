// The only C++ of the project besides the Verilator output: owns one VerilatedContext + model per instance,
// moves port values in and out as one struct per cycle, optionally traces RTL internals to VCD, and holds the
// plain C++ main loop that the benchmark compares the Rust lockstep harness against.
#include "shim.h"

#include <cstdio>
#include <memory>

#include "Vscan_core.h"
#include "verilated.h"
#include "verilated_vcd_c.h"

struct ScCore {
    std::unique_ptr<VerilatedContext> ctx;
    std::unique_ptr<Vscan_core> top;
    std::unique_ptr<VerilatedVcdC> vcd;
    uint64_t time = 0;
};

static inline void apply(Vscan_core* t, const ScInputs* in) {
    t->rst_i = in->rst & 1u;
    t->task_valid_i = in->task_valid & 1u;
    t->task_x_i = in->task_x & 0xFFFFFFFu;
    t->task_y_i = in->task_y & 0xFFFFFFFu;
    t->task_dx_i = in->task_dx & 0xFFFFFFFu;
    t->task_dy_i = in->task_dy & 0xFFFFFFFu;
    t->task_n_i = in->task_n & 0x7FFFu;
    t->task_avg_i = in->task_avg & 0xFu;
    t->task_settle_i = in->task_settle;
    t->task_thresh_i = in->task_thresh & 0x3FFFu;
    t->task_id_i = in->task_id;
    t->task_mode_i = in->task_mode & 3u;
    t->task_cont_i = in->task_cont & 1u;
    t->reg_we_i = in->reg_we & 1u;
    t->reg_addr_i = in->reg_addr & 0xFu;
    t->reg_wdata_i = in->reg_wdata;
    t->adc_i = in->adc & 0x3FFFu;
    t->res_ready_i = in->res_ready & 1u;
    t->pix_ready_i = in->pix_ready & 1u;
}

static inline void collect(const Vscan_core* t, ScOutputs* o) {
    o->task_ready = t->task_ready_o;
    o->dac_x = t->dac_x_o;
    o->dac_y = t->dac_y_o;
    o->res_valid = t->res_valid_o;
    o->res_id = t->res_id_o;
    o->res_sw = t->res_sw_o;
    o->res_sv = t->res_sv_o;
    o->res_pmin = t->res_pmin_o;
    o->res_pmax = t->res_pmax_o;
    o->res_count = t->res_count_o;
    o->res_nabove = t->res_nabove_o;
    o->res_flags = t->res_flags_o;
    o->pix_valid = t->pix_valid_o;
    o->pix_value = t->pix_value_o;
    o->pix_index = t->pix_index_o;
    o->pix_id = t->pix_id_o;
    o->pix_last = t->pix_last_o;
    o->busy = t->busy_o;
    o->err = t->err_o;
    o->cnt_sat = t->cnt_sat_o;
    o->cnt_pixdrop = t->cnt_pixdrop_o;
    o->cnt_badtask = t->cnt_badtask_o;
    o->cnt_cfgerr = t->cnt_cfgerr_o;
    o->cnt_xfsat = t->cnt_xfsat_o;
    o->delay = t->delay_o;
}

// One rising edge: inputs settle with clk low, then clk rises. With tracing, both half cycles are dumped
// (10 time units per cycle, the rising edge at 5).
static inline void edge(ScCore* c) {
    Vscan_core* t = c->top.get();
    t->clk_i = 0;
    t->eval();
    if (c->vcd) c->vcd->dump(c->time);
    t->clk_i = 1;
    t->eval();
    if (c->vcd) c->vcd->dump(c->time + 5);
    c->time += 10;
}

extern "C" {

__attribute__((visibility("default"))) ScCore* sc_new(size_t in_size, size_t out_size) {
    if (in_size != sizeof(ScInputs) || out_size != sizeof(ScOutputs)) {
        std::fprintf(stderr, "rtl-sim: struct layout mismatch (inputs %zu/%zu, outputs %zu/%zu)\n", in_size,
                     sizeof(ScInputs), out_size, sizeof(ScOutputs));
        return nullptr;
    }
    ScCore* c = new ScCore;
    c->ctx.reset(new VerilatedContext);
    c->ctx->traceEverOn(true);
    c->ctx->randReset(0);
    c->top.reset(new Vscan_core{c->ctx.get(), "scan_core"});
    c->top->clk_i = 0;
    c->top->eval();
    return c;
}

__attribute__((visibility("default"))) void sc_free(ScCore* c) {
    if (!c) return;
    if (c->vcd) c->vcd->close();
    c->top->final();
    delete c;
}

__attribute__((visibility("default"))) void sc_step(ScCore* c, const ScInputs* in, ScOutputs* out) {
    apply(c->top.get(), in);
    edge(c);
    collect(c->top.get(), out);
}

__attribute__((visibility("default"))) void sc_outputs(const ScCore* c, ScOutputs* out) { collect(c->top.get(), out); }

__attribute__((visibility("default"))) int sc_trace_open(ScCore* c, const char* path) {
    if (c->vcd) c->vcd->close();
    c->vcd.reset(new VerilatedVcdC);
    c->top->trace(c->vcd.get(), 99);
    c->vcd->open(path);
    if (!c->vcd->isOpen()) {
        c->vcd.reset();
        return -1;
    }
    return 0;
}

__attribute__((visibility("default"))) void sc_trace_close(ScCore* c) {
    if (c->vcd) {
        c->vcd->close();
        c->vcd.reset();
    }
}

__attribute__((visibility("default"))) uint64_t sc_time(const ScCore* c) { return c->time; }

// The benchmark's ceiling: a plain C++ main loop over the same model, replaying the same input trace `n_in`
// entries long, `cycles` edges in all (wrapping around the trace), and folding every output into a checksum so
// that nothing is optimised away. Returns the checksum.
__attribute__((visibility("default"))) uint64_t sc_plain_loop(ScCore* c, const ScInputs* trace, size_t n_in,
                                                              uint64_t cycles) {
    Vscan_core* t = c->top.get();
    uint64_t sum = 0;
    size_t k = 0;
    ScOutputs o;
    for (uint64_t i = 0; i < cycles; ++i) {
        apply(t, &trace[k]);
        t->clk_i = 0;
        t->eval();
        t->clk_i = 1;
        t->eval();
        collect(t, &o);
        sum = sum * 31u + o.dac_x + (uint64_t(o.dac_y) << 14) + o.res_sw + o.res_valid + o.pix_value + o.busy;
        if (++k == n_in) k = 0;
    }
    return sum;
}

}
