//! Tracker settings, their defaults and their validation.

use crate::coords::Calibration;

/// Clock cycles per second of the scan generator (25 MHz).
pub const CLOCK_HZ: f64 = 25e6;

/// An invalid tracker setting: names the field, the rejected value and the allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid tracker setting `{field}` = {value}: allowed {allowed}")]
pub struct SettingsError {
    pub field: &'static str,
    pub value: String,
    pub allowed: String,
}

fn bad(field: &'static str, value: impl std::fmt::Display, allowed: impl Into<String>) -> SettingsError {
    SettingsError { field, value: value.to_string(), allowed: allowed.into() }
}

/// Everything the tracking firmware can be told. Times are in 40 ns clock cycles.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackerConfig {
    /// Length of each of the two orthogonal line scans (nm), centred on the last known position. Default
    /// 3600 nm: the 2 um pattern plus the +-0.6 um tracking range on both sides, plus 200 nm of background,
    /// so that a pattern anywhere inside the tracking range lies wholly on the line. Range: > 0, and the line
    /// must fit the DAC range (checked against the calibration: at most 16000 LSB).
    pub line_length_nm: f64,
    /// Pixels per line N. Default 256 (14 nm pixels at the default length). Range 2 ..= 16384.
    pub pixels: u32,
    /// Samples per pixel A (pixel averaging). Default 32, so two lines take 2 x 8192 samples = 0.66 ms and the
    /// pair fits the paper's 1 ms update with the 100 us compute time. Range: a power of two in 1 ..= 16384.
    pub avg: u32,
    /// Settle cycles after the jump to each line's start. Default 64 (2.6 us): 8 scan-coil time constants of
    /// the simulated SEM (tau = 320 ns), so a 2.5 um jump has settled to 0.7 LSB. Range 0 ..= 65535.
    pub settle_cycles: u32,
    /// Threshold rule fraction alpha: T = pmin + alpha (pmax - pmin) of the previous scan of the same pattern
    /// and axis. Range 0 ..< 1 (alpha = 1 leaves no pixel above T). Default 0.25: on the FIB ring the darkest
    /// pixel is the trench and the brightest the column's edge, so 0.25 puts T between the background and the
    /// column top (tungsten preset: trench 1877, background 3177, column 4063, walls up to ~8500 LSB gives
    /// T ~ 3530) and the whole column, not only its two bright walls, weighs in the centre of gravity. Measured
    /// with `scangen track --golden-only --alpha A` (seed 1): stationary noise x/y 30.9/28.9 nm at 0.5,
    /// 12.6/13.7 at 0.3, 11.2/9.4 at 0.25, 19.5/18.8 at 0.2 (T reaches the background and its noise passes).
    pub alpha: f64,
    /// Lost if pmax - pmin of a line is below this (LSB). Default 1500: above the noise range of a patternless
    /// line for the tungsten preset (256 pixels of 32 samples on the background: pixel sigma ~160 LSB, range
    /// of 256 draws ~6 sigma ~ 1000 LSB), far below the ring's contrast (~6000 LSB). Range 0 ..= 16383.
    pub min_contrast_lsb: u16,
    /// Lost if fewer pixels than this lie above the threshold. Default 2. Range 1 ..= `pixels`.
    pub min_above: u16,
    /// Lost if a measured position moves more than this from the last known position, per axis (nm).
    /// Default 600 nm (the paper's +-0.6 um limit). Range: > 0 ..= line_length_nm / 2.
    pub tracking_range_nm: f64,
    /// Microcontroller compute time per update: cycles from the second result of a pair until the position is
    /// available and the next pair may be issued. Default 2500 (100 us, paper Section II-C). Range 0 ..= 25e6.
    pub compute_cycles: u64,
    /// Target update period: cycles between the issue of consecutive line pairs (one pair = one update of one
    /// pattern), kept if the scans and the compute time fit, otherwise the scheduler runs as fast as it can and
    /// reports the overrun. Default 25000 (1 ms: 1 kHz, two patterns alternately at 500 Hz each, as in the
    /// paper). Range 1 ..= 250e6.
    pub update_period_cycles: u64,
    /// The refinement stage (SPEC section 14, [`crate::refine`]): `Some(template)` makes every line's position the
    /// template fit from the unit's sums, the CoG staying for capture and as the fallback; `None` (default): the
    /// CoG alone. The caller loads `template.config.writes()` into the core before the first pair.
    pub refine: Option<crate::refine::RefineTemplate>,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            line_length_nm: 3600.0,
            pixels: 256,
            avg: 32,
            settle_cycles: 64,
            alpha: 0.25,
            min_contrast_lsb: 1500,
            min_above: 2,
            tracking_range_nm: 600.0,
            compute_cycles: 2500,
            update_period_cycles: 25_000,
            refine: None,
        }
    }
}

