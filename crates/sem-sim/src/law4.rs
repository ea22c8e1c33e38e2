//! The SEM's brightness/contrast law, equation (4) of Jasper and Fatikow (CASE 2010), measured on a Zeiss LEO 1450:
//!
//! p = s * e^(c * k1) + (b - k2) * k3
//!
//! with p the pixel value (ADC LSB), s the detector signal (here in "ADC LSB at contrast 0", see
//! [`crate::SemConfig::detector_gain_lsb_per_electron`]), b the brightness and c the contrast setting (both 0..1,
//! i.e. 0..100 %), and the paper's fitted constants k1 = 28, k2 = 0.496, k3 = 26000. Brightness is a linear
//! offset, contrast an exponential gain.

/// Exponential contrast constant k1 of law (4) (dimensionless; paper, Section II-D).
pub const K1: f64 = 28.0;
/// Brightness zero point k2 of law (4) (dimensionless; paper, Section II-D).
pub const K2: f64 = 0.496;
/// Brightness scale k3 of law (4) (ADC LSB per unit brightness; paper, Section II-D).
pub const K3: f64 = 26000.0;

/// Contrast gain e^(c k1) of law (4).
#[inline]
pub fn contrast_gain(c: f64) -> f64 {
    (c * K1).exp()
}

/// Brightness offset (b - k2) k3 of law (4), in ADC LSB.
#[inline]
pub fn brightness_offset(b: f64) -> f64 {
    (b - K2) * K3
}

/// Law (4): pixel value p (ADC LSB, before noise of the ADC input and before clipping) from detector signal `s`.
#[inline]
pub fn pixel_from_signal(s: f64, b: f64, c: f64) -> f64 {
    s * contrast_gain(c) + brightness_offset(b)
}

/// The inverse of law (4): the detector signal s that gives pixel value `p` at brightness `b`, contrast `c`.
#[inline]
pub fn signal_from_pixel(p: f64, b: f64, c: f64) -> f64 {
    (p - brightness_offset(b)) / contrast_gain(c)
}

/// The brightness b that puts detector signal `s` at pixel value `p` for contrast `c` (inverse in b).
pub fn brightness_for(p: f64, s: f64, c: f64) -> f64 {
    (p - s * contrast_gain(c)) / K3 + K2
}

/// The contrast c that maps the signal difference `ds` onto the pixel difference `dp` (inverse in c; both must
/// have the same sign and be non-zero, else NaN).
pub fn contrast_for(dp: f64, ds: f64) -> f64 {
    (dp / ds).ln() / K1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        for &b in &[0.0, 0.3, 0.496, 0.55, 1.0] {
            for &c in &[0.0, 0.1, 0.3, 0.5, 1.0] {
                for &s in &[0.0, 1e-3, 0.5, 3.0, 1e3] {
                    let p = pixel_from_signal(s, b, c);
                    let s2 = signal_from_pixel(p, b, c);
                    assert!((s2 - s).abs() <= 1e-9 * s.abs().max(1e-6), "s {s} b {b} c {c}: {s2}");
                    assert!((brightness_for(p, s, c) - b).abs() < 1e-9);
                }
                let ds = 2.5;
                let dp = pixel_from_signal(1.0 + ds, b, c) - pixel_from_signal(1.0, b, c);
                assert!((contrast_for(dp, ds) - c).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn paper_constants() {
        // c = 0: the offset alone, b = k2 gives zero offset.
        assert_eq!(pixel_from_signal(100.0, K2, 0.0), 100.0);
        assert!((brightness_offset(1.0) - 13104.0).abs() < 1e-9);
    }
}
