// vl-bind runtime: the $display / $stop hooks and the helpers every generated shim uses. Compiled once per
// vl-bind build, with the Verilator runtime (VL_USER_STOP: vl_stop here replaces Verilator's, which would end the
// simulation).
#include "vlbind_runtime.h"

#include <atomic>
#include <cstdarg>
#include <cstdio>
#include <cstring>

VLB_TLS VlbInst* vlb_current = nullptr;
VLB_TLS uint64_t vlb_current_id = 0;

uint64_t vlb_next_id() {
    static std::atomic<uint64_t> next{1};
    return next.fetch_add(1, std::memory_order_relaxed);
}

// Matching lines printed per instance; later ones are only kept as the pending message (a violated invariant
// usually stays violated).
static constexpr uint64_t VLB_MAX_PRINTED = 4;

std::mutex& vlb_construct_mutex() {
    static std::mutex m;
    return m;
}

uint64_t vlb_time_scale(const VerilatedContext* ctx) {
    uint64_t s = 1;
    for (int p = ctx->timeprecision(); p < -9; ++p) s *= 10;
    return s;
}

extern "C" int vlb_printf(const char* fmt, ...) {
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    int n = std::vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    VlbInst* c = vlb_current;
    const size_t plen = c ? std::strlen(c->stop_prefix) : 0;
    const bool matching = c && plen > 0 && std::strncmp(buf, c->stop_prefix, plen) == 0;
    if (!matching || c->stops < VLB_MAX_PRINTED) {
        std::fputs(buf, stdout);
        std::fflush(stdout);
    }
    if (c && (matching || plen == 0)) {
        std::string m(buf);
        while (!m.empty() && (m.back() == '\n' || m.back() == '\r')) m.pop_back();
        c->pending_msg = m;
    }
    return n;
}

void vl_stop(const char* filename, int linenum, const char* hier) {
    VlbInst* c = vlb_current;
    if (!c) {
        std::fprintf(stderr, "vl-bind: $stop at %s:%d (%s) outside a step\n", filename, linenum, hier);
        return;
    }
    if (c->stops++ == 0) {
        char where[512];
        std::snprintf(where, sizeof where, "$stop at %s:%d (%s)", filename ? filename : "?", linenum,
                      hier ? hier : "?");
        c->first_msg = c->pending_msg.empty() ? std::string(where) : c->pending_msg + " [" + where + "]";
        c->first_stop_cycle = c->cycles;
    }
    c->pending_msg.clear();
}

uint64_t vlb_violations(const VlbInst* c, char* msg, size_t cap, uint64_t* cycle) {
    if (c->stops && cap) {
        std::snprintf(msg, cap, "%s", c->first_msg.c_str());
        *cycle = c->first_stop_cycle;
    }
    return c->stops;
}
