//! The lockstep checker: two models of `scan_core` (normally the Verilated RTL and the golden model) get the
//! same inputs every cycle and every output port is compared, bit for bit, every cycle.
//!
//! All mismatches are collected with their cycle numbers (the first [`MAX_LISTED`] in full, the rest counted).
//! On failure the [`Report`] names the first divergent cycle, port and both values, the seed and a command that
//! replays the run, and a bounded waveform ([`window`]) is written with the inputs and both models' outputs:
//! [`WINDOW`] cycles either side of the first divergence plus at most [`window::LATER_WINDOWS`] later windows,
//! a size cap, and a GTKWave save file pairing `rtl.X` with `golden.X`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use scan_iface::{Inputs, Outputs, ScanCoreModel, INPUT_PORTS, OUTPUT_PORTS};

pub mod overlap;
pub mod window;
pub use overlap::{LeadLockstep, Mode, OverlapLockstep, Piped};
pub use window::{WaveSummary, Windows, WINDOW};

/// 64-bit words of [`Outputs`].
const OUT_WORDS: usize = std::mem::size_of::<Outputs>() / 8;
// The byte-wise compare below relies on this layout: 72 bytes, 8-aligned, every byte a field (the spare bytes
// are the `_pad` field, which both models leave at 0); the binding's layout check pins the same offsets.
const _: () = assert!(std::mem::size_of::<Outputs>() == 72 && std::mem::align_of::<Outputs>() == 8);

/// Whether two output structs are equal on every port: the same answer as `a == b` (the derived, field by field
/// compare, which compiles to 30 compare-and-branch pairs), as one OR over the XOR of nine 64-bit words without
/// branches. Only on a difference does [`Lockstep`] look at the ports one by one.
#[inline(always)]
pub fn same_outputs(a: &Outputs, b: &Outputs) -> bool {
    // SAFETY: Outputs is repr(C), Copy, 8-aligned and 72 bytes long with no implicit padding (asserted above and
    // by the test `same_outputs_is_derived_eq`), so both are fully initialised arrays of nine u64.
    let (a, b) = unsafe {
        (&*(a as *const Outputs).cast::<[u64; OUT_WORDS]>(), &*(b as *const Outputs).cast::<[u64; OUT_WORDS]>())
    };
    let mut diff = 0u64;
    for k in 0..OUT_WORDS {
        diff |= a[k] ^ b[k];
    }
    diff == 0
}

/// Mismatches listed in full in a report (all are counted).
pub const MAX_LISTED: usize = 32;

/// One output port that differed at one cycle.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mismatch {
    /// Edge number, counted from 0 at the first step.
    pub cycle: u64,
    pub port: &'static str,
    /// Value of the device under test (the RTL).
    pub dut: u64,
    /// Value of the reference (the golden model).
    pub reference: u64,
}

/// What identifies a run so that it can be replayed.
#[derive(Clone, Debug, Default)]
pub struct RunInfo {
    /// Short name, used in the waveform file name.
    pub name: String,
    pub seed: u64,
    /// A shell command that replays this run.
    pub replay: String,
}

/// A stand-in reference for runs without a second model (e.g. the golden model alone, for speed): it is never
/// stepped and nothing is compared.
#[derive(Clone, Copy, Debug, Default)]
pub struct Unchecked;

impl ScanCoreModel for Unchecked {
    fn step(&mut self, _inputs: &Inputs) -> Outputs {
        Outputs::default()
    }
    fn outputs(&self) -> Outputs {
        Outputs::default()
    }
}

/// Drives a device under test and a reference model in lockstep.
pub struct Lockstep<D: ScanCoreModel, R: ScanCoreModel> {
    pub dut: D,
    pub reference: R,
    /// Compare every cycle (false only for [`Unchecked`] runs).
    compare: bool,
    info: RunInfo,
    cycle: u64,
    listed: Vec<Mismatch>,
    mismatching_ports: u64,
    mismatching_cycles: u64,
    /// The mismatch waveform windows (bounded, see [`window`]).
    windows: Windows,
    vcd_dir: Option<PathBuf>,
}

