// vl-bind: the model-independent part of one simulation instance, shared by every generated shim of a build.
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include "verilated.h"

#define VLB_EXPORT __attribute__((visibility("default")))

// A process-unique instance number (never reused, unlike an address).
uint64_t vlb_next_id();

struct VlbInst {
    const uint64_t id = vlb_next_id();
    std::unique_ptr<VerilatedContext> ctx;
    uint64_t time = 0;     // ns at the start of the next edge
    uint64_t cycles = 0;   // edges applied
    uint64_t tscale = 1;   // context time units per ns
    // $stop calls: how many, the first one's message and edge.
    uint64_t stops = 0;
    uint64_t first_stop_cycle = 0;
    std::string first_msg;
    std::string pending_msg;          // the last matching $display line, waiting for its $stop
    const char* stop_prefix = "";     // only lines starting with this are kept as $stop messages ("" = any)
    virtual ~VlbInst() = default;
};

// Thread-local state of the shims, initial-exec: a plain %fs-relative access on every edge, with no TLS wrapper
// call (the library is linked into the executable, never dlopen'ed).
#define VLB_TLS __thread __attribute__((tls_model("initial-exec")))

// The instance being evaluated on this thread (set around every eval): the $stop and $display hooks, which
// Verilator calls without a model pointer, find it here. vlb_current_id is its id, or 0 after anything else set
// Verilator's thread context.
extern VLB_TLS VlbInst* vlb_current;
extern VLB_TLS uint64_t vlb_current_id;

// Set Verilator's thread context directly (construction, destruction, trace open): the next vlb_enter on this
// thread sets it again for its instance.
inline void vlb_thread_context(VerilatedContext* ctx) {
    Verilated::threadContextp(ctx);
    vlb_current_id = 0;
}

// Make `c` the instance being evaluated on this thread: the hooks' instance, and Verilator's thread context,
// which `$time` in a `$display` reads (Verilated::threadContextp()->time()): without this, a thread that built
// another model after this one, or never built one (the overlap's second thread), prints that other context's
// time. Nothing to do when this thread's last instance is `c` and nothing set the context since (every setter
// in the shims goes through vlb_thread_context): one thread-local compare per edge.
inline void vlb_enter(VlbInst* c) {
    if (VL_LIKELY(vlb_current_id == c->id)) return;
    vlb_current = c;
    vlb_current_id = c->id;
    Verilated::threadContextp(c->ctx.get());
}

// One model construction at a time: with --x-initial unique the constructor draws initial values from the
// thread's random state, which Verilator reseeds whenever any context calls randSeed.
std::mutex& vlb_construct_mutex();

// Context time units per ns for a context whose models are constructed (from its time precision).
uint64_t vlb_time_scale(const VerilatedContext* ctx);

// Copy the first $stop message (NUL-terminated, truncated to cap - 1) and its edge; returns the $stop count.
uint64_t vlb_violations(const VlbInst* c, char* msg, size_t cap, uint64_t* cycle);
