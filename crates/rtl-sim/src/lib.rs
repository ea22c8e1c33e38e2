//! Safe Rust binding to the Verilator models of `scan_core` (`rtl/`).
//!
//! This is the only crate of the workspace that knows about Verilator or C++. `build.rs` verilates the RTL and
//! compiles it with a small C shim (`csrc/`) into a static library; this module wraps it in [`RtlCore`], which
//! implements [`scan_iface::ScanCoreModel`]: set inputs, one rising edge, read outputs, one FFI call per cycle.
//!
//! Models ([`Variant`]): the default one (X as 0, `-O3`) is always built; the `variants` feature adds an
//! X-unique build (initial values and explicit X drawn from a seeded random reset, [`RandReset`]), the FIFO
//! depths at their minimum and maximum, and a build with a planted credit fault that the RTL's invariant checks
//! must catch. The `coverage` feature instruments the default model with line and toggle coverage, `fst` traces
//! FST instead of VCD.
//!
//! Invariants:
//! * every [`RtlCore`] owns its own `VerilatedContext`, so instances in different threads (parallel tests) never
//!   share simulation state; the random reset state of an instance depends only on its seed;
//! * [`RtlCore`] is `Send` but not `Sync`: one thread steps it at a time;
//! * the struct layouts of [`scan_iface::Inputs`]/[`scan_iface::Outputs`] are checked against the C++ side when
//!   an instance is created;
//! * an RTL invariant check (`SCAN_ASSERT` + `$stop` in `rtl/*.v`) that fires makes [`ScanCoreModel::step`]
//!   panic with its message (unless [`Options::panic_on_violation`] is off; then [`RtlCore::violation`] tells).

use std::ffi::{CStr, CString};
use std::os::raw::c_char;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use scan_iface::{Inputs, Outputs, ScanCoreModel};

mod built {
    include!(concat!(env!("OUT_DIR"), "/variants.rs"));
}

#[repr(C)]
struct ScCore {
    _private: [u8; 0],
}

extern "C" {
    fn sc_new(in_size: usize, out_size: usize, variant: i32, rand_reset: i32, seed: i32) -> *mut ScCore;
    fn sc_free(c: *mut ScCore);
    fn sc_step(c: *mut ScCore, i: *const Inputs, o: *mut Outputs) -> i32;
    fn sc_outputs(c: *const ScCore, o: *mut Outputs);
    fn sc_trace_open(c: *mut ScCore, path: *const c_char) -> i32;
    fn sc_trace_close(c: *mut ScCore);
    fn sc_trace_is_fst() -> i32;
    fn sc_violations(c: *const ScCore, msg: *mut c_char, cap: usize, cycle: *mut u64) -> u64;
    fn sc_coverage_built() -> i32;
    fn sc_coverage_write(c: *mut ScCore, path: *const c_char) -> i32;
    fn sc_plain_loop(c: *mut ScCore, trace: *const Inputs, n: usize, cycles: u64) -> u64;
}

/// Which Verilated model of `scan_core` an instance runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Variant {
    /// Default depths (4, 4, 16), `--x-assign fast --x-initial fast`, C++ -O3: the model of every other test,
    /// the CLI and the benchmark.
    Default,
    /// Default depths, `--x-assign unique --x-initial unique`: with [`RandReset::Random`] every register
    /// without a reset, and every explicit X, starts from a seeded random value.
    XUnique,
    /// TASK_DEPTH = RES_DEPTH = PIX_DEPTH = 2 (the minimum), X-unique.
    DepthMin,
    /// TASK_DEPTH = RES_DEPTH = PIX_DEPTH = 64 (the maximum), X-unique.
    DepthMax,
    /// Default depths, X-unique, built with `SCAN_FAULT_CREDIT`: one result credit more than the result FIFO
    /// holds. Only for the test that shows the RTL invariant check fails a run.
    FaultCredit,
}

impl Variant {
    pub const ALL: [Variant; 5] =
        [Variant::Default, Variant::XUnique, Variant::DepthMin, Variant::DepthMax, Variant::FaultCredit];

    /// The name build.rs gives the model (`Vsc_<name>`; `Vscan_core` for the default).
    pub fn name(self) -> &'static str {
        match self {
            Variant::Default => "default",
            Variant::XUnique => "x_unique",
            Variant::DepthMin => "depth_min",
            Variant::DepthMax => "depth_max",
            Variant::FaultCredit => "fault_credit",
        }
    }

    /// The model's (TASK_DEPTH, RES_DEPTH, PIX_DEPTH), for `scan_golden::Golden::with_depths`.
    pub fn depths(self) -> (usize, usize, usize) {
        match self {
            Variant::DepthMin => (2, 2, 2),
            Variant::DepthMax => (64, 64, 64),
            _ => (4, 4, 16),
        }
    }

    /// Whether this build compiled the model (the non-default ones need the `variants` feature).
    pub fn built(self) -> bool {
        built::BUILT.contains(&self.name())
    }

    fn index(self) -> Option<i32> {
        built::BUILT.iter().position(|n| *n == self.name()).map(|k| k as i32)
    }
}