/// Cycles from the issue of a line pair to its second result, beyond the samples and settles: task FIFO pop,
/// beam transform latency (3), beam delay D, pixel completion and result push (4), result pop; an upper
/// estimate for D <= 16 (used only to report whether a period is feasible).
pub const PIPELINE_SLACK_CYCLES: u64 = 32;

impl TrackerConfig {
    /// Check every field; `cal` is needed to check that a line fits the DAC range.
    pub fn validate(&self, cal: &Calibration) -> Result<(), SettingsError> {
        let l = self.line_length_nm;
        if !(l.is_finite() && l > 0.0) {
            return Err(bad("line_length_nm", l, "> 0 nm (finite)"));
        }
        let codes = cal
            .nm_vec_to_dac(nalgebra::Vector2::new(l, 0.0))
            .norm()
            .max(cal.nm_vec_to_dac(nalgebra::Vector2::new(0.0, l)).norm());
        if codes > 16000.0 {
            let max = l * 16000.0 / codes;
            return Err(bad("line_length_nm", l, format!("> 0 ..= {max:.0} nm (16000 DAC LSB with this calibration)")));
        }
        if !(2..=16384).contains(&self.pixels) {
            return Err(bad("pixels", self.pixels, "2 ..= 16384"));
        }
        if !(self.avg.is_power_of_two() && self.avg <= 16384) {
            return Err(bad("avg", self.avg, "a power of two in 1 ..= 16384"));
        }
        if self.settle_cycles > 65535 {
            return Err(bad("settle_cycles", self.settle_cycles, "0 ..= 65535 cycles"));
        }
        if !(self.alpha.is_finite() && (0.0..1.0).contains(&self.alpha)) {
            return Err(bad("alpha", self.alpha, "0 ..< 1"));
        }
        if self.min_contrast_lsb > 16383 {
            return Err(bad("min_contrast_lsb", self.min_contrast_lsb, "0 ..= 16383 LSB"));
        }
        if !(1..=self.pixels).contains(&(self.min_above as u32)) {
            return Err(bad("min_above", self.min_above, format!("1 ..= pixels ({})", self.pixels)));
        }
        let r = self.tracking_range_nm;
        if !(r.is_finite() && r > 0.0 && r <= l / 2.0) {
            return Err(bad("tracking_range_nm", r, format!("> 0 ..= line_length_nm / 2 = {} nm", l / 2.0)));
        }
        if self.compute_cycles > 25_000_000 {
            return Err(bad("compute_cycles", self.compute_cycles, "0 ..= 25000000 cycles (1 s)"));
        }
        if !(1..=250_000_000).contains(&self.update_period_cycles) {
            return Err(bad("update_period_cycles", self.update_period_cycles, "1 ..= 250000000 cycles (10 s)"));
        }
        if let Some(t) = &self.refine {
            let d = t.max_disagree_px;
            if !(d.is_finite() && d > 0.0) {
                return Err(bad("refine.max_disagree_px", d, "> 0 pixels (finite)"));
            }
            let m = t.min_match;
            if !(m > 0.0 && m < 1.0) {
                return Err(bad("refine.min_match", m, "0 < min_match < 1 (of the template's contrast)"));
            }
            let sm = t.strong_match;
            if !(sm.is_finite() && sm >= m) {
                return Err(bad("refine.strong_match", sm, format!(">= refine.min_match ({m}), finite")));
            }
        }
        Ok(())
    }

