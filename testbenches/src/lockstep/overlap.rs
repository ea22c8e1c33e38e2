//! The overlapped lockstep: the device under test (the RTL) runs on the calling thread, the reference model and
//! the comparison run on a second thread, fed through a bounded queue of batches of per-cycle inputs and
//! device outputs.
//!
//! The checking side is an ordinary [`Lockstep`] whose device is a [`Recorded`] model that replays the outputs the
//! real device produced, so mismatch collection, cycle numbers, the [`Report`] and the bounded mismatch waveform
//! windows are exactly those of the single-thread lockstep: a mismatch still reports its exact cycle.
//!
//! Bounds: at most [`QUEUE_BATCHES`] full batches wait in the queue (the device blocks when the checker is that
//! far behind), plus the one being filled and the one being checked, each of [`BATCH`] cycles; the buffers are
//! recycled, so memory does not grow with run length.
//!
//! Results lag: [`OverlapLockstep::mismatching_cycles`] counts what the checker has finished so far;
//! [`OverlapLockstep::sync`] waits for everything stepped so far, and [`OverlapLockstep::finish`] always does.
//! Use the single-thread [`Lockstep`] where the reference must be read in step with the device (the coverage
//! monitor reads the golden model's probe) or where no second core is free (see [`Mode`]).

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
    /// Reference model and compare on a second thread ([`OverlapLockstep`]).
    Overlap,
    /// [`Mode::Overlap`] if the machine has at least two hardware threads, else [`Mode::Single`].
    Auto,
}

impl Mode {
    /// The mode from `SCAN_LOCKSTEP` (`single`, `overlap` or `auto`; unset: `auto`). An unknown value is an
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
                    Mode::Overlap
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
            "auto" => Ok(Mode::Auto),
            _ => Err(format!("SCAN_LOCKSTEP = `{s}`: allowed single, overlap, auto")),
        }
    }
}

/// A model that returns the outputs it was given: the device side of the checking thread's [`Lockstep`].
#[derive(Clone, Copy, Debug, Default)]
pub struct Recorded {
    pub next: Outputs,
}

impl ScanCoreModel for Recorded {
    #[inline(always)]
    fn step(&mut self, _inputs: &Inputs) -> Outputs {
        self.next
    }
    fn outputs(&self) -> Outputs {
        self.next
    }
}

type Batch = Vec<(Inputs, Outputs)>;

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

/// The device on this thread, the reference and the compare on a second one (see the module documentation).
pub struct OverlapLockstep<D: ScanCoreModel, R: ScanCoreModel + Send + 'static> {
    pub dut: D,
    batch: Batch,
    tx: Option<SyncSender<Msg>>,
    /// Emptied batches coming back for reuse.
    free: Receiver<Batch>,
    worker: Option<JoinHandle<Lockstep<Recorded, R>>>,
    shared: Arc<Shared>,
    info: RunInfo,
    cycle: u64,
    /// Cycles per batch.
    batch_len: usize,
}

impl<D: ScanCoreModel, R: ScanCoreModel + Send + 'static> OverlapLockstep<D, R> {
    pub fn new(dut: D, reference: R, info: RunInfo) -> Self {
        Self::with_batch(dut, reference, info, BATCH).expect("the default batch size is in range")
    }

    /// [`OverlapLockstep::new`] with `batch` cycles per hand-over ([`BATCH_RANGE`]; else an error naming it):
    /// the checker sees the same cycles in the same order whatever the size, only the speed differs.
    pub fn with_batch(dut: D, reference: R, info: RunInfo, batch: usize) -> Result<Self, String> {
        if !BATCH_RANGE.contains(&batch) {
            return Err(format!("overlap batch = {batch}: allowed {}..={}", BATCH_RANGE.start(), BATCH_RANGE.end()));
        }
        let (tx, rx) = sync_channel::<Msg>(QUEUE_BATCHES);
        let (free_tx, free) = sync_channel::<Batch>(QUEUE_BATCHES + 2);
        let shared = Arc::new(Shared::default());
        let sh = Arc::clone(&shared);
        let mut ls = Lockstep::new(Recorded::default(), reference, info.clone());
        let worker = std::thread::Builder::new()
            .name("lockstep-check".into())
            .spawn(move || {
                while let Ok(m) = rx.recv() {
                    match m {
                        Msg::Batch(mut b) => {
                            for (i, o) in &b {
                                ls.dut.next = *o;
                                ls.step(i);
                            }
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
        Ok(OverlapLockstep {
            dut,
            batch: Vec::with_capacity(batch),
            tx: Some(tx),
            free,
            worker: Some(worker),
            shared,
            info,
            cycle: 0,
            batch_len: batch,
        })
    }

    /// Where the mismatch waveform goes (`None`: write none).
    pub fn set_vcd_dir(&mut self, dir: Option<PathBuf>) {
        self.send(Msg::SetVcdDir(dir));
    }

    pub fn info(&self) -> &RunInfo {
        &self.info
    }

    /// Apply one edge to the device and queue it for the check. Returns the device's outputs.
    #[inline]
    pub fn step(&mut self, inputs: &Inputs) -> Outputs {
        let d = self.dut.step(inputs);
        self.batch.push((*inputs, d));
        self.cycle += 1;
        if self.batch.len() == self.batch_len {
            self.flush();
        }
        d
    }

    /// Hand the partly filled batch to the checker.
    #[cold]
    #[inline(never)]
    fn flush(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let next = self.free.try_recv().unwrap_or_else(|_| Vec::with_capacity(self.batch_len));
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

    /// Wait until every edge stepped so far has been checked.
    pub fn sync(&mut self) {
        self.flush();
        let (ack_tx, ack) = sync_channel(1);
        self.send(Msg::Sync(ack_tx));
        if ack.recv().is_err() {
            self.checker_died();
        }
    }

    /// Edges applied to the device so far.
    pub fn cycles(&self) -> u64 {
        self.cycle
    }

    /// Edges the checker has compared so far (at most [`OverlapLockstep::cycles`]).
    pub fn checked_cycles(&self) -> u64 {
        self.shared.checked.load(Ordering::Acquire)
    }

    /// Mismatching cycles among those checked so far (call [`OverlapLockstep::sync`] first for all of them).
    pub fn mismatching_cycles(&self) -> u64 {
        self.shared.mismatching.load(Ordering::Relaxed)
    }

    /// Always true: a reference model is compared.
    pub fn compares(&self) -> bool {
        true
    }

    /// End the run: check everything still queued, stop the checking thread, write the waveform windows if there
    /// was a mismatch, and return the report (the same as the single-thread [`Lockstep::finish`]'s). The last
    /// call: stepping after it panics.
    pub fn finish(&mut self) -> Report {
        self.flush();
        self.tx = None; // the checker leaves its loop once the queue is drained
        let h = self.worker.take().expect("finish is called once");
        match h.join() {
            Ok(mut ls) => ls.finish(),
            Err(p) => std::panic::resume_unwind(p),
        }
    }
}

impl<D: ScanCoreModel, R: ScanCoreModel + Send + 'static> Drop for OverlapLockstep<D, R> {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.worker.take() {
            let _ = h.join();
        }
    }
}
