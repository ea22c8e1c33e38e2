//! The paper's headline experiment (Section IV, Fig. 9): closed-loop trajectory control of the mobile robot
//! along a 16 um square at 320 um/s (50 ms per edge), with the position measured by line-scan tracking at
//! 1 kHz through the scan core (RTL in lockstep with the golden model by default), and brightness/contrast
//! tracking (Section II-D) against a drifting SEM.
//!
//! # The loop, per 40 ns clock cycle
//! * **Robot carries the pattern.** Every `motion_every_cycles` (default 4 = 160 ns, 0.05 nm at 320 um/s) the
//!   robot model ([`nanorobot::Robot`]) is advanced to the present time and the ring's position in the SEM is set
//!   to the robot's true position ([`sem_sim::Sem::set_pattern_position`]): the robot carries the tracked ring
//!   (robot coordinates = SEM field coordinates, nm, the ring's centre at the robot's reference point).
//! * **Tracking** ([`scan_firmware::Tracker`], unchanged): one ring, pairs of orthogonal line scans every 1 ms,
//!   100 us compute time; each pair ends in [`Event::Position`] (or [`Event::Lost`]).
//! * **One control iteration per tracking update**: [`scan_control::TrajectoryController::update`] with the
//!   measurement's time stamp (the cycle of the pair's second result), then
//!   [`nanorobot::ActuationCommand::from_direction`] (equation (8)); the command is given with
//!   [`nanorobot::Robot::command`] when the position becomes *available* (time stamp + the firmware's 100 us
//!   compute time; the robot is advanced to that time first), and the robot applies it 80 us later (its
//!   latency). The controller's feedforward looks ahead by `actuation_delay_s` = compute time + robot
//!   latency (180 us), i.e. over exactly the interval the command acts in.
//! * **Per-axis time alignment** (`align_axes`, default on): the x line crosses the pattern about 0.33 ms
//!   before the y line, and both lie before the time stamp. The firmware knows each line's centre time
//!   ([`scan_firmware::PlannedLine::mid_cycle`]) and the path, so it compares each axis with the set point *at
//!   the time its line crossed the pattern*: the controller gets
//!   `m'_a = m_a + p_a(stamp) - p_a(t_a)` (set point p, path time), so that its error is
//!   `e_a = p_a(t_a) - m_a`. This is a shift by the planned set point, not an estimate of the robot: nothing
//!   is extrapolated, and with the set point standing still it changes nothing. Without it, an edge at v
//!   gives a constant error v (stamp - t_a) (up to 0.5 ms x 320 um/s = 160 nm) that the integral part turns
//!   into a lead along the edge and an overshoot at each corner.
//! * **Line placement** (`predict_lines`, default on): the tracker centres each pair on the pattern's last
//!   known position. Without help that is the position measured 1 ms (x) or 1.33 ms (y, the x of the
//!   previous pair) before the line crosses the pattern: at 320 um/s the y line then passes 0.43 um beside the
//!   ring's centre, close to its 0.5 um column radius, and the pattern is lost as soon as the robot runs a
//!   little faster (the tracking experiment's single-ring limit is about 340 um/s along an axis; without the
//!   placement 7 of 8 seeds lose the pattern on the default square). So, like the robot controller in the
//!   paper's architecture that knows what it commanded, the loop tells the tracker
//!   ([`Tracker::place`], the firmware's public API for external corrections) where the commanded motion
//!   takes the pattern by the next pair's line centres: per axis m_a + d_old (t_act - t_a) + d_new
//!   (t_next_a - t_act), d the control vector (the robot's commanded velocity, the old one acting until the
//!   new one does at t_act). This only places the scans; every reported position is still measured, and the
//!   jump check now compares the measurement with the prediction. A prediction is clamped so that the lines
//!   stay in the DAC range (counted in [`SquareResult::placements_clamped`]): near the field's edge the
//!   pattern is then scanned slightly off-centre rather than lost before the scan.
//! * **Brightness/contrast tracking**: the brightest and darkest pixel of every line (the result record's
//!   pmax/pmin) go through [`scan_control::BrightnessContrastTracker`] (equations (5)-(7), low-pass
//!   `bc.filter`); its settings are the firmware's b and c, written to the SEM at the available time. The set points d_b, d_d are the
//!   means of the first `bc.reference_lines` lines (default 10, the first five updates of the lead-in), as the
//!   paper stores them "at the start". Lines with an extreme on an ADC rail (pmax = 16383 or pmin = 0) are not
//!   fed (they would underestimate the span).
//! * **Drift** ([`Drift`]): from the start of the path the SEM's effective settings are the firmware's plus a
//!   slow drift, b_SEM = b_fw + db(t), c_SEM = c_fw + dc(t) (clamped to 0..1), and its detector gain is
//!   g0 x gain_factor(t) ([`sem_sim::Sem::set_detector_gain`]): a ramp per second for each, a sinusoid on the
//!   gain, and an optional step (for the recovery test). They are written to the SEM every
//!   `drift.update_every_cycles` (default 250 = 10 us) and after every brightness/contrast update.
//! * **Lost**: an [`Event::Lost`] is recorded, the robot is commanded to stop (f = 0) at the time the
//!   firmware knows it, and the run ends `LOST_GRACE_MS` later; no position is ever made up, and no further
//!   control iteration happens.
//!
//! # Timeline
//! Cycle 0 is the core's reset. The tracker starts with the ring at the path's start (known from
//! initialisation), primes it with its first pair, and measures from the second (1 ms). The robot holds the
//! start during the lead-in (`lead_in_ms`, default 10 ms: priming, the brightness/contrast reference lines and a
//! few settled updates); path time 0 is then; the run goes on for `settle_ms` (default 20 ms) after the path's
//! end. All times in the result are path times (s after path time 0; negative during the lead-in).
//!
//! # Measures
//! * **Deviation from the path**: distance from the path's polyline, of the robot's *true* position (sampled
//!   every `trace_every_cycles`, default 50 = 2 us) and of the *tracked* positions (every update), max and RMS
//!   over path time 0 .. end + settle; also on the true position "mid-edge", excluding `corner_window_ms`
//!   (default 3 ms) either side of each corner (the paper's magnification of Fig. 9, right).
//! * **Following error**: |p(t) - true position|, max and RMS over the same window.
//! * **Per-edge duration**: from the segment's start (path time) until the true position first comes within
//!   `corner_tolerance_nm` of the segment's end point. Default 150 nm: the feedforward cuts a corner along the
//!   chord of one update period, which passes the corner point at up to v T / (2 sqrt 2) = 113 nm at 320 um/s
//!   (crate `scan-control`, "Feedforward"), plus tracking noise. Also the closest approach to each corner.
//! * **Total time**: from path time 0 until the true position first comes within `final_tolerance_nm`
//!   (default 20 nm, twice the paper's positioning accuracy) of the path's end point, searched from the start
//!   of the last segment; and the time from which it stays within that tolerance until the run's end.
//! * **Tracking error**: tracked minus true position at each line's centre time (true position interpolated
//!   from the trace), mean and standard deviation per axis: the measurement noise in motion.
//! * Update rate, overruns, lost events, brightness/contrast set points and final p_min/p_max (mean over the
//!   last 20 lines) against them, what they would have been without tracking, lockstep mismatches, simulated
//!   cycles and cycles/s ([`RunStats`]).
//!
//! # Scenario files
//! [`SquareConfig::from_scenario`] reads a TOML text (the CLI reads the file): the square's parameters or
//! waypoints with durations, SEM preset, seed, drift, robot and brightness/contrast settings; every key is
//! optional (defaults of [`SquareConfig::new`]), unknown keys, wrong types and out-of-range values are errors
//! that name the key and the allowed range. See `scenarios/square.toml` and `scenarios/zigzag.toml`.
//!
//! No file IO here; [`SquareObserver`] lets the caller watch the progress and reach the Verilated model (to
//! trace it to a VCD file).

