//! The robot: command queue with latency, sawtooth phase, step noise, cabling bias and slips.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::command::channel_sum;
use crate::{ActuationCommand, CommandError, ConfigError, RobotConfig};

/// Counters of what the robot has done so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RobotStats {
    /// Completed stick phases with non-zero activity (one per sawtooth period while stepping).
    pub steps: u64,
    /// Slips drawn (each at the end of a step's stick phase).
    pub slips: u64,
    /// Commands that have taken effect (latency elapsed).
    pub commands_applied: u64,
}

/// The piezo stick-slip mobile robot (model in the crate docs). Seeded, deterministic, no IO.
///
/// Time is simulation time in seconds and only runs forward: [`command`](Self::command) queues a command for
/// t + latency, [`advance_to`](Self::advance_to) integrates the motion up to t, applying queued commands at
/// their effect times on the way.
#[derive(Debug, Clone)]
pub struct Robot {
    cfg: RobotConfig,
    rng: ChaCha8Rng,
    t_s: f64,
    pos: [f64; 2],
    active: ActuationCommand,
    /// (effect time, command), in time order.
    pending: VecDeque<(f64, ActuationCommand)>,
    last_command_t_s: f64,
    /// Sawtooth phase in 0 .. 1 (stick for phase < 1 - flyback_fraction).
    phase: f64,
    /// Whether the current period's channel noise has been drawn.
    period_open: bool,
    /// This period's per-channel length factors max(0, 1 + sigma n_i).
    gains: [f64; 3],
    stats: RobotStats,
}

