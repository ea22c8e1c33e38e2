// Minimal C shim over the Verilated can_tx (one model, no trace): one call per clock edge moves one repr(C)
// input struct in and one output struct out (crates/can-bus/src/rtl.rs; layouts checked by size at creation).
#include <cstdint>
#include <memory>

#include "Vcan_tx.h"
#include "verilated.h"

struct CanIn {
    uint64_t q_data;
    uint32_t cfg;
    uint16_t q_id;
    uint8_t rst, rx, cfg_we, q_we, q_dlc, flags_clr;
};

struct CanOut {
    uint16_t tec, txok_cnt, rxok_cnt;
    uint8_t tx, state, rec, q_level, flags, ovf_cnt, rej_cnt, arb_cnt, bit_cnt, ack_cnt, stuff_cnt, form_cnt,
        crc_cnt, busoff_cnt, mode;
};

struct CanModel {
    std::unique_ptr<VerilatedContext> ctx;
    std::unique_ptr<Vcan_tx> m;
};

extern "C" {

size_t can_rtl_in_size() { return sizeof(CanIn); }
size_t can_rtl_out_size() { return sizeof(CanOut); }

void* can_rtl_new() {
    auto* h = new CanModel;
    h->ctx.reset(new VerilatedContext);
    h->m.reset(new Vcan_tx(h->ctx.get(), "can_tx"));
    h->m->clk_i = 0;
    h->m->eval();
    return h;
}

void can_rtl_free(void* p) { delete static_cast<CanModel*>(p); }

void can_rtl_step(void* p, const CanIn* in, CanOut* out) {
    auto* m = static_cast<CanModel*>(p)->m.get();
    m->rst_i = in->rst & 1;
    m->rx_i = in->rx & 1;
    m->cfg_we_i = in->cfg_we & 1;
    m->cfg_i = in->cfg & 0x1FFFF;
    m->q_we_i = in->q_we & 1;
    m->q_id_i = in->q_id & 0x7FF;
    m->q_dlc_i = in->q_dlc & 0xF;
    m->q_data_i = in->q_data;
    m->flags_clr_i = in->flags_clr & 1;
    m->clk_i = 0;
    m->eval();
    m->clk_i = 1;
    m->eval();
    out->tx = m->tx_o;
    out->state = m->state_o;
    out->tec = m->tec_o;
    out->rec = m->rec_o;
    out->q_level = m->q_level_o;
    out->flags = m->flags_o;
    out->ovf_cnt = m->ovf_cnt_o;
    out->rej_cnt = m->rej_cnt_o;
    out->txok_cnt = m->txok_cnt_o;
    out->rxok_cnt = m->rxok_cnt_o;
    out->arb_cnt = m->arb_cnt_o;
    out->bit_cnt = m->bit_cnt_o;
    out->ack_cnt = m->ack_cnt_o;
    out->stuff_cnt = m->stuff_cnt_o;
    out->form_cnt = m->form_cnt_o;
    out->crc_cnt = m->crc_cnt_o;
    out->busoff_cnt = m->busoff_cnt_o;
    out->mode = m->mode_o;
}
}
