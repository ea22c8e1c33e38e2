//! The 2D PID controller of equation (10), time-aware, with output limit and anti-windup.

use crate::ControlError;

/// PID gains in continuous-time units. For the trajectory controller the error is in nm and the output a
/// velocity demand in nm/s, so `kp` is in 1/s, `ki` in 1/s^2 and `kd` dimensionless.
///
/// Relation to the paper's (10), d_t = Kp e_t + Ki sum e + Kd (e_t - e_{t-1}), which counts iterations: with a
/// constant update period T the paper's gains are Kp = kp, Ki = ki T, Kd = kd / T. Here the sum and the
/// difference are weighted by the actual dt of each iteration, because tracking updates are not exactly
/// periodic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain (per second of accumulated error).
    pub ki: f64,
    /// Derivative gain (times the error's rate of change).
    pub kd: f64,
}

impl PidGains {
    /// PI gains that put both closed-loop poles of the sampled loop "integrator plant (robot: position' =
    /// demanded velocity) + PI" at z = r, for update period `period_s`.
    ///
    /// Derivation: plant x_{k+1} = x_k + T d_k, controller d_k = kp e_k + ki I_k with I_k = I_{k-1} + T e_k.
    /// The characteristic polynomial is z^2 + (a + b - 2) z + (1 - a) with a = kp T and b = ki T^2; matching
    /// (z - r)^2 gives a = 1 - r^2, b = (1 - r)^2, i.e. kp = (1 - r^2)/T, ki = (1 - r)^2/T^2, kd = 0.
    /// A deviation then decays like k r^k per update.
    pub fn double_pole(r: f64, period_s: f64) -> PidGains {
        PidGains { kp: (1.0 - r * r) / period_s, ki: (1.0 - r) * (1.0 - r) / (period_s * period_s), kd: 0.0 }
    }
}

/// PID configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidConfig {
    /// The gains.
    pub gains: PidGains,
    /// Largest output magnitude |d| (the vector is scaled down to it, direction kept): for the trajectory
    /// controller the robot's top speed. Range: > 0 (may be infinite).
    pub output_limit: f64,
    /// Anti-windup by conditional integration: while the output is saturated, an iteration whose integral
    /// increment would push the output further into saturation (increment . output > 0) does not integrate.
    pub conditional_integration: bool,
    /// Anti-windup by clamping: |ki * integral| is kept <= this (the integral vector is scaled down).
    /// `f64::INFINITY` disables the clamp. Range: > 0.
    pub integral_limit: f64,
    /// dt used for the first iteration (no previous time), s. Range: > 0.
    pub nominal_period_s: f64,
    /// Longest dt integrated or differentiated in one iteration, s (after a tracking gap the integral would
    /// otherwise jump). Range: >= `nominal_period_s`.
    pub max_period_s: f64,
}

impl PidConfig {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), ControlError> {
        let g = self.gains;
        for (field, v) in [("gains.kp", g.kp), ("gains.ki", g.ki), ("gains.kd", g.kd)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ControlError::OutOfRange { field, value: v, range: ">= 0 (finite)" });
            }
        }
        if self.output_limit.is_nan() || self.output_limit <= 0.0 {
            return Err(ControlError::OutOfRange {
                field: "output_limit",
                value: self.output_limit,
                range: "> 0 (may be infinite)",
            });
        }
        if self.integral_limit.is_nan() || self.integral_limit <= 0.0 {
            return Err(ControlError::OutOfRange {
                field: "integral_limit",
                value: self.integral_limit,
                range: "> 0 (may be infinite)",
            });
        }
        if !(self.nominal_period_s.is_finite() && self.nominal_period_s > 0.0) {
            return Err(ControlError::OutOfRange {
                field: "nominal_period_s",
                value: self.nominal_period_s,
                range: "> 0 s (finite)",
            });
        }
        if !(self.max_period_s.is_finite() && self.max_period_s >= self.nominal_period_s) {
            return Err(ControlError::OutOfRange {
                field: "max_period_s",
                value: self.max_period_s,
                range: ">= nominal_period_s (finite)",
            });
        }
        Ok(())
    }
}

/// One PID iteration's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidOutput {
    /// The output, limited to `output_limit` in magnitude.
    pub output: [f64; 2],
    /// The output before the limit.
    pub unlimited: [f64; 2],
    /// Whether the limit was active.
    pub saturated: bool,
    /// Whether this iteration added to the integral (false when conditional integration held it).
    pub integrated: bool,
    /// The three terms (after the integral clamp), for diagnostics.
    pub terms: PidTerms,
}

/// The proportional, integral and derivative contributions of one iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidTerms {
    /// kp e.
    pub p: [f64; 2],
    /// ki * integral.
    pub i: [f64; 2],
    /// kd * de/dt.
    pub d: [f64; 2],
}

