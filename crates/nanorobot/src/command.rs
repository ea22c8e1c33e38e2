//! Actuation commands, the paper's equation (8), and the noise-free kinematics of the three channels.

use crate::CommandError;

/// cos 60 deg.
const COS60: f64 = 0.5;
/// sin 60 deg = sqrt(3)/2.
const SIN60: f64 = 0.866_025_403_784_438_6;

/// Unit axes of the three translational channels (0, 120 and 240 degrees from +x), in the order of (8):
/// u_i = K e_i . p.
pub const CHANNEL_AXES: [[f64; 2]; 3] = [[1.0, 0.0], [-COS60, SIN60], [-COS60, -SIN60]];

/// Fraction of [`RobotConfig::step_length_nm`](crate::RobotConfig::step_length_nm) that one channel moves the
/// robot along its own axis per period at |u| = 1: 2/3, because sum_i e_i e_i^T = 3/2 I (crate docs).
pub const CHANNEL_STEP_FRACTION: f64 = 2.0 / 3.0;

/// What the robot controller applies: the three translational channels' signed, normalised sawtooth amplitudes
/// (sign = polarity, |u| <= 1 = full piezo stroke) and the common step frequency.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuationCommand {
    /// u1, u2, u3 of (8), each in -1 ..= 1.
    pub amplitudes: [f64; 3],
    /// Sawtooth (step) frequency, Hz, 0 ..= [`RobotConfig::max_frequency_hz`](crate::RobotConfig::max_frequency_hz).
    pub frequency_hz: f64,
}

impl ActuationCommand {
    /// All channels at rest.
    pub const STOP: ActuationCommand = ActuationCommand { amplitudes: [0.0; 3], frequency_hz: 0.0 };

    /// Equation (8): amplitudes for unit direction (px, py) and gain K:
    /// u1 = K px, u2 = -K cos60 px + K sin60 py, u3 = -K cos60 px - K sin60 py, i.e. u_i = K e_i . p.
    ///
    /// (px, py) must be a unit vector (within 1e-6), K in 0 ..= 1 (then |u_i| <= K <= 1), the frequency finite
    /// and >= 0; the upper frequency limit is the robot's and is checked by [`Robot::command`](crate::Robot::command).
    pub fn from_direction(px: f64, py: f64, frequency_hz: f64, k: f64) -> Result<Self, CommandError> {
        if !px.is_finite() {
            return Err(out_of_range("px", px, "finite, with px^2 + py^2 = 1".into()));
        }
        if !py.is_finite() {
            return Err(out_of_range("py", py, "finite, with px^2 + py^2 = 1".into()));
        }
        let norm = (px * px + py * py).sqrt();
        if (norm - 1.0).abs() > 1e-6 {
            return Err(out_of_range("|(px, py)|", norm, "1 +- 1e-6 (a unit direction)".into()));
        }
        if !(k.is_finite() && (0.0..=1.0).contains(&k)) {
            return Err(out_of_range("K", k, "0 ..= 1".into()));
        }
        if !(frequency_hz.is_finite() && frequency_hz >= 0.0) {
            return Err(out_of_range("frequency_hz", frequency_hz, ">= 0 Hz (finite)".into()));
        }
        let amplitudes = [k * px, -k * COS60 * px + k * SIN60 * py, -k * COS60 * px - k * SIN60 * py];
        Ok(ActuationCommand { amplitudes, frequency_hz })
    }

    /// Checks |u_i| <= 1 (finite) and 0 <= f <= `max_frequency_hz`.
    pub fn validate(&self, max_frequency_hz: f64) -> Result<(), CommandError> {
        const NAMES: [&str; 3] = ["amplitudes[0]", "amplitudes[1]", "amplitudes[2]"];
        for (i, &u) in self.amplitudes.iter().enumerate() {
            if !(u.is_finite() && u.abs() <= 1.0) {
                return Err(out_of_range(NAMES[i], u, "-1 ..= 1".into()));
            }
        }
        let f = self.frequency_hz;
        if !(f.is_finite() && (0.0..=max_frequency_hz).contains(&f)) {
            return Err(out_of_range("frequency_hz", f, format!("0 ..= {max_frequency_hz} Hz (max_frequency_hz)")));
        }
        Ok(())
    }

    /// The equivalent gain K of the amplitudes: sqrt(2/3 sum u_i^2), capped at 1. Exactly K for a command from
    /// [`from_direction`](Self::from_direction) (since sum (e_i . p)^2 = 3/2 for a unit p). Scales the cabling
    /// bias; 0 means the feet never release and no step (or slip) happens.
    pub fn activity(&self) -> f64 {
        let s: f64 = self.amplitudes.iter().map(|u| u * u).sum();
        (CHANNEL_STEP_FRACTION * s).sqrt().min(1.0)
    }

    /// Noise-free displacement per period, nm: L * 2/3 * sum_i u_i e_i (= L K p for a command from (8)).
    pub fn ideal_step_nm(&self, step_length_nm: f64) -> [f64; 2] {
        channel_sum(&self.amplitudes, &[1.0; 3], step_length_nm)
    }

    /// Noise-free, disturbance-free velocity, nm/s: the ideal step times the frequency.
    pub fn ideal_velocity_nm_per_s(&self, step_length_nm: f64) -> [f64; 2] {
        let s = self.ideal_step_nm(step_length_nm);
        [s[0] * self.frequency_hz, s[1] * self.frequency_hz]
    }
}

/// L * 2/3 * sum_i u_i g_i e_i: the step of the three channels with per-channel length factors g_i.
pub(crate) fn channel_sum(u: &[f64; 3], gain: &[f64; 3], step_length_nm: f64) -> [f64; 2] {
    let mut d = [0.0; 2];
    for i in 0..3 {
        let a = CHANNEL_STEP_FRACTION * step_length_nm * u[i] * gain[i];
        d[0] += a * CHANNEL_AXES[i][0];
        d[1] += a * CHANNEL_AXES[i][1];
    }
    d
}

fn out_of_range(field: &'static str, value: f64, range: String) -> CommandError {
    CommandError::OutOfRange { field, value, range }
}
