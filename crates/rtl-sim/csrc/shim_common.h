// Shared between the per-model translation units (shim_model.inc) and the dispatcher (shim.cpp): the
// model-independent part of one simulation instance, and the hooks that turn the RTL's invariant checks
// (`$display("SCAN_ASSERT ...")` + `$stop`, see rtl/scan_core.v) into a flag the Rust side reads after each edge.
#pragma once
#include <cstdint>
#include <memory>
#include <string>

#include "shim.h"
#include "verilated.h"

// The trace writer of this build: VCD by default, FST with the `fst` feature (a model has only one of the two;
// Verilator generates trace code for one format).
#if SC_TRACE_FST
#include "verilated_fst_c.h"
typedef VerilatedFstC ScTrace;
#else
#include "verilated_vcd_c.h"
typedef VerilatedVcdC ScTrace;
#endif

// RTL VCD timing: 40 ns per cycle (25 MHz) under a 1 ns timescale; inputs applied at 40 k, rising edge at
// 40 k + 20.
static constexpr uint64_t SC_CYCLE_NS = 40;

struct ScCore {
    std::unique_ptr<VerilatedContext> ctx;
    std::unique_ptr<ScTrace> trace;
    uint64_t time = 0;
    uint64_t cycles = 0;
    // Invariant violations: the first message and cycle, and how many $stop calls followed.
    uint64_t stops = 0;
    uint64_t first_stop_cycle = 0;
    std::string first_msg;
    std::string pending_msg;   // the last SCAN_ASSERT line printed at this edge, waiting for its $stop

    virtual ~ScCore() = default;
    virtual int step(const ScInputs* in, ScOutputs* out) = 0;
    virtual void outputs(ScOutputs* out) const = 0;
    virtual void attach_trace() = 0;
    virtual void final_() = 0;
    virtual uint64_t plain_loop(const ScInputs* trace, size_t n_in, uint64_t cycles) = 0;
};

// The instance whose model is being evaluated on this thread (set around every eval), so that the $stop and
// $display hooks, which Verilator calls without a model pointer, can find it.
extern thread_local ScCore* sc_current;

// $stop hook (compiled into verilated.cpp with VL_USER_STOP) and printf hook (VL_PRINTF).
extern "C" int sc_vl_printf(const char* fmt, ...);