use std::cell::RefCell;
use std::collections::VecDeque;

use nalgebra::Point2;
use nanorobot::{ActuationCommand, Robot, RobotConfig};
use rtl_sim::RtlCore;
use scan_control::{BcConfig, BrightnessContrastTracker, ControlError, ControllerConfig, Path, TrajectoryController};
use scan_firmware::{Event, PositionUpdate, Tracker, TrackerConfig, CLOCK_HZ};
use scan_golden::Golden;
use scan_iface::REG_DELAY;
use scan_testbench::driver::RegWrite;
use scan_testbench::{Cosim, RunInfo, Unchecked};
use sem_sim::{PatternId, PatternSpec, PlacedPattern, Pose, RingPattern, Sem, SemConfig};
use serde::Deserialize;

use crate::rig::{calibration_of, mean_std, setting, CoreLoop, ExpError, Flow, Loop, Preset, RunStats};

/// How long the loop goes on after a lost pattern (ms): the robot's stop (80 us latency) is in the trace.
pub const LOST_GRACE_MS: f64 = 5.0;

/// Margin (nm) beyond half a scan line that every path vertex must keep from the field's edge, for the
/// deviation from the path (the tracker loses a pattern whose next line would leave the DAC range).
pub const FIELD_MARGIN_NM: f64 = 100.0;

/// The path to drive.
#[derive(Clone, Debug, PartialEq)]
pub enum PathSpec {
    /// The paper's square ([`Path::square`]): from `origin_nm` along +x, +y, -x, -y back to it, each edge
    /// `side_nm` long and `edge_s` long in time. `origin_nm` None: the square centred on the field.
    Square { origin_nm: Option<(f64, f64)>, side_nm: f64, edge_s: f64 },
    /// From `start_nm` through each (waypoint nm, duration s to reach it) ([`Path::from_waypoints`]); a
    /// waypoint equal to the previous one is a pause.
    Waypoints { start_nm: (f64, f64), waypoints: Vec<((f64, f64), f64)> },
}

impl PathSpec {
    /// The path's vertices, start first.
    pub fn vertices(&self) -> Vec<(f64, f64)> {
        match self {
            PathSpec::Square { origin_nm, side_nm, .. } => {
                let (x, y) = origin_nm.unwrap_or((-side_nm / 2.0, -side_nm / 2.0));
                vec![(x, y), (x + side_nm, y), (x + side_nm, y + side_nm), (x, y + side_nm), (x, y)]
            }
            PathSpec::Waypoints { start_nm, waypoints } => {
                std::iter::once(*start_nm).chain(waypoints.iter().map(|w| w.0)).collect()
            }
        }
    }

    /// The controller's path.
    pub fn build(&self) -> Result<Path, ControlError> {
        match self {
            PathSpec::Square { side_nm, edge_s, .. } => Path::square(self.vertices()[0], *side_nm, *edge_s),
            PathSpec::Waypoints { start_nm, waypoints } => Path::from_waypoints(*start_nm, waypoints),
        }
    }

    /// One line for a summary.
    pub fn describe(&self) -> String {
        match self {
            PathSpec::Square { side_nm, edge_s, .. } => {
                let (x, y) = self.vertices()[0];
                format!(
                    "square {:.3} um x {:.1} ms per edge ({:.0} um/s) from ({:.3}, {:.3}) um",
                    side_nm / 1000.0,
                    edge_s * 1000.0,
                    side_nm / edge_s / 1000.0,
                    x / 1000.0,
                    y / 1000.0
                )
            }
            PathSpec::Waypoints { start_nm, waypoints } => format!(
                "{} waypoints from ({:.3}, {:.3}) um, {:.1} ms",
                waypoints.len(),
                start_nm.0 / 1000.0,
                start_nm.1 / 1000.0,
                waypoints.iter().map(|w| w.1).sum::<f64>() * 1000.0
            ),
        }
    }
}

/// A one-off change of the SEM's effective settings (added to the ramps), at path time `at_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriftStep {
    /// Path time of the step (s).
    pub at_s: f64,
    /// Added to the brightness (0..1 scale).
    pub brightness: f64,
    /// Added to the contrast (0..1 scale).
    pub contrast: f64,
    /// Multiplies the detector gain (> 0).
    pub gain_factor: f64,
}

/// Slow drift of the SEM's brightness, contrast and detector gain, from path time 0 (before it: none).
///
/// At path time t >= 0: db = `brightness_per_s` t, dc = `contrast_per_s` t, gain factor
/// 1 + `gain_per_s` t + `gain_sine_amplitude` sin(2 pi t / `gain_sine_period_s`), plus the step from its time
/// on. Defaults ([`Drift::default`]), chosen to be visible within the 0.23 s run while slow against the
/// brightness/contrast filter's time constant (19.5 lines = 10 ms at two lines per update):
/// * brightness +0.04 /s: +0.009 over the run, 240 LSB on every pixel (law (4): k3 = 26000 LSB per unit);
/// * contrast -0.02 /s: -0.0046, the signal gain e^(28 dc) falls by 12 %;
/// * detector gain: no ramp, +-5 % sinusoid with a 0.4 s period (emission of a tungsten cathode wanders);
/// * no step.
///
/// A first-order filter follows a ramp r with a lag r tau (tau = 10 ms): for the brightness 0.04/s x 10 ms =
/// 4e-4 (10 LSB on every pixel). The signal gain e^(28 c) g falls at 28 x 0.02 = 0.56 /s from the contrast ramp
/// and at up to 0.05 x 2 pi / 0.4 s = 0.79 /s from the gain's sinusoid, so the span p_max - p_min lags by up to
/// 1.35 % (about 95 LSB of the ring's 7000); the mid-level rule (7) splits that between the two extremes:
/// p_max about 0.5 % low, p_min about 2.8 % high (of 1700 LSB), plus the noise of the 20-line mean (the default
/// run ends at +0.2 % and +3.8 %), against -8 % and +11 % without tracking.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drift {
    pub brightness_per_s: f64,
    pub contrast_per_s: f64,
    /// Relative detector-gain ramp (1/s).
    pub gain_per_s: f64,
    /// Relative amplitude of the detector-gain sinusoid (0 ..= 0.5).
    pub gain_sine_amplitude: f64,
    pub gain_sine_period_s: f64,
    pub step: Option<DriftStep>,
    /// Cycles between writes of the drifting settings to the SEM. Default 250 (10 us). Range 1 ..= 25000.
    pub update_every_cycles: u64,
}

