//! The overlapped locksteps: one model runs on the calling thread, the other model and the comparison on a
//! second thread, fed through a bounded queue of batches of per-cycle inputs and the first model's outputs.
//! Two directions:
//!
//! * [`OverlapLockstep`]: the device under test (the RTL) on the calling thread, the reference (the golden model)
//!   and the compare on the second; the environment sees the device's outputs.
//! * [`LeadLockstep`]: the reference on the calling thread, the device and the compare on the second; the
//!   environment sees the reference's outputs (equal to the device's on every port until a mismatch, which is
//!   reported). Faster when the environment costs much (the experiments' SEM and firmware): the Verilated
//!   model then runs alone on its core. [`Mode::Auto`] picks it.
//!
//! The checking side is an ordinary [`Lockstep`] one of whose models is a [`Recorded`] model standing for the
//! calling thread's model; the other model is stepped over each batch with one [`ScanCoreModel::step_batch`]
//! (for the RTL, one call into C++ per batch instead of one per cycle), and each edge is then compared with the
//! recorded outputs by the single-thread lockstep's own compare, so mismatch collection, cycle numbers, the
//! [`Report`] and the bounded mismatch waveform windows are exactly those of the single-thread lockstep: a
//! mismatch still reports its exact cycle.
//!
//! Bounds: at most [`QUEUE_BATCHES`] full batches wait in the queue (the calling thread blocks when the checker
//! is that far behind), plus the one being filled and the one being checked, each of [`BATCH`] cycles; the
//! buffers are recycled, so memory does not grow with run length.
//!
//! Results lag: `mismatching_cycles` counts what the checker has finished so far; `sync` waits for everything
//! stepped so far, and `finish` always does. Use the single-thread [`Lockstep`] where both models must be read
//! in step (the coverage monitor reads the golden model's probe) or where no second core is free (see
//! [`Mode`]).

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

use scan_iface::{Inputs, Outputs, ScanCoreModel};

use super::{Lockstep, Report, RunInfo};

/// Cycles per batch by default: one queue hand-over per this many cycles (about 100 us of RTL time); see
/// [`OverlapLockstep::with_batch`] for other sizes.
pub const BATCH: usize = 1024;
/// Allowed batch sizes of [`OverlapLockstep::with_batch`].
pub const BATCH_RANGE: std::ops::RangeInclusive<usize> = 1..=1 << 16;
/// Full batches that may wait for the checker before the device blocks.
pub const QUEUE_BATCHES: usize = 8;

/// How to run a lockstep pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Both models and the compare on the calling thread.
    Single,
    /// Device on the calling thread, reference model and compare on a second thread ([`OverlapLockstep`]).
    Overlap,
    /// Reference model on the calling thread, device and compare on a second thread ([`LeadLockstep`]).
    Lead,
    /// [`Mode::Lead`] if the machine has at least two hardware threads, else [`Mode::Single`].
    Auto,
}

impl Mode {
    /// The mode from `SCAN_LOCKSTEP` (`single`, `overlap`, `lead` or `auto`; unset: `auto`). An unknown value is an
    /// error naming the variable and the allowed values.
    pub fn from_env() -> Result<Mode, String> {
        match std::env::var("SCAN_LOCKSTEP") {
            Err(_) => Ok(Mode::Auto),
            Ok(s) => s.parse(),
        }
    }

    /// [`Mode::Auto`] resolved for this machine: never `Auto`.
    pub fn resolve(self) -> Mode {
        match self {
            Mode::Auto => {
                if std::thread::available_parallelism().map(|n| n.get() >= 2).unwrap_or(false) {
                    Mode::Lead
                } else {
                    Mode::Single
                }
            }
            m => m,
        }
    }
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Mode, String> {
        match s {
            "single" => Ok(Mode::Single),
            "overlap" => Ok(Mode::Overlap),
            "lead" => Ok(Mode::Lead),
            "auto" => Ok(Mode::Auto),
            _ => Err(format!("SCAN_LOCKSTEP = `{s}`: allowed single, overlap, lead, auto")),
        }
    }
}

/// The calling thread's model as the checking thread's [`Lockstep`] sees it: a place holder, never stepped (its
/// outputs arrive with each batch and go straight to [`Lockstep::check_batch`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct Recorded;

impl ScanCoreModel for Recorded {
    fn step(&mut self, _inputs: &Inputs) -> Outputs {
        unreachable!("Recorded stands for the calling thread's model and is never stepped")
    }
    fn outputs(&self) -> Outputs {
        unreachable!("Recorded stands for the calling thread's model and has no outputs of its own")
    }
}

