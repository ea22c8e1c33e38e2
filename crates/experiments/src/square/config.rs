//! The experiment's settings: the path, the SEM's drift, brightness/contrast tracking, and their validation.

use nanorobot::RobotConfig;
use scan_control::{ControlError, ControllerConfig, Path};
use scan_firmware::{TrackerConfig, CLOCK_HZ};
use sem_sim::{RingPattern, SemConfig};

use super::FIELD_MARGIN_NM;
use scan_firmware::acquire::AcquireConfig;

use crate::rig::{setting, ExpError, Preset};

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
    /// Position estimator (default: the refined one, SPEC section 14; `Cog` for the CoG alone).
    pub estimator: crate::refine::Estimator,
    pub golden_only: bool,
    pub tracker: TrackerConfig,
    pub ring: RingPattern,
    /// The robot; its `initial_position_nm` is replaced by the path's start. Default [`RobotConfig::default`]
    /// (cabling bias, step noise, slips on).
    pub robot: RobotConfig,
    /// The controller; None: [`SquareConfig::controller_config`] derives it from the robot and the tracker
    /// for [`SquareConfig::control`].
    pub controller: Option<ControllerConfig>,
    /// Which control law `controller_config` derives (ignored when `controller` is set). Default
    /// [`ControlLaw::Compensated`].
    pub control: ControlLaw,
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
    /// Where the ring is at the start. Default [`Init::Truth`] (the paper's run as before).
    pub init: Init,
    /// A forced slip of the robot during the run (None: none).
    pub slip: Option<Slip>,
    /// After a lost pattern, recover by images and resume the trajectory ([`Init::Image`] runs only; with
    /// [`Init::Truth`] there is no scene to image and a loss ends the run as before). Default true.
    pub recover: bool,
    /// At most this many recoveries per run. Default 10. Range 0 ..= 1000.
    pub max_recoveries: u32,
    /// How positions reach the robot controller (issue 13). Default [`Link::Direct`].
    pub link: Link,
}

/// The control law of [`SquareConfig::controller_config`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ControlLaw {
    /// [`ControllerConfig::for_robot`]: prediction (latency compensation), knot commands, integral while
    /// moving, amplitude step law, poles at z = 0.5 (crate `scan-control`).
    #[default]
    Compensated,
    /// [`ControllerConfig::uncompensated`]: the PID (10) on the measured error with the mean-velocity
    /// feedforward, full-amplitude steps at f = Kf |d| (14), poles at z = 0.7 (the loop before issue 11).
    Paper,
}

impl ControlLaw {
    /// `compensated` or `paper`.
    pub fn name(self) -> &'static str {
        match self {
            ControlLaw::Compensated => "compensated",
            ControlLaw::Paper => "paper",
        }
    }
}

/// How the firmware's positions reach the robot controller.
#[derive(Clone, Debug, PartialEq)]
pub enum Link {
    /// As Rust values, at the cycle the firmware has them (the run before issue 13).
    Direct,
    /// Over CAN (crates/can-bus): a position frame per update, queued in the node when ready, applied when the
    /// controller's receiver accepted it. `rtl`: the RTL node in lockstep with the golden model (else the golden
    /// model alone); `timing`: the node's bit timing (default 1 Mbit/s at 25 MHz); `faults` on the bus.
    Can { rtl: bool, timing: can_bus::BitTiming, faults: can_bus::Faults },
}

impl Link {
    /// CAN at 1 Mbit/s, a clean bus, the golden node (`rtl` false) or the RTL in lockstep.
    pub fn can(rtl: bool) -> Link {
        Link::Can { rtl, timing: can_bus::BitTiming::default(), faults: can_bus::Faults::default() }
    }

    /// The name `--link` takes.
    pub fn name(&self) -> &'static str {
        match self {
            Link::Direct => "direct",
            Link::Can { .. } => "can",
        }
    }
}

/// How the loop knows where the ring is at the start.
#[derive(Clone, Debug, PartialEq)]
pub enum Init {
    /// From the truth: the ring alone on the specimen at the path's start, the tracker started there.
    Truth,
    /// From images (paper Section III-C): the work cell ([`sem_sim::SceneConfig::workcell`]) with the tool's
    /// reference point at `start_nm` (stage; None: random from the seed, [`crate::acquire::start_pose`] within
    /// 50 um of the working range's edge), the
    /// firmware's [`scan_firmware::acquire::Acquisition`] finds the tool at low magnification and zooms onto its
    /// first ring, centring the tracking view so that the ring appears at the path's start; the robot carries the
    /// tool. `acq.target_field_nm` is set to the path's start at run time.
    Image { acq: Box<AcquireConfig>, start_nm: Option<(f64, f64)> },
}