impl Default for Drift {
    fn default() -> Self {
        Drift {
            brightness_per_s: 0.04,
            contrast_per_s: -0.02,
            gain_per_s: 0.0,
            gain_sine_amplitude: 0.05,
            gain_sine_period_s: 0.4,
            step: None,
            update_every_cycles: 250,
        }
    }
}

impl Drift {
    /// No drift at all.
    pub fn none() -> Drift {
        Drift {
            brightness_per_s: 0.0,
            contrast_per_s: 0.0,
            gain_per_s: 0.0,
            gain_sine_amplitude: 0.0,
            gain_sine_period_s: 1.0,
            step: None,
            update_every_cycles: 250,
        }
    }

    /// (db, dc, gain factor) at path time `t_s` (none before 0).
    pub fn at(&self, t_s: f64) -> (f64, f64, f64) {
        if t_s <= 0.0 {
            return (0.0, 0.0, 1.0);
        }
        let mut db = self.brightness_per_s * t_s;
        let mut dc = self.contrast_per_s * t_s;
        let mut g = 1.0
            + self.gain_per_s * t_s
            + self.gain_sine_amplitude * (std::f64::consts::TAU * t_s / self.gain_sine_period_s).sin();
        if let Some(s) = self.step {
            if t_s >= s.at_s {
                db += s.brightness;
                dc += s.contrast;
                g *= s.gain_factor;
            }
        }
        (db, dc, g)
    }

    fn validate(&self, run_s: f64) -> Result<(), ExpError> {
        let finite_in = |field: &'static str, v: f64, lo: f64, hi: f64, unit: &str| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(setting(field, v, format!("{lo} ..= {hi}{unit}")))
            }
        };
        finite_in("drift.brightness_per_s", self.brightness_per_s, -1.0, 1.0, " per s")?;
        finite_in("drift.contrast_per_s", self.contrast_per_s, -1.0, 1.0, " per s")?;
        finite_in("drift.gain_per_s", self.gain_per_s, -1.0, 1.0, " (relative) per s")?;
        finite_in("drift.gain_sine_amplitude", self.gain_sine_amplitude, 0.0, 0.5, " (relative)")?;
        if !(self.gain_sine_period_s.is_finite() && self.gain_sine_period_s > 0.0 && self.gain_sine_period_s <= 1e4) {
            return Err(setting("drift.gain_sine_period_s", self.gain_sine_period_s, "> 0 ..= 10000 s"));
        }
        if let Some(s) = self.step {
            if !(s.at_s.is_finite() && s.at_s >= 0.0) {
                return Err(setting("drift.step_at_ms", s.at_s * 1e3, ">= 0 ms (path time)"));
            }
            finite_in("drift.step_brightness", s.brightness, -1.0, 1.0, "")?;
            finite_in("drift.step_contrast", s.contrast, -1.0, 1.0, "")?;
            finite_in("drift.step_gain_factor", s.gain_factor, 0.1, 10.0, "")?;
        }
        if !(1..=25_000).contains(&self.update_every_cycles) {
            return Err(setting("drift.update_every_cycles", self.update_every_cycles, "1 ..= 25000 cycles"));
        }
        // The gain factor must stay positive over the run (worst case of ramp and sinusoid).
        let worst = 1.0 - self.gain_per_s.abs() * run_s - self.gain_sine_amplitude;
        let worst = worst * self.step.map_or(1.0, |s| s.gain_factor.min(1.0));
        if worst < 0.1 {
            return Err(setting(
                "drift.gain_per_s",
                self.gain_per_s,
                format!("a ramp that keeps the gain factor >= 0.1 over the {run_s:.3} s run (worst case {worst:.3})"),
            ));
        }
        Ok(())
    }
}

/// Brightness/contrast tracking settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BcSettings {
    /// Track at all (false: the SEM drifts freely). Default true.
    pub enabled: bool,
    /// Low-pass factor alpha of (6)-(7). Default 0.05 ([`BcConfig::new`]). Range 0 < alpha <= 1.
    pub filter: f64,
    /// Lines whose mean extremes become d_b, d_d. Default 10. Range 1 ..= 1000 (they must fit in the lead-in:
    /// two lines per update).
    pub reference_lines: u32,
}

impl Default for BcSettings {
    fn default() -> Self {
        BcSettings { enabled: true, filter: 0.05, reference_lines: 10 }
    }
}

/// Settings of the square experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct SquareConfig {
    /// The SEM preset `sem` came from (reporting only).
    pub preset: Preset,
    /// SEM parameters; its patterns are replaced by the ring.
    pub sem: SemConfig,
    /// Seed of the SEM's noise and of the robot's disturbances (the robot's ChaCha8 stream gets the same u64).
    pub seed: u64,
    pub golden_only: bool,
    pub tracker: TrackerConfig,
    pub ring: RingPattern,
    /// The robot; its `initial_position_nm` is replaced by the path's start. Default [`RobotConfig::default`]
    /// (cabling bias, step noise, slips on).
    pub robot: RobotConfig,
    /// The controller; None: [`SquareConfig::controller_config`] derives it from the robot and the tracker.
    pub controller: Option<ControllerConfig>,
    pub path: PathSpec,
    /// Time before path time 0 (ms). Default 10. Range 3 ..= 10000.
    pub lead_in_ms: f64,
    /// Time after the path's end (ms). Default 20. Range 0 ..= 10000.
    pub settle_ms: f64,
    pub drift: Drift,
    pub bc: BcSettings,
    /// Per-axis time alignment of the control error (module docs). Default true.
    pub align_axes: bool,
    /// Place the next pair's lines where the commanded motion takes the pattern ([`Tracker::place`]; module
    /// docs). Default true.
    pub predict_lines: bool,
    /// Per-edge duration: distance to the edge's end point that counts as arrived (nm). Default 150.
    pub corner_tolerance_nm: f64,
    /// Total time: distance to the path's end point that counts as arrived (nm). Default 20.
    pub final_tolerance_nm: f64,
    /// Mid-edge deviation: time excluded either side of each corner (ms). Default 3.
    pub corner_window_ms: f64,
    /// Move the robot and the pattern every this many cycles. Default 4. Range 1 ..= 1000.
    pub motion_every_cycles: u64,
    /// Record the true position every this many cycles. Default 50 (2 us). Range 1 ..= 25000.
    pub trace_every_cycles: u64,
}

impl SquareConfig {
    /// The paper's experiment: 16 um square centred on the 20 um field, 50 ms per edge (320 um/s), the default
    /// robot and drift, RTL in lockstep.
    pub fn new(preset: Preset, seed: u64) -> SquareConfig {
        SquareConfig {
            preset,
            sem: preset.config(),
            seed,
            golden_only: false,
            tracker: TrackerConfig::default(),
            ring: RingPattern::default(),
            robot: RobotConfig::default(),
            controller: None,
            path: PathSpec::Square { origin_nm: None, side_nm: 16_000.0, edge_s: 0.050 },
            lead_in_ms: 10.0,
            settle_ms: 20.0,
            drift: Drift::default(),
            bc: BcSettings::default(),
            align_axes: true,
            predict_lines: true,
            corner_tolerance_nm: 150.0,
            final_tolerance_nm: 20.0,
            corner_window_ms: 3.0,
            motion_every_cycles: 4,
            trace_every_cycles: 50,
        }
    }

