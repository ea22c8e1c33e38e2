//! The closed loop: firmware, core (RTL in lockstep with the golden model, or the golden model alone) and the
//! simulated SEM as the ADC source, stepped one 40 ns clock edge at a time.

use std::time::Instant;

use rtl_sim::RtlCore;
use scan_firmware::{Event, FirmwareError, Tracker};
use scan_golden::Golden;
use scan_iface::{HwTask, Outputs, Pixel, ResultRecord, ScanCoreModel, REG_DELAY};
use scan_testbench::driver::RegWrite;
use scan_testbench::{Cosim, Mode, OverlapCosim, Piped, Report, RunInfo, Unchecked};
use sem_sim::{ConfigError, Sem, SemConfig};

/// Why an experiment could not run (as opposed to what it measured).
#[derive(Debug, Clone, PartialEq)]
pub enum ExpError {
    /// A setting of the experiment itself; names the field and the allowed range.
    Setting {
        field: &'static str,
        value: String,
        allowed: String,
    },
    Sem(ConfigError),
    Tracker(scan_firmware::SettingsError),
    Firmware(FirmwareError),
    /// The core did not take the DELAY register write.
    Delay {
        wanted: u32,
        got: u8,
    },
    Crlb(scan_firmware::CrlbError),
    /// The firmware's image-based acquisition (settings, templates, image sizes).
    Acquire(scan_firmware::acquire::AcquireError),
}

impl std::fmt::Display for ExpError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExpError::Setting { field, value, allowed } => {
                write!(f, "invalid experiment setting `{field}` = {value}: allowed {allowed}")
            }
            ExpError::Sem(e) => write!(f, "{e}"),
            ExpError::Tracker(e) => write!(f, "{e}"),
            ExpError::Firmware(e) => write!(f, "firmware protocol error: {e}"),
            ExpError::Delay { wanted, got } => write!(f, "the core refused DELAY = {wanted} (delay_o = {got})"),
            ExpError::Crlb(e) => write!(f, "{e}"),
            ExpError::Acquire(e) => write!(f, "acquisition: {e}"),
        }
    }
}

impl std::error::Error for ExpError {}

impl From<ConfigError> for ExpError {
    fn from(e: ConfigError) -> Self {
        ExpError::Sem(e)
    }
}
impl From<scan_firmware::SettingsError> for ExpError {
    fn from(e: scan_firmware::SettingsError) -> Self {
        ExpError::Tracker(e)
    }
}
impl From<FirmwareError> for ExpError {
    fn from(e: FirmwareError) -> Self {
        ExpError::Firmware(e)
    }
}
impl From<scan_firmware::acquire::AcquireError> for ExpError {
    fn from(e: scan_firmware::acquire::AcquireError) -> Self {
        ExpError::Acquire(e)
    }
}
impl From<scan_firmware::CalibrationError> for ExpError {
    fn from(e: scan_firmware::CalibrationError) -> Self {
        ExpError::Acquire(e.into())
    }
}
impl From<scan_firmware::CrlbError> for ExpError {
    fn from(e: scan_firmware::CrlbError) -> Self {
        ExpError::Crlb(e)
    }
}

pub(crate) fn setting(field: &'static str, value: impl std::fmt::Display, allowed: impl Into<String>) -> ExpError {
    ExpError::Setting { field, value: value.to_string(), allowed: allowed.into() }
}

/// The simulated SEM's presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    Tungsten,
    Noisy,
    Clean,
}

impl Preset {
    pub fn config(self) -> SemConfig {
        match self {
            Preset::Tungsten => SemConfig::tungsten(),
            Preset::Noisy => SemConfig::noisy(),
            Preset::Clean => SemConfig::clean(),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Preset::Tungsten => "tungsten",
            Preset::Noisy => "noisy",
            Preset::Clean => "clean",
        }
    }
}

impl std::str::FromStr for Preset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "tungsten" => Ok(Preset::Tungsten),
            "noisy" => Ok(Preset::Noisy),
            "clean" => Ok(Preset::Clean),
            _ => Err(format!("unknown SEM preset `{s}`: allowed tungsten, noisy, clean")),
        }
    }
}