impl Init {
    pub fn name(&self) -> &'static str {
        match self {
            Init::Truth => "truth",
            Init::Image { .. } => "image",
        }
    }

    /// Image initialisation with the firmware's default indirect acquisition.
    pub fn image() -> Init {
        Init::Image { acq: Box::new(AcquireConfig::indirect()), start_nm: None }
    }
}

/// A sudden displacement of the robot (a stick-slip "slip" far larger than the model's random ones), at path
/// time `at_s`: from then on the true position is the robot model's plus (`dx_nm`, `dy_nm`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slip {
    pub at_s: f64,
    pub dx_nm: f64,
    pub dy_nm: f64,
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
            estimator: crate::refine::Estimator::default(),
            tracker: TrackerConfig::default(),
            ring: RingPattern::default(),
            robot: RobotConfig::default(),
            controller: None,
            control: ControlLaw::Compensated,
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
            init: Init::Truth,
            slip: None,
            recover: true,
            max_recoveries: 10,
            link: Link::Direct,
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
        let link = match &self.link {
            Link::Direct => 0.0,
            // The controller knows its link: a position frame's nominal time on the bus (SOF to acceptance).
            Link::Can { timing, .. } => can_bus::link::nominal_frame_s(timing, CLOCK_HZ),
        };
        self.tracker.compute_cycles as f64 / CLOCK_HZ + self.robot.latency_s + link
    }

    /// The controller: `controller` if set, else [`ControllerConfig::for_robot`] with the robot's step
    /// length and top frequency, [`SquareConfig::actuation_delay_s`] and the tracker's update period.
    pub fn controller_config(&self) -> ControllerConfig {
        self.controller.unwrap_or_else(|| {
            let mut c = ControllerConfig::for_robot(
                self.robot.step_length_nm,
                self.robot.max_frequency_hz,
                self.actuation_delay_s(),
                self.tracker.update_period_cycles as f64 / CLOCK_HZ,
            );
            if self.control == ControlLaw::Paper {
                c = ControllerConfig::uncompensated(
                    self.robot.step_length_nm,
                    self.robot.max_frequency_hz,
                    self.actuation_delay_s(),
                    self.tracker.update_period_cycles as f64 / CLOCK_HZ,
                );
            }
            c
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
        if let Some(sl) = self.slip {
            if !(sl.at_s.is_finite() && sl.at_s >= 0.0) {
                return Err(setting("slip.at_ms", sl.at_s * 1e3, ">= 0 ms (path time)"));
            }
            for (f, v) in [("slip.dx_um", sl.dx_nm), ("slip.dy_um", sl.dy_nm)] {
                if !(v.is_finite() && v.abs() <= 20_000.0) {
                    return Err(setting(f, v / 1000.0, "-20 ..= 20 um"));
                }
            }
        }
        if let Link::Can { timing, .. } = &self.link {
            if let Err(e) = timing.validate() {
                return Err(setting("link.can.timing", format!("{timing:?}"), e.to_string()));
            }
        }
        if self.max_recoveries > 1000 {
            return Err(setting("max_recoveries", self.max_recoveries, "0 ..= 1000"));
        }
        if let Init::Image { acq, start_nm } = &self.init {
            acq.validate().map_err(|e| ExpError::Acquire(e.into()))?;
            let field = acq.track_fov_um * 1000.0;
            if (field - self.sem.field_of_view_nm).abs() > 1e-6 {
                return Err(setting(
                    "init.track_fov_um",
                    acq.track_fov_um,
                    format!("the tracking field the path is planned in, {} um", self.sem.field_of_view_nm / 1000.0),
                ));
            }
            if let Some((x, y)) = start_nm {
                let half = sem_sim::SceneConfig::workcell().half_range_nm();
                for (f, v) in [("init.start_um.x", *x), ("init.start_um.y", *y)] {
                    if !(v.is_finite() && v.abs() <= half) {
                        return Err(setting(
                            f,
                            v / 1000.0,
                            format!("-{} ..= {} um (the working range)", half / 1000.0, half / 1000.0),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The SEM of an [`Init::Image`] run: the preset's with the default work cell, in the tracking field at the
    /// stage origin (the firmware's acquisition changes the view).
    pub fn scene_sem(&self) -> SemConfig {
        let sc = self.sem.clone().with_scene(sem_sim::SceneConfig::workcell());
        SemConfig { field_of_view_nm: self.sem.field_of_view_nm, ..sc }
    }
}