    /// Replace the SEM by another preset's.
    pub fn set_preset(&mut self, preset: Preset) {
        self.preset = preset;
        self.sem = preset.config();
    }

    /// Time from a measurement's time stamp (the pair's second result) to the robot acting on the command
    /// computed from it: the firmware's compute time plus the robot's latency (180 us by default).
    pub fn actuation_delay_s(&self) -> f64 {
        self.tracker.compute_cycles as f64 / CLOCK_HZ + self.robot.latency_s
    }

    /// The controller: `controller` if set, else [`ControllerConfig::for_robot`] with the robot's step
    /// length and top frequency, [`SquareConfig::actuation_delay_s`] and the tracker's update period.
    pub fn controller_config(&self) -> ControllerConfig {
        self.controller.unwrap_or_else(|| {
            ControllerConfig::for_robot(
                self.robot.step_length_nm,
                self.robot.max_frequency_hz,
                self.actuation_delay_s(),
                self.tracker.update_period_cycles as f64 / CLOCK_HZ,
            )
        })
    }

    /// Largest |x|, |y| (nm) of a path vertex: half the field less half a scan line and [`FIELD_MARGIN_NM`].
    pub fn vertex_limit_nm(&self) -> f64 {
        self.sem.field_of_view_nm / 2.0 - self.tracker.line_length_nm / 2.0 - FIELD_MARGIN_NM
    }

    /// Simulated time of the whole run (s): lead-in, path, settle.
    pub fn run_s(&self) -> f64 {
        let path_s = match &self.path {
            PathSpec::Square { edge_s, .. } => 4.0 * edge_s,
            PathSpec::Waypoints { waypoints, .. } => waypoints.iter().map(|w| w.1).sum(),
        };
        (self.lead_in_ms + self.settle_ms) * 1e-3 + path_s
    }

    /// Check every setting of the experiment itself (the SEM, tracker, robot and controller validate their own).
    pub fn validate(&self) -> Result<(), ExpError> {
        let lim = self.vertex_limit_nm();
        match &self.path {
            PathSpec::Square { origin_nm, side_nm, edge_s } => {
                if !(side_nm.is_finite() && *side_nm > 0.0) || (origin_nm.is_none() && *side_nm > 2.0 * lim) {
                    return Err(setting(
                        "side_nm",
                        side_nm,
                        format!("> 0 ..= {:.0} nm (a centred square whose scan lines stay in the field)", 2.0 * lim),
                    ));
                }
                if !(edge_s.is_finite() && *edge_s > 0.0 && *edge_s <= 100.0) {
                    return Err(setting("edge_s", edge_s, "> 0 ..= 100 s"));
                }
            }
            PathSpec::Waypoints { waypoints, .. } => {
                if waypoints.is_empty() || waypoints.len() > 10_000 {
                    return Err(setting("waypoints", waypoints.len(), "1 ..= 10000 waypoints"));
                }
                if let Some((i, w)) =
                    waypoints.iter().enumerate().find(|(_, w)| !(w.1.is_finite() && w.1 > 0.0 && w.1 <= 100.0))
                {
                    return Err(setting("waypoints.duration_s", format!("{} (waypoint {i})", w.1), "> 0 ..= 100 s"));
                }
            }
        }
        for (i, v) in self.path.vertices().iter().enumerate() {
            if !(v.0.is_finite() && v.1.is_finite() && v.0.abs() <= lim && v.1.abs() <= lim) {
                return Err(setting(
                    "path",
                    format!("vertex {i} at ({:.1}, {:.1}) nm", v.0, v.1),
                    format!(
                        "every vertex within +-{lim:.0} nm of the field centre (half the {:.0} nm field less half a {:.0} nm scan line and {FIELD_MARGIN_NM:.0} nm)",
                        self.sem.field_of_view_nm, self.tracker.line_length_nm
                    ),
                ));
            }
        }
        if !(self.lead_in_ms.is_finite() && (3.0..=10_000.0).contains(&self.lead_in_ms)) {
            return Err(setting("lead_in_ms", self.lead_in_ms, "3 ..= 10000 ms"));
        }
        if !(self.settle_ms.is_finite() && (0.0..=10_000.0).contains(&self.settle_ms)) {
            return Err(setting("settle_ms", self.settle_ms, "0 ..= 10000 ms"));
        }
        self.drift.validate(self.run_s())?;
        let bc = &self.bc;
        if !(bc.filter > 0.0 && bc.filter <= 1.0) {
            return Err(setting("bc.filter", bc.filter, "0 < filter <= 1"));
        }
        if !(1..=1000).contains(&bc.reference_lines) {
            return Err(setting("bc.reference_lines", bc.reference_lines, "1 ..= 1000 lines"));
        }
        for (field, v) in
            [("corner_tolerance_nm", self.corner_tolerance_nm), ("final_tolerance_nm", self.final_tolerance_nm)]
        {
            if !(v.is_finite() && v > 0.0 && v <= 1e5) {
                return Err(setting(field, v, "> 0 ..= 100000 nm"));
            }
        }
        if !(self.corner_window_ms.is_finite() && (0.0..=1e4).contains(&self.corner_window_ms)) {
            return Err(setting("corner_window_ms", self.corner_window_ms, "0 ..= 10000 ms"));
        }
        if !(1..=1000).contains(&self.motion_every_cycles) {
            return Err(setting("motion_every_cycles", self.motion_every_cycles, "1 ..= 1000"));
        }
        if !(1..=25_000).contains(&self.trace_every_cycles) {
            return Err(setting("trace_every_cycles", self.trace_every_cycles, "1 ..= 25000"));
        }
        Ok(())
    }
}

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

// ----- results -----------------------------------------------------------------------------------------------

/// Max and RMS of a deviation over a set of samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Deviation {
    pub max_nm: f64,
    pub rms_nm: f64,
    pub samples: usize,
}

impl Deviation {
    fn of(v: impl Iterator<Item = f64>) -> Deviation {
        let (mut max, mut sq, mut n) = (0.0f64, 0.0, 0usize);
        for d in v {
            max = max.max(d);
            sq += d * d;
            n += 1;
        }
        if n == 0 {
            return Deviation { max_nm: f64::NAN, rms_nm: f64::NAN, samples: 0 };
        }
        Deviation { max_nm: max, rms_nm: (sq / n as f64).sqrt(), samples: n }
    }
}

/// One segment ("edge") of the path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeStats {
    pub index: usize,
    pub start_nm: (f64, f64),
    pub end_nm: (f64, f64),
    /// Start of the segment (path time, s).
    pub start_s: f64,
    /// The segment's planned duration (s).
    pub planned_s: f64,
    /// From the segment's start until the true position first came within `corner_tolerance_nm` of its end
    /// point (s); None if it never did.
    pub duration_s: Option<f64>,
    /// Closest approach of the true position to the end point, from the segment's start on (nm).
    pub closest_nm: f64,
    /// Deviation of the true position from the polyline while the segment was the set point's.
    pub deviation: Deviation,
}

