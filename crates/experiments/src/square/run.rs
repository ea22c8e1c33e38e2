//! The closed loop, one clock cycle at a time: robot, tracking, control, brightness/contrast, drift (module docs
//! of [`super`]).

use std::cell::RefCell;
use std::collections::VecDeque;

use nalgebra::Point2;
use nanorobot::{ActuationCommand, Robot, RobotConfig};
use rtl_sim::RtlCore;
use scan_control::{BcConfig, BrightnessContrastTracker, ControlError, Path, TrajectoryController};
use scan_firmware::{Event, PositionUpdate, Tracker, CLOCK_HZ};
use scan_golden::Golden;
use scan_iface::REG_DELAY;
use scan_testbench::driver::RegWrite;
use scan_testbench::{Cosim, RunInfo, Unchecked};
use sem_sim::{PatternId, PatternSpec, PlacedPattern, Pose, Sem};

use super::scoring::{summarise, LostEvent, SeriesPoint, SquareResult, TruePoint};
use super::{SquareConfig, LOST_GRACE_MS};
use crate::rig::{calibration_of, CoreLoop, ExpError, Flow, Loop, RunStats};

// ----- errors ------------------------------------------------------------------------------------------------

/// Why the square experiment could not run.
#[derive(Debug, Clone, PartialEq)]
pub enum SquareError {
    /// Setting, SEM, tracker or core (as the other experiments).
    Exp(ExpError),
    /// The controller's configuration or path (or a rejected control iteration).
    Control(ControlError),
    /// The robot's configuration.
    Robot(nanorobot::ConfigError),
    /// A rejected actuation command.
    Command(nanorobot::CommandError),
}

impl std::fmt::Display for SquareError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SquareError::Exp(e) => write!(f, "{e}"),
            SquareError::Control(e) => write!(f, "trajectory controller: {e}"),
            SquareError::Robot(e) => write!(f, "{e}"),
            SquareError::Command(e) => write!(f, "robot: {e}"),
        }
    }
}

impl std::error::Error for SquareError {}

impl From<ExpError> for SquareError {
    fn from(e: ExpError) -> Self {
        SquareError::Exp(e)
    }
}
impl From<ControlError> for SquareError {
    fn from(e: ControlError) -> Self {
        SquareError::Control(e)
    }
}
impl From<nanorobot::ConfigError> for SquareError {
    fn from(e: nanorobot::ConfigError) -> Self {
        SquareError::Robot(e)
    }
}
impl From<nanorobot::CommandError> for SquareError {
    fn from(e: nanorobot::CommandError) -> Self {
        SquareError::Command(e)
    }
}
impl From<sem_sim::ConfigError> for SquareError {
    fn from(e: sem_sim::ConfigError) -> Self {
        SquareError::Exp(e.into())
    }
}
impl From<scan_firmware::FirmwareError> for SquareError {
    fn from(e: scan_firmware::FirmwareError) -> Self {
        SquareError::Exp(e.into())
    }
}
impl From<scan_firmware::SettingsError> for SquareError {
    fn from(e: scan_firmware::SettingsError) -> Self {
        SquareError::Exp(e.into())
    }
}

/// Watches a run: progress and the Verilated model (RTL runs only). Called before the first cycle, every
/// simulated millisecond and once at the end (`last`).
pub trait SquareObserver {
    /// `done_s` of `total_s` simulated seconds are done.
    fn progress(&mut self, _done_s: f64, _total_s: f64) {}
    /// The RTL model at `cycle` (e.g. to start or stop tracing it with [`RtlCore::trace_to`]).
    fn rtl(&mut self, _core: &mut RtlCore, _cycle: u64, _last: bool) {}
}

/// An observer that does nothing.
pub struct NoObserver;
impl SquareObserver for NoObserver {}

// ----- the core pair, with access to the RTL model --------------------------------------------------------------

/// [`CoreLoop`] plus access to the Verilated model (None for the golden model alone).
trait SquareCore: CoreLoop {
    fn rtl(&mut self) -> Option<&mut RtlCore>;
}

impl SquareCore for Cosim<Sem, RtlCore, Golden> {
    fn rtl(&mut self) -> Option<&mut RtlCore> {
        Some(&mut self.ls.dut)
    }
}

impl SquareCore for Cosim<Sem, Golden, Unchecked> {
    fn rtl(&mut self) -> Option<&mut RtlCore> {
        None
    }
}