/// One hand-over: the edges' inputs and the outputs of the model on the calling thread.
struct Batch {
    inputs: Vec<Inputs>,
    outputs: Vec<Outputs>,
}

impl Batch {
    fn with_capacity(n: usize) -> Batch {
        Batch { inputs: Vec::with_capacity(n), outputs: Vec::with_capacity(n) }
    }
    fn len(&self) -> usize {
        self.inputs.len()
    }
    fn is_empty(&self) -> bool {
        self.inputs.is_empty()
    }
    fn clear(&mut self) {
        self.inputs.clear();
        self.outputs.clear();
    }
}

/// How the checking thread runs one batch on its lockstep: step its own model over the batch's inputs (one
/// `step_batch`, so the RTL binding crosses into C++ once per batch) into `scratch`, then compare edge by edge.
type RunBatch<D, R> = fn(&mut Lockstep<D, R>, &Batch, &mut Vec<Outputs>);

enum Msg {
    Batch(Batch),
    /// Acknowledge on the given channel once every earlier batch is checked.
    Sync(SyncSender<()>),
    SetVcdDir(Option<PathBuf>),
}

/// Counters the checking thread publishes after each batch.
#[derive(Default)]
struct Shared {
    checked: AtomicU64,
    mismatching: AtomicU64,
}

/// The queue to the second thread and that thread, which runs an ordinary [`Lockstep`] `ls` over each queued
/// batch of (inputs, outputs of the model on the calling thread): `run(ls, batch, scratch)` steps the
/// lockstep's other model over the batch and compares edge by edge ([`Lockstep::check_batch`], the compare of
/// [`Lockstep::step`] over the batch). Both directions of the overlap ([`OverlapLockstep`], [`LeadLockstep`]) are this pipe
/// with the [`Recorded`] model (never stepped) standing for the calling thread's model.
struct Pipe<D: ScanCoreModel + Send + 'static, R: ScanCoreModel + Send + 'static> {
    batch: Batch,
    tx: Option<SyncSender<Msg>>,
    /// Emptied batches coming back for reuse.
    free: Receiver<Batch>,
    worker: Option<JoinHandle<Lockstep<D, R>>>,
    shared: Arc<Shared>,
    /// Cycles per batch.
    batch_len: usize,
}

impl<D: ScanCoreModel + Send + 'static, R: ScanCoreModel + Send + 'static> Pipe<D, R> {
    fn new(mut ls: Lockstep<D, R>, batch: usize, run: RunBatch<D, R>) -> Result<Self, String> {
        if !BATCH_RANGE.contains(&batch) {
            return Err(format!("overlap batch = {batch}: allowed {}..={}", BATCH_RANGE.start(), BATCH_RANGE.end()));
        }
        let (tx, rx) = sync_channel::<Msg>(QUEUE_BATCHES);
        let (free_tx, free) = sync_channel::<Batch>(QUEUE_BATCHES + 2);
        let shared = Arc::new(Shared::default());
        let sh = Arc::clone(&shared);
        let worker = std::thread::Builder::new()
            .name("lockstep-check".into())
            .spawn(move || {
                let mut scratch = Vec::with_capacity(batch);
                while let Ok(m) = rx.recv() {
                    match m {
                        Msg::Batch(mut b) => {
                            run(&mut ls, &b, &mut scratch);
                            sh.mismatching.store(ls.mismatching_cycles(), Ordering::Relaxed);
                            sh.checked.store(ls.cycles(), Ordering::Release);
                            b.clear();
                            // The producer may have enough buffers already; then this one is dropped.
                            let _ = free_tx.try_send(b);
                        }
                        Msg::Sync(ack) => {
                            let _ = ack.send(());
                        }
                        Msg::SetVcdDir(d) => ls.set_vcd_dir(d),
                    }
                }
                ls
            })
            .expect("spawn the lockstep checking thread");
        Ok(Pipe {
            batch: Batch::with_capacity(batch),
            tx: Some(tx),
            free,
            worker: Some(worker),
            shared,
            batch_len: batch,
        })
    }

    /// Queue one edge: its inputs and the calling thread's model's outputs.
    #[inline(always)]
    fn push(&mut self, inputs: &Inputs, outputs: Outputs) {
        self.batch.inputs.push(*inputs);
        self.batch.outputs.push(outputs);
        if self.batch.len() == self.batch_len {
            self.flush();
        }
    }

