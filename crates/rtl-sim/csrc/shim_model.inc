// One Verilated model's half of the shim, included once per model by a generated unity file after
// `#define SC_MODEL <prefix>` and `#define SC_FACTORY <factory name>`. Everything here is inlined into the
// model's own translation unit: the per-cycle path (apply, two evals, collect) sees the model's code.
#include "shim_common.h"

namespace {

template <typename M>
inline void sc_apply(M* t, const ScInputs* in) {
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

template <typename M>
inline void sc_collect(const M* t, ScOutputs* o) {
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
    o->res_rok = t->res_rok_o;
    o->res_rk = t->res_rk_o;
    o->res_rp = t->res_rp_o;
    o->res_rf = t->res_rf_o;
    o->res_rg = t->res_rg_o;
}

struct SC_FACTORY_T : ScCore {
    std::unique_ptr<SC_MODEL> top;

    // One rising edge: inputs settle with clk low, then clk rises. With tracing, both half cycles are dumped.
    inline void edge() {
        SC_MODEL* t = top.get();
        t->clk_i = 0;
        t->eval();
        if (trace) trace->dump(time);
        t->clk_i = 1;
        // $time of the RTL's messages: the rising edge in ns (the context counts the 1 ps precision).
        ctx->time((time + SC_CYCLE_NS / 2) * 1000);
        t->eval();
        if (trace) trace->dump(time + SC_CYCLE_NS / 2);
        time += SC_CYCLE_NS;
    }

    int step(const ScInputs* in, ScOutputs* out) override {
        const uint64_t before = stops;
        sc_current = this;
        sc_apply(top.get(), in);
        edge();
        ++cycles;
        sc_collect(top.get(), out);
        return stops != before;
    }

    void outputs(ScOutputs* out) const override { sc_collect(top.get(), out); }

    void attach_trace() override { top->trace(trace.get(), 99); }

    void final_() override {
        sc_current = this;
        top->final();
    }

    uint64_t plain_loop(const ScInputs* tr, size_t n_in, uint64_t n) override {
        SC_MODEL* t = top.get();
        sc_current = this;
        uint64_t sum = 0;
        size_t k = 0;
        ScOutputs o;
        for (uint64_t i = 0; i < n; ++i) {
            sc_apply(t, &tr[k]);
            t->clk_i = 0;
            t->eval();
            t->clk_i = 1;
            t->eval();
            sc_collect(t, &o);
            sum = sum * 31u + o.dac_x + (uint64_t(o.dac_y) << 14) + o.res_sw + o.res_valid + o.pix_value + o.busy;
            if (++k == n_in) k = 0;
        }
        cycles += n;
        return sum;
    }
};

}  // namespace

// Called by sc_new with the context already configured (random reset mode and seed) and made this thread's
// context, so that the model's constructor draws its initial values from it.
ScCore* SC_FACTORY(VerilatedContext* ctx) {
    SC_FACTORY_T* c = new SC_FACTORY_T;
    c->ctx.reset(ctx);
    c->top.reset(new SC_MODEL{ctx, "scan_core"});
    c->top->clk_i = 0;
    sc_current = c;
    c->top->eval();
    return c;
}
