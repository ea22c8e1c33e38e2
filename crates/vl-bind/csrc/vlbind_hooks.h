// vl-bind: force-included into every C++ file of a vl-bind build (the Verilator runtime, the models, the shims).
// Routes the runtime's printf (VL_PRINTF, used by $display) through vlb_printf so that the message before a $stop
// can be kept; $stop itself is replaced through VL_USER_STOP (vl_stop in vlbind_runtime.cpp).
#pragma once
extern "C" int vlb_printf(const char* fmt, ...);
#define VL_PRINTF vlb_printf
