//! Safe Rust binding to the Verilator model of `scan_core` (`rtl/`).
//!
//! This is the only crate of the workspace that knows about Verilator or C++. `build.rs` verilates the RTL and
//! compiles it with a small C shim (`csrc/shim.cpp`) into a static library; this module wraps it in [`RtlCore`],
//! which implements [`scan_iface::ScanCoreModel`]: set inputs, one rising edge, read outputs, one FFI call per
//! cycle.
//!
//! Invariants:
//! * every [`RtlCore`] owns its own `VerilatedContext`, so instances in different threads (parallel tests) never
//!   share simulation state;
//! * [`RtlCore`] is `Send` but not `Sync`: one thread steps it at a time;
//! * the struct layouts of [`scan_iface::Inputs`]/[`scan_iface::Outputs`] are checked against the C++ side when
//!   an instance is created.

use std::ffi::CString;
use std::path::Path;

use scan_iface::{Inputs, Outputs, ScanCoreModel};

#[repr(C)]
struct ScCore {
    _private: [u8; 0],
}

extern "C" {
    fn sc_new(in_size: usize, out_size: usize) -> *mut ScCore;
    fn sc_free(c: *mut ScCore);
    fn sc_step(c: *mut ScCore, i: *const Inputs, o: *mut Outputs);
    fn sc_outputs(c: *const ScCore, o: *mut Outputs);
    fn sc_trace_open(c: *mut ScCore, path: *const std::os::raw::c_char) -> i32;
    fn sc_trace_close(c: *mut ScCore);
    fn sc_plain_loop(c: *mut ScCore, trace: *const Inputs, n: usize, cycles: u64) -> u64;
}

/// Errors of the binding.
#[derive(Debug)]
pub enum RtlError {
    /// The C++ side has another struct layout than `scan_iface` (a build out of sync).
    Layout,
    /// The VCD file could not be opened.
    Trace(String),
}

impl std::fmt::Display for RtlError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RtlError::Layout => write!(f, "rtl-sim: C++ and Rust port struct layouts differ (rebuild rtl-sim)"),
            RtlError::Trace(p) => write!(f, "rtl-sim: cannot open VCD file {p} for RTL tracing"),
        }
    }
}

impl std::error::Error for RtlError {}

/// One instance of the Verilated `scan_core`, with its own `VerilatedContext`.
pub struct RtlCore {
    raw: *mut ScCore,
    last: Outputs,
    cycles: u64,
}

// SAFETY: the model and its context are owned exclusively by this value and touched only through `&mut self`
// (or `&self` for a read of the outputs); Verilator 5 keeps no global mutable per-model state outside the
// context, so moving an instance to another thread is sound.
unsafe impl Send for RtlCore {}

impl RtlCore {
    /// A fresh model in its power-up state. Apply a reset cycle before relying on any output.
    pub fn new() -> Result<RtlCore, RtlError> {
        // SAFETY: plain constructor; a null return is handled.
        let raw = unsafe { sc_new(std::mem::size_of::<Inputs>(), std::mem::size_of::<Outputs>()) };
        if raw.is_null() {
            return Err(RtlError::Layout);
        }
        let mut c = RtlCore { raw, last: Outputs::default(), cycles: 0 };
        // SAFETY: raw is valid.
        unsafe { sc_outputs(c.raw, &mut c.last) };
        Ok(c)
    }

    /// Trace every RTL signal (internals included) to a VCD file from now on, 10 time units per cycle.
    pub fn trace_to(&mut self, path: &Path) -> Result<(), RtlError> {
        let s = path.to_string_lossy().to_string();
        let c = CString::new(s.clone()).map_err(|_| RtlError::Trace(s.clone()))?;
        // SAFETY: raw valid, c a NUL-terminated string that outlives the call.
        let rc = unsafe { sc_trace_open(self.raw, c.as_ptr()) };
        if rc != 0 {
            return Err(RtlError::Trace(s));
        }
        Ok(())
    }

    /// Stop tracing and flush the VCD file.
    pub fn trace_close(&mut self) {
        // SAFETY: raw valid.
        unsafe { sc_trace_close(self.raw) };
    }

    /// Number of edges applied so far.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// The benchmark ceiling: run `cycles` edges in a plain C++ loop, replaying `trace` (wrapping around).
    /// Returns a checksum of the outputs so the loop cannot be optimised away.
    pub fn plain_cpp_loop(&mut self, trace: &[Inputs], cycles: u64) -> u64 {
        assert!(!trace.is_empty(), "plain_cpp_loop needs a non-empty input trace");
        // SAFETY: raw valid; the trace pointer/length describe a live slice.
        let sum = unsafe { sc_plain_loop(self.raw, trace.as_ptr(), trace.len(), cycles) };
        self.cycles += cycles;
        // SAFETY: raw valid.
        unsafe { sc_outputs(self.raw, &mut self.last) };
        sum
    }
}

impl ScanCoreModel for RtlCore {
    #[inline]
    fn step(&mut self, inputs: &Inputs) -> Outputs {
        // SAFETY: raw valid; both pointers reference live, correctly laid out structs (checked in `new`).
        unsafe { sc_step(self.raw, inputs, &mut self.last) };
        self.cycles += 1;
        self.last
    }

    fn outputs(&self) -> Outputs {
        self.last
    }
}

impl Drop for RtlCore {
    fn drop(&mut self) {
        // SAFETY: raw came from sc_new and is freed exactly once.
        unsafe { sc_free(self.raw) };
    }
}