    /// Hand the partly filled batch to the checker.
    #[cold]
    #[inline(never)]
    fn flush(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let next = self.free.try_recv().unwrap_or_else(|_| Batch::with_capacity(self.batch_len));
        let full = std::mem::replace(&mut self.batch, next);
        self.send(Msg::Batch(full));
    }

    fn send(&mut self, m: Msg) {
        let tx = self.tx.as_ref().expect("no step, sync or set_vcd_dir after finish");
        if tx.send(m).is_err() {
            self.checker_died();
        }
    }

    /// The checker is gone, so it panicked: re-raise its panic here.
    #[cold]
    fn checker_died(&mut self) -> ! {
        self.tx = None;
        if let Some(h) = self.worker.take() {
            if let Err(p) = h.join() {
                std::panic::resume_unwind(p);
            }
        }
        panic!("the lockstep checking thread stopped");
    }

    fn sync(&mut self) {
        self.flush();
        let (ack_tx, ack) = sync_channel(1);
        self.send(Msg::Sync(ack_tx));
        if ack.recv().is_err() {
            self.checker_died();
        }
    }

    fn finish(&mut self) -> Report {
        self.flush();
        self.tx = None; // the checker leaves its loop once the queue is drained
        let h = self.worker.take().expect("finish is called once");
        match h.join() {
            Ok(mut ls) => ls.finish(),
            Err(p) => std::panic::resume_unwind(p),
        }
    }
}

impl<D: ScanCoreModel + Send + 'static, R: ScanCoreModel + Send + 'static> Drop for Pipe<D, R> {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.worker.take() {
            let _ = h.join();
        }
    }
}

/// What the experiments' co-simulation needs of a lockstep whose check runs on a second thread
/// ([`OverlapLockstep`], [`LeadLockstep`]); see [`OverlapLockstep`] for each method.
pub trait Piped {
    /// Apply one edge; returns the outputs of the model on the calling thread.
    fn step(&mut self, inputs: &Inputs) -> Outputs;
    fn set_vcd_dir(&mut self, dir: Option<PathBuf>);
    fn sync(&mut self);
    fn cycles(&self) -> u64;
    fn checked_cycles(&self) -> u64;
    fn mismatching_cycles(&self) -> u64;
    fn compares(&self) -> bool {
        true
    }
    fn finish(&mut self) -> Report;
}

/// The [`Piped`] methods both directions implement alike through their `pipe` and `cycle` fields.
macro_rules! piped_common {
    () => {
        /// Where the mismatch waveform goes (`None`: write none).
        pub fn set_vcd_dir(&mut self, dir: Option<PathBuf>) {
            self.pipe.send(Msg::SetVcdDir(dir));
        }

        pub fn info(&self) -> &RunInfo {
            &self.info
        }

        /// Wait until every edge stepped so far has been checked.
        pub fn sync(&mut self) {
            self.pipe.sync();
        }

        /// Edges applied so far.
        pub fn cycles(&self) -> u64 {
            self.cycle
        }

        /// Edges the checker has compared so far (at most `cycles()`).
        pub fn checked_cycles(&self) -> u64 {
            self.pipe.shared.checked.load(Ordering::Acquire)
        }

        /// Mismatching cycles among those checked so far (call `sync()` first for all of them).
        pub fn mismatching_cycles(&self) -> u64 {
            self.pipe.shared.mismatching.load(Ordering::Relaxed)
        }

        /// Always true: a reference model is compared.
        pub fn compares(&self) -> bool {
            true
        }

        /// End the run: check everything still queued, stop the checking thread, write the waveform windows if
        /// there was a mismatch, and return the report (the same as the single-thread [`Lockstep::finish`]'s).
        /// The last call: stepping after it panics.
        pub fn finish(&mut self) -> Report {
            self.pipe.finish()
        }
    };
}

macro_rules! piped_impl {
    () => {
        #[inline]
        fn step(&mut self, inputs: &Inputs) -> Outputs {
            Self::step(self, inputs)
        }
        fn set_vcd_dir(&mut self, dir: Option<PathBuf>) {
            Self::set_vcd_dir(self, dir)
        }
        fn sync(&mut self) {
            Self::sync(self)
        }
        fn cycles(&self) -> u64 {
            Self::cycles(self)
        }
        fn checked_cycles(&self) -> u64 {
            Self::checked_cycles(self)
        }
        fn mismatching_cycles(&self) -> u64 {
            Self::mismatching_cycles(self)
        }
        fn finish(&mut self) -> Report {
            Self::finish(self)
        }
    };
}