/// What every experiment reports about how it ran.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunStats {
    /// RTL in lockstep with the golden model (true) or the golden model alone.
    pub lockstep: bool,
    /// Separate co-simulation runs (one core and one SEM each).
    pub runs: u32,
    /// Simulated clock cycles, all runs.
    pub cycles: u64,
    pub wall_s: f64,
    /// cycles / wall_s of the whole loop (core(s), SEM, firmware).
    pub cycles_per_s: f64,
    /// Lockstep cycles in which RTL and golden model differed (must be 0; 0 also when not compared).
    pub mismatching_cycles: u64,
    /// The lockstep report of the first run that mismatched (with its replay hint), if any.
    pub first_mismatch: Option<String>,
    /// ADC samples the SEM clipped to a rail.
    pub clipped_samples: u64,
}

impl RunStats {
    /// Account one finished run (its report from `CoreLoop::finish`).
    pub fn add(&mut self, c: &dyn CoreLoop, wall_s: f64, report: &Report) {
        self.runs += 1;
        self.lockstep = c.compares();
        self.cycles += report.cycles;
        self.wall_s += wall_s;
        self.cycles_per_s = if self.wall_s > 0.0 { self.cycles as f64 / self.wall_s } else { 0.0 };
        self.mismatching_cycles += report.mismatching_cycles;
        if !report.passed() && self.first_mismatch.is_none() {
            self.first_mismatch = Some(report.to_string());
        }
        self.clipped_samples += c.sem_ref().clipped_samples();
    }
}

/// The co-simulation as the loop needs it, over either pair of models.
pub trait CoreLoop {
    fn step(&mut self);
    /// The edge the next step applies.
    fn cycle(&self) -> u64;
    fn sem(&mut self) -> &mut Sem;
    fn sem_ref(&self) -> &Sem;
    fn push_task(&mut self, t: HwTask);
    fn push_reg(&mut self, w: RegWrite);
    fn results(&self) -> &[(u64, ResultRecord)];
    fn pixels(&self) -> &[(u64, Pixel)];
    fn outputs(&self) -> &Outputs;
    fn compares(&self) -> bool;
    fn finish(&mut self) -> Report;
    /// Lockstep cycles with a difference so far (0 when not compared); the overlapped lockstep first waits for
    /// its checker to reach the current cycle.
    fn mismatching_cycles(&mut self) -> u64;
    /// Tasks queued in the driver, not yet accepted by the core.
    fn queued_tasks(&self) -> usize;
    /// How often the pixel consumer is ready (per mille per cycle; 1000 = always, the default).
    fn set_pix_ready_per_mille(&mut self, per_mille: u32);
    /// [`Loop::run`] on this co-simulation: one virtual call per run; the default method is compiled for each
    /// implementing type, so the per-cycle loop calls `step`, `cycle`, `results` ... directly (no virtual call
    /// per edge).
    fn run_loop(
        &mut self,
        lp: &mut Loop,
        until: u64,
        motion: &mut dyn FnMut(&mut Sem, u64),
        on_event: &mut dyn FnMut(&mut Tracker, Event, &Sem) -> Flow,
    ) -> Result<bool, ExpError> {
        lp.run_on(self, until, motion, on_event)
    }
}

/// The [`CoreLoop`] methods both co-simulations implement alike (their driver, `drv`, and lockstep, `ls`, are
/// fields of the same names); `$mismatching` is how each reads its mismatch count so far.
macro_rules! core_loop_impl {
    ($ty:ident, $self_:ident => $mismatching:expr) => {
        #[inline]
        fn step(&mut self) {
            $ty::step(self);
        }
        #[inline]
        fn cycle(&self) -> u64 {
            self.drv.cycle()
        }
        #[inline]
        fn sem(&mut self) -> &mut Sem {
            &mut self.drv.source
        }
        fn sem_ref(&self) -> &Sem {
            &self.drv.source
        }
        fn push_task(&mut self, t: HwTask) {
            self.drv.push_task(t);
        }
        fn push_reg(&mut self, w: RegWrite) {
            self.drv.push_reg(w);
        }
        #[inline]
        fn results(&self) -> &[(u64, ResultRecord)] {
            &self.drv.log.results
        }
        fn pixels(&self) -> &[(u64, Pixel)] {
            &self.drv.log.pixels
        }
        fn outputs(&self) -> &Outputs {
            $ty::outputs(self)
        }
        fn compares(&self) -> bool {
            self.ls.compares()
        }
        fn finish(&mut self) -> Report {
            $ty::finish(self)
        }
        fn mismatching_cycles(&mut $self_) -> u64 {
            $mismatching
        }
        fn queued_tasks(&self) -> usize {
            self.drv.queued()
        }
        fn set_pix_ready_per_mille(&mut self, per_mille: u32) {
            self.drv.policy.pix_ready_per_mille = per_mille;
        }
    };
}

