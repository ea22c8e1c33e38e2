//! Safe Rust binding to the Verilator models of `scan_core` (`rtl/`).
//!
//! This is the only crate of the workspace that knows about Verilator or C++. `build.rs` verilates the RTL
//! through `vl-bind`, which generates the port structs and the C++ shim from Verilator's model header and
//! compiles each model as one translation unit; this module wraps them in [`RtlCore`], which implements
//! [`scan_iface::ScanCoreModel`]: set inputs, one rising edge, read outputs, one FFI call per cycle.
//!
//! Tracing: the default build has the model twice, without tracing code (`scan_core_fast`, used unless a
//! waveform is asked for, and by the plain C++ loop) and with it (`scan_core_traced`). [`RtlCore::trace_to`]
//! on an untraced instance switches to the traced model *from the start of the run*: a fresh traced instance
//! (same options, so the same initial state) replays the inputs of every edge so far (kept for the first
//! [`REPLAY_MAX`] edges, a bound), its outputs must equal the untraced one's, and the trace file covers the whole
//! run from edge 0. Later than that, or after [`RtlCore::plain_cpp_loop`], it is [`RtlError::TraceLate`]:
//! create the instance with [`RtlCore::with_options_traced`]. A step is a `match` over this build's models with
//! direct calls into the model's own translation unit (no virtual call).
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
//! * [`scan_iface::Inputs`]/[`scan_iface::Outputs`] have exactly the fields, types and layout of the structs
//!   vl-bind generates from the RTL's port list (checked at compile time: a port added to `scan_core` without
//!   its field in scan-iface, or a width that changes a field's type, fails the build naming the field);
//! * an RTL invariant check (`SCAN_ASSERT` + `$stop` in `rtl/*.v`) that fires makes [`ScanCoreModel::step`]
//!   panic with its message (unless [`Options::panic_on_violation`] is off; then [`RtlCore::violation`] tells).

use std::ffi::{CStr, CString};
use std::os::raw::c_char;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use scan_iface::{Inputs, Outputs, ScanCoreModel};

mod models {
    include!(concat!(env!("OUT_DIR"), "/models.rs"));
}
use models::{with_model, Kind};

/// The Verilator release this crate was built with (from its `verilated_config.h`), e.g. "5.006".
pub const VERILATOR_VERSION: &str = env!("VL_BIND_VERILATOR_VERSION");

/// Edges kept for a switch to the traced model ([`RtlCore::trace_to`] after the first step): 40 bytes each.
pub const REPLAY_MAX: usize = 1 << 16;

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

    /// The variant name build.rs lists the model under (model `sc_<name>`; `scan_core_fast`/`_traced` for the default).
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
        models::MODELS.iter().any(|(_, n, _)| *n == self.name())
    }

    /// The model of this variant: untraced if built and `!traced`, else the traced one.
    fn kind(self, traced: bool) -> Option<(Kind, bool)> {
        let all: Vec<_> = models::MODELS.iter().filter(|(_, n, _)| *n == self.name()).collect();
        all.iter().find(|(_, _, t)| *t == traced).or_else(|| all.iter().find(|(_, _, t)| *t)).map(|(k, _, t)| (*k, *t))
    }

    fn built_names() -> Vec<&'static str> {
        let mut v: Vec<&str> = models::MODELS.iter().map(|(_, n, _)| *n).collect();
        v.dedup();
        v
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
    /// A waveform asked of an untraced instance after the edges kept for the switch ([`REPLAY_MAX`]) or after
    /// [`RtlCore::plain_cpp_loop`].
    TraceLate { cycles: u64 },
    /// The traced model's replay of the run so far did not reproduce the untraced model's outputs.
    Replay { cycle: u64 },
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
                Variant::built_names()
            ),
            RtlError::Seed(s) => write!(f, "rtl-sim: random reset seed {s} out of range, allowed 1 ..= 2147483647"),
            RtlError::Coverage(m) => write!(f, "rtl-sim: coverage: {m}"),
            RtlError::TraceLate { cycles } => write!(
                f,
                "rtl-sim: trace requested after {cycles} edges of an untraced instance (the switch to the traced \
                 model replays at most {REPLAY_MAX} edges, and none after plain_cpp_loop): create it with \
                 RtlCore::with_options_traced"
            ),
            RtlError::Replay { cycle } => write!(
                f,
                "rtl-sim: the traced model replaying the run diverged from the untraced one (after edge {cycle})"
            ),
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
    raw: *mut std::ffi::c_void,
    kind: Kind,
    traced: bool,
    last: Outputs,
    cycles: u64,
    opts: Options,
    /// Inputs of the edges so far, for a switch to the traced model (untraced instances, first REPLAY_MAX
    /// edges); `None` once that switch is no longer possible.
    history: Option<Vec<Inputs>>,
}