/// The device on this thread, the reference and the compare on a second one (see the module documentation).
pub struct OverlapLockstep<D: ScanCoreModel, R: ScanCoreModel + Send + 'static> {
    pub dut: D,
    pipe: Pipe<Recorded, R>,
    info: RunInfo,
    cycle: u64,
}

impl<D: ScanCoreModel, R: ScanCoreModel + Send + 'static> OverlapLockstep<D, R> {
    pub fn new(dut: D, reference: R, info: RunInfo) -> Self {
        Self::with_batch(dut, reference, info, BATCH).expect("the default batch size is in range")
    }

    /// [`OverlapLockstep::new`] with `batch` cycles per hand-over ([`BATCH_RANGE`]; else an error naming it):
    /// the checker sees the same cycles in the same order whatever the size, only the speed differs.
    pub fn with_batch(dut: D, reference: R, info: RunInfo, batch: usize) -> Result<Self, String> {
        let ls = Lockstep::new(Recorded, reference, info.clone());
        let pipe = Pipe::new(ls, batch, |ls, b, scratch| {
            scratch.resize(b.len(), Outputs::default());
            ls.reference.step_batch(&b.inputs, scratch);
            ls.check_batch(&b.inputs, &b.outputs, scratch);
        })?;
        Ok(OverlapLockstep { dut, pipe, info, cycle: 0 })
    }

    /// Apply one edge to the device and queue it for the check. Returns the device's outputs.
    #[inline]
    pub fn step(&mut self, inputs: &Inputs) -> Outputs {
        let d = self.dut.step(inputs);
        self.pipe.push(inputs, d);
        self.cycle += 1;
        d
    }

    piped_common!();
}

impl<D: ScanCoreModel, R: ScanCoreModel + Send + 'static> Piped for OverlapLockstep<D, R> {
    piped_impl!();
}

/// The other direction: the reference model on this thread (its outputs are what [`LeadLockstep::step`]
/// returns, so it leads the environment), the device under test and the compare on a second thread. The
/// check is the same [`Lockstep`] with the device stepped for real and the reference's outputs replayed, so the
/// report, the first-mismatch cycle and the waveform windows are the single-thread lockstep's.
///
/// This is the faster direction when the environment is expensive: the closed loops run their simulated SEM
/// and firmware on the calling thread beside the golden model, about a fifth of the Verilated model's cost,
/// while the Verilated model runs alone on the other core. What differs from [`OverlapLockstep`]: after a
/// mismatch, the environment keeps following the reference, not the device (until the first mismatch the two
/// are equal on every port, so the run is the device's), and the device must be [`Send`].
pub struct LeadLockstep<D: ScanCoreModel + Send + 'static, R: ScanCoreModel> {
    pub reference: R,
    pipe: Pipe<D, Recorded>,
    info: RunInfo,
    cycle: u64,
}

impl<D: ScanCoreModel + Send + 'static, R: ScanCoreModel> LeadLockstep<D, R> {
    pub fn new(dut: D, reference: R, info: RunInfo) -> Self {
        Self::with_batch(dut, reference, info, BATCH).expect("the default batch size is in range")
    }

    /// [`LeadLockstep::new`] with `batch` cycles per hand-over ([`BATCH_RANGE`]; else an error naming it).
    pub fn with_batch(dut: D, reference: R, info: RunInfo, batch: usize) -> Result<Self, String> {
        let ls = Lockstep::new(dut, Recorded, info.clone());
        let pipe = Pipe::new(ls, batch, |ls, b, scratch| {
            scratch.resize(b.len(), Outputs::default());
            ls.dut.step_batch(&b.inputs, scratch);
            ls.check_batch(&b.inputs, scratch, &b.outputs);
        })?;
        Ok(LeadLockstep { reference, pipe, info, cycle: 0 })
    }

    /// Apply one edge to the reference and queue it for the device and the check. Returns the reference's
    /// outputs.
    #[inline]
    pub fn step(&mut self, inputs: &Inputs) -> Outputs {
        let r = self.reference.step(inputs);
        self.pipe.push(inputs, r);
        self.cycle += 1;
        r
    }

    piped_common!();
}

impl<D: ScanCoreModel + Send + 'static, R: ScanCoreModel> Piped for LeadLockstep<D, R> {
    piped_impl!();
}