impl<D: ScanCoreModel, R: ScanCoreModel> CoreLoop for Cosim<Sem, D, R> {
    core_loop_impl!(Cosim, self => self.ls.mismatching_cycles());
}

impl<L: Piped> CoreLoop for OverlapCosim<Sem, L> {
    // The checker runs behind the stepping thread: wait for it to reach the current cycle first.
    core_loop_impl!(OverlapCosim, self => {
        self.ls.sync();
        self.ls.mismatching_cycles()
    });
}

/// Build the co-simulation for `sem`, program DELAY = the SEM's total lag, and hand it to `f` (monomorphised
/// for each model pair), the lockstep run as [`lockstep_mode`] says.
pub fn with_core<T>(
    sem: Sem,
    golden_only: bool,
    info: RunInfo,
    f: impl FnOnce(&mut dyn CoreLoop) -> Result<T, ExpError>,
) -> Result<T, ExpError> {
    with_core_in(sem, golden_only, lockstep_mode(), info, f)
}

/// [`with_core`] with the lockstep `mode` given (e.g. [`Mode::Single`] for a caller that already runs one
/// co-simulation per core).
pub fn with_core_in<T>(
    sem: Sem,
    golden_only: bool,
    mode: Mode,
    info: RunInfo,
    f: impl FnOnce(&mut dyn CoreLoop) -> Result<T, ExpError>,
) -> Result<T, ExpError> {
    let delay = sem.total_lag_samples();
    if golden_only {
        let mut c: Cosim<Sem, Golden, Unchecked> = Cosim::golden_only(sem, info);
        c.ls.set_vcd_dir(None);
        program_delay(&mut c, delay)?;
        f(&mut c)
    } else {
        match mode.resolve() {
            Mode::Lead => {
                let mut c = OverlapCosim::golden_leads_rtl(sem, info);
                program_delay(&mut c, delay)?;
                f(&mut c)
            }
            Mode::Overlap => {
                let mut c = OverlapCosim::rtl_vs_golden(sem, info);
                program_delay(&mut c, delay)?;
                f(&mut c)
            }
            Mode::Single | Mode::Auto => {
                let mut c: Cosim<Sem, RtlCore, Golden> = Cosim::rtl_vs_golden(sem, info);
                program_delay(&mut c, delay)?;
                f(&mut c)
            }
        }
    }
}

/// How the experiments run the RTL-golden lockstep (never [`Mode::Auto`]): `SCAN_LOCKSTEP` = `single` (one
/// thread), `overlap` (RTL with the SEM and firmware, golden model and compare on a second thread), `lead`
/// (golden model with the SEM and firmware, RTL and compare on a second thread) or `auto` (the default: `lead`
/// when the machine has two hardware threads, else `single`). Results are identical; only the speed differs.
/// An unknown value panics with the allowed ones. [`set_lockstep_mode`] overrides it for the whole process (the
/// benchmark measures every mode in one run).
pub fn lockstep_mode() -> Mode {
    match MODE_OVERRIDE.load(std::sync::atomic::Ordering::Relaxed) {
        1 => Mode::Single,
        2 => Mode::Overlap,
        3 => Mode::Lead,
        _ => Mode::from_env().unwrap_or_else(|e| panic!("{e}")).resolve(),
    }
}

static MODE_OVERRIDE: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// Override `SCAN_LOCKSTEP` for the experiments run after this call (`None`: back to the environment).
pub fn set_lockstep_mode(mode: Option<Mode>) {
    let v = match mode.map(Mode::resolve) {
        None => 0,
        Some(Mode::Single) => 1,
        Some(Mode::Overlap) => 2,
        Some(Mode::Lead | Mode::Auto) => 3,
    };
    MODE_OVERRIDE.store(v, std::sync::atomic::Ordering::Relaxed);
}

/// Write DELAY (the core is idle after reset) and check that it took.
pub(crate) fn program_delay(c: &mut dyn CoreLoop, delay: u32) -> Result<(), ExpError> {
    c.push_reg(RegWrite { at_cycle: 1, addr: REG_DELAY, data: delay });
    for _ in 0..4 {
        c.step();
    }
    if c.outputs().delay as u32 != delay {
        return Err(ExpError::Delay { wanted: delay, got: c.outputs().delay });
    }
    Ok(())
}

