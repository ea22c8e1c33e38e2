//! Brightness/contrast tracking, equations (5)-(7), against the SEM's law (4).

use crate::BcError;

/// The paper's law (4), p = s e^(c k1) + (b - k2) k3, with the constants Jasper and Fatikow fitted for their
/// Zeiss LEO 1450 (section II-D). Defined here rather than taken from `sem_sim::law4` so that the firmware does
/// not depend on the simulated microscope; the values are the same.
pub mod law4 {
    /// k1 = 28: contrast exponent (the paper's (6) writes ln f / a; a is this k1).
    pub const K1: f64 = 28.0;
    /// k2 = 0.496: brightness at which the offset is zero.
    pub const K2: f64 = 0.496;
    /// k3 = 26000: offset per unit brightness, pixel units.
    pub const K3: f64 = 26000.0;

    /// Pixel value for detector signal `s` at brightness `b` and contrast `c` (no ADC clipping).
    pub fn pixel(s: f64, b: f64, c: f64) -> f64 {
        s * (c * K1).exp() + (b - K2) * K3
    }
}

/// Tracker parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BcConfig {
    /// d_b: the brightest pixel value to hold (stored at the start of an operation).
    pub desired_bright: f64,
    /// d_d: the darkest pixel value to hold; must be < d_b.
    pub desired_dark: f64,
    /// First-order low-pass factor alpha applied to both changes: c' = c + alpha ln(f)/k1,
    /// b' = b + alpha ((d_b + d_d)/2 - (p_b + p_d)/2)/k3. alpha = 1 is the unfiltered (5)-(7). A setting error
    /// decays like (1 - alpha)^n: time constant -1/ln(1 - alpha) updates. Default **0.05**: 19.5 updates,
    /// about 20 ms at one update per millisecond, which averages the extreme pixels of some 40 noisy lines
    /// (variance factor alpha/(2 - alpha) = 0.026) while still following brightness drifts of seconds.
    /// Range: 0 < alpha <= 1.
    pub filter: f64,
    /// k1 of law (4), default [`law4::K1`].
    pub k1: f64,
    /// k3 of law (4), default [`law4::K3`].
    pub k3: f64,
}

impl BcConfig {
    /// Desired extremes with the default filter and the paper's constants.
    pub fn new(desired_bright: f64, desired_dark: f64) -> BcConfig {
        BcConfig { desired_bright, desired_dark, filter: 0.05, k1: law4::K1, k3: law4::K3 }
    }

    /// Checks the ranges; the message names the field.
    pub fn validate(&self) -> Result<(), crate::ControlError> {
        use crate::ControlError::OutOfRange;
        if !self.desired_bright.is_finite() {
            return Err(OutOfRange { field: "desired_bright", value: self.desired_bright, range: "finite" });
        }
        if !(self.desired_dark.is_finite() && self.desired_dark < self.desired_bright) {
            return Err(OutOfRange {
                field: "desired_dark",
                value: self.desired_dark,
                range: "finite and < desired_bright",
            });
        }
        if !(self.filter > 0.0 && self.filter <= 1.0) {
            return Err(OutOfRange { field: "filter", value: self.filter, range: "0 < alpha <= 1" });
        }
        if !(self.k1.is_finite() && self.k1 > 0.0) {
            return Err(OutOfRange { field: "k1", value: self.k1, range: "> 0 (finite)" });
        }
        if !(self.k3.is_finite() && self.k3 > 0.0) {
            return Err(OutOfRange { field: "k3", value: self.k3, range: "> 0 (finite)" });
        }
        Ok(())
    }
}

/// The settings after one accepted line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BcUpdate {
    /// New brightness b in 0 ..= 1.
    pub brightness: f64,
    /// New contrast c in 0 ..= 1.
    pub contrast: f64,
    /// f of (5) for this line.
    pub factor: f64,
    /// Whether b was clamped to 0 or 1 (the desired levels are out of reach of the brightness range).
    pub brightness_clamped: bool,
    /// Whether c was clamped to 0 or 1.
    pub contrast_clamped: bool,
}