// SAFETY: the model and its context are owned exclusively by this value and touched only through `&mut self`
// (or `&self` for a read of the outputs); Verilator 5 keeps no global mutable per-model state outside the
// context, so moving an instance to another thread is sound.
unsafe impl Send for RtlCore {}

static COVERAGE_FILES: AtomicU64 = AtomicU64::new(0);

fn reset_args(r: RandReset) -> Result<(i32, i32), RtlError> {
    match r {
        RandReset::Zeros => Ok((0, 1)),
        RandReset::Ones => Ok((1, 1)),
        RandReset::Random(s) if (1..=i32::MAX as u32).contains(&s) => Ok((2, s as i32)),
        RandReset::Random(s) => Err(RtlError::Seed(s)),
    }
}

impl RtlCore {
    /// A fresh default model in its power-up state. Apply a reset cycle before relying on any output.
    pub fn new() -> Result<RtlCore, RtlError> {
        RtlCore::with_options(Options::default())
    }

    /// A fresh model of `variant`, registers without reset at 0 ([`RandReset::Zeros`]).
    pub fn with_variant(variant: Variant) -> Result<RtlCore, RtlError> {
        RtlCore::with_options(Options { variant, ..Options::default() })
    }

    /// The untraced model of `opts.variant` when this build has one (the default variant), else its traced one.
    pub fn with_options(opts: Options) -> Result<RtlCore, RtlError> {
        RtlCore::build(opts, false)
    }

    /// The traced model of `opts.variant`: [`RtlCore::trace_to`] works at any edge, at the traced model's speed.
    pub fn with_options_traced(opts: Options) -> Result<RtlCore, RtlError> {
        RtlCore::build(opts, true)
    }

    fn build(opts: Options, traced: bool) -> Result<RtlCore, RtlError> {
        let (kind, traced) = opts.variant.kind(traced).ok_or(RtlError::NotBuilt(opts.variant))?;
        let (mode, seed) = reset_args(opts.rand_reset)?;
        let sizes_ok = with_model!(kind, m => {
            let (mut si, mut so) = (0usize, 0usize);
            // SAFETY: writes two sizes.
            unsafe { m::ffi::sizes(&mut si, &mut so) };
            si == std::mem::size_of::<Inputs>() && so == std::mem::size_of::<Outputs>()
        });
        if !sizes_ok {
            return Err(RtlError::Layout);
        }
        // SAFETY: plain constructor; a null return is handled.
        let raw = with_model!(kind, m => unsafe { m::ffi::new(mode, seed) as *mut std::ffi::c_void });
        if raw.is_null() {
            return Err(RtlError::Layout);
        }
        let has_traced_twin = !traced && opts.variant.kind(true).is_some_and(|(_, t)| t);
        let mut c = RtlCore {
            raw,
            kind,
            traced,
            last: Outputs::default(),
            cycles: 0,
            opts,
            history: has_traced_twin.then(Vec::new),
        };
        // SAFETY: raw valid, of model `kind`; Outputs has that model's layout (checked at compile time).
        with_model!(kind, m => unsafe { m::ffi::outputs(c.raw as *const m::ffi::Raw, &mut c.last as *mut Outputs as *mut m::Outputs) });
        Ok(c)
    }

    pub fn options(&self) -> Options {
        self.opts
    }

    /// Whether this instance runs a traced model.
    pub fn is_traced(&self) -> bool {
        self.traced
    }