/// The 2D PID of (10) with a feedforward input: d = ff + kp e + ki sum(e dt) + kd (e - e_prev)/dt.
///
/// One call of [`update`](Self::update) per tracking update, with that update's time; dt is the time since the
/// previous call (the first uses `nominal_period_s`, and the first has no derivative kick: e_prev := e).
#[derive(Debug, Clone, PartialEq)]
pub struct Pid {
    cfg: PidConfig,
    integral: [f64; 2],
    prev_error: Option<[f64; 2]>,
    prev_t_s: Option<f64>,
}

impl Pid {
    /// A PID at rest (zero integral, no history).
    pub fn new(cfg: PidConfig) -> Result<Pid, ControlError> {
        cfg.validate()?;
        Ok(Pid { cfg, integral: [0.0; 2], prev_error: None, prev_t_s: None })
    }

    /// The configuration.
    pub fn config(&self) -> &PidConfig {
        &self.cfg
    }

    /// The accumulated integral sum(e dt) (error units times s).
    pub fn integral(&self) -> [f64; 2] {
        self.integral
    }

    /// Forgets integral and history.
    pub fn reset(&mut self) {
        self.integral = [0.0; 2];
        self.prev_error = None;
        self.prev_t_s = None;
    }

    fn dt(&self, t_s: f64) -> Result<f64, ControlError> {
        if !t_s.is_finite() {
            return Err(ControlError::OutOfRange { field: "t_s", value: t_s, range: "finite" });
        }
        match self.prev_t_s {
            None => Ok(self.cfg.nominal_period_s),
            Some(p) if t_s > p => Ok((t_s - p).min(self.cfg.max_period_s)),
            Some(p) => Err(ControlError::TimeNotIncreasing { t_s, previous_s: p }),
        }
    }

    /// Records an error sample at `t_s` without producing an output or integrating (used in the dead band),
    /// so that the next iteration's dt and derivative refer to this sample.
    pub fn observe(&mut self, t_s: f64, error: [f64; 2]) -> Result<(), ControlError> {
        check_finite2("error", error)?;
        self.dt(t_s)?;
        self.prev_t_s = Some(t_s);
        self.prev_error = Some(error);
        Ok(())
    }

    /// One iteration at time `t_s` with control deviation `error` and feedforward `feedforward` (added to the
    /// output before the limit; zero for the plain (10)).
    pub fn update(&mut self, t_s: f64, error: [f64; 2], feedforward: [f64; 2]) -> Result<PidOutput, ControlError> {
        self.update_gated(t_s, error, feedforward, true)
    }

    /// As [`update`](Self::update); with `integral_active` false the integral is neither applied nor
    /// integrated in this iteration (it is held: for a disturbance that only exists in some operating state,
    /// e.g. a force that acts only while the robot steps).
    pub fn update_gated(
        &mut self,
        t_s: f64,
        error: [f64; 2],
        feedforward: [f64; 2],
        integral_active: bool,
    ) -> Result<PidOutput, ControlError> {
        check_finite2("error", error)?;
        check_finite2("feedforward", feedforward)?;
        let dt = self.dt(t_s)?;
        let g = self.cfg.gains;
        let e_prev = self.prev_error.unwrap_or(error);
        let p = scale(error, g.kp);
        let d = [g.kd * (error[0] - e_prev[0]) / dt, g.kd * (error[1] - e_prev[1]) / dt];
        let clamp_integral = |mut i: [f64; 2]| {
            let m = g.ki * norm(i);
            if m > self.cfg.integral_limit {
                i = scale(i, self.cfg.integral_limit / m);
            }
            i
        };
        let ki_out = if integral_active { g.ki } else { 0.0 };
        let sum = |i: [f64; 2]| {
            let it = scale(i, ki_out);
            ([feedforward[0] + p[0] + it[0] + d[0], feedforward[1] + p[1] + it[1] + d[1]], it)
        };
        let mut integral = if integral_active {
            clamp_integral([self.integral[0] + error[0] * dt, self.integral[1] + error[1] * dt])
        } else {
            self.integral
        };
        let (mut u, mut i_term) = sum(integral);
        let mut integrated = integral_active;
        if integral_active && self.cfg.conditional_integration && norm(u) > self.cfg.output_limit {
            let inc = [g.ki * error[0] * dt, g.ki * error[1] * dt];
            if inc[0] * u[0] + inc[1] * u[1] > 0.0 {
                integrated = false;
                integral = self.integral;
                (u, i_term) = sum(integral);
            }
        }
        let m = norm(u);
        let saturated = m > self.cfg.output_limit;
        let output = if saturated { scale(u, self.cfg.output_limit / m) } else { u };
        self.integral = integral;
        self.prev_error = Some(error);
        self.prev_t_s = Some(t_s);
        Ok(PidOutput { output, unlimited: u, saturated, integrated, terms: PidTerms { p, i: i_term, d } })
    }
}

fn check_finite2(field: &'static str, v: [f64; 2]) -> Result<(), ControlError> {
    for x in v {
        if !x.is_finite() {
            return Err(ControlError::OutOfRange { field, value: x, range: "finite" });
        }
    }
    Ok(())
}

pub(crate) fn norm(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}

fn scale(v: [f64; 2], k: f64) -> [f64; 2] {
    [v[0] * k, v[1] * k]
}