/// One tracking update with what the loop did with it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeriesPoint {
    /// Path time of the measurement's time stamp (the pair's second result), s.
    pub t_s: f64,
    /// Set point p(t) at the time stamp (nm).
    pub set_point_nm: (f64, f64),
    /// The robot's true position at the time stamp (nm).
    pub true_nm: (f64, f64),
    /// The tracked position (x from the x line, y from the y line; nm).
    pub tracked_nm: (f64, f64),
    /// Path times at which the x and the y line crossed the pattern's centre (their centre of mass, s).
    pub line_t_s: (f64, f64),
    /// Distance of the true position from the polyline (nm).
    pub deviation_nm: f64,
    /// Distance of the tracked position from the polyline (nm).
    pub tracked_deviation_nm: f64,
    /// The controller's error (after the per-axis alignment; nm).
    pub error_nm: (f64, f64),
    /// Tracked minus true position at each line's centre time (nm).
    pub tracking_error_nm: (f64, f64),
    /// Step frequency commanded (Hz) and whether the controller saturated.
    pub frequency_hz: f64,
    pub saturated: bool,
    /// Segment of the path in progress.
    pub segment: usize,
    /// The SEM's effective brightness, contrast and detector gain after this update.
    pub brightness: f64,
    pub contrast: f64,
    pub detector_gain: f64,
    /// The firmware's brightness and contrast settings after this update.
    pub fw_brightness: f64,
    pub fw_contrast: f64,
    /// Mean darkest and brightest pixel of the update's two lines (LSB).
    pub pmin: f64,
    pub pmax: f64,
}

/// A sample of the robot's true motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruePoint {
    /// Path time (s).
    pub t_s: f64,
    pub x_nm: f64,
    pub y_nm: f64,
}

/// A lost pattern.
#[derive(Clone, Debug, PartialEq)]
pub struct LostEvent {
    /// Path time at which the firmware knew (s).
    pub t_s: f64,
    pub reason: String,
    /// The last known (measured) position (nm).
    pub last_known_nm: (f64, f64),
}

/// Brightness/contrast tracking outcome.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BcSummary {
    pub enabled: bool,
    /// d_b, d_d (LSB), once the reference lines were taken.
    pub set_points: Option<(f64, f64)>,
    /// Mean pmax, pmin over the last 20 lines of the run (LSB).
    pub final_pmax: f64,
    pub final_pmin: f64,
    /// (final - set point) / set point, for pmax and pmin.
    pub final_rel_err: (f64, f64),
    /// Largest |pmax - d_b| / d_b and |pmin - d_d| / d_d of the per-update means (two lines) after the
    /// reference lines.
    pub max_rel_err: (f64, f64),
    /// What pmax, pmin would be at the end with the firmware's settings left as they were (law (4) with the
    /// drift at the end applied to the set points).
    pub untracked_final: Option<(f64, f64)>,
    pub lines_fed: u64,
    /// Lines not fed: an extreme on an ADC rail (or no span).
    pub lines_skipped: u64,
    /// The drift at the end (db, dc, gain factor).
    pub drift_at_end: (f64, f64, f64),
    /// The firmware's settings at the end (b, c).
    pub fw_final: (f64, f64),
}

/// Results of the square experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct SquareResult {
    pub path: Path,
    /// Path time 0 in simulated time from reset (s).
    pub path_start_s: f64,
    pub edges: Vec<EdgeStats>,
    /// Deviation of the true position from the polyline, path time 0 .. end + settle (or until lost).
    pub deviation_true: Deviation,
    /// The same excluding `corner_window_ms` around each corner.
    pub deviation_mid_edge: Deviation,
    /// Deviation of the tracked positions from the polyline, same window.
    pub deviation_tracked: Deviation,
    /// |p(t) - true position|, same window.
    pub following_error: Deviation,
    /// Until the true position first came within `final_tolerance_nm` of the end point (s).
    pub total_time_s: Option<f64>,
    /// From when on it stayed within that tolerance until the run's end (s).
    pub settled_time_s: Option<f64>,
    /// Position updates, achieved update rate (Hz, pairs, priming included), target, overruns.
    pub updates: usize,
    pub achieved_rate_hz: f64,
    pub target_rate_hz: f64,
    pub overruns: u64,
    /// Updates whose controller output hit the robot's top speed.
    pub saturated_updates: usize,
    /// Tracking error (tracked - true at the line centres) over the path window: mean and standard
    /// deviation per axis (nm).
    pub tracking_bias_nm: (f64, f64),
    pub tracking_noise_nm: (f64, f64),
    /// The same during the lead-in (robot at rest): the stationary tracking noise.
    pub rest_noise_nm: (f64, f64),
    pub lost: Vec<LostEvent>,
    pub bc: BcSummary,
    pub series: Vec<SeriesPoint>,
    pub trace: Vec<TruePoint>,
    pub robot_steps: u64,
    pub robot_slips: u64,
    /// Line placements clamped so that the next pair's lines stay in the DAC range (a prediction near the
    /// field's edge; the lines are then off the predicted centre by the clamped distance).
    pub placements_clamped: u64,
    /// Line placements the tracker refused (the measured position was used).
    pub placements_refused: u64,
    pub stats: RunStats,
}

