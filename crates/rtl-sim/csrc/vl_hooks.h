// Force-included into every C++ file of rtl-sim (the Verilator runtime, the models, the shim): routes the
// runtime's printf (VL_PRINTF, used by $display) through the shim so that a `SCAN_ASSERT` line reaches the
// Rust side. See shim.cpp.
#pragma once
extern "C" int sc_vl_printf(const char* fmt, ...);
#define VL_PRINTF sc_vl_printf