    /// The trace format of this build: "VCD", or "FST" with the `fst` feature.
    pub fn trace_format() -> &'static str {
        if cfg!(feature = "fst") {
            "FST"
        } else {
            "VCD"
        }
    }

    /// Switch an untraced instance to the traced model from edge 0 (see the crate docs).
    fn switch_to_traced(&mut self, path: &std::ffi::CStr, shown: &str) -> Result<(), RtlError> {
        let hist = self.history.take().ok_or(RtlError::TraceLate { cycles: self.cycles })?;
        let mut t = RtlCore::build(self.opts, true)?;
        if !t.traced {
            return Err(RtlError::TraceLate { cycles: self.cycles });
        }
        t.open_trace(path, shown)?;
        let panic_on_violation = t.opts.panic_on_violation;
        t.opts.panic_on_violation = false;
        for i in &hist {
            t.step(i);
        }
        t.opts.panic_on_violation = panic_on_violation;
        if t.last != self.last || t.cycles != self.cycles || t.violation() != self.violation() {
            return Err(RtlError::Replay { cycle: self.cycles });
        }
        std::mem::swap(self, &mut t);
        Ok(())
    }

    fn open_trace(&mut self, c: &std::ffi::CStr, shown: &str) -> Result<(), RtlError> {
        // SAFETY: raw valid, c a NUL-terminated string that outlives the call.
        let rc = with_model!(self.kind, m => unsafe { m::ffi::trace_open(self.raw as *mut m::ffi::Raw, c.as_ptr()) });
        if rc != 0 {
            return Err(RtlError::Trace(shown.to_string()));
        }
        Ok(())
    }

    /// Trace every RTL signal (internals included): 40 ns per cycle under a 1 ns timescale (25 MHz), inputs of
    /// edge k (counted from the model's creation) applied at 40 k ns, its rising edge at 40 k + 20 ns. The
    /// format follows the file name: `.vcd`, or `.fst` in a build with the `fst` feature; a name ending in the
    /// other format's extension is an error. On a traced instance the trace starts now; on an untraced one the
    /// instance switches to the traced model and the trace covers the run from edge 0 (crate docs).
    pub fn trace_to(&mut self, path: &Path) -> Result<(), RtlError> {
        let s = path.to_string_lossy().to_string();
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
        let built = RtlCore::trace_format();
        let other = if built == "VCD" { "fst" } else { "vcd" };
        if ext.as_deref() == Some(other) {
            return Err(RtlError::TraceFormat { path: s, built });
        }
        let c = CString::new(s.clone()).map_err(|_| RtlError::Trace(s.clone()))?;
        if self.traced {
            self.open_trace(&c, &s)
        } else {
            self.switch_to_traced(&c, &s)
        }
    }

    /// Stop tracing and flush the trace file.
    pub fn trace_close(&mut self) {
        // SAFETY: raw valid.
        with_model!(self.kind, m => unsafe { m::ffi::trace_close(self.raw as *mut m::ffi::Raw) });
    }

    /// Evaluations of the Verilated model per clock edge (1: the one-eval edge of `vl_bind::edge`; 2: traced
    /// models, or a design the analysis did not accept) and the reason.
    pub fn edge_evals(&self) -> (u32, &'static str) {
        with_model!(self.kind, m => (m::EDGE_EVALS, m::EDGE))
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
        let n = with_model!(self.kind, m => unsafe {
            m::ffi::violations(self.raw as *const m::ffi::Raw, buf.as_mut_ptr() as *mut c_char, buf.len(), &mut cycle)
        });
        if n == 0 {
            return None;
        }
        let message = CStr::from_bytes_until_nul(&buf).map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Some(Violation { cycle, message, count: n })
    }

    /// Whether this build's default model carries line/toggle coverage (the `coverage` feature).
    pub fn coverage_built() -> bool {
        cfg!(feature = "coverage")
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
        let rc =
            with_model!(self.kind, m => unsafe { m::ffi::coverage_write(self.raw as *mut m::ffi::Raw, c.as_ptr()) });
        if rc != 0 {
            return Err(RtlError::Coverage(format!("cannot write {s} (model without coverage)")));
        }
        Ok(())
    }

    /// The benchmark ceiling: run `cycles` edges in a plain C++ loop, replaying `trace` (wrapping around), on
    /// this instance's model (the untraced one unless created traced). Returns a checksum of the outputs so the
    /// loop cannot be optimised away. A later [`RtlCore::trace_to`] is [`RtlError::TraceLate`] unless traced.
    /// The loop uses the step's edge ([`RtlCore::edge_evals`]).
    pub fn plain_cpp_loop(&mut self, trace: &[Inputs], cycles: u64) -> u64 {
        self.plain_cpp_loop_evals(trace, cycles, 1)
    }

    /// As [`RtlCore::plain_cpp_loop`] with `evals` 1 (the step's edge) or 2 (two evals per edge, the portable
    /// edge, whatever the model's [`RtlCore::edge_evals`]): the bench's measure of the one-eval edge.
    pub fn plain_cpp_loop_evals(&mut self, trace: &[Inputs], cycles: u64, evals: u32) -> u64 {
        assert!(!trace.is_empty(), "plain_cpp_loop needs a non-empty input trace");
        assert!(evals == 1 || evals == 2, "plain_cpp_loop_evals: evals is 1 or 2, not {evals}");
        self.history = None;
        let raw = self.raw;
        // SAFETY: raw valid; the trace pointer/length describe a live slice of the model's input layout.
        let sum = with_model!(self.kind, m => unsafe {
            let s = m::ffi::plain_loop(raw as *mut m::ffi::Raw, trace.as_ptr() as *const m::Inputs, trace.len(), cycles, evals as i32);
            m::ffi::outputs(raw as *const m::ffi::Raw, &mut self.last as *mut Outputs as *mut m::Outputs);
            s
        });
        self.cycles += cycles;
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

    #[cold]
    #[inline(never)]
    fn record(&mut self, inputs: &[Inputs]) {
        if let Some(h) = &mut self.history {
            // Past REPLAY_MAX edges the switch to the traced model is no longer possible: drop the history.
            if h.len() + inputs.len() <= REPLAY_MAX {
                h.extend_from_slice(inputs);
            } else {
                self.history = None;
            }
        }
    }
}