impl Robot {
    /// A robot at `cfg.initial_position_nm`, at time 0, at rest, with its random stream seeded by `seed`.
    pub fn new(cfg: RobotConfig, seed: u64) -> Result<Robot, ConfigError> {
        cfg.validate()?;
        let pos = [cfg.initial_position_nm.0, cfg.initial_position_nm.1];
        Ok(Robot {
            cfg,
            rng: ChaCha8Rng::seed_from_u64(seed),
            t_s: 0.0,
            pos,
            active: ActuationCommand::STOP,
            pending: VecDeque::new(),
            last_command_t_s: f64::NEG_INFINITY,
            phase: 0.0,
            period_open: false,
            gains: [1.0; 3],
            stats: RobotStats::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &RobotConfig {
        &self.cfg
    }

    /// Present simulation time, s (the last `advance_to`).
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// Position at the present time, nm.
    pub fn position_nm(&self) -> (f64, f64) {
        (self.pos[0], self.pos[1])
    }

    /// The command in effect now.
    pub fn active_command(&self) -> ActuationCommand {
        self.active
    }

    /// Commands given but not yet in effect.
    pub fn pending_commands(&self) -> usize {
        self.pending.len()
    }

    /// Counters (steps, slips, applied commands).
    pub fn stats(&self) -> RobotStats {
        self.stats
    }

    /// Gives `cmd` at time `t_s`; it takes effect at `t_s + latency_s`. Commands must come in time order
    /// (t_s not before the previous command's) and their effect time must not lie before the present time.
    /// Rejected (state unchanged): amplitude |u| > 1, frequency < 0 or > `max_frequency_hz`, anything NaN.
    pub fn command(&mut self, t_s: f64, cmd: ActuationCommand) -> Result<(), CommandError> {
        if !t_s.is_finite() {
            return Err(CommandError::OutOfRange { field: "t_s", value: t_s, range: "finite".into() });
        }
        cmd.validate(self.cfg.max_frequency_hz)?;
        if t_s < self.last_command_t_s {
            return Err(CommandError::TimeOrder {
                what: "command (commands must come in time order)",
                t_s,
                earliest_s: self.last_command_t_s,
            });
        }
        let effect = t_s + self.cfg.latency_s;
        if effect < self.t_s {
            return Err(CommandError::TimeOrder {
                what: "command (effect time t + latency before the robot's present time)",
                t_s,
                earliest_s: self.t_s - self.cfg.latency_s,
            });
        }
        self.last_command_t_s = t_s;
        self.pending.push_back((effect, cmd));
        Ok(())
    }

    /// Integrates the motion from the present time to `t_s`, applying each queued command at its effect time.
    /// `t_s` must be finite and not before the present time (equal is a no-op apart from applying commands due
    /// exactly now).
    pub fn advance_to(&mut self, t_s: f64) -> Result<(), CommandError> {
        if !t_s.is_finite() {
            return Err(CommandError::OutOfRange { field: "t_s", value: t_s, range: "finite".into() });
        }
        if t_s < self.t_s {
            return Err(CommandError::TimeOrder {
                what: "advance_to (time never runs backwards)",
                t_s,
                earliest_s: self.t_s,
            });
        }
        while let Some(&(effect, cmd)) = self.pending.front() {
            if effect > t_s {
                break;
            }
            self.integrate_to(effect);
            self.active = cmd;
            self.stats.commands_applied += 1;
            self.pending.pop_front();
        }
        self.integrate_to(t_s);
        Ok(())
    }

    /// Motion under the active command from `self.t_s` to `t_b` (> or = `self.t_s`).
    fn integrate_to(&mut self, t_b: f64) {
        let dt = t_b - self.t_s;
        self.t_s = t_b;
        let f = self.active.frequency_hz;
        if dt <= 0.0 || f <= 0.0 {
            return;
        }
        let stick_end = 1.0 - self.cfg.flyback_fraction;
        let activity = self.active.activity();
        let mut remaining = f * dt; // periods still to run
        while remaining > 0.0 {
            if !self.period_open {
                self.open_period();
            }
            let to_end = 1.0 - self.phase;
            let wraps = remaining >= to_end;
            let take = if wraps { to_end } else { remaining };
            let new_phase = if wraps { 1.0 } else { self.phase + take };
            // Stick phase: the body follows the ramp; this period's step is spread uniformly over it.
            let s0 = self.phase.min(stick_end);
            let s1 = new_phase.min(stick_end);
            if s1 > s0 && activity > 0.0 {
                let step = self.step_nm(activity);
                let frac = (s1 - s0) / stick_end;
                self.pos[0] += step[0] * frac;
                self.pos[1] += step[1] * frac;
            }
            // End of the stick phase: the step is complete; the release may let a particle make it slip.
            if self.phase < stick_end && new_phase >= stick_end && activity > 0.0 {
                self.stats.steps += 1;
                self.maybe_slip();
            }
            remaining -= take;
            if wraps {
                self.phase = 0.0;
                self.period_open = false;
            } else {
                self.phase = new_phase;
            }
        }
    }

    /// Draws this period's channel length factors (always three normals, so that the random stream does not
    /// depend on the noise level).
    fn open_period(&mut self) {
        let sigma = self.cfg.step_noise_rel;
        for g in &mut self.gains {
            let n: f64 = self.rng.sample(StandardNormal);
            *g = (1.0 + sigma * n).max(0.0);
        }
        self.period_open = true;
    }

    /// This period's displacement, nm: noisy channel sum plus the cabling bias scaled by the activity.
    fn step_nm(&self, activity: f64) -> [f64; 2] {
        let mut s = channel_sum(&self.active.amplitudes, &self.gains, self.cfg.step_length_nm);
        s[0] += self.cfg.cable_bias_nm_per_step[0] * activity;
        s[1] += self.cfg.cable_bias_nm_per_step[1] * activity;
        s
    }

    /// One Bernoulli draw per completed step; on a slip, a uniform direction and a uniform magnitude.
    fn maybe_slip(&mut self) {
        let u: f64 = self.rng.random();
        if u < self.cfg.slip_probability_per_step {
            let theta = std::f64::consts::TAU * self.rng.random::<f64>();
            let r = self.cfg.slip_max_nm * self.rng.random::<f64>();
            self.pos[0] += r * theta.cos();
            self.pos[1] += r * theta.sin();
            self.stats.slips += 1;
        }
    }
}
