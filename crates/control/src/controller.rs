//! The trajectory controller: path set point, PID (10), direction (11)-(13), step frequency (14).

use crate::direction::{direction_from_control, step_frequency_hz};
use crate::pid::{norm, Pid, PidConfig, PidGains};
use crate::{ControlError, Path};

/// Controller parameters. [`ControllerConfig::default`] is [`ControllerConfig::for_robot`] for the default
/// robot of crate `nanorobot` (100 nm steps, 5 kHz, 80 us latency) at 1 kHz tracking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    /// The PID (gains in 1/s, 1/s^2 and 1; output in nm/s, limited to the robot's top speed).
    pub pid: PidConfig,
    /// Kf of (14), Hz per nm/s. Range: > 0.
    pub kf_hz_per_nm_s: f64,
    /// Upper limit of the step frequency, Hz. Range: > 0.
    pub max_frequency_hz: f64,
    /// Add the set point's velocity to the PID output (see the crate docs). `false` is the paper's plain (10).
    pub velocity_feedforward: bool,
    /// Time from a tracking result's time stamp to the robot acting on the command computed from it, s: the
    /// feedforward looks ahead by this much. Range: >= 0.
    pub actuation_delay_s: f64,
    /// Dead band, nm: while the set point stands still and |e| <= this, the controller asks for f = 0 and does
    /// not integrate (no dithering around a reached target). 0 disables it. Range: >= 0.
    pub dead_band_nm: f64,
}

impl ControllerConfig {
    /// The documented defaults, derived from the robot and the update period T:
    ///
    /// * Kf = 1/L (robot speed L f = |d|), output limit L f_max (the robot's top speed);
    /// * gains [`PidGains::double_pole`]`(0.7, T)`: kp = 0.51/T, ki = 0.09/T^2, kd = 0;
    /// * anti-windup: conditional integration on, |ki integral| <= L f_max;
    /// * dt of the first iteration T, longest dt 10 T;
    /// * feedforward on, looking ahead by `actuation_delay_s`;
    /// * dead band 5 nm (half the paper's 10 nm positioning accuracy).
    pub fn for_robot(
        step_length_nm: f64,
        max_frequency_hz: f64,
        actuation_delay_s: f64,
        update_period_s: f64,
    ) -> ControllerConfig {
        let v_max = step_length_nm * max_frequency_hz;
        ControllerConfig {
            pid: PidConfig {
                gains: PidGains::double_pole(0.7, update_period_s),
                output_limit: v_max,
                conditional_integration: true,
                integral_limit: v_max,
                nominal_period_s: update_period_s,
                max_period_s: 10.0 * update_period_s,
            },
            kf_hz_per_nm_s: 1.0 / step_length_nm,
            max_frequency_hz,
            velocity_feedforward: true,
            actuation_delay_s,
            dead_band_nm: 5.0,
        }
    }

    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), ControlError> {
        self.pid.validate()?;
        let checks = [
            ("kf_hz_per_nm_s", self.kf_hz_per_nm_s, self.kf_hz_per_nm_s > 0.0, "> 0 Hz per nm/s (finite)"),
            ("max_frequency_hz", self.max_frequency_hz, self.max_frequency_hz > 0.0, "> 0 Hz (finite)"),
            ("actuation_delay_s", self.actuation_delay_s, self.actuation_delay_s >= 0.0, ">= 0 s (finite)"),
            ("dead_band_nm", self.dead_band_nm, self.dead_band_nm >= 0.0, ">= 0 nm (finite)"),
        ];
        for (field, value, ok, range) in checks {
            if !(value.is_finite() && ok) {
                return Err(ControlError::OutOfRange { field, value, range });
            }
        }
        Ok(())
    }
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig::for_robot(100.0, 5000.0, 80e-6, 1e-3)
    }
}

/// What the robot controller should apply: unit direction (px, py) and step frequency, at full amplitude
/// (the paper: "the robot moves with the maximum step length into the direction given by px and py").
/// For crate `nanorobot`: `ActuationCommand::from_direction(px, py, frequency_hz, amplitude)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuationRequest {
    /// x component of the unit direction, (12).
    pub px: f64,
    /// y component of the unit direction, (13).
    pub py: f64,
    /// Step frequency, Hz, (14), in 0 ..= `max_frequency_hz`.
    pub frequency_hz: f64,
    /// Gain K of (8): always 1 (full amplitude).
    pub amplitude: f64,
}