impl SquareResult {
    /// The set point at path time `t_s`.
    pub fn set_point(&self, t_s: f64) -> (f64, f64) {
        self.path.set_point(t_s).position_nm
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
struct RawPoint {
    p: SeriesPoint,
    mid_s: [f64; 2],
}

/// Everything the two closures of the loop share.
struct Live<'a> {
    cfg: &'a SquareConfig,
    robot: Robot,
    ctl: TrajectoryController,
    path: Path,
    path_start_s: f64,
    g0: f64,
    /// The firmware's brightness and contrast as applied to the SEM (the drift comes on top).
    b_fw: f64,
    c_fw: f64,
    bc: Option<BrightnessContrastTracker>,
    reference: Vec<(f64, f64)>,
    lines_fed: u64,
    lines_skipped: u64,
    pending: VecDeque<Pending>,
    /// Velocity (nm/s) of the command in effect until the next one acts (for the line placement).
    d_prev: (f64, f64),
    stopped: bool,
    stop_at: Option<u64>,
    lost: Vec<LostEvent>,
    last_known: (f64, f64),
    placements_clamped: u64,
    placements_refused: u64,
    raw: Vec<RawPoint>,
    trace: Vec<TruePoint>,
    /// Every fed line's (path time, pmax, pmin).
    lines: Vec<(f64, f64, f64)>,
    error: Option<SquareError>,
}

fn cyc_s(c: u64) -> f64 {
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

/// Linear interpolation of the true trace at path time `t`.
fn true_at(trace: &[TruePoint], t: f64) -> Option<(f64, f64)> {
    let i = trace.partition_point(|p| p.t_s < t);
    if i == 0 || i >= trace.len() {
        return None;
    }
    let (a, b) = (trace[i - 1], trace[i]);
    let w = if b.t_s > a.t_s { (t - a.t_s) / (b.t_s - a.t_s) } else { 0.0 };
    Some((a.x_nm + w * (b.x_nm - a.x_nm), a.y_nm + w * (b.y_nm - a.y_nm)))
}

fn summarise(
    cfg: &SquareConfig,
    live: Live<'_>,
    fw: scan_firmware::TrackerStats,
    stats: RunStats,
    end_cycle: u64,
) -> SquareResult {
    let path = live.path.clone();
    let trace = live.trace;
    let dist = |x: f64, y: f64| path.distance_to_polyline_nm((x, y));
    let path_end = path.duration_s();
    let window_end = path_end + cfg.settle_ms * 1e-3;
    let in_window = |t: f64| (0.0..=window_end).contains(&t);
    let series: Vec<SeriesPoint> = live
        .raw
        .into_iter()
        .map(|r| {
            let mut p = r.p;
            if let (Some(tx), Some(ty)) = (true_at(&trace, r.mid_s[0]), true_at(&trace, r.mid_s[1])) {
                p.tracking_error_nm = (p.tracked_nm.0 - tx.0, p.tracked_nm.1 - ty.1);
            }
            p
        })
        .collect();
    let deviation_true = Deviation::of(trace.iter().filter(|p| in_window(p.t_s)).map(|p| dist(p.x_nm, p.y_nm)));
    let w = cfg.corner_window_ms * 1e-3;
    let mid_edge = |t: f64| {
        path.segments().iter().enumerate().any(|(i, s)| {
            let t0 = path.segment_start_s(i);
            s.length_nm() > 0.0 && t > t0 + w && t < t0 + s.duration_s - w
        })
    };
    let deviation_mid_edge =
        Deviation::of(trace.iter().filter(|p| in_window(p.t_s) && mid_edge(p.t_s)).map(|p| dist(p.x_nm, p.y_nm)));
    let deviation_tracked = Deviation::of(series.iter().filter(|p| in_window(p.t_s)).map(|p| p.tracked_deviation_nm));
    let following_error = Deviation::of(trace.iter().filter(|p| in_window(p.t_s)).map(|p| {
        let s = path.set_point(p.t_s).position_nm;
        (p.x_nm - s.0).hypot(p.y_nm - s.1)
    }));
    let near = |p: &TruePoint, q: (f64, f64)| (p.x_nm - q.0).hypot(p.y_nm - q.1);
    let edges: Vec<EdgeStats> = path
        .segments()
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let t0 = path.segment_start_s(i);
            let after: Vec<&TruePoint> = trace.iter().filter(|p| p.t_s >= t0).collect();
            let duration_s = after.iter().find(|p| near(p, s.end_nm) <= cfg.corner_tolerance_nm).map(|p| p.t_s - t0);
            let closest_nm = after.iter().map(|p| near(p, s.end_nm)).fold(f64::NAN, f64::min);
            let seg_end = t0 + s.duration_s;
            let deviation = Deviation::of(
                trace.iter().filter(|p| p.t_s >= t0 && p.t_s < seg_end && p.t_s >= 0.0).map(|p| dist(p.x_nm, p.y_nm)),
            );
            EdgeStats {
                index: i,
                start_nm: s.start_nm,
                end_nm: s.end_nm,
                start_s: t0,
                planned_s: s.duration_s,
                duration_s,
                closest_nm,
                deviation,
            }
        })
        .collect();
    let last = path.segments().len() - 1;
    let goal = path.segments()[last].end_nm;
    let t_last = path.segment_start_s(last);
    let total_time_s = trace.iter().find(|p| p.t_s >= t_last && near(p, goal) <= cfg.final_tolerance_nm).map(|p| p.t_s);
    let settled_time_s = total_time_s.and_then(|_| {
        let outside = trace.iter().rposition(|p| near(p, goal) > cfg.final_tolerance_nm);
        match outside {
            None => trace.first().map(|p| p.t_s),
            Some(i) if i + 1 < trace.len() && trace[i + 1].t_s >= t_last => Some(trace[i + 1].t_s),
            _ => None,
        }
    });
    let moving: Vec<&SeriesPoint> =
        series.iter().filter(|p| in_window(p.t_s) && p.tracking_error_nm.0.is_finite()).collect();
    let rest: Vec<&SeriesPoint> = series.iter().filter(|p| p.t_s < 0.0 && p.tracking_error_nm.0.is_finite()).collect();
    let ms = |v: &[&SeriesPoint], y: bool| {
        mean_std(&v.iter().map(|p| if y { p.tracking_error_nm.1 } else { p.tracking_error_nm.0 }).collect::<Vec<_>>())
    };
    let ((bx, sx), (by, sy)) = (ms(&moving, false), ms(&moving, true));
    let ((_, rx), (_, ry)) = (ms(&rest, false), ms(&rest, true));
    // Brightness/contrast.
    let set_points = live.bc.as_ref().map(|b| (b.config().desired_bright, b.config().desired_dark));
    let tail = &live.lines[live.lines.len().saturating_sub(20)..];
    let tn = tail.len().max(1) as f64;
    let (final_pmax, final_pmin) = if tail.is_empty() {
        (f64::NAN, f64::NAN)
    } else {
        (tail.iter().map(|l| l.1).sum::<f64>() / tn, tail.iter().map(|l| l.2).sum::<f64>() / tn)
    };
    let end_t = cyc_s(end_cycle) - live.path_start_s;
    let drift_at_end = cfg.drift.at(end_t);
    let (b0, c0) = (cfg.sem.brightness, cfg.sem.contrast);
    let (final_rel_err, max_rel_err, untracked_final) = match set_points {
        Some((d_b, d_d)) => {
            let first_tracked = live.lines.first().map_or(f64::INFINITY, |l| l.0);
            let mx = series.iter().filter(|p| p.t_s >= first_tracked).fold((0.0f64, 0.0f64), |m, p| {
                (m.0.max(((p.pmax - d_b) / d_b).abs()), m.1.max(((p.pmin - d_d) / d_d).abs()))
            });
            // Law (4) with the firmware's settings as at the reference: p = s G + off, scaled by the drift.
            let off0 = scan_control::law4::pixel(0.0, b0, c0);
            let (db, dc, gf) = drift_at_end;
            let open = |d: f64| {
                let off = scan_control::law4::pixel(0.0, (b0 + db).clamp(0.0, 1.0), c0);
                (d - off0) * gf * (scan_control::law4::K1 * ((c0 + dc).clamp(0.0, 1.0) - c0)).exp() + off
            };
            (((final_pmax - d_b) / d_b, (final_pmin - d_d) / d_d), mx, Some((open(d_b), open(d_d))))
        }
        None => ((f64::NAN, f64::NAN), (f64::NAN, f64::NAN), None),
    };
    let bc = BcSummary {
        enabled: cfg.bc.enabled,
        set_points,
        final_pmax,
        final_pmin,
        final_rel_err,
        max_rel_err,
        untracked_final,
        lines_fed: live.lines_fed,
        lines_skipped: live.lines_skipped,
        drift_at_end,
        fw_final: (live.b_fw, live.c_fw),
    };
    let rs = live.robot.stats();
    SquareResult {
        path_start_s: live.path_start_s,
        edges,
        deviation_true,
        deviation_mid_edge,
        deviation_tracked,
        following_error,
        total_time_s,
        settled_time_s,
        updates: series.len(),
        achieved_rate_hz: fw.achieved_rate_hz().unwrap_or(f64::NAN),
        target_rate_hz: cfg.tracker.target_rate_hz(),
        overruns: fw.overruns,
        saturated_updates: series.iter().filter(|p| p.saturated).count(),
        tracking_bias_nm: (bx, by),
        tracking_noise_nm: (sx, sy),
        rest_noise_nm: (rx, ry),
        lost: live.lost,
        bc,
        series,
        trace,
        robot_steps: rs.steps,
        robot_slips: rs.slips,
        placements_clamped: live.placements_clamped,
        placements_refused: live.placements_refused,
        stats,
        path,
    }
}