/// What the event handler tells the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// A closed loop over one core: the firmware's tracker plus the cycle count, result cursor and wall clock.
pub struct Loop {
    pub fw: Tracker,
    seen: usize,
    t0: Instant,
}

impl Loop {
    pub fn new(fw: Tracker, c: &dyn CoreLoop) -> Loop {
        Loop { fw, seen: c.results().len(), t0: Instant::now() }
    }

    pub fn wall_s(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// Step until `on_event` says stop or cycle `until` is reached. Before each edge `motion(sem, cycle)` may move
    /// the patterns; due tasks are pushed; after it every popped record goes to the firmware and every event to
    /// `on_event` (with the cycle). Returns whether the handler stopped the loop.
    pub fn run(
        &mut self,
        c: &mut dyn CoreLoop,
        until: u64,
        motion: &mut dyn FnMut(&mut Sem, u64),
        on_event: &mut dyn FnMut(&mut Tracker, Event, &Sem) -> Flow,
    ) -> Result<bool, ExpError> {
        c.run_loop(self, until, motion, on_event)
    }

    /// The body of [`Loop::run`], for one concrete co-simulation type (see [`CoreLoop::run_loop`]).
    #[inline]
    fn run_on<C: CoreLoop + ?Sized>(
        &mut self,
        c: &mut C,
        until: u64,
        motion: &mut dyn FnMut(&mut Sem, u64),
        on_event: &mut dyn FnMut(&mut Tracker, Event, &Sem) -> Flow,
    ) -> Result<bool, ExpError> {
        while c.cycle() < until {
            let now = c.cycle();
            motion(c.sem(), now);
            if let Some(t) = self.fw.next_issue_cycle() {
                if now >= t {
                    for task in self.fw.poll(now) {
                        c.push_task(task);
                    }
                    if self.dispatch(c, on_event) == Flow::Stop {
                        return Ok(true);
                    }
                }
            }
            c.step();
            while c.results().len() > self.seen {
                let (e, rec) = c.results()[self.seen];
                self.seen += 1;
                self.fw.on_result(e, rec)?;
                if self.dispatch(c, on_event) == Flow::Stop {
                    return Ok(true);
                }
            }
        }
        Ok(false)
    }

    fn dispatch<C: CoreLoop + ?Sized>(
        &mut self,
        c: &mut C,
        on_event: &mut dyn FnMut(&mut Tracker, Event, &Sem) -> Flow,
    ) -> Flow {
        let evs: Vec<Event> = self.fw.drain_events().collect();
        let mut flow = Flow::Continue;
        for e in evs {
            if on_event(&mut self.fw, e, c.sem_ref()) == Flow::Stop {
                flow = Flow::Stop;
            }
        }
        flow
    }
}

/// Mean and (sample) standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (m, f64::NAN);
    }
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, var.sqrt())
}

/// The simulated SEM as the firmware's detector model (CRLB, refinement templates). Positions are in the field
/// frame of [`calibration_of`] (nm from the view centre, what the firmware's calibration gives for a DAC code);
/// the SEM's specimen is in stage coordinates, so the view centre is added (0 in the truth runs, the acquired view
/// in image runs: before, a template taken after the acquisition's view shift showed the specimen beside the ring,
/// and every line of `scangen square --init image` fell back to the CoG).
pub struct SemModel<'a>(pub &'a Sem);

impl scan_firmware::DetectorModel for SemModel<'_> {
    fn mean_at(&self, beam_nm: nalgebra::Point2<f64>) -> f64 {
        // Field -> stage: the same DAC code in both frames (Sem::dac_to_nm / Sem::dac_to_stage_nm).
        let (sx, sy) = self.0.dac_to_stage_nm(0.0, 0.0);
        let f0 = self.0.dac_to_nm(0.0);
        self.0.expected_signal_at(beam_nm.x + (sx - f0), beam_nm.y + (sy - f0))
    }
    fn covariance(&self, mean: f64, lag: u32) -> f64 {
        self.0.noise_covariance(mean, lag)
    }
}

/// The firmware's calibration from the SEM: `nm_per_lsb` and the field centre at code 8192 (`Sem::dac_to_nm`).
pub fn calibration_of(sem: &Sem) -> scan_firmware::Calibration {
    let origin = sem.nm_to_dac(0.0);
    scan_firmware::Calibration::isotropic(sem.nm_per_lsb(), origin).expect("the SEM's calibration is valid")
}
