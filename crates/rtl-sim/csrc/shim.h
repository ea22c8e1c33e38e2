// C ABI between rtl-sim (Rust) and the Verilated scan_core models. The two structs mirror
// scan_iface::Inputs / scan_iface::Outputs (repr(C)); sc_new() checks their sizes.
#pragma once
#include <cstddef>
#include <cstdint>

extern "C" {

struct ScInputs {
    uint32_t task_x, task_y, task_dx, task_dy, reg_wdata;
    uint16_t task_n, task_settle, task_thresh, adc;
    uint8_t rst, task_valid, task_avg, task_id, task_mode, task_cont, reg_we, reg_addr, res_ready, pix_ready;
    uint8_t pad[2];
};

struct ScOutputs {
    uint64_t res_sw;
    uint32_t res_sv;
    uint16_t dac_x, dac_y, res_pmin, res_pmax, res_count, res_nabove, pix_value, pix_index;
    uint16_t cnt_sat, cnt_pixdrop, cnt_badtask, cnt_cfgerr, cnt_xfsat;
    uint8_t task_ready, res_valid, res_id, res_flags, pix_valid, pix_id, pix_last, busy, err, delay;
    uint8_t res_rok, res_rk;
    uint32_t res_rp;
    uint64_t res_rf, res_rg;
};

struct ScCore;

}
