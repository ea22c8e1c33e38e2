//! The scan generator's control algorithms that run on its microcontroller besides tracking (Jasper and
//! Fatikow, CASE 2010): trajectory control of a mobile nanorobot from the tracked position (section III-B,
//! equations (9)-(14)) and brightness/contrast tracking from the line scans' extreme pixels (section II-D,
//! equations (5)-(7)).
//!
//! # What it is for
//! The closed loop `scangen square`: every tracking update (position in nm, about every 1 ms) goes into
//! [`TrajectoryController::update`], whose [`ActuationRequest`] (direction and step frequency) the robot
//! controller turns into channel amplitudes with equation (8) (crate `nanorobot`,
//! `ActuationCommand::from_direction`). Every line's brightest and darkest pixel go into
//! [`BrightnessContrastTracker::update`], whose settings are written to the SEM.
//!
//! # What it is not
//! Not the tracking itself (CoG, scan planning: crate `scan-firmware`), not a robot model, no rotation
//! control, no trajectory shapes other than linear segments, no fixed-point arithmetic (the paper's
//! microcontroller has an FPU; f64 here).
//!
//! # Invariants
//! * **No IO**, no threads, no clock: time is an argument of every update.
//! * **No dependency** on the RTL, the golden model, the simulated SEM or the robot model (the robot model is a
//!   dev-dependency for the closed-loop test only), so the firmware cannot peek at simulation truth.
//! * **Deterministic**: no randomness; the same inputs give the same outputs.
//! * **Validated**: every configuration and input is checked; a rejected update changes no state and says
//!   which field was wrong ([`ControlError`], [`BcError`]).
//!
//! # Trajectory control
//! * **Paths** ([`Path`]) are sequences of linear trajectories (9), p(t) = s + (d - s) t/T, clamped to d for
//!   t >= T; [`Path::square`] is the paper's 16 um square (edges +x, +y, -x, -y). [`Path::set_point`] gives the
//!   set point and the index of the segment in progress.
//! * **PID (10)** ([`Pid`]) on the 2D deviation e = p(t) - measured, one iteration per tracking update with
//!   that update's dt: d = kp e + ki sum(e dt) + kd (e - e_prev)/dt (the paper's per-iteration gains are
//!   kp, ki T and kd/T for a constant period T). d is a velocity demand in nm/s.
//! * **Feedforward** (an addition to the paper, on by default, off with
//!   [`ControllerConfig::velocity_feedforward`]): d = v + PID(e), where v is the set point's mean velocity over
//!   the interval the new command will act in, [t + delay, t + delay + T]. Without it the integral part alone
//!   must learn each edge's velocity, and at every corner the robot keeps the old velocity for the update
//!   interval and latency before the loop can see the error: a corner error of the order of
//!   v (T + delay) = 320 um/s x 1.08 ms = 346 nm, three times the paper's 120 nm. With it the robot moves along
//!   the chords between the set points at the command boundaries, cutting a corner by at most v T / 4 = 80 nm,
//!   and the PID only has to reject disturbances.
//! * **Default gains** ([`ControllerConfig::for_robot`]): the robot, commanded at full amplitude with
//!   f = Kf |d| and Kf = 1/L (L its net step), moves with velocity exactly d (crate `nanorobot`'s kinematics:
//!   speed = L f along (px, py)), so the plant is an integrator. [`PidGains::double_pole`] places both poles of
//!   the sampled PI loop at z = 0.7 per update: kp = 0.51/T = 510 /s, ki = 0.09/T^2 = 90 000 /s^2 at 1 kHz.
//!   kp means a 100 nm deviation asks for 51 um/s, i.e. half the deviation is closed per update period; a
//!   disturbance decays with time constant -T/ln 0.7 = 2.8 update periods ("within a few update periods").
//!   Faster poles would pass more of the tracking noise into the motion and leave less margin for the 80 us
//!   latency and for late tracking updates (kp dt stays about 1 even for a doubled interval). ki removes the
//!   steady deviation a constant disturbance (the cabling force: 5 nm per step, 16 um/s at 3.2 kHz) would
//!   leave with P only (16 um/s / 510 /s = 31 nm). kd = 0: the plant already has the integrator's 90 degree
//!   phase, and a derivative of a 1 kHz position measurement with nm noise mostly adds noise
//!   (kd sigma sqrt 2 / T).
//! * **Anti-windup**: the output is limited to the robot's top speed L f_max (the vector is scaled, the
//!   direction kept); while it is limited, an iteration whose integral increment points along the output does
//!   not integrate (conditional integration); and |ki integral| is clamped to the top speed. dt is capped at
//!   10 T after tracking gaps.
//! * **Direction (11)-(13)** ([`direction_from_control`]): alpha = atan2(dx, dy), the bearing of d from +y
//!   towards +x, so that the paper's px = sin alpha, py = cos alpha is the unit vector along d in every
//!   quadrant (the literal alpha = arctan(dy/dx) would swap the axes and lose the quadrant).
//! * **Step frequency (14)** ([`step_frequency_hz`]): f = Kf |d| in 0 ..= f_max.
//! * **Dead band**: while the set point stands still and |e| <= [`ControllerConfig::dead_band_nm`] (5 nm),
//!   f = 0 and the integral is held, so a reached target is not dithered around.
//!
//! # Brightness/contrast tracking
//! From a line's brightest p_b and darkest p_d and the desired d_b, d_d: f = (d_b - d_d)/(p_b - p_d) (5),
//! c' = c + alpha ln(f)/k1 (6), b' = b + alpha ((d_b + d_d)/2 - (p_b + p_d)/2)/k3 (7), with [`law4`]'s
//! k1 = 28, k3 = 26000; alpha is the first-order low-pass factor ([`BcConfig::filter`], default 0.05, time
//! constant 19.5 updates). Against law (4) the contrast error decays exactly as (1 - alpha)^n; the brightness
//! error follows with a transient from the contrast's effect on the mid level (the closed-loop test derives
//! the number of lines to 1 %). Settings are clamped to 0 ..= 1 with a flag; p_b <= p_d and non-finite
//! values are rejected and counted.
//!
//! ```
//! use scan_control::{ControllerConfig, Path, TrajectoryController};
//! let path = Path::square((0.0, 0.0), 16_000.0, 0.050).unwrap();
//! let mut ctl = TrajectoryController::new(ControllerConfig::default(), path, 0.0).unwrap();
//! // The first update before path time 0: the knot at 0 (the start) is scheduled to act exactly then.
//! let out = ctl.update(-1e-3 + 1e-6, (0.0, 0.0)).unwrap();
//! assert_eq!(out.request.frequency_hz, 0.0);
//! let k = ctl.scheduled()[0];
//! assert!((k.effect_time_s - 0.0).abs() < 1e-12);
//! // The first edge's 320 um/s along +x: top frequency (5 kHz), amplitude 0.64 (amplitude step law).
//! assert!((k.request.px - 1.0).abs() < 1e-12 && k.request.py.abs() < 1e-12);
//! assert!((k.request.frequency_hz - 5000.0).abs() < 1e-9 && (k.request.amplitude - 0.64).abs() < 1e-12);
//! ```

mod brightness;
mod controller;
mod direction;
mod error;
mod pid;
mod trajectory;

pub use brightness::{law4, BcConfig, BcUpdate, BrightnessContrastTracker};
pub use controller::{
    ActuationRequest, ControlOutput, ControllerConfig, ScheduledRequest, StepLaw, TrajectoryController, MAX_HISTORY,
    PREDICTED_POLE,
};
pub use direction::{direction_from_control, step_frequency_hz};
pub use error::{BcError, ControlError};
pub use pid::{Pid, PidConfig, PidGains, PidOutput, PidTerms};
pub use trajectory::{LinearTrajectory, Path, SetPoint};