/// As [`crate::rig::with_core`]'s DELAY programming: write DELAY (the core is idle after reset), check it took.
fn program_delay(c: &mut dyn CoreLoop, delay: u32) -> Result<(), ExpError> {
    c.push_reg(RegWrite { at_cycle: 1, addr: REG_DELAY, data: delay });
    for _ in 0..4 {
        c.step();
    }
    if c.outputs().delay as u32 != delay {
        return Err(ExpError::Delay { wanted: delay, got: c.outputs().delay });
    }
    Ok(())
}

// ----- the run -----------------------------------------------------------------------------------------------

/// Run the experiment (no observer).
pub fn run(cfg: &SquareConfig) -> Result<SquareResult, SquareError> {
    run_observed(cfg, &mut NoObserver)
}

/// Run the experiment, reporting to `obs`.
pub fn run_observed(cfg: &SquareConfig, obs: &mut dyn SquareObserver) -> Result<SquareResult, SquareError> {
    cfg.validate()?;
    let path = cfg.path.build()?;
    let start = path.segments()[0].start_nm;
    let mut sc = cfg.sem.clone();
    sc.patterns = vec![PlacedPattern { spec: PatternSpec::Ring(cfg.ring), pose: Pose::new(start.0, start.1, 0.0) }];
    let sem = Sem::new(sc, cfg.seed)?;
    let fw = Tracker::new(cfg.tracker.clone(), calibration_of(&sem), sem.total_lag_samples())?;
    let robot = Robot::new(RobotConfig { initial_position_nm: start, ..cfg.robot.clone() }, cfg.seed)?;
    let path_start_s = cfg.lead_in_ms * 1e-3;
    let ctl = TrajectoryController::new(cfg.controller_config(), path.clone(), path_start_s)?;
    let info = RunInfo {
        name: "square".into(),
        seed: cfg.seed,
        replay: format!("cargo run --release -p scangen -- square --seed {} (same options)", cfg.seed),
    };
    let delay = sem.total_lag_samples();
    let parts = Parts { fw, robot, ctl, path, path_start_s };
    if cfg.golden_only {
        let mut c: Cosim<Sem, Golden, Unchecked> = Cosim::golden_only(sem, info);
        c.ls.set_vcd_dir(None);
        program_delay(&mut c, delay)?;
        drive(&mut c, cfg, parts, obs)
    } else {
        let mut c: Cosim<Sem, RtlCore, Golden> = Cosim::rtl_vs_golden(sem, info);
        program_delay(&mut c, delay)?;
        drive(&mut c, cfg, parts, obs)
    }
}

struct Parts {
    fw: Tracker,
    robot: Robot,
    ctl: TrajectoryController,
    path: Path,
    path_start_s: f64,
}

/// What the firmware applies at a tracking update's available cycle, or a lost pattern waiting for the
/// firmware to know.
enum Pending {
    /// The robot command (None: stopped) and the firmware's new brightness/contrast settings.
    Apply {
        at: u64,
        cmd: Option<ActuationCommand>,
        b_fw: f64,
        c_fw: f64,
    },
    Lost {
        at: u64,
        reason: String,
    },
}

/// A series point before the tracking error (needs the trace) is filled in.
pub(super) struct RawPoint {
    pub(super) p: SeriesPoint,
    pub(super) mid_s: [f64; 2],
}

/// Everything the two closures of the loop share.
pub(super) struct Live<'a> {
    pub(super) cfg: &'a SquareConfig,
    pub(super) robot: Robot,
    pub(super) ctl: TrajectoryController,
    pub(super) path: Path,
    pub(super) path_start_s: f64,
    pub(super) g0: f64,
    /// The firmware's brightness and contrast as applied to the SEM (the drift comes on top).
    pub(super) b_fw: f64,
    pub(super) c_fw: f64,
    pub(super) bc: Option<BrightnessContrastTracker>,
    pub(super) reference: Vec<(f64, f64)>,
    pub(super) lines_fed: u64,
    pub(super) lines_skipped: u64,
    pending: VecDeque<Pending>,
    /// Velocity (nm/s) of the command in effect until the next one acts (for the line placement).
    pub(super) d_prev: (f64, f64),
    pub(super) stopped: bool,
    pub(super) stop_at: Option<u64>,
    pub(super) lost: Vec<LostEvent>,
    pub(super) last_known: (f64, f64),
    pub(super) placements_clamped: u64,
    pub(super) placements_refused: u64,
    pub(super) raw: Vec<RawPoint>,
    pub(super) trace: Vec<TruePoint>,
    /// Every fed line's (path time, pmax, pmin).
    pub(super) lines: Vec<(f64, f64, f64)>,
    pub(super) error: Option<SquareError>,
}

