//! Direction (11)-(13) and step frequency (14) from the control vector.

/// Equations (11)-(13) with atan2: the unit direction (px, py) of the control vector d = (dx, dy).
///
/// **Convention.** The paper writes alpha = arctan(dy/dx), px = sin alpha, py = cos alpha. Taken literally
/// that is not the direction of d (for d = (1, 0) it gives alpha = 0 and p = (0, 1)), and arctan of a ratio
/// loses the quadrant. (12)-(13) are consistent when alpha is the *bearing*, measured from +y towards +x; so
/// here
///
/// ```text
/// alpha = atan2(dx, dy)     (bearing of d: 0 along +y, pi/2 along +x, range -pi ..= pi)
/// px = sin(alpha) = dx/|d|, py = cos(alpha) = dy/|d|
/// ```
///
/// which is the unit vector along d in all four quadrants and on the axes. For d = 0 the direction is
/// undefined; atan2(0, 0) = 0 gives (0, 1), harmless because the frequency (14) is then 0.
pub fn direction_from_control(dx: f64, dy: f64) -> (f64, f64) {
    let alpha = dx.atan2(dy);
    (alpha.sin(), alpha.cos())
}

/// Equation (14): f = Kf |d|, limited to 0 ..= `max_frequency_hz`; returns (f, saturated).
///
/// With d in nm/s, `kf_hz_per_nm_s` is in Hz per nm/s; for a robot whose net full-amplitude step is L nm,
/// Kf = 1/L makes the robot's speed L f equal |d| (the paper's Kf translates um/s to Hz: 1000/L Hz per um/s).
/// A NaN, zero or negative product gives 0 (no motion, not saturated); +infinity gives the limit.
pub fn step_frequency_hz(d_norm: f64, kf_hz_per_nm_s: f64, max_frequency_hz: f64) -> (f64, bool) {
    let f = kf_hz_per_nm_s * d_norm;
    if f.is_nan() || f <= 0.0 {
        return (0.0, false);
    }
    if f > max_frequency_hz {
        (max_frequency_hz, true)
    } else {
        (f, false)
    }
}