/// Initial values of registers without a reset (and of explicit X, in the X-unique models), applied when the
/// model is constructed: Verilator's `randReset` 0 / 1 / 2. The default model (`--x-initial fast`) starts from
/// zeros whatever this says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RandReset {
    Zeros,
    Ones,
    /// Random values from this seed, 1 ..= 2^31 - 1 (Verilator's `randSeed`; 0 would mean "from the clock").
    Random(u32),
}

/// How to build an instance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Options {
    pub variant: Variant,
    pub rand_reset: RandReset,
    /// Panic in [`ScanCoreModel::step`] at the first RTL invariant violation (default); off: keep running and
    /// report it through [`RtlCore::violation`].
    pub panic_on_violation: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options { variant: Variant::Default, rand_reset: RandReset::Zeros, panic_on_violation: true }
    }
}

/// Errors of the binding.
#[derive(Debug)]
pub enum RtlError {
    /// The C++ side has another struct layout than `scan_iface` (a build out of sync).
    Layout,
    /// The trace file could not be opened.
    Trace(String),
    /// The trace file's extension names a format this build does not write.
    TraceFormat { path: String, built: &'static str },
    /// The model was not compiled into this build.
    NotBuilt(Variant),
    /// A random reset seed out of range.
    Seed(u32),
    /// Coverage was asked of a build without it, or the file could not be written.
    Coverage(String),
}

impl std::fmt::Display for RtlError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RtlError::Layout => write!(f, "rtl-sim: C++ and Rust port struct layouts differ (rebuild rtl-sim)"),
            RtlError::Trace(p) => write!(f, "rtl-sim: cannot open trace file {p} for RTL tracing"),
            RtlError::TraceFormat { path, built } => write!(
                f,
                "rtl-sim: trace file {path}: this build writes {built} (file name ending .{}); \
                 build rtl-sim {} the `fst` feature for the other format",
                built.to_lowercase(),
                if *built == "VCD" { "with" } else { "without" }
            ),
            RtlError::NotBuilt(v) => write!(
                f,
                "rtl-sim: model variant `{}` not in this build (compiled: {:?}); build with `--features rtl-sim/variants`",
                v.name(),
                built::BUILT
            ),
            RtlError::Seed(s) => write!(f, "rtl-sim: random reset seed {s} out of range, allowed 1 ..= 2147483647"),
            RtlError::Coverage(m) => write!(f, "rtl-sim: coverage: {m}"),
        }
    }
}

impl std::error::Error for RtlError {}

/// An RTL invariant check that fired (`SCAN_ASSERT` + `$stop`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Violation {
    /// Edge number of the first violation, counted from 0 at the first step.
    pub cycle: u64,
    /// The first violation's `SCAN_ASSERT` line and the `$stop` location.
    pub message: String,
    /// Number of violations so far.
    pub count: u64,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "RTL invariant violated at edge {}: {} ({} violation(s) so far)",
            self.cycle, self.message, self.count
        )
    }
}

/// One instance of a Verilated `scan_core`, with its own `VerilatedContext`.
pub struct RtlCore {
    raw: *mut ScCore,
    last: Outputs,
    cycles: u64,
    opts: Options,
}

// SAFETY: the model and its context are owned exclusively by this value and touched only through `&mut self`
// (or `&self` for a read of the outputs); Verilator 5 keeps no global mutable per-model state outside the
// context, so moving an instance to another thread is sound.
unsafe impl Send for RtlCore {}

static COVERAGE_FILES: AtomicU64 = AtomicU64::new(0);

impl RtlCore {
    /// A fresh default model in its power-up state. Apply a reset cycle before relying on any output.
    pub fn new() -> Result<RtlCore, RtlError> {
        RtlCore::with_options(Options::default())
    }

    /// A fresh model of `variant`, registers without reset at 0 ([`RandReset::Zeros`]).
    pub fn with_variant(variant: Variant) -> Result<RtlCore, RtlError> {
        RtlCore::with_options(Options { variant, ..Options::default() })
    }

    pub fn with_options(opts: Options) -> Result<RtlCore, RtlError> {
        let index = opts.variant.index().ok_or(RtlError::NotBuilt(opts.variant))?;
        let (mode, seed) = match opts.rand_reset {
            RandReset::Zeros => (0, 1),
            RandReset::Ones => (1, 1),
            RandReset::Random(s) if (1..=i32::MAX as u32).contains(&s) => (2, s as i32),
            RandReset::Random(s) => return Err(RtlError::Seed(s)),
        };
        // SAFETY: plain constructor; a null return is handled.
        let raw = unsafe { sc_new(std::mem::size_of::<Inputs>(), std::mem::size_of::<Outputs>(), index, mode, seed) };
        if raw.is_null() {
            return Err(RtlError::Layout);
        }
        let mut c = RtlCore { raw, last: Outputs::default(), cycles: 0, opts };
        // SAFETY: raw is valid.
        unsafe { sc_outputs(c.raw, &mut c.last) };
        Ok(c)
    }