/// One control iteration: the request plus what it was computed from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// The actuation to apply.
    pub request: ActuationRequest,
    /// p(t) at the measurement's time, nm.
    pub set_point_nm: (f64, f64),
    /// e = p(t) - measured, nm.
    pub error_nm: (f64, f64),
    /// The control vector d after the output limit, nm/s (zero in the dead band).
    pub control_nm_per_s: (f64, f64),
    /// The feedforward part of d, nm/s (zero when disabled).
    pub feedforward_nm_per_s: (f64, f64),
    /// Index of the path segment in progress.
    pub segment: usize,
    /// Whether the path time is past the last segment's end.
    pub path_finished: bool,
    /// Whether the output was limited (speed demand above the robot's top speed).
    pub saturated: bool,
    /// Whether the dead band held the robot.
    pub in_dead_band: bool,
}

/// Trajectory control of section III-B: one [`update`](Self::update) per tracking update.
///
/// Per update at time t with measured position m: path time tau = t - start; set point p(tau) (9);
/// e = p(tau) - m; feedforward v = (p(tau + delay + T) - p(tau + delay)) / T (T the nominal update period),
/// the mean set-point velocity over the interval the command will act in; d = v + PID(e) (10), limited to the
/// top speed; direction (11)-(13) by [`direction_from_control`]; f = Kf |d| (14) by [`step_frequency_hz`].
#[derive(Debug, Clone)]
pub struct TrajectoryController {
    cfg: ControllerConfig,
    path: Path,
    start_time_s: f64,
    pid: Pid,
}

impl TrajectoryController {
    /// A controller that starts `path` at time `start_time_s` (path time 0).
    pub fn new(cfg: ControllerConfig, path: Path, start_time_s: f64) -> Result<Self, ControlError> {
        cfg.validate()?;
        check_time("start_time_s", start_time_s)?;
        Ok(TrajectoryController { cfg, path, start_time_s, pid: Pid::new(cfg.pid)? })
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// The path being driven.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// When path time 0 is, s.
    pub fn start_time_s(&self) -> f64 {
        self.start_time_s
    }

    /// The PID state (integral), for diagnostics.
    pub fn pid(&self) -> &Pid {
        &self.pid
    }

    /// Replaces the path, starting it at `start_time_s`. The PID keeps its integral (it holds the cancellation
    /// of slowly varying disturbances such as the cabling force).
    pub fn set_path(&mut self, path: Path, start_time_s: f64) -> Result<(), ControlError> {
        check_time("start_time_s", start_time_s)?;
        self.path = path;
        self.start_time_s = start_time_s;
        Ok(())
    }

    /// One control iteration for the tracking result `measured_nm` valid at time `t_s` (times strictly
    /// increasing). Errors (non-finite input, time not increasing) leave the state unchanged.
    pub fn update(&mut self, t_s: f64, measured_nm: (f64, f64)) -> Result<ControlOutput, ControlError> {
        check_time("t_s", t_s)?;
        for (field, v) in [("measured_nm.0", measured_nm.0), ("measured_nm.1", measured_nm.1)] {
            if !v.is_finite() {
                return Err(ControlError::OutOfRange { field, value: v, range: "finite" });
            }
        }
        let tau = t_s - self.start_time_s;
        let sp = self.path.set_point(tau);
        let e = [sp.position_nm.0 - measured_nm.0, sp.position_nm.1 - measured_nm.1];
        let t_ahead = tau + self.cfg.actuation_delay_s;
        let v_ref = self.path.mean_velocity_nm_per_s(t_ahead, t_ahead + self.cfg.pid.nominal_period_s);
        let moving = v_ref != (0.0, 0.0);
        let ff = if self.cfg.velocity_feedforward { [v_ref.0, v_ref.1] } else { [0.0; 2] };
        let mut out = ControlOutput {
            request: ActuationRequest { px: 0.0, py: 1.0, frequency_hz: 0.0, amplitude: 1.0 },
            set_point_nm: sp.position_nm,
            error_nm: (e[0], e[1]),
            control_nm_per_s: (0.0, 0.0),
            feedforward_nm_per_s: (ff[0], ff[1]),
            segment: sp.segment,
            path_finished: sp.finished,
            saturated: false,
            in_dead_band: false,
        };
        if !moving && norm(e) <= self.cfg.dead_band_nm {
            self.pid.observe(t_s, e)?;
            out.in_dead_band = true;
            return Ok(out);
        }
        let pid = self.pid.update(t_s, e, ff)?;
        let d = pid.output;
        let (px, py) = direction_from_control(d[0], d[1]);
        let (f, f_sat) = step_frequency_hz(norm(d), self.cfg.kf_hz_per_nm_s, self.cfg.max_frequency_hz);
        out.request = ActuationRequest { px, py, frequency_hz: f, amplitude: 1.0 };
        out.control_nm_per_s = (d[0], d[1]);
        out.saturated = pid.saturated || f_sat;
        Ok(out)
    }
}

fn check_time(field: &'static str, t: f64) -> Result<(), ControlError> {
    if t.is_finite() {
        Ok(())
    } else {
        Err(ControlError::OutOfRange { field, value: t, range: "finite" })
    }
}