impl<D: ScanCoreModel, R: ScanCoreModel> Lockstep<D, R> {
    pub fn new(dut: D, reference: R, info: RunInfo) -> Self {
        Lockstep {
            dut,
            reference,
            compare: std::any::type_name::<R>() != std::any::type_name::<Unchecked>(),
            info,
            cycle: 0,
            listed: Vec::new(),
            mismatching_ports: 0,
            mismatching_cycles: 0,
            windows: Windows::new(),
            vcd_dir: Some(default_vcd_dir()),
        }
    }

    /// Where the mismatch waveform goes (`None`: write none).
    pub fn set_vcd_dir(&mut self, dir: Option<PathBuf>) {
        self.vcd_dir = dir;
    }

    pub fn info(&self) -> &RunInfo {
        &self.info
    }

    /// Apply one edge to both models and compare. Returns the device's outputs.
    #[inline]
    pub fn step(&mut self, inputs: &Inputs) -> Outputs {
        let d = self.dut.step(inputs);
        if !self.compare {
            self.cycle += 1;
            return d;
        }
        let r = self.reference.step(inputs);
        self.check(inputs, &d, &r);
        d
    }

    /// [`Lockstep::check`] for consecutive edges (inputs, device outputs, reference outputs of each): the same
    /// verdicts, cycle numbers and windows, with the clean stretches handed to the windows in one piece.
    pub(crate) fn check_batch(&mut self, inputs: &[Inputs], d: &[Outputs], r: &[Outputs]) {
        assert!(inputs.len() == d.len() && d.len() == r.len(), "check_batch: one output of each model per input");
        let n = inputs.len();
        let mut k = 0;
        while k < n {
            let mut m = k;
            while m < n && same_outputs(&d[m], &r[m]) {
                m += 1;
            }
            if m > k {
                self.windows.clean_run(self.cycle, &inputs[k..m], &d[k..m]);
                self.cycle += (m - k) as u64;
            }
            if m < n {
                self.record(&inputs[m], &d[m], &r[m]);
                self.cycle += 1;
                m += 1;
            }
            k = m;
        }
    }

    /// Compare one edge's outputs of both models, stepped elsewhere (the overlapped locksteps step the model
    /// of the checking thread a whole batch at a time), and count the edge: the compare of [`Lockstep::step`].
    #[inline]
    pub(crate) fn check(&mut self, inputs: &Inputs, d: &Outputs, r: &Outputs) {
        if !same_outputs(d, r) {
            self.record(inputs, d, r);
        } else {
            self.windows.clean(self.cycle, inputs, d);
        }
        self.cycle += 1;
    }

    #[cold]
    fn record(&mut self, inputs: &Inputs, d: &Outputs, r: &Outputs) {
        self.mismatching_cycles += 1;
        for p in OUTPUT_PORTS {
            let (a, b) = ((p.get)(d), (p.get)(r));
            if a != b {
                self.mismatching_ports += 1;
                if self.listed.len() < MAX_LISTED {
                    self.listed.push(Mismatch { cycle: self.cycle, port: p.name, dut: a, reference: b });
                }
            }
        }
        self.windows.mismatch(self.cycle, inputs, d, r);
    }

    /// The mismatch waveform windows collected so far (bounded whatever the run length).
    pub fn windows(&self) -> &Windows {
        &self.windows
    }

    /// Edges applied so far.
    pub fn cycles(&self) -> u64 {
        self.cycle
    }

    /// Number of cycles in which at least one port differed.
    pub fn mismatching_cycles(&self) -> u64 {
        self.mismatching_cycles
    }

    /// Whether a reference model is compared at all.
    pub fn compares(&self) -> bool {
        self.compare
    }

    /// The outputs of both models are equal so far.
    pub fn clean(&self) -> bool {
        self.mismatching_cycles == 0
    }

    /// End the run: write the waveform windows if there was a mismatch, and return the report.
    pub fn finish(&mut self) -> Report {
        let mut vcd = None;
        let mut wave = None;
        if let (Some(dir), Some(first)) = (&self.vcd_dir, self.listed.first()) {
            let path =
                dir.join(format!("{}-seed{}-cycle{}.vcd", sanitize(&self.info.name), self.info.seed, first.cycle));
            let mut ports: Vec<&str> = Vec::new();
            for m in &self.listed {
                if !ports.contains(&m.port) {
                    ports.push(m.port);
                }
            }
            vcd = Some(match window::write(&path, self.windows.windows(), &ports) {
                Ok(s) => {
                    wave = Some(s);
                    Ok(path)
                }
                Err(e) => Err(format!("{}: {e}", path.display())),
            });
        }
        Report {
            info: self.info.clone(),
            cycles: self.cycle,
            mismatching_cycles: self.mismatching_cycles,
            mismatching_ports: self.mismatching_ports,
            listed: self.listed.clone(),
            first_inputs: self.windows.first_mismatch().map(|s| s.inputs),
            windows: self.windows.windows().len(),
            uncaptured_mismatches: self.windows.uncaptured(),
            vcd,
            wave,
        }
    }
}

