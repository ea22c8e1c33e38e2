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
use scan_testbench::{Cosim, LeadLockstep, Mode, OverlapCosim, OverlapLockstep, RunInfo, Unchecked};
use sem_sim::{PatternId, PatternSpec, PlacedPattern, Pose, Sem};

use scan_firmware::acquire::{AcquireConfig, Acquisition, Outcome, View};
use sem_sim::Gray16;

use super::config::Init;
use super::scoring::{summarise, InitReport, LostEvent, Recovery, SeriesPoint, SquareResult, TruePoint};
use super::{SquareConfig, LOST_GRACE_MS};
use crate::rig::{calibration_of, lockstep_mode, program_delay, CoreLoop, ExpError, Flow, Loop, RunStats};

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
    /// Image initialisation did not find the ring (an outcome of the run, not a bad setting): every reason.
    NotFound(String),
    /// The CAN link (`--link can`): a position out of the frame's range, or the RTL node left the golden model.
    Can(can_bus::link::LinkError),
}

impl std::fmt::Display for SquareError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SquareError::Exp(e) => write!(f, "{e}"),
            SquareError::Control(e) => write!(f, "trajectory controller: {e}"),
            SquareError::Robot(e) => write!(f, "{e}"),
            SquareError::Command(e) => write!(f, "robot: {e}"),
            SquareError::NotFound(why) => write!(f, "initialisation: the ring was not found: {why}"),
            SquareError::Can(e) => write!(f, "{e}"),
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
impl From<scan_firmware::acquire::AcquireError> for SquareError {
    fn from(e: scan_firmware::acquire::AcquireError) -> Self {
        SquareError::Exp(e.into())
    }
}
impl From<scan_firmware::CalibrationError> for SquareError {
    fn from(e: scan_firmware::CalibrationError) -> Self {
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
    /// The RTL model at `cycle` (e.g. to start or stop tracing it with [`RtlCore::trace_to`]); called only if
    /// [`SquareObserver::wants_rtl`].
    fn rtl(&mut self, _core: &mut RtlCore, _cycle: u64, _last: bool) {}
    /// Whether [`SquareObserver::rtl`] must be called: the run then keeps the RTL model on the calling thread.
    fn wants_rtl(&self) -> bool {
        false
    }
    /// A cycle the observer wants to be called at besides the millisecond ticks (e.g. the end of a trace
    /// window, so that a 0.5 ms trace is 0.5 ms long); `None`: only the ticks.
    fn wake_at(&self) -> Option<u64> {
        None
    }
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

impl SquareCore for OverlapCosim<Sem, OverlapLockstep<RtlCore, Golden>> {
    fn rtl(&mut self) -> Option<&mut RtlCore> {
        Some(&mut self.ls.dut)
    }
}

/// The RTL runs on the checking thread: the observer cannot reach it (runs whose observer asks for the model,
/// [`SquareObserver::wants_rtl`], use [`Mode::Overlap`] instead).
impl SquareCore for OverlapCosim<Sem, LeadLockstep<RtlCore, Golden>> {
    fn rtl(&mut self) -> Option<&mut RtlCore> {
        None
    }
}

impl SquareCore for Cosim<Sem, Golden, Unchecked> {
    fn rtl(&mut self) -> Option<&mut RtlCore> {
        None
    }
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
    let (sem, robot_start, init) = match &cfg.init {
        Init::Truth => {
            let mut sc = cfg.sem.clone();
            sc.patterns =
                vec![PlacedPattern { spec: PatternSpec::Ring(cfg.ring), pose: Pose::new(start.0, start.1, 0.0) }];
            (Sem::new(sc, cfg.seed)?, start, None)
        }
        Init::Image { acq, start_nm } => {
            let sc = cfg.scene_sem();
            let scene = sc.scene.clone().expect("scene_sem has a scene");
            // Random starts keep 50 um from the working range's edge: the path (at most 20 um) must not carry the
            // tool's reference point out of it.
            let tool =
                start_nm.unwrap_or_else(|| crate::acquire::start_pose(cfg.seed, scene.half_range_nm() - 50_000.0));
            let mut sem = Sem::new(sc.clone(), cfg.seed)?;
            sem.set_tool_pose(tool.0, tool.1, 0.0)?;
            let ring = sem.pattern_positions_nm()[0];
            let offset = (ring.0 - tool.0, ring.1 - tool.1);
            let acq = AcquireConfig { target_field_nm: start, ..(**acq).clone() };
            let (ct, ft) = crate::acquire::templates_for(&sc, &acq)?;
            (sem, ring, Some(ImageInit { acq, tool_start: tool, offset, templates: (ct, ft) }))
        }
    };
    let robot = Robot::new(RobotConfig { initial_position_nm: robot_start, ..cfg.robot.clone() }, cfg.seed)?;
    let info = RunInfo {
        name: "square".into(),
        seed: cfg.seed,
        replay: format!("cargo run --release -p scangen -- square --seed {} (same options)", cfg.seed),
    };
    let delay = sem.total_lag_samples();
    let parts = Parts { robot, path, init };
    // An observer that reads the RTL model (its waveform) needs it on this thread.
    let mode = match lockstep_mode() {
        Mode::Lead if obs.wants_rtl() => Mode::Overlap,
        m => m,
    };
    if cfg.golden_only {
        let mut c: Cosim<Sem, Golden, Unchecked> = Cosim::golden_only(sem, info);
        c.ls.set_vcd_dir(None);
        program_delay(&mut c, delay)?;
        drive(&mut c, cfg, parts, obs)
    } else if mode == Mode::Lead {
        let mut c = OverlapCosim::golden_leads_rtl(sem, info);
        program_delay(&mut c, delay)?;
        drive(&mut c, cfg, parts, obs)
    } else if mode == Mode::Overlap {
        let mut c = OverlapCosim::rtl_vs_golden(sem, info);
        program_delay(&mut c, delay)?;
        drive(&mut c, cfg, parts, obs)
    } else {
        let mut c: Cosim<Sem, RtlCore, Golden> = Cosim::rtl_vs_golden(sem, info);
        program_delay(&mut c, delay)?;
        drive(&mut c, cfg, parts, obs)
    }
}

/// What an image-initialised run needs besides the truth run's parts.
struct ImageInit {
    acq: AcquireConfig,
    /// The tool's reference point at the start and the ring's offset from it (stage nm; the robot carries the
    /// ring, the tool follows at -offset).
    tool_start: (f64, f64),
    offset: (f64, f64),
    templates: (Gray16, Gray16),
}

struct Parts {
    robot: Robot,
    path: Path,
    init: Option<ImageInit>,
}

/// A recovery in progress.
struct Recovering {
    /// Cycle at which the firmware knew the pattern was lost.
    lost_cycle: u64,
    /// Path time at the loss (frozen until the re-lock).
    lost_path_s: f64,
    reason: String,
    /// Cycle at which the recovery's imaging starts (the robot's stop has acted).
    start_at: u64,
    /// The acquisition's outcome, once it has run.
    relocked_cycle: Option<u64>,
    images: u32,
    window_nm: f64,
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
    /// A knot command of the controller (corner-timed feedforward): superseded by the next update's command.
    Knot {
        at: u64,
        cmd: ActuationCommand,
    },
}

impl Pending {
    fn at(&self) -> u64 {
        match self {
            Pending::Apply { at, .. } | Pending::Lost { at, .. } | Pending::Knot { at, .. } => *at,
        }
    }
}

/// Inserts `p` after every pending entry due at or before it (the queue stays in time order).
fn push_pending(q: &mut VecDeque<Pending>, p: Pending) {
    let i = q.partition_point(|x| x.at() <= p.at());
    q.insert(i, p);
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
    /// Stage position of the tracking view's centre: true field position = robot + slip - this (0 for truth
    /// runs, whose robot coordinates are the field's).
    pub(super) view_centre: (f64, f64),
    /// Image runs: the ring's offset from the tool's reference point (the robot carries the ring).
    pub(super) tool_offset: Option<(f64, f64)>,
    /// The forced slip's displacement once it happened.
    pub(super) slip_nm: (f64, f64),
    pub(super) slipped_at: Option<f64>,
    /// Path time while a recovery runs (frozen at the loss).
    frozen_path_s: Option<f64>,
    recovering: Option<Recovering>,
    pub(super) recoveries: Vec<Recovery>,
    pub(super) init: Option<InitReport>,
    /// `--link can`: the CAN link positions travel over to the controller.
    pub(super) can: Option<can_bus::CanLink>,
}

pub(super) fn cyc_s(c: u64) -> f64 {
    c as f64 / CLOCK_HZ
}

impl Live<'_> {
    fn path_t(&self, cycle: u64) -> f64 {
        self.frozen_path_s.unwrap_or(cyc_s(cycle) - self.path_start_s)
    }

    /// The carried ring's true position in the tracking field (nm).
    fn true_field(&self) -> (f64, f64) {
        let (x, y) = self.robot.position_nm();
        (x + self.slip_nm.0 - self.view_centre.0, y + self.slip_nm.1 - self.view_centre.1)
    }

    fn set_point(&self, path_t: f64) -> (f64, f64) {
        self.path.set_point(path_t).position_nm
    }

    /// Robot to `now`, pattern to the robot.
    fn move_robot(&mut self, sem: &mut Sem, now: u64) -> Result<(), SquareError> {
        self.robot.advance_to(cyc_s(now))?;
        let (x, y) = self.robot.position_nm();
        match self.tool_offset {
            None => sem.set_pattern_position(PatternId(0), x + self.slip_nm.0, y + self.slip_nm.1)?,
            Some(o) => sem.set_tool_pose(x + self.slip_nm.0 - o.0, y + self.slip_nm.1 - o.1, 0.0)?,
        }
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
        if let (Some(sl), None) = (cfg.slip, self.slipped_at) {
            if self.frozen_path_s.is_none() && self.path_t(now) >= sl.at_s {
                self.slip_nm = (sl.dx_nm, sl.dy_nm);
                self.slipped_at = Some(self.path_t(now));
                self.move_robot(sem, now)?;
            }
        }
        if now.is_multiple_of(cfg.trace_every_cycles) {
            let (x, y) = self.true_field();
            self.trace.push(TruePoint { t_s: self.path_t(now), x_nm: x, y_nm: y });
        }
        if now.is_multiple_of(cfg.drift.update_every_cycles) {
            self.apply_settings(sem, now)?;
        }
        while self.pending.front().is_some_and(|p| p.at() <= now) {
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
                Pending::Knot { cmd, .. } => {
                    if !self.stopped {
                        self.robot.command(cyc_s(now), cmd)?;
                    }
                }
                Pending::Lost { reason, .. } => {
                    self.robot.command(cyc_s(now), ActuationCommand::STOP)?;
                    self.stopped = true;
                    let t = self.path_t(now);
                    self.lost.push(LostEvent { t_s: t, reason: reason.clone(), last_known_nm: self.last_known });
                    let can = cfg.recover && self.tool_offset.is_some();
                    if can && (self.recoveries.len() as u32) < cfg.max_recoveries && self.recovering.is_none() {
                        // Image the window once the stop has acted (the robot's latency), path time frozen.
                        self.frozen_path_s = Some(t);
                        let lat = (cfg.robot.latency_s * CLOCK_HZ).ceil() as u64;
                        self.recovering = Some(Recovering {
                            lost_cycle: now,
                            lost_path_s: t,
                            reason,
                            start_at: now + lat,
                            relocked_cycle: None,
                            images: 0,
                            window_nm: 0.0,
                        });
                    } else {
                        self.stop_at = Some(now + (LOST_GRACE_MS * 1e-3 * CLOCK_HZ) as u64);
                    }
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
        let true_at_stamp = self.true_field();
        let m = (u.position_nm.x, u.position_nm.y);
        // --link can: the position travels as a frame (queued when ready), the controller acts when its receiver
        // has accepted it, on the value it received (1/16 nm on the wire).
        let (m, avail) = match self.can.as_mut() {
            None => (m, u.available_cycle),
            Some(link) => {
                let got = link
                    .send(u.available_cycle, 0, m.0, m.1, can_bus::frame::status::VALID)
                    .map_err(SquareError::Can)?;
                match got.last() {
                    Some(g) => ((g.position.x_nm, g.position.y_nm), g.accept_clock),
                    // Not accepted within the link's wait bound: the controller has nothing new.
                    None => return Ok(()),
                }
            }
        };
        if let Some(init) = &mut self.init {
            if init.lock_cycle.is_none() {
                init.lock_cycle = Some(u.available_cycle);
                init.lock_error_nm = Some((m.0 - true_at_stamp.0).hypot(m.1 - true_at_stamp.1));
                init.priming_ms = (u.available_cycle - init.handover_cycle) as f64 / CLOCK_HZ * 1e3;
            }
        }
        if let Some(rc) = self.recovering.as_ref().filter(|r| r.relocked_cycle.is_some()) {
            // Re-locked: resume the path where it stopped, with a fresh controller (its integral and last error
            // are from before the stop).
            let frozen = self.frozen_path_s.take().unwrap_or(rc.lost_path_s);
            self.path_start_s = cyc_s(stamp) - frozen;
            self.ctl = TrajectoryController::new(cfg.controller_config(), self.path.clone(), self.path_start_s)?;
            self.stopped = false;
            self.d_prev = (0.0, 0.0);
            let rc = self.recovering.take().expect("checked");
            self.recoveries.push(Recovery {
                lost_at_s: rc.lost_path_s,
                lost_cycle: rc.lost_cycle,
                recovered_after_s: (u.available_cycle - rc.lost_cycle) as f64 / CLOCK_HZ,
                reason: rc.reason,
                images: rc.images,
                window_nm: rc.window_nm,
                relocked_at_nm: m,
            });
        }
        let t_stamp = self.path_t(stamp);
        self.last_known = m;
        let mid_s = [self.path_t(u.lines[0].line.mid_cycle), self.path_t(u.lines[1].line.mid_cycle)];
        let sp = self.set_point(t_stamp);
        let predict = self.ctl.config().predict;
        let out = if predict {
            // The controller moves each axis's measurement on from its line's centre time itself.
            let at = (cyc_s(u.lines[0].line.mid_cycle), cyc_s(u.lines[1].line.mid_cycle));
            self.ctl.update_measured(cyc_s(stamp), m, at)?
        } else {
            let m_ctl = if cfg.align_axes {
                (m.0 + sp.0 - self.set_point(mid_s[0]).0, m.1 + sp.1 - self.set_point(mid_s[1]).1)
            } else {
                m
            };
            self.ctl.update(cyc_s(stamp), m_ctl)?
        };
        let r = out.request;
        let cmd = ActuationCommand::from_direction(r.px, r.py, r.frequency_hz, r.amplitude)?;
        // Line placement: where the commanded motion takes the pattern by the next pair's line centres (the
        // old command acts until the new one does, the robot's speed is |d| along d).
        let d_new = if self.stopped { (0.0, 0.0) } else { out.control_nm_per_s };
        if cfg.predict_lines && !self.stopped {
            let t_act = cyc_s(avail) + cfg.robot.latency_s;
            let next_issue = u.available_cycle.max(u.issued_cycle + cfg.tracker.update_period_cycles);
            let mut pred = [m.0, m.1];
            for (a, l) in u.lines.iter().enumerate() {
                let t_meas = cyc_s(l.line.mid_cycle);
                let t_next = cyc_s(l.line.mid_cycle + (next_issue - u.issued_cycle));
                if predict {
                    // The controller's own record of what it commanded (knot commands included).
                    let d = self.ctl.commanded_displacement_nm(t_meas, t_next);
                    pred[a] += if a == 0 { d.0 } else { d.1 };
                    continue;
                }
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
        if avail != u.available_cycle {
            // The firmware's own settings take effect when it has them; the command when the controller has the
            // position.
            push_pending(&mut self.pending, Pending::Apply { at: u.available_cycle, cmd: None, b_fw, c_fw });
        }
        // This command supersedes knot commands of earlier updates not yet given (the controller has dropped
        // them from its record too).
        self.pending.retain(|p| !matches!(p, Pending::Knot { at, .. } if *at >= avail));
        push_pending(&mut self.pending, Pending::Apply { at: avail, cmd: Some(cmd), b_fw, c_fw });
        let lat = cfg.robot.latency_s;
        for k in self.ctl.scheduled() {
            let r = k.request;
            let kcmd = ActuationCommand::from_direction(r.px, r.py, r.frequency_hz, r.amplitude)?;
            // Given one robot latency before the knot, never before the controller has the position.
            let at = (((k.effect_time_s - lat) * CLOCK_HZ).round().max(0.0) as u64).max(avail);
            push_pending(&mut self.pending, Pending::Knot { at, cmd: kcmd });
        }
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
    let t_wall = std::time::Instant::now();
    let Parts { robot, path, init } = parts;
    let delay = c.sem_ref().total_lag_samples();
    let start = path.segments()[0].start_nm;
    // Where the tracker starts, in which view, and (image runs) the acquisition that found it.
    let (fw, first, view, report, image) = match init {
        None => {
            let fw = Tracker::new(cfg.tracker.clone(), calibration_of(c.sem_ref()), delay)?;
            let v = View { fov_um: c.sem_ref().field_of_view_um(), centre_nm: (0.0, 0.0) };
            (fw, start, v, None, None)
        }
        Some(ii) => {
            obs.progress(0.0, cfg.run_s());
            let sem = c.sem_ref();
            let current = View { fov_um: sem.field_of_view_um(), centre_nm: sem.view_centre_nm() };
            let (ct, ft) = ii.templates.clone();
            let mut a = Acquisition::new(ii.acq.clone(), ct, ft, current)?;
            let d = crate::acquire::drive(c, &mut a, false, &mut |_, _| {})?;
            let lock = match d.outcome {
                Outcome::NotFound { reasons } => return Err(SquareError::NotFound(reasons.join("; "))),
                Outcome::Locked(l) => *l,
            };
            let truth = lock.view.stage_to_field(c.sem_ref().pattern_positions_nm()[0]);
            let ms = |cyc: u64| cyc as f64 / CLOCK_HZ * 1e3;
            let b = d.breakdown;
            let rep = InitReport {
                method: "image".into(),
                tool_start_nm: ii.tool_start,
                view_centre_nm: lock.view.centre_nm,
                handover_field_nm: lock.field_nm,
                handover_error_nm: (lock.field_nm.0 - truth.0).hypot(lock.field_nm.1 - truth.1),
                coarse_score: lock.coarse.as_ref().map(|m| m.result.best.score as f64),
                fine_score: lock.fine.result.best.score as f64,
                start_cycle: d.start_cycle,
                handover_cycle: c.cycle(),
                lock_cycle: None,
                lock_error_nm: None,
                imaging_ms: ms(b.imaging_cycles),
                matching_ms: ms(b.matching_cycles),
                zoom_ms: ms(b.zoom_cycles),
                priming_ms: f64::NAN,
                matching_wall_ms: d.matching_wall_ms,
            };
            let tcfg = scan_firmware::TrackerConfig { alpha: ii.acq.tracker_alpha, ..cfg.tracker.clone() };
            let fw = Tracker::new(tcfg, lock.view.calibration()?, delay)?;
            (fw, lock.field_nm, lock.view, Some(rep), Some(ii))
        }
    };
    // Truth runs: path time 0 at the lead-in's end from reset, exactly as before; image runs: from the hand-over.
    let path_start_s = match &report {
        None => cfg.lead_in_ms * 1e-3,
        Some(_) => cyc_s(c.cycle()) + cfg.lead_in_ms * 1e-3,
    };
    let ctl = TrajectoryController::new(cfg.controller_config(), path.clone(), path_start_s)?;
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
        last_known: first,
        placements_clamped: 0,
        placements_refused: 0,
        raw: Vec::new(),
        trace: Vec::new(),
        lines: Vec::new(),
        error: None,
        view_centre: view.centre_nm,
        tool_offset: image.as_ref().map(|ii| ii.offset),
        slip_nm: (0.0, 0.0),
        slipped_at: None,
        frozen_path_s: None,
        recovering: None,
        recoveries: Vec::new(),
        init: report,
        can: match &cfg.link {
            super::Link::Direct => None,
            super::Link::Can { rtl, timing, faults } => {
                let model = if *rtl { can_bus::NodeModel::RtlLockstep } else { can_bus::NodeModel::Golden };
                Some(can_bus::CanLink::new(model, *timing, faults.clone(), CLOCK_HZ, c.cycle()))
            }
        },
    });
    let total_s = cfg.run_s();
    let base_end = (total_s * CLOCK_HZ).round() as u64;
    // Second stage (SPEC section 14): the template of the ring's line through the start, loaded before the
    // first pair; the CoG keeps capture and the fallback.
    let fw = match cfg.estimator {
        crate::refine::Estimator::Cog => fw,
        crate::refine::Estimator::Refined => {
            let mut tcfg = fw.config().clone();
            let t = crate::refine::template_for(
                c.sem_ref(),
                &tcfg,
                Point2::new(first.0, first.1),
                crate::refine::DEFAULT_CANDIDATES,
            )?;
            crate::refine::program(c, &t.config)?;
            tcfg.refine = Some(t);
            Tracker::new(tcfg, fw.calibration().clone(), delay)?
        }
    };
    let mut lp = Loop::new(fw, &*c);
    let pattern = lp.fw.add_pattern(Point2::new(first.0, first.1))?;
    let mut motion = |sem: &mut Sem, now: u64| {
        let mut l = live.borrow_mut();
        if l.error.is_none() {
            if let Err(e) = l.on_cycle(sem, now) {
                l.error = Some(e);
            }
        }
    };
    let recover_capable = cfg.recover && image.is_some();
    let lat = (cfg.robot.latency_s * CLOCK_HZ).ceil() as u64;
    let wake = std::cell::Cell::new(None::<u64>);
    let mut on_event = |fw: &mut Tracker, ev: Event, _: &Sem| {
        let mut l = live.borrow_mut();
        match ev {
            Event::Position(u) => {
                if l.error.is_none() {
                    if let Err(e) = l.on_position(fw, &u) {
                        l.error = Some(e);
                    }
                }
                Flow::Continue
            }
            Event::Lost { cycle, reason, .. } => {
                l.pending.push_back(Pending::Lost { at: cycle, reason: reason.to_string() });
                if recover_capable {
                    // Come back when the stop has acted, to start the recovery on time.
                    wake.set(Some(cycle + lat + 1));
                    Flow::Stop
                } else {
                    Flow::Continue
                }
            }
            Event::Primed { .. } => Flow::Continue,
        }
    };
    let tick = 25_000u64;
    obs.progress(0.0, total_s);
    if let Some(r) = c.rtl() {
        obs.rtl(r, 0, false);
    }
    loop {
        let (stop_at, rec_at, shift) = {
            let l = live.borrow();
            let rec = l.recovering.as_ref().filter(|r| r.relocked_cycle.is_none()).map(|r| r.start_at);
            // Everything after the original lead-in (initialisation, recoveries) moves the end.
            let shift = ((l.frozen_path_s.map_or(l.path_start_s, |f| l.path_start_s.max(cyc_s(c.cycle()) - f))
                - cfg.lead_in_ms * 1e-3)
                * CLOCK_HZ)
                .round()
                .max(0.0) as u64;
            (l.stop_at.unwrap_or(u64::MAX), rec, shift)
        };
        let end = base_end + shift;
        let now = c.cycle();
        if now >= end.min(stop_at) || live.borrow().error.is_some() {
            break;
        }
        if let Some(at) = rec_at.filter(|&at| now >= at) {
            let _ = at;
            let ii = image.as_ref().expect("recoveries only in image runs");
            let last = live.borrow().last_known;
            let (ct, ft) = ii.templates.clone();
            let mut a = Acquisition::recover(ii.acq.clone(), ct, ft, view, last)?;
            let d = crate::acquire::drive(c, &mut a, false, &mut motion)?;
            let mut l = live.borrow_mut();
            match d.outcome {
                Outcome::Locked(lock) => {
                    lp.fw.reacquire(pattern, Point2::new(lock.field_nm.0, lock.field_nm.1))?;
                    let rc = l.recovering.as_mut().expect("recovering");
                    rc.relocked_cycle = Some(c.cycle());
                    rc.images = d.breakdown.images;
                    rc.window_nm = lock.fine.request.side_nm();
                }
                Outcome::NotFound { reasons } => {
                    let rc = l.recovering.take().expect("recovering");
                    let t = l.path_t(c.cycle());
                    l.lost.push(LostEvent {
                        t_s: t,
                        reason: format!("recovery after \"{}\" failed: {}", rc.reason, reasons.join("; ")),
                        last_known_nm: last,
                    });
                    l.stop_at = Some(c.cycle() + (LOST_GRACE_MS * 1e-3 * CLOCK_HZ) as u64);
                }
            }
            continue;
        }
        let mut until = (now + tick).min(end).min(stop_at).min(rec_at.unwrap_or(u64::MAX));
        if let Some(w) = wake.take().filter(|&w| w > now) {
            until = until.min(w);
        }
        if let Some(w) = obs.wake_at().filter(|&w| w > now) {
            until = until.min(w);
        }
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
    let wall = if report_is_truth(&live) { lp.wall_s() } else { t_wall.elapsed().as_secs_f64() };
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

fn report_is_truth(l: &RefCell<Live<'_>>) -> bool {
    l.borrow().init.is_none()
}