pub(super) fn cyc_s(c: u64) -> f64 {
    c as f64 / CLOCK_HZ
}

impl Live<'_> {
    fn path_t(&self, cycle: u64) -> f64 {
        cyc_s(cycle) - self.path_start_s
    }

    fn set_point(&self, path_t: f64) -> (f64, f64) {
        self.path.set_point(path_t).position_nm
    }

    /// Robot to `now`, pattern to the robot.
    fn move_robot(&mut self, sem: &mut Sem, now: u64) -> Result<(), SquareError> {
        self.robot.advance_to(cyc_s(now))?;
        let (x, y) = self.robot.position_nm();
        sem.set_pattern_position(PatternId(0), x, y)?;
        Ok(())
    }

    /// The SEM's effective settings for firmware settings (b, c) and the drift at path time `t`.
    fn effective(&self, b: f64, c: f64, t: f64) -> (f64, f64, f64) {
        let (db, dc, gf) = self.cfg.drift.at(t);
        ((b + db).clamp(0.0, 1.0), (c + dc).clamp(0.0, 1.0), self.g0 * gf)
    }

    fn apply_settings(&self, sem: &mut Sem, now: u64) -> Result<(), SquareError> {
        let (b, c, g) = self.effective(self.b_fw, self.c_fw, self.path_t(now));
        sem.set_brightness(b)?;
        sem.set_contrast(c)?;
        sem.set_detector_gain(g)?;
        Ok(())
    }

    /// Before each clock edge: robot and pattern, trace, drift, and what falls due.
    fn on_cycle(&mut self, sem: &mut Sem, now: u64) -> Result<(), SquareError> {
        let cfg = self.cfg;
        if now.is_multiple_of(cfg.motion_every_cycles) {
            self.move_robot(sem, now)?;
        }
        if now.is_multiple_of(cfg.trace_every_cycles) {
            let (x, y) = self.robot.position_nm();
            self.trace.push(TruePoint { t_s: self.path_t(now), x_nm: x, y_nm: y });
        }
        if now.is_multiple_of(cfg.drift.update_every_cycles) {
            self.apply_settings(sem, now)?;
        }
        while self.pending.front().is_some_and(|p| match p {
            Pending::Apply { at, .. } | Pending::Lost { at, .. } => *at <= now,
        }) {
            // Robot first at the present time, then the command (it acts after the robot's latency).
            self.move_robot(sem, now)?;
            match self.pending.pop_front().expect("checked") {
                Pending::Apply { cmd, b_fw, c_fw, .. } => {
                    if let (Some(cmd), false) = (cmd, self.stopped) {
                        self.robot.command(cyc_s(now), cmd)?;
                    }
                    self.b_fw = b_fw;
                    self.c_fw = c_fw;
                    self.apply_settings(sem, now)?;
                }
                Pending::Lost { reason, .. } => {
                    self.robot.command(cyc_s(now), ActuationCommand::STOP)?;
                    self.stopped = true;
                    self.stop_at = Some(now + (LOST_GRACE_MS * 1e-3 * CLOCK_HZ) as u64);
                    self.lost.push(LostEvent { t_s: self.path_t(now), reason, last_known_nm: self.last_known });
                }
            }
        }
        Ok(())
    }

    /// A position update, at the cycle its second record was popped (its time stamp): one control iteration,
    /// the brightness/contrast update from its two lines, and the placement of the next pair. What they
    /// produce is applied at the available cycle (the microcontroller's compute time); the placement now
    /// (the next pair is issued after the available cycle).
    fn on_position(&mut self, fw: &mut Tracker, u: &PositionUpdate) -> Result<(), SquareError> {
        let cfg = self.cfg;
        let stamp = u.available_cycle - cfg.tracker.compute_cycles;
        self.robot.advance_to(cyc_s(stamp))?;
        let true_at_stamp = self.robot.position_nm();
        let t_stamp = self.path_t(stamp);
        let m = (u.position_nm.x, u.position_nm.y);
        self.last_known = m;
        let mid_s = [self.path_t(u.lines[0].line.mid_cycle), self.path_t(u.lines[1].line.mid_cycle)];
        let sp = self.set_point(t_stamp);
        let m_ctl = if cfg.align_axes {
            (m.0 + sp.0 - self.set_point(mid_s[0]).0, m.1 + sp.1 - self.set_point(mid_s[1]).1)
        } else {
            m
        };
        let out = self.ctl.update(cyc_s(stamp), m_ctl)?;
        let r = out.request;
        let cmd = ActuationCommand::from_direction(r.px, r.py, r.frequency_hz, r.amplitude)?;
        // Line placement: where the commanded motion takes the pattern by the next pair's line centres (the
        // old command acts until the new one does, the robot's speed is |d| along d).
        let d_new = if self.stopped { (0.0, 0.0) } else { out.control_nm_per_s };
        if cfg.predict_lines && !self.stopped {
            let t_act = cyc_s(u.available_cycle) + cfg.robot.latency_s;
            let next_issue = u.available_cycle.max(u.issued_cycle + cfg.tracker.update_period_cycles);
            let mut pred = [m.0, m.1];
            for (a, l) in u.lines.iter().enumerate() {
                let t_meas = cyc_s(l.line.mid_cycle);
                let t_next = cyc_s(l.line.mid_cycle + (next_issue - u.issued_cycle));
                let (dp, dn) = if a == 0 { (self.d_prev.0, d_new.0) } else { (self.d_prev.1, d_new.1) };
                pred[a] += dp * (t_act - t_meas).max(0.0) + dn * (t_next - t_act).max(0.0);
            }
            // Keep the lines in the DAC range (5 nm inside, for the 14.14 rounding of start and increment): a
            // pattern near the field's edge is then scanned off-centre instead of lost before the scan.
            let lim = cfg.sem.field_of_view_nm / 2.0 - cfg.tracker.line_length_nm / 2.0 - 5.0;
            let clamped = pred.map(|v| v.clamp(-lim, lim));
            if clamped != pred {
                self.placements_clamped += 1;
            }
            if fw.place(u.pattern, Point2::new(clamped[0], clamped[1])).is_err() {
                self.placements_refused += 1;
            }
        }
        self.d_prev = d_new;
        // Brightness/contrast: each line's extremes.
        let mut ext = [(0.0, 0.0); 2];
        let (mut b_fw, mut c_fw) = self.bc.as_ref().map_or((self.b_fw, self.c_fw), |b| (b.brightness(), b.contrast()));
        for (k, l) in u.lines.iter().enumerate() {
            let (pmax, pmin) = (l.record.pmax, l.record.pmin);
            ext[k] = (pmax as f64, pmin as f64);
            if !cfg.bc.enabled {
                continue;
            }
            if pmax >= scan_iface::CODE_MAX || pmin == 0 || pmax <= pmin {
                self.lines_skipped += 1;
                continue;
            }
            match &mut self.bc {
                None => {
                    self.reference.push((pmax as f64, pmin as f64));
                    if self.reference.len() == cfg.bc.reference_lines as usize {
                        let n = self.reference.len() as f64;
                        let d_b = self.reference.iter().map(|r| r.0).sum::<f64>() / n;
                        let d_d = self.reference.iter().map(|r| r.1).sum::<f64>() / n;
                        let bcc = BcConfig { filter: cfg.bc.filter, ..BcConfig::new(d_b, d_d) };
                        self.bc = Some(BrightnessContrastTracker::new(bcc, b_fw, c_fw)?);
                    }
                }
                Some(bc) => match bc.update(pmax as f64, pmin as f64) {
                    Ok(up) => {
                        (b_fw, c_fw) = (up.brightness, up.contrast);
                        self.lines_fed += 1;
                        self.lines.push((t_stamp, pmax as f64, pmin as f64));
                    }
                    Err(_) => self.lines_skipped += 1,
                },
            }
        }
        self.pending.push_back(Pending::Apply { at: u.available_cycle, cmd: Some(cmd), b_fw, c_fw });
        let (b_sem, c_sem, g_sem) = self.effective(b_fw, c_fw, self.path_t(u.available_cycle));
        let dev = |p: (f64, f64)| self.path.distance_to_polyline_nm(p);
        let p = SeriesPoint {
            t_s: t_stamp,
            set_point_nm: sp,
            true_nm: true_at_stamp,
            tracked_nm: m,
            line_t_s: (mid_s[0], mid_s[1]),
            deviation_nm: dev(true_at_stamp),
            tracked_deviation_nm: dev(m),
            error_nm: out.error_nm,
            tracking_error_nm: (f64::NAN, f64::NAN),
            frequency_hz: if self.stopped { 0.0 } else { r.frequency_hz },
            saturated: out.saturated,
            segment: out.segment,
            brightness: b_sem,
            contrast: c_sem,
            detector_gain: g_sem,
            fw_brightness: b_fw,
            fw_contrast: c_fw,
            pmin: (ext[0].1 + ext[1].1) / 2.0,
            pmax: (ext[0].0 + ext[1].0) / 2.0,
        };
        self.raw.push(RawPoint { p, mid_s });
        Ok(())
    }
}

