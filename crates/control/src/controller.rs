//! The trajectory controller: path set point, PID (10), direction (11)-(13), step frequency (14).

use std::collections::VecDeque;

use crate::direction::{direction_from_control, step_frequency_hz};
use crate::pid::{norm, Pid, PidConfig, PidGains};
use crate::{ControlError, Path};

/// How a control vector d becomes a step frequency and an amplitude (the robot's speed is L K f along d).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepLaw {
    /// The paper's (14): full amplitude K = 1, f = Kf |d| (limited to the top frequency).
    Frequency,
    /// The top frequency whenever |d| > 0 and K = Kf |d| / f_max (<= 1): the same speed in smaller steps. The
    /// robot model's step noise is relative to the step, so its variance per unit time scales with K^2 f, i.e.
    /// with K at a given speed; but more steps per second meet more particles (slips are per step).
    Amplitude,
}

/// Longest command history the controller keeps for its prediction (entries; older ones are dropped first).
pub const MAX_HISTORY: usize = 256;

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
    /// Latency compensation (see the crate docs, "Prediction"): the error is taken at the time the new command
    /// will act, t + `actuation_delay_s`, against the measurement moved on by the motion the controller has
    /// itself commanded since each axis was measured. `false`: e = p(t) - measured (the paper's (10)).
    pub predict: bool,
    /// Corner-timed feedforward (crate docs, "Knot commands"): the feedforward is the set point's velocity at
    /// the time the command acts, and for every knot of the path (corner, start, end) inside the interval the
    /// command covers, an extra request timed to act exactly at the knot switches to the next segment's
    /// velocity ([`TrajectoryController::scheduled`]). `false`: the mean velocity over the interval (a chord).
    /// Only with `velocity_feedforward`.
    pub knot_commands: bool,
    /// How |d| becomes frequency and amplitude.
    pub step_law: StepLaw,
    /// Apply (and integrate) the integral only while the set point moves (crate docs, "Integral while
    /// moving"): the disturbance it cancels, the cabling force, acts only while the robot steps, so holding it
    /// while the set point stands keeps a stopped robot from being pushed off by its compensation.
    pub integral_while_moving: bool,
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
    /// * prediction, knot commands and the integral while moving on, [`StepLaw::Amplitude`], gains
    ///   [`PidGains::double_pole`]`(`[`PREDICTED_POLE`]`, T)`.
    ///
    /// [`ControllerConfig::uncompensated`] is the loop without prediction and knot commands.
    pub fn for_robot(
        step_length_nm: f64,
        max_frequency_hz: f64,
        actuation_delay_s: f64,
        update_period_s: f64,
    ) -> ControllerConfig {
        let mut c = Self::uncompensated(step_length_nm, max_frequency_hz, actuation_delay_s, update_period_s);
        c.pid.gains = PidGains::double_pole(PREDICTED_POLE, update_period_s);
        c.predict = true;
        c.knot_commands = true;
        c.integral_while_moving = true;
        c.step_law = StepLaw::Amplitude;
        c
    }

    /// The loop before the latency compensation: no prediction, mean-velocity feedforward (chords across the
    /// corners), poles at z = 0.7.
    pub fn uncompensated(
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
            predict: false,
            knot_commands: false,
            step_law: StepLaw::Frequency,
            integral_while_moving: false,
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

/// Double pole (z) of the sampled PI loop with prediction: see the crate docs ("Prediction").
pub const PREDICTED_POLE: f64 = 0.5;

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
    /// Gain K of (8): 1 (full amplitude) with [`StepLaw::Frequency`], f / f_max with [`StepLaw::Amplitude`].
    pub amplitude: f64,
}

/// A request timed to act at a knot of the path (corner-timed feedforward).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledRequest {
    /// When the request should act at the robot, s (controller time): give it `latency` earlier.
    pub effect_time_s: f64,
    /// The actuation.
    pub request: ActuationRequest,
    /// Its control vector, nm/s (next segment's velocity plus the iteration's feedback).
    pub control_nm_per_s: (f64, f64),
}

