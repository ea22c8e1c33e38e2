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

mod config;
mod run;
mod scenario;
mod scoring;

pub use config::{BcSettings, ControlLaw, Drift, DriftStep, Init, Link, PathSpec, Slip, SquareConfig};
pub use run::{run, run_observed, NoObserver, SquareError, SquareObserver};
pub use scenario::{ScenarioError, ScenarioInfo};
pub use scoring::{
    BcSummary, Deviation, EdgeStats, InitReport, LostEvent, Recovery, SeriesPoint, SquareResult, TruePoint,
};

/// How long the loop goes on after a lost pattern (ms): the robot's stop (80 us latency) is in the trace.
pub const LOST_GRACE_MS: f64 = 5.0;

/// Margin (nm) beyond half a scan line that every path vertex must keep from the field's edge, for the
/// deviation from the path (the tracker loses a pattern whose next line would leave the DAC range).
pub const FIELD_MARGIN_NM: f64 = 100.0;