    pub fn options(&self) -> Options {
        self.opts
    }

    /// The trace format of this build: "VCD", or "FST" with the `fst` feature.
    pub fn trace_format() -> &'static str {
        // SAFETY: pure function.
        if unsafe { sc_trace_is_fst() } != 0 {
            "FST"
        } else {
            "VCD"
        }
    }

    /// Trace every RTL signal (internals included) from now on: 40 ns per cycle under a 1 ns timescale (25 MHz),
    /// inputs of edge k (counted from the model's creation) applied at 40 k ns, its rising edge at 40 k + 20 ns.
    /// The format follows the file name: `.vcd`, or `.fst` in a build with the `fst` feature; a name ending in
    /// the other format's extension is an error.
    pub fn trace_to(&mut self, path: &Path) -> Result<(), RtlError> {
        let s = path.to_string_lossy().to_string();
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
        let built = RtlCore::trace_format();
        let other = if built == "VCD" { "fst" } else { "vcd" };
        if ext.as_deref() == Some(other) {
            return Err(RtlError::TraceFormat { path: s, built });
        }
        let c = CString::new(s.clone()).map_err(|_| RtlError::Trace(s.clone()))?;
        // SAFETY: raw valid, c a NUL-terminated string that outlives the call.
        let rc = unsafe { sc_trace_open(self.raw, c.as_ptr()) };
        if rc != 0 {
            return Err(RtlError::Trace(s));
        }
        Ok(())
    }

    /// Stop tracing and flush the trace file.
    pub fn trace_close(&mut self) {
        // SAFETY: raw valid.
        unsafe { sc_trace_close(self.raw) };
    }

    /// Number of edges applied so far.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// The first RTL invariant violation so far, if any.
    pub fn violation(&self) -> Option<Violation> {
        let mut buf = vec![0u8; 1024];
        let mut cycle = 0u64;
        // SAFETY: raw valid; buf has the capacity passed.
        let n = unsafe { sc_violations(self.raw, buf.as_mut_ptr() as *mut c_char, buf.len(), &mut cycle) };
        if n == 0 {
            return None;
        }
        let message = CStr::from_bytes_until_nul(&buf).map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Some(Violation { cycle, message, count: n })
    }

    /// Whether this build's default model carries line/toggle coverage (the `coverage` feature).
    pub fn coverage_built() -> bool {
        // SAFETY: pure function.
        unsafe { sc_coverage_built() != 0 }
    }

    /// Write the line/toggle coverage this instance collected (a `verilator_coverage` data file).
    pub fn write_coverage(&mut self, path: &Path) -> Result<(), RtlError> {
        if !RtlCore::coverage_built() {
            return Err(RtlError::Coverage(
                "this build has no coverage (build with `--features rtl-sim/coverage`)".into(),
            ));
        }
        let s = path.to_string_lossy().to_string();
        let c = CString::new(s.clone()).map_err(|_| RtlError::Coverage(format!("bad path {s}")))?;
        // SAFETY: raw valid, c NUL-terminated.
        if unsafe { sc_coverage_write(self.raw, c.as_ptr()) } != 0 {
            return Err(RtlError::Coverage(format!("cannot write {s}")));
        }
        Ok(())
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

    #[cold]
    #[inline(never)]
    fn on_violation(&self) {
        if self.opts.panic_on_violation {
            if let Some(v) = self.violation() {
                panic!("{v} [model {}]", self.opts.variant.name());
            }
        }
    }
}

impl ScanCoreModel for RtlCore {
    #[inline]
    fn step(&mut self, inputs: &Inputs) -> Outputs {
        // SAFETY: raw valid; both pointers reference live, correctly laid out structs (checked in `new`).
        let fired = unsafe { sc_step(self.raw, inputs, &mut self.last) };
        self.cycles += 1;
        if fired != 0 {
            self.on_violation();
        }
        self.last
    }

    fn outputs(&self) -> Outputs {
        self.last
    }
}

impl Drop for RtlCore {
    fn drop(&mut self) {
        // Coverage builds: every instance leaves its counts in $SCAN_RTL_COVERAGE_DIR (merged by
        // tools/rtl_coverage.py), so that a whole `cargo test` run is measured.
        if RtlCore::coverage_built() {
            if let Some(dir) = std::env::var_os("SCAN_RTL_COVERAGE_DIR") {
                let k = COVERAGE_FILES.fetch_add(1, Ordering::Relaxed);
                let p = Path::new(&dir).join(format!("rtl-{}-{k}.dat", std::process::id()));
                if let Err(e) = self.write_coverage(&p) {
                    eprintln!("{e}");
                }
            }
        }
        // SAFETY: raw came from sc_new and is freed exactly once.
        unsafe { sc_free(self.raw) };
    }
}