/// One control iteration: the request plus what it was computed from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// The actuation to apply.
    pub request: ActuationRequest,
    /// The set point the error refers to, nm: p(t) at the update's time, or with `predict` at the time the
    /// command acts.
    pub set_point_nm: (f64, f64),
    /// e = set point - measured (with `predict`: - the measurement moved on by the commanded motion), nm.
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
    /// Commanded velocity (nm/s) from each effect time on (controller time), time order, at most
    /// [`MAX_HISTORY`] entries.
    history: VecDeque<(f64, [f64; 2])>,
    scheduled: Vec<ScheduledRequest>,
}

impl TrajectoryController {
    /// A controller that starts `path` at time `start_time_s` (path time 0).
    pub fn new(cfg: ControllerConfig, path: Path, start_time_s: f64) -> Result<Self, ControlError> {
        cfg.validate()?;
        check_time("start_time_s", start_time_s)?;
        Ok(TrajectoryController {
            cfg,
            path,
            start_time_s,
            pid: Pid::new(cfg.pid)?,
            history: VecDeque::new(),
            scheduled: Vec::new(),
        })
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

    /// The knot requests of the last iteration (empty without `knot_commands`), in time order. A later
    /// iteration supersedes those of an earlier one that act after its own command.
    pub fn scheduled(&self) -> &[ScheduledRequest] {
        &self.scheduled
    }

    /// The displacement the commanded velocities give between times `t0_s` and `t1_s` (controller time; the
    /// negative for t1 < t0), nm: the integral of the piecewise-constant velocity demand from each command's
    /// effect time on (0 before the first). What the robot does without disturbances.
    pub fn commanded_displacement_nm(&self, t0_s: f64, t1_s: f64) -> (f64, f64) {
        if t1_s < t0_s {
            let d = self.commanded_displacement_nm(t1_s, t0_s);
            return (-d.0, -d.1);
        }
        let (mut acc, mut v, mut t) = ([0.0; 2], [0.0; 2], t0_s);
        for &(te, d) in &self.history {
            if te <= t0_s {
                v = d;
                continue;
            }
            if te >= t1_s {
                break;
            }
            acc = [acc[0] + v[0] * (te - t), acc[1] + v[1] * (te - t)];
            (t, v) = (te, d);
        }
        (acc[0] + v[0] * (t1_s - t), acc[1] + v[1] * (t1_s - t))
    }

    fn record(&mut self, effect_s: f64, d: [f64; 2]) {
        while self.history.back().is_some_and(|h| h.0 >= effect_s) {
            self.history.pop_back();
        }
        self.history.push_back((effect_s, d));
        while self.history.len() > MAX_HISTORY {
            self.history.pop_front();
        }
    }

    /// One control iteration for the tracking result `measured_nm` valid at time `t_s` (times strictly
    /// increasing). Errors (non-finite input, time not increasing) leave the state unchanged.
    pub fn update(&mut self, t_s: f64, measured_nm: (f64, f64)) -> Result<ControlOutput, ControlError> {
        self.update_measured(t_s, measured_nm, (t_s, t_s))
    }

    /// As [`update`](Self::update), with the time at which each axis was measured (`measured_at_s`, not after
    /// `t_s`; the line scan's centre): with `predict` the measurement of axis a is moved on by the commanded
    /// displacement from `measured_at_s.a` to the command's effect time. Without `predict` the times are
    /// only checked.
    pub fn update_measured(
        &mut self,
        t_s: f64,
        measured_nm: (f64, f64),
        measured_at_s: (f64, f64),
    ) -> Result<ControlOutput, ControlError> {
        check_time("t_s", t_s)?;
        for (field, v) in [("measured_nm.0", measured_nm.0), ("measured_nm.1", measured_nm.1)] {
            if !v.is_finite() {
                return Err(ControlError::OutOfRange { field, value: v, range: "finite" });
            }
        }
        for (field, v) in [("measured_at_s.0", measured_at_s.0), ("measured_at_s.1", measured_at_s.1)] {
            if !(v.is_finite() && v <= t_s) {
                return Err(ControlError::OutOfRange { field, value: v, range: "finite, <= t_s" });
            }
        }
        let tau = t_s - self.start_time_s;
        let t_act = t_s + self.cfg.actuation_delay_s;
        let tau_act = tau + self.cfg.actuation_delay_s;
        let knots = self.cfg.knot_commands && self.cfg.velocity_feedforward;
        let (sp, m) = if self.cfg.predict {
            let dx = self.commanded_displacement_nm(measured_at_s.0, t_act).0;
            let dy = self.commanded_displacement_nm(measured_at_s.1, t_act).1;
            (self.path.set_point(tau_act), (measured_nm.0 + dx, measured_nm.1 + dy))
        } else {
            (self.path.set_point(tau), measured_nm)
        };
        let e = [sp.position_nm.0 - m.0, sp.position_nm.1 - m.1];
        let period = self.cfg.pid.nominal_period_s;
        let v_ref = if knots {
            self.path.velocity_at(tau_act)
        } else {
            self.path.mean_velocity_nm_per_s(tau_act, tau_act + period)
        };
        let knot_times: Vec<f64> =
            if knots { self.path.knots_in(tau_act, tau_act + period).collect() } else { Vec::new() };
        self.scheduled.clear();
        let moving = v_ref != (0.0, 0.0) || !knot_times.is_empty();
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
            self.record(t_act, [0.0; 2]);
            return Ok(out);
        }
        let i_on = !self.cfg.integral_while_moving || v_ref != (0.0, 0.0);
        let pid = self.pid.update_gated(t_s, e, ff, i_on)?;
        let d = pid.output;
        let (request, f_sat) = self.request_for(d);
        out.request = request;
        out.control_nm_per_s = (d[0], d[1]);
        out.saturated = pid.saturated || f_sat;
        self.record(t_act, d);
        // Knot commands: the next segment's velocity plus the feedback on the error predicted for the knot
        // (with `predict`: the prediction at the command's effect time moved on by the commanded motion; else
        // this iteration's feedback).
        let corr = [pid.unlimited[0] - ff[0], pid.unlimited[1] - ff[1]];
        let g = self.cfg.pid.gains;
        let integral = self.pid.integral();
        for k in knot_times {
            let v = self.path.velocity_at(k);
            let t_k = self.start_time_s + k;
            let c = if self.cfg.predict {
                let dm = self.commanded_displacement_nm(t_act, t_k);
                let p = self.path.set_point(k).position_nm;
                let ek = [p.0 - (m.0 + dm.0), p.1 - (m.1 + dm.1)];
                let ki = if !self.cfg.integral_while_moving || v != (0.0, 0.0) { g.ki } else { 0.0 };
                [g.kp * ek[0] + ki * integral[0], g.kp * ek[1] + ki * integral[1]]
            } else {
                corr
            };
            let mut u = [v.0 + c[0], v.1 + c[1]];
            let n = norm(u);
            if n > self.cfg.pid.output_limit {
                u = [u[0] * self.cfg.pid.output_limit / n, u[1] * self.cfg.pid.output_limit / n];
            }
            let (request, _) = self.request_for(u);
            let effect_time_s = t_k;
            self.scheduled.push(ScheduledRequest { effect_time_s, request, control_nm_per_s: (u[0], u[1]) });
            self.record(effect_time_s, u);
        }
        Ok(out)
    }

    /// Direction (11)-(13) and the step law for control vector `d`; the flag says the frequency was limited.
    fn request_for(&self, d: [f64; 2]) -> (ActuationRequest, bool) {
        let (px, py) = direction_from_control(d[0], d[1]);
        let (f, f_sat) = step_frequency_hz(norm(d), self.cfg.kf_hz_per_nm_s, self.cfg.max_frequency_hz);
        match self.cfg.step_law {
            StepLaw::Frequency => (ActuationRequest { px, py, frequency_hz: f, amplitude: 1.0 }, f_sat),
            StepLaw::Amplitude if f > 0.0 => {
                let k = f / self.cfg.max_frequency_hz;
                (ActuationRequest { px, py, frequency_hz: self.cfg.max_frequency_hz, amplitude: k }, f_sat)
            }
            StepLaw::Amplitude => (ActuationRequest { px, py, frequency_hz: 0.0, amplitude: 1.0 }, false),
        }
    }
}

fn check_time(field: &'static str, t: f64) -> Result<(), ControlError> {
    if t.is_finite() {
        Ok(())
    } else {
        Err(ControlError::OutOfRange { field, value: t, range: "finite" })
    }
}