impl ScanCoreModel for RtlCore {
    #[inline]
    fn step(&mut self, inputs: &Inputs) -> Outputs {
        if self.history.is_some() {
            self.record(std::slice::from_ref(inputs));
        }
        let raw = self.raw;
        // SAFETY: raw valid, of model `kind`; both pointers reference live structs whose layout is that model's
        // (checked at compile time against the generated structs).
        let fired = with_model!(self.kind, m => unsafe {
            m::ffi::step(raw as *mut m::ffi::Raw, inputs as *const Inputs as *const m::Inputs, &mut self.last as *mut Outputs as *mut m::Outputs)
        });
        self.cycles += 1;
        if fired != 0 {
            self.on_violation();
        }
        self.last
    }

    fn outputs(&self) -> Outputs {
        self.last
    }

    /// The batch in one call into the shim per `$stop` (none in a correct run): an RTL invariant violation
    /// is handled at its own edge, as by [`ScanCoreModel::step`] (panic, or go on with the rest).
    fn step_batch(&mut self, inputs: &[Inputs], outputs: &mut [Outputs]) {
        assert_eq!(inputs.len(), outputs.len(), "step_batch: one output per input");
        if self.history.is_some() {
            self.record(inputs);
        }
        let raw = self.raw;
        let mut at = 0;
        while at < inputs.len() {
            let (i, o) = (&inputs[at..], &mut outputs[at..]);
            // SAFETY: raw valid, of model `kind`; the slices are live, of equal length, and their element layout
            // is the model's (checked at compile time against the generated structs).
            let mut fired = 0;
            let done = with_model!(self.kind, m => unsafe {
                m::ffi::step_batch(raw as *mut m::ffi::Raw, i.as_ptr() as *const m::Inputs, i.len(), o.as_mut_ptr() as *mut m::Outputs, &mut fired)
            });
            at += done;
            self.cycles += done as u64;
            self.last = outputs[at - 1];
            if fired != 0 {
                self.on_violation();
            }
        }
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
        // SAFETY: raw came from the model's new and is freed exactly once.
        with_model!(self.kind, m => unsafe { m::ffi::free(self.raw as *mut m::ffi::Raw) });
    }
}
