//! A seeded model of the piezo stick-slip mobile nanorobot of Jasper and Fatikow (CASE 2010), section III-A:
//! three translational actuation channels driven by synchronous sawtooth signals, with the robot controller's
//! actuation latency and the disturbances the paper blames for its trajectory deviation (cabling force,
//! particles on the working surface) plus step-to-step noise.
//!
//! # What it is for
//! The closed loop `tracking update -> trajectory controller (crate scan-control) -> robot -> pattern in the
//! simulated SEM`: the controller turns a control vector into a direction and a step frequency, equation (8)
//! ([`ActuationCommand::from_direction`]) into channel amplitudes, and [`Robot`] into a position (nm) at any
//! simulation time, which the integration writes into the SEM (`sem_sim::Sem::set_pattern_position`).
//!
//! # What it is not
//! No IO, no threads, no dependency on the RTL, the golden model, the SEM or the controller. Only the three
//! translational channels (Fig. 8b); the rotational channels (Fig. 8c) and any out-of-plane motion are not
//! modelled. No piezo electromechanics (hysteresis, creep, resonances, amplitude-to-step nonlinearity): the
//! step length is taken as proportional to the amplitude. Parameters are plausible, not measured (see
//! [`RobotConfig`]).
//!
//! # Invariants
//! * **Seeded.** All randomness comes from one ChaCha8 stream seeded by the `u64` given to [`Robot::new`]; the
//!   same seed, configuration and call sequence give the same positions bit for bit. The number of draws does
//!   not depend on parameter values (three normals per period, one uniform per step, two more per slip), so
//!   two robots that differ only in, say, the noise level see the same slips.
//! * **Causal.** Time only runs forward; a command given at t acts from t + latency, never earlier.
//! * **Validated.** Invalid configurations and commands are rejected with an error naming the field and its
//!   range ([`ConfigError`], [`CommandError`]); the state is unchanged after a rejection.
//!
//! # Kinematics of the three channels
//! Channel i drives the robot along its own unit axis e_i, at 0, 120 and 240 degrees
//! ([`CHANNEL_AXES`]): e_1 = (1, 0), e_2 = (-cos 60, sin 60), e_3 = (-cos 60, -sin 60). Equation (8),
//! u1 = K px, u2 = -K cos60 px + K sin60 py, u3 = -K cos60 px - K sin60 py, is exactly u_i = K e_i . p for the
//! unit direction p = (px, py). The sign of u_i is the sawtooth's polarity, |u_i| <= 1 its stroke. Per sawtooth
//! period channel i moves the robot by c L u_i e_i (L = [`RobotConfig::step_length_nm`], c a constant), and
//! the channels add:
//!
//! ```text
//! step = c L sum_i u_i e_i = c L K (sum_i e_i e_i^T) p = c L K (3/2) I p,
//! ```
//!
//! because for three unit vectors 120 degrees apart sum_i e_i e_i^T = 3/2 I (the x-x entry is
//! 1 + 1/4 + 1/4, the y-y entry 0 + 3/4 + 3/4, the off-diagonal terms cancel). So the sum realises the
//! commanded direction exactly, for every direction, with a magnitude independent of the direction; with
//! c = 2/3 ([`CHANNEL_STEP_FRACTION`]) the step is L K p: **L is the net step at full amplitude**, and the
//! speed is L K f along p. Since |e_i . p| <= 1, K <= 1 keeps every |u_i| <= 1. Arbitrary amplitude triples are
//! accepted too (e.g. u1 = u2 = u3 cancel to no motion).
//!
//! # Sawtooth steps, per period of 1/f
//! * **Stick** (phase 0 .. 1 - r, r = [`RobotConfig::flyback_fraction`]): the body follows the piezo ramp; the
//!   period's displacement is spread uniformly over this phase, so the motion is continuous and piecewise
//!   linear, with mean speed (step length) x (step frequency).
//! * **Slip / flyback** (phase 1 - r .. 1): the piezos retract fast; the body stands still. At the start of
//!   the flyback the step counts as complete, and a particle may make the robot slip (below).
//! * The phase is a phase accumulator: a frequency change keeps the phase, an amplitude change changes the
//!   ramp's slope from then on (no position jump). f = 0 freezes the phase and the body.
//!
//! # Disturbances (all seeded, all off in [`RobotConfig::ideal`])
//! * **Step noise**: at the start of each period each channel's length factor is drawn as max(0, 1 + sigma n),
//!   n ~ N(0, 1) ([`RobotConfig::step_noise_rel`]); independent per channel, so speed and direction jitter.
//!   Per step the displacement noise has covariance (2/3 L sigma)^2 sum_i u_i^2 e_i e_i^T.
//! * **Cabling force**: a constant vector b nm per step times the command's
//!   [`activity`](ActuationCommand::activity) is added to every step ([`RobotConfig::cable_bias_nm_per_step`]):
//!   a drift velocity b K f while stepping, none at rest.
//! * **Particles**: at the end of every stick phase a Bernoulli draw with probability
//!   [`RobotConfig::slip_probability_per_step`] decides a slip; a slip shifts the robot at once by a magnitude
//!   uniform in 0 ..= [`RobotConfig::slip_max_nm`] in a uniform direction. Over N steps the slip count is
//!   binomial (N, p), the Poisson law for small p.
//!
//! # Latency
//! [`Robot::command`] at time t queues the command for t + [`RobotConfig::latency_s`] (80 us by default, the
//! paper's controller); until then the previous command stays in effect. [`Robot::advance_to`] applies queued
//! commands exactly at their effect times while integrating.
//!
//! ```
//! use nanorobot::{ActuationCommand, Robot, RobotConfig};
//! let mut robot = Robot::new(RobotConfig::ideal(), 1).unwrap();
//! // Full amplitude towards +y at 1 kHz: 100 nm per period after the 80 us latency.
//! let cmd = ActuationCommand::from_direction(0.0, 1.0, 1000.0, 1.0).unwrap();
//! robot.command(0.0, cmd).unwrap();
//! robot.advance_to(80e-6 + 0.010).unwrap();
//! let (x, y) = robot.position_nm();
//! assert!(x.abs() < 1e-9 && (y - 1000.0).abs() < 1e-9);
//! ```

mod command;
mod config;
mod error;
mod robot;

pub use command::{ActuationCommand, CHANNEL_AXES, CHANNEL_STEP_FRACTION};
pub use config::RobotConfig;
pub use error::{CommandError, ConfigError};
pub use robot::{Robot, RobotStats};