/// Holds the brightest and darkest pixel of each line at d_b and d_d by adjusting the SEM's brightness and
/// contrast (section II-D). Feed one line's extremes per [`update`](Self::update); write the returned settings
/// to the SEM.
#[derive(Debug, Clone, PartialEq)]
pub struct BrightnessContrastTracker {
    cfg: BcConfig,
    b: f64,
    c: f64,
    accepted: u64,
    rejected: u64,
}

impl BrightnessContrastTracker {
    /// A tracker starting from the SEM's present settings `brightness`, `contrast` (each 0 ..= 1).
    pub fn new(cfg: BcConfig, brightness: f64, contrast: f64) -> Result<Self, crate::ControlError> {
        use crate::ControlError::OutOfRange;
        cfg.validate()?;
        if !(0.0..=1.0).contains(&brightness) {
            return Err(OutOfRange { field: "brightness", value: brightness, range: "0 ..= 1" });
        }
        if !(0.0..=1.0).contains(&contrast) {
            return Err(OutOfRange { field: "contrast", value: contrast, range: "0 ..= 1" });
        }
        Ok(BrightnessContrastTracker { cfg, b: brightness, c: contrast, accepted: 0, rejected: 0 })
    }

    /// The configuration.
    pub fn config(&self) -> &BcConfig {
        &self.cfg
    }

    /// Present brightness setting.
    pub fn brightness(&self) -> f64 {
        self.b
    }

    /// Present contrast setting.
    pub fn contrast(&self) -> f64 {
        self.c
    }

    /// Lines accepted so far.
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// Lines rejected so far (non-finite, or brightest <= darkest).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// One line with brightest pixel `p_b` and darkest `p_d`:
    /// f = (d_b - d_d)/(p_b - p_d) (5); c' = c + alpha ln(f)/k1 (6); b' = b + alpha ((d_b + d_d)/2 -
    /// (p_b + p_d)/2)/k3 (7); each clamped to 0 ..= 1 with a flag. Both use the same line (the old b and c).
    /// Rejected lines change nothing but the rejection counter.
    ///
    /// Lines whose extremes sit on the ADC rails (0 or full scale) underestimate the span and would push the
    /// contrast up even when it is already too high; the caller should not feed clipped extremes.
    pub fn update(&mut self, p_b: f64, p_d: f64) -> Result<BcUpdate, BcError> {
        let reject = |s: &mut Self, e| {
            s.rejected += 1;
            Err(e)
        };
        if !p_b.is_finite() {
            return reject(self, BcError::NonFinite { which: "brightest", value: p_b });
        }
        if !p_d.is_finite() {
            return reject(self, BcError::NonFinite { which: "darkest", value: p_d });
        }
        if p_b <= p_d {
            return reject(self, BcError::NoSpan { brightest: p_b, darkest: p_d });
        }
        let cfg = &self.cfg;
        let f = (cfg.desired_bright - cfg.desired_dark) / (p_b - p_d);
        let c_new = self.c + cfg.filter * f.ln() / cfg.k1;
        let mid_err = (cfg.desired_bright + cfg.desired_dark) / 2.0 - (p_b + p_d) / 2.0;
        let b_new = self.b + cfg.filter * mid_err / cfg.k3;
        let (b, b_cl) = clamp01(b_new);
        let (c, c_cl) = clamp01(c_new);
        self.b = b;
        self.c = c;
        self.accepted += 1;
        Ok(BcUpdate { brightness: b, contrast: c, factor: f, brightness_clamped: b_cl, contrast_clamped: c_cl })
    }
}

fn clamp01(v: f64) -> (f64, bool) {
    if v < 0.0 {
        (0.0, true)
    } else if v > 1.0 {
        (1.0, true)
    } else {
        (v, false)
    }
}