fn sanitize(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// The directory set by [`set_default_vcd_dir`] (the CLI's `--mismatch-dir`), if any.
static DEFAULT_VCD_DIR: std::sync::RwLock<Option<PathBuf>> = std::sync::RwLock::new(None);

/// Where every [`Lockstep`] created from now on in this process writes its mismatch waveform, unless
/// [`Lockstep::set_vcd_dir`] overrides it for one checker. The lockstep checkers of the experiments are built deep
/// inside them; this is how a front end moves their waveforms (`scangen --mismatch-dir DIR`).
pub fn set_default_vcd_dir(dir: PathBuf) {
    *DEFAULT_VCD_DIR.write().unwrap_or_else(|e| e.into_inner()) = Some(dir);
}

/// The directory set by [`set_default_vcd_dir`], else `<workspace>/target/lockstep`, or
/// `$CARGO_TARGET_DIR/lockstep`.
pub fn default_vcd_dir() -> PathBuf {
    if let Some(d) = DEFAULT_VCD_DIR.read().unwrap_or_else(|e| e.into_inner()).clone() {
        return d;
    }
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("target"));
    target.join("lockstep")
}

/// The outcome of a lockstep run.
#[derive(Clone, Debug)]
pub struct Report {
    pub info: RunInfo,
    pub cycles: u64,
    pub mismatching_cycles: u64,
    pub mismatching_ports: u64,
    pub listed: Vec<Mismatch>,
    first_inputs: Option<Inputs>,
    /// Waveform windows collected (the first mismatch's and later ones).
    pub windows: usize,
    /// Mismatching cycles outside every window (not in the waveform).
    pub uncaptured_mismatches: u64,
    /// The waveform, if one was written (or why it could not be).
    pub vcd: Option<Result<PathBuf, String>>,
    /// What was written: the GTKWave save file, cycles, bytes, cycles cut by the size cap.
    pub wave: Option<WaveSummary>,
}

impl Report {
    pub fn passed(&self) -> bool {
        self.mismatching_cycles == 0
    }

    pub fn first(&self) -> Option<&Mismatch> {
        self.listed.first()
    }

