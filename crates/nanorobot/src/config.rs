//! Robot parameters ([`RobotConfig`]) with their defaults and the reasons for them.

use crate::ConfigError;

/// Parameters of the robot model. All lengths in nm, times in s, frequencies in Hz.
///
/// [`RobotConfig::default`] is the "typical" robot (disturbances on), [`RobotConfig::ideal`] the same robot
/// with every disturbance switched off (latency kept). The defaults are plausible values for the class of
/// piezo stick-slip mobile platforms used in the paper (its reference \[3\]), not measurements; each field says
/// why it was chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotConfig {
    /// Net displacement per sawtooth period, nm, at full amplitude K = 1 along the commanded direction, all three
    /// channels together (kinematics in the crate docs: each channel at |u| = 1 contributes 2/3 of this along
    /// its own axis). Default **100 nm**: the order of full-amplitude steps of such platforms; it makes the
    /// paper's 320 um/s a step frequency of 3.2 kHz. Range: > 0.
    pub step_length_nm: f64,
    /// Highest step (sawtooth) frequency, Hz. Default **5000 Hz**: top speed L f_max = 500 um/s, 56 % above the
    /// paper's 320 um/s, which leaves the trajectory controller headroom for corrections; a few kHz keeps the
    /// sawtooth well below the mechanical resonances of a cm-size platform. Range: > 0.
    pub max_frequency_hz: f64,
    /// Fraction of each period spent in the fast flyback (slip) phase, during which the body stands still;
    /// during the remaining stick phase it follows the ramp at constant speed. Default **0.05** (a 20:1
    /// sawtooth). Range: 0 ..< 1 (0 = instantaneous flyback).
    pub flyback_fraction: f64,
    /// Actuation latency, s: a command given at t takes effect at t + latency. Default **80e-6 s**, the paper's
    /// robot controller ("changed within 80 us"). Range: >= 0.
    pub latency_s: f64,
    /// Relative step-to-step noise: each channel's step length is multiplied by max(0, 1 + sigma n), n ~ N(0, 1),
    /// drawn independently per channel and per period (so both speed and direction jitter). Default **0.10**:
    /// stick-slip steps vary by some ten percent from step to step. Range: 0 ..= 1.
    pub step_noise_rel: f64,
    /// Cabling force bias, nm per step at full amplitude: a constant vector added to every step, scaled by the
    /// command's activity (the equivalent K, see [`ActuationCommand::activity`](crate::ActuationCommand::activity)).
    /// The cable pulls the robot while its feet are released during stepping; at rest static friction holds it,
    /// so there is no drift with f = 0. Default **(3, -4) nm** (5 nm, 5 % of a step, towards -53 deg): at
    /// 3.2 kHz a 16 um/s disturbance that the controller's integral part must cancel. Range: finite.
    pub cable_bias_nm_per_step: [f64; 2],
    /// Probability per completed step that a particle on the surface makes the robot slip (Bernoulli per step,
    /// i.e. Poisson events at this rate per step). Default **1e-3**: about one slip per 16 um square.
    /// Range: 0 ..= 1.
    pub slip_probability_per_step: f64,
    /// Largest slip displacement, nm: a slip shifts the robot by a magnitude uniform in 0 ..= this, in a
    /// direction uniform in 0 .. 2 pi (bounded, so that closed-loop deviation bounds can be derived).
    /// Default **40 nm** (below half a step). Range: >= 0.
    pub slip_max_nm: f64,
    /// Start position, nm. Default (0, 0). Range: finite.
    pub initial_position_nm: (f64, f64),
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            step_length_nm: 100.0,
            max_frequency_hz: 5000.0,
            flyback_fraction: 0.05,
            latency_s: 80e-6,
            step_noise_rel: 0.10,
            cable_bias_nm_per_step: [3.0, -4.0],
            slip_probability_per_step: 1e-3,
            slip_max_nm: 40.0,
            initial_position_nm: (0.0, 0.0),
        }
    }
}

impl RobotConfig {
    /// The default robot without disturbances: no step noise, no cabling bias, no slips (latency kept).
    pub fn ideal() -> Self {
        RobotConfig {
            step_noise_rel: 0.0,
            cable_bias_nm_per_step: [0.0, 0.0],
            slip_probability_per_step: 0.0,
            slip_max_nm: 0.0,
            ..RobotConfig::default()
        }
    }

    /// Top speed L * f_max, nm/s (full amplitude, highest frequency, no disturbances).
    pub fn max_speed_nm_per_s(&self) -> f64 {
        self.step_length_nm * self.max_frequency_hz
    }

    /// Checks every field; the error names the first one out of range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn check(field: &'static str, value: f64, ok: bool, range: &'static str) -> Result<(), ConfigError> {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(ConfigError::OutOfRange { field, value, range })
            }
        }
        let c = self;
        check("step_length_nm", c.step_length_nm, c.step_length_nm > 0.0, "> 0 nm (finite)")?;
        check("max_frequency_hz", c.max_frequency_hz, c.max_frequency_hz > 0.0, "> 0 Hz (finite)")?;
        check("flyback_fraction", c.flyback_fraction, (0.0..1.0).contains(&c.flyback_fraction), "0 ..< 1")?;
        check("latency_s", c.latency_s, c.latency_s >= 0.0, ">= 0 s (finite)")?;
        check("step_noise_rel", c.step_noise_rel, (0.0..=1.0).contains(&c.step_noise_rel), "0 ..= 1")?;
        check("cable_bias_nm_per_step[0]", c.cable_bias_nm_per_step[0], true, "finite")?;
        check("cable_bias_nm_per_step[1]", c.cable_bias_nm_per_step[1], true, "finite")?;
        check(
            "slip_probability_per_step",
            c.slip_probability_per_step,
            (0.0..=1.0).contains(&c.slip_probability_per_step),
            "0 ..= 1",
        )?;
        check("slip_max_nm", c.slip_max_nm, c.slip_max_nm >= 0.0, ">= 0 nm (finite)")?;
        check("initial_position_nm.0", c.initial_position_nm.0, true, "finite")?;
        check("initial_position_nm.1", c.initial_position_nm.1, true, "finite")?;
        Ok(())
    }
}