    /// Samples of one line, N A.
    pub fn samples_per_line(&self) -> u64 {
        self.pixels as u64 * self.avg as u64
    }

    /// Shortest possible time per update (cycles): two lines with their settles, the pipeline, the compute time.
    pub fn min_update_cycles(&self) -> u64 {
        2 * (self.samples_per_line() + self.settle_cycles as u64) + PIPELINE_SLACK_CYCLES + self.compute_cycles
    }

    /// Target update rate (Hz).
    pub fn target_rate_hz(&self) -> f64 {
        CLOCK_HZ / self.update_period_cycles as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cal() -> Calibration {
        Calibration::isotropic(20000.0 / 16384.0, 8192.0).unwrap()
    }

    #[test]
    fn defaults_are_valid_and_fit_one_millisecond() {
        let c = TrackerConfig::default();
        c.validate(&cal()).unwrap();
        assert!(c.min_update_cycles() <= c.update_period_cycles, "{}", c.min_update_cycles());
        assert_eq!(c.target_rate_hz(), 1000.0);
    }

    #[test]
    fn each_bad_setting_names_its_field_and_range() {
        let d = TrackerConfig::default;
        let cases: Vec<(TrackerConfig, &str)> = vec![
            (TrackerConfig { line_length_nm: 0.0, ..d() }, "line_length_nm"),
            (TrackerConfig { line_length_nm: f64::NAN, ..d() }, "line_length_nm"),
            (TrackerConfig { line_length_nm: 30000.0, ..d() }, "line_length_nm"),
            (TrackerConfig { pixels: 1, ..d() }, "pixels"),
            (TrackerConfig { pixels: 16385, ..d() }, "pixels"),
            (TrackerConfig { avg: 3, ..d() }, "avg"),
            (TrackerConfig { avg: 32768, ..d() }, "avg"),
            (TrackerConfig { settle_cycles: 65536, ..d() }, "settle_cycles"),
            (TrackerConfig { alpha: 1.0, ..d() }, "alpha"),
            (TrackerConfig { alpha: -0.1, ..d() }, "alpha"),
            (TrackerConfig { min_contrast_lsb: 16384, ..d() }, "min_contrast_lsb"),
            (TrackerConfig { min_above: 0, ..d() }, "min_above"),
            (TrackerConfig { min_above: 257, ..d() }, "min_above"),
            (TrackerConfig { tracking_range_nm: 0.0, ..d() }, "tracking_range_nm"),
            (TrackerConfig { tracking_range_nm: 2000.0, ..d() }, "tracking_range_nm"),
            (TrackerConfig { compute_cycles: 25_000_001, ..d() }, "compute_cycles"),
            (TrackerConfig { update_period_cycles: 0, ..d() }, "update_period_cycles"),
        ];
        let step: Vec<f64> = (0..256).map(|i| if (100..150).contains(&i) { 1000.0 } else { 0.0 }).collect();
        let t = crate::refine::RefineTemplate::from_profile(&step, &[1.0; 256], 5, 0, 128.0, 16.0).unwrap();
        let mut cases = cases;
        for (d_px, m, field) in [
            (0.0, 0.3, "refine.max_disagree_px"),
            (16.0, 0.0, "refine.min_match"),
            (16.0, 1.0, "refine.min_match"),
            (16.0, f64::NAN, "refine.min_match"),
        ] {
            let refine = Some(crate::refine::RefineTemplate { max_disagree_px: d_px, min_match: m, ..t.clone() });
            cases.push((TrackerConfig { refine, ..d() }, field));
        }
        for sm in [0.2, f64::NAN, f64::INFINITY] {
            let refine = Some(crate::refine::RefineTemplate { strong_match: sm, ..t.clone() });
            cases.push((TrackerConfig { refine, ..d() }, "refine.strong_match"));
        }
        for (c, field) in cases {
            let e = c.validate(&cal()).unwrap_err();
            let msg = e.to_string();
            assert_eq!(e.field, field, "{msg}");
            assert!(msg.contains(&format!("`{field}`")) && msg.contains("allowed"), "{msg}");
        }
    }
}