// ----- scenario files ----------------------------------------------------------------------------------------

/// A number for a message: at most 6 decimals, trailing zeros dropped (16.2, not 16.200000000000003).
fn short(v: f64) -> String {
    if !v.is_finite() {
        return v.to_string();
    }
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// A scenario file that could not be used: names the source, and the key with its allowed range where a value
/// was wrong.
#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioError {
    /// TOML syntax, an unknown key, or a value of the wrong type: the TOML parser's message (with line and
    /// column).
    Parse { source: String, message: String },
    /// A value out of its range.
    Value { source: String, key: String, value: String, allowed: String },
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ScenarioError::Parse { source, message } => write!(f, "scenario {source}: {}", message.trim_end()),
            ScenarioError::Value { source, key, value, allowed } => {
                write!(f, "scenario {source}: `{key}` = {value}: allowed {allowed}")
            }
        }
    }
}

impl std::error::Error for ScenarioError {}

/// What a scenario says about itself.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScenarioInfo {
    pub name: Option<String>,
    pub description: Option<String>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Option<String>,
    description: Option<String>,
    preset: Option<String>,
    seed: Option<u64>,
    golden_only: Option<bool>,
    lead_in_ms: Option<f64>,
    settle_ms: Option<f64>,
    corner_tolerance_nm: Option<f64>,
    final_tolerance_nm: Option<f64>,
    align_axes: Option<bool>,
    predict_lines: Option<bool>,
    square: Option<ScSquare>,
    path: Option<ScPath>,
    drift: Option<ScDrift>,
    robot: Option<ScRobot>,
    brightness_contrast: Option<ScBc>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScSquare {
    side_um: Option<f64>,
    edge_ms: Option<f64>,
    origin_um: Option<[f64; 2]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScPath {
    start_um: [f64; 2],
    waypoints: Vec<ScWaypoint>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScWaypoint {
    to_um: [f64; 2],
    ms: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScDrift {
    enabled: Option<bool>,
    brightness_per_s: Option<f64>,
    contrast_per_s: Option<f64>,
    gain_per_s: Option<f64>,
    gain_sine_amplitude: Option<f64>,
    gain_sine_period_s: Option<f64>,
    step_at_ms: Option<f64>,
    step_brightness: Option<f64>,
    step_contrast: Option<f64>,
    step_gain_factor: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScRobot {
    ideal: Option<bool>,
    step_length_nm: Option<f64>,
    max_frequency_hz: Option<f64>,
    latency_us: Option<f64>,
    step_noise_rel: Option<f64>,
    cable_bias_nm_per_step: Option<[f64; 2]>,
    slip_probability_per_step: Option<f64>,
    slip_max_nm: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScBc {
    enabled: Option<bool>,
    filter: Option<f64>,
    reference_lines: Option<u32>,
}

impl SquareConfig {
    /// The configuration a TOML scenario describes; `source` names it in errors (e.g. the file name). Every
    /// key is optional; missing ones keep the values of [`SquareConfig::new`]`(preset, 1)`. Keys (units in the
    /// names):
    ///
    /// ```toml
    /// name = "..."; description = "..."
    /// preset = "tungsten"          # tungsten | noisy | clean
    /// seed = 1
    /// golden_only = false
    /// lead_in_ms = 10.0            # 3 ..= 10000
    /// settle_ms = 20.0             # 0 ..= 10000
    /// corner_tolerance_nm = 150.0  # per-edge duration; final_tolerance_nm = 20.0 for the total time
    /// align_axes = true; predict_lines = true
    /// [square]                     # either [square] ...
    /// side_um = 16.0               # > 0, the square and its scan lines inside the field
    /// edge_ms = 50.0               # > 0 ..= 100000
    /// origin_um = [-8.0, -8.0]     # first corner; default: centred
    /// [path]                       # ... or [path] with waypoints (not both)
    /// start_um = [-6.0, -6.0]
    /// waypoints = [{ to_um = [6.0, -6.0], ms = 40.0 }, ...]
    /// [drift]                      # enabled = false: none; else Drift's fields (defaults: Drift::default)
    /// brightness_per_s = 0.04; contrast_per_s = -0.02; gain_per_s = 0.0
    /// gain_sine_amplitude = 0.05; gain_sine_period_s = 0.4
    /// step_at_ms = 20.0; step_brightness = 0.02; step_contrast = -0.01; step_gain_factor = 1.0
    /// [robot]                      # ideal = true starts from RobotConfig::ideal()
    /// step_length_nm = 100.0; max_frequency_hz = 5000.0; latency_us = 80.0; step_noise_rel = 0.1
    /// cable_bias_nm_per_step = [3.0, -4.0]; slip_probability_per_step = 0.001; slip_max_nm = 40.0
    /// [brightness_contrast]
    /// enabled = true; filter = 0.05; reference_lines = 10
    /// ```
    pub fn from_scenario(text: &str, source: &str) -> Result<(SquareConfig, ScenarioInfo), ScenarioError> {
        let src = source.to_string();
        let f: ScenarioFile =
            toml::from_str(text).map_err(|e| ScenarioError::Parse { source: src.clone(), message: e.to_string() })?;
        let bad = |key: &str, value: String, allowed: String| ScenarioError::Value {
            source: src.clone(),
            key: key.to_string(),
            value,
            allowed,
        };
        let num = |key: &str, v: f64, lo: f64, hi: f64, lo_open: bool| -> Result<f64, ScenarioError> {
            let ok = v.is_finite() && (if lo_open { v > lo } else { v >= lo }) && v <= hi;
            if ok {
                Ok(v)
            } else {
                Err(bad(
                    key,
                    short(v),
                    format!("{} {} v ..= {}", short(lo), if lo_open { "<" } else { "<=" }, short(hi)),
                ))
            }
        };
        let preset = match &f.preset {
            Some(p) => p
                .parse::<Preset>()
                .map_err(|_| bad("preset", format!("\"{p}\""), "\"tungsten\", \"noisy\" or \"clean\"".into()))?,
            None => Preset::Tungsten,
        };
        let mut cfg = SquareConfig::new(preset, f.seed.unwrap_or(1));
        if let Some(g) = f.golden_only {
            cfg.golden_only = g;
        }
        if let Some(v) = f.lead_in_ms {
            cfg.lead_in_ms = num("lead_in_ms", v, 3.0, 10_000.0, false)?;
        }
        if let Some(v) = f.settle_ms {
            cfg.settle_ms = num("settle_ms", v, 0.0, 10_000.0, false)?;
        }
        if let Some(v) = f.corner_tolerance_nm {
            cfg.corner_tolerance_nm = num("corner_tolerance_nm", v, 0.0, 1e5, true)?;
        }
        if let Some(v) = f.final_tolerance_nm {
            cfg.final_tolerance_nm = num("final_tolerance_nm", v, 0.0, 1e5, true)?;
        }
        if let Some(a) = f.align_axes {
            cfg.align_axes = a;
        }
        if let Some(a) = f.predict_lines {
            cfg.predict_lines = a;
        }
        let lim_um = cfg.vertex_limit_nm() / 1000.0;
        let inside = |key: String, p: [f64; 2]| -> Result<(f64, f64), ScenarioError> {
            if p.iter().all(|v| v.is_finite() && v.abs() <= lim_um) {
                Ok((p[0] * 1000.0, p[1] * 1000.0))
            } else {
                Err(bad(
                    &key,
                    format!("[{}, {}]", p[0], p[1]),
                    format!(
                        "each coordinate within +-{} um (the field less half a scan line and {FIELD_MARGIN_NM} nm)",
                        short(lim_um)
                    ),
                ))
            }
        };
        match (f.square, f.path) {
            (Some(_), Some(_)) => {
                return Err(bad(
                    "path",
                    "given together with [square]".into(),
                    "either [square] or [path], not both".into(),
                ))
            }
            (Some(s), None) => {
                let side_um = s.side_um.unwrap_or(16.0);
                num("square.side_um", side_um, 0.0, 2.0 * lim_um, true)?;
                let edge_ms = num("square.edge_ms", s.edge_ms.unwrap_or(50.0), 0.0, 100_000.0, true)?;
                let origin_nm = match s.origin_um {
                    Some(o) => {
                        let o_nm = inside("square.origin_um".into(), o)?;
                        inside("square.origin_um + side_um".into(), [o[0] + side_um, o[1] + side_um])?;
                        Some(o_nm)
                    }
                    None => None,
                };
                cfg.path = PathSpec::Square { origin_nm, side_nm: side_um * 1000.0, edge_s: edge_ms * 1e-3 };
            }
            (None, Some(p)) => {
                let start_nm = inside("path.start_um".into(), p.start_um)?;
                if p.waypoints.is_empty() || p.waypoints.len() > 10_000 {
                    return Err(bad(
                        "path.waypoints",
                        format!("{} waypoints", p.waypoints.len()),
                        "1 ..= 10000 waypoints".into(),
                    ));
                }
                let mut wps = Vec::with_capacity(p.waypoints.len());
                for (i, w) in p.waypoints.iter().enumerate() {
                    let to = inside(format!("path.waypoints[{i}].to_um"), w.to_um)?;
                    let ms = num(&format!("path.waypoints[{i}].ms"), w.ms, 0.0, 100_000.0, true)?;
                    wps.push((to, ms * 1e-3));
                }
                cfg.path = PathSpec::Waypoints { start_nm, waypoints: wps };
            }
            (None, None) => {}
        }
        if let Some(d) = f.drift {
            if d.enabled == Some(false) {
                cfg.drift = Drift::none();
            }
            let dr = &mut cfg.drift;
            if let Some(v) = d.brightness_per_s {
                dr.brightness_per_s = num("drift.brightness_per_s", v, -1.0, 1.0, false)?;
            }
            if let Some(v) = d.contrast_per_s {
                dr.contrast_per_s = num("drift.contrast_per_s", v, -1.0, 1.0, false)?;
            }
            if let Some(v) = d.gain_per_s {
                dr.gain_per_s = num("drift.gain_per_s", v, -1.0, 1.0, false)?;
            }
            if let Some(v) = d.gain_sine_amplitude {
                dr.gain_sine_amplitude = num("drift.gain_sine_amplitude", v, 0.0, 0.5, false)?;
            }
            if let Some(v) = d.gain_sine_period_s {
                dr.gain_sine_period_s = num("drift.gain_sine_period_s", v, 0.0, 1e4, true)?;
            }
            let any_step = d.step_brightness.is_some() || d.step_contrast.is_some() || d.step_gain_factor.is_some();
            match (d.step_at_ms, any_step) {
                (Some(at), _) => {
                    dr.step = Some(DriftStep {
                        at_s: num("drift.step_at_ms", at, 0.0, 1e8, false)? * 1e-3,
                        brightness: num("drift.step_brightness", d.step_brightness.unwrap_or(0.0), -1.0, 1.0, false)?,
                        contrast: num("drift.step_contrast", d.step_contrast.unwrap_or(0.0), -1.0, 1.0, false)?,
                        gain_factor: num(
                            "drift.step_gain_factor",
                            d.step_gain_factor.unwrap_or(1.0),
                            0.1,
                            10.0,
                            false,
                        )?,
                    })
                }
                (None, true) => {
                    return Err(bad(
                        "drift.step_at_ms",
                        "missing".into(),
                        "a path time >= 0 ms when a step_* key is given".into(),
                    ))
                }
                (None, false) => {}
            }
        }
        if let Some(r) = f.robot {
            if r.ideal == Some(true) {
                cfg.robot = RobotConfig::ideal();
            }
            let rb = &mut cfg.robot;
            if let Some(v) = r.step_length_nm {
                rb.step_length_nm = num("robot.step_length_nm", v, 0.0, 1e6, true)?;
            }
            if let Some(v) = r.max_frequency_hz {
                rb.max_frequency_hz = num("robot.max_frequency_hz", v, 0.0, 1e6, true)?;
            }
            if let Some(v) = r.latency_us {
                rb.latency_s = num("robot.latency_us", v, 0.0, 1e6, false)? * 1e-6;
            }
            if let Some(v) = r.step_noise_rel {
                rb.step_noise_rel = num("robot.step_noise_rel", v, 0.0, 1.0, false)?;
            }
            if let Some(v) = r.cable_bias_nm_per_step {
                for (k, x) in v.iter().enumerate() {
                    num(&format!("robot.cable_bias_nm_per_step[{k}]"), *x, -1e4, 1e4, false)?;
                }
                rb.cable_bias_nm_per_step = v;
            }
            if let Some(v) = r.slip_probability_per_step {
                rb.slip_probability_per_step = num("robot.slip_probability_per_step", v, 0.0, 1.0, false)?;
            }
            if let Some(v) = r.slip_max_nm {
                rb.slip_max_nm = num("robot.slip_max_nm", v, 0.0, 1e5, false)?;
            }
        }
        if let Some(b) = f.brightness_contrast {
            if let Some(e) = b.enabled {
                cfg.bc.enabled = e;
            }
            if let Some(v) = b.filter {
                cfg.bc.filter = num("brightness_contrast.filter", v, 0.0, 1.0, true)?;
            }
            if let Some(v) = b.reference_lines {
                if !(1..=1000).contains(&v) {
                    return Err(bad("brightness_contrast.reference_lines", v.to_string(), "1 ..= 1000 lines".into()));
                }
                cfg.bc.reference_lines = v;
            }
        }
        // Whatever the keys could not check alone (e.g. the drift's gain over the run's length).
        cfg.validate().map_err(|e| match e {
            ExpError::Setting { field, value, allowed } => bad(field, value, allowed),
            e => ScenarioError::Parse { source: src.clone(), message: e.to_string() },
        })?;
        Ok((cfg, ScenarioInfo { name: f.name, description: f.description }))
    }
}