    /// Panic with the full report if the run diverged.
    #[track_caller]
    pub fn assert_clean(&self) {
        if !self.passed() {
            panic!("{self}");
        }
    }
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.passed() {
            return write!(
                f,
                "lockstep `{}`: {} cycles, RTL == golden on every port every cycle",
                self.info.name, self.cycles
            );
        }
        let first = &self.listed[0];
        writeln!(
            f,
            "LOCKSTEP MISMATCH in `{}`: {} mismatching cycles, {} port-cycles, out of {} cycles",
            self.info.name, self.mismatching_cycles, self.mismatching_ports, self.cycles
        )?;
        writeln!(
            f,
            "first divergence: cycle {} port {}: rtl = {} (0x{:x}), golden = {} (0x{:x})",
            first.cycle, first.port, first.dut, first.dut, first.reference, first.reference
        )?;
        if let Some(i) = &self.first_inputs {
            let mut s = String::new();
            for (name, _, get) in INPUT_PORTS {
                let v = get(i);
                if v != 0 {
                    let _ = write!(s, " {name}={v}");
                }
            }
            writeln!(f, "inputs at that edge (non-zero):{s}")?;
        }
        writeln!(f, "mismatches (first {} of {}):", self.listed.len(), self.mismatching_ports)?;
        for m in &self.listed {
            writeln!(f, "  cycle {:>10}  {:<14} rtl {:>16}  golden {:>16}", m.cycle, m.port, m.dut, m.reference)?;
        }
        writeln!(f, "seed: {}", self.info.seed)?;
        writeln!(f, "replay: {}", self.info.replay)?;
        match (&self.vcd, &self.wave) {
            (Some(Ok(p)), Some(w)) => {
                writeln!(
                    f,
                    "waveform (inputs, rtl.*, golden.*; {} window(s) of +-{WINDOW} cycles, {} cycles, {} bytes): {}",
                    w.windows,
                    w.cycles,
                    w.bytes,
                    p.display()
                )?;
                writeln!(f, "gtkwave save file (rtl.X next to golden.X): {}", w.gtkw.display())?;
                if w.truncated_cycles != 0 {
                    writeln!(f, "waveform size cap reached: {} window cycles not written", w.truncated_cycles)?;
                }
            }
            (Some(Ok(p)), None) => writeln!(f, "waveform: {}", p.display())?,
            (Some(Err(e)), _) => writeln!(f, "waveform could not be written: {e}")?,
            (None, _) => writeln!(f, "waveform: none requested")?,
        }
        writeln!(f, "mismatching cycles not captured in any waveform window: {}", self.uncaptured_mismatches)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `check_batch` over any split into batches is `check` edge by edge: the same mismatch list, counts,
    /// windows (every snapshot), history ring and uncaptured count, for stretches of every length around the
    /// window size, enough mismatches to fill every later window and overflow them.
    #[test]
    fn check_batch_is_check_edge_by_edge() {
        use super::overlap::Recorded;
        let n = 6000usize;
        let ins: Vec<Inputs> =
            (0..n).map(|k| Inputs { adc: k as u16, task_x: k as u32 * 7, ..Inputs::default() }).collect();
        let d: Vec<Outputs> =
            (0..n).map(|k| Outputs { dac_x: k as u16, res_sw: k as u64, ..Outputs::default() }).collect();
        // Mismatches: a burst, isolated ones at distances below, at and above WINDOW, then many (uncaptured).
        let bad = |k: usize| {
            (100..103).contains(&k)
                || [300, 330, 394, 395, 600, 700, 1500].contains(&k)
                || (k > 3000 && k.is_multiple_of(97))
        };
        let r: Vec<Outputs> = (0..n).map(|k| if bad(k) { Outputs { busy: 1, ..d[k] } } else { d[k] }).collect();
        let state = |ls: &Lockstep<Recorded, Recorded>| {
            format!(
                "{:?} {} {} {} {:?} {} {}",
                ls.listed,
                ls.mismatching_cycles,
                ls.mismatching_ports,
                ls.cycle,
                ls.windows.windows(),
                ls.windows.held(),
                ls.windows.uncaptured()
            )
        };
        let mut one = Lockstep::new(Recorded, Recorded, RunInfo::default());
        for k in 0..n {
            one.check(&ins[k], &d[k], &r[k]);
        }
        assert!(one.windows.uncaptured() > 0 && one.windows.windows().len() == 1 + window::LATER_WINDOWS);
        for batch in [1, 7, 63, 64, 65, 1024, n] {
            let mut many = Lockstep::new(Recorded, Recorded, RunInfo::default());
            let mut k = 0;
            while k < n {
                let e = (k + batch).min(n);
                many.check_batch(&ins[k..e], &d[k..e], &r[k..e]);
                k = e;
            }
            assert_eq!(state(&many), state(&one), "batch {batch}");
        }
    }

    /// Every byte of `Outputs` belongs to a field the derived compare looks at, and the word-wise compare gives
    /// the derived answer for a change in any byte (an implicit padding byte would make the two disagree).
    #[test]
    fn same_outputs_is_derived_eq() {
        let base = Outputs { dac_x: 0x1234, res_sw: 0x0102_0304_0506_0708, busy: 1, ..Outputs::default() };
        assert!(same_outputs(&base, &base.clone()));
        for k in 0..std::mem::size_of::<Outputs>() {
            for bit in [0x01u8, 0x80] {
                let mut o = base;
                // SAFETY: k is inside the struct and every byte of it is part of an integer field.
                unsafe { *(&mut o as *mut Outputs).cast::<u8>().add(k) ^= bit };
                assert!(o != base, "byte {k} bit {bit:#x} is not compared by the derived PartialEq");
                assert!(!same_outputs(&o, &base), "byte {k} bit {bit:#x}: word compare says equal");
                assert!(!same_outputs(&base, &o), "byte {k} bit {bit:#x}: word compare says equal");
            }
        }
    }
}