fn drive<C: SquareCore>(
    c: &mut C,
    cfg: &SquareConfig,
    parts: Parts,
    obs: &mut dyn SquareObserver,
) -> Result<SquareResult, SquareError> {
    let Parts { fw, robot, ctl, path, path_start_s } = parts;
    let sem0 = c.sem_ref();
    let live = RefCell::new(Live {
        cfg,
        robot,
        ctl,
        path: path.clone(),
        path_start_s,
        g0: sem0.detector_gain(),
        b_fw: sem0.brightness(),
        c_fw: sem0.contrast(),
        bc: None,
        reference: Vec::new(),
        lines_fed: 0,
        lines_skipped: 0,
        pending: VecDeque::new(),
        d_prev: (0.0, 0.0),
        stopped: false,
        stop_at: None,
        lost: Vec::new(),
        last_known: path.segments()[0].start_nm,
        placements_clamped: 0,
        placements_refused: 0,
        raw: Vec::new(),
        trace: Vec::new(),
        lines: Vec::new(),
        error: None,
    });
    let total_s = cfg.run_s();
    let end = (total_s * CLOCK_HZ).round() as u64;
    let mut lp = Loop::new(fw, &*c);
    let start = live.borrow().last_known;
    lp.fw.add_pattern(Point2::new(start.0, start.1))?;
    let mut motion = |sem: &mut Sem, now: u64| {
        let mut l = live.borrow_mut();
        if l.error.is_none() {
            if let Err(e) = l.on_cycle(sem, now) {
                l.error = Some(e);
            }
        }
    };
    let mut on_event = |fw: &mut Tracker, ev: Event, _: &Sem| {
        let mut l = live.borrow_mut();
        match ev {
            Event::Position(u) => {
                if l.error.is_none() {
                    if let Err(e) = l.on_position(fw, &u) {
                        l.error = Some(e);
                    }
                }
            }
            Event::Lost { cycle, reason, .. } => {
                l.pending.push_back(Pending::Lost { at: cycle, reason: reason.to_string() })
            }
            Event::Primed { .. } => {}
        }
        Flow::Continue
    };
    let tick = 25_000u64;
    obs.progress(0.0, total_s);
    if let Some(r) = c.rtl() {
        obs.rtl(r, 0, false);
    }
    loop {
        let stop_at = live.borrow().stop_at.unwrap_or(u64::MAX);
        let now = c.cycle();
        if now >= end.min(stop_at) || live.borrow().error.is_some() {
            break;
        }
        let until = (now + tick).min(end).min(stop_at);
        lp.run(c, until, &mut motion, &mut on_event)?;
        obs.progress(cyc_s(c.cycle()).min(total_s), total_s);
        let cyc = c.cycle();
        if let Some(r) = c.rtl() {
            obs.rtl(r, cyc, false);
        }
    }
    let cyc = c.cycle();
    if let Some(r) = c.rtl() {
        obs.rtl(r, cyc, true);
    }
    let wall = lp.wall_s();
    let report = c.finish();
    let mut stats = RunStats::default();
    stats.add(&*c, wall, &report);
    let fw_stats = *lp.fw.stats();
    let live = live.into_inner();
    if let Some(e) = live.error {
        return Err(e);
    }
    Ok(summarise(cfg, live, fw_stats, stats, cyc))
}
