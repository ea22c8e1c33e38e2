//! What the microcontroller does with one result record: the centre of gravity, the threshold of the next scan,
//! and the checks that decide whether the record still shows the pattern.
//!
//! **CoG** (paper eq. (3)): `c = sw / sv` in pixel units, with `sw = sum i t(p_i)`, `sv = sum t(p_i)` and
//! `t(p) = p - T` for `p >= T`, else 0, computed by the hardware during the scan.
//!
//! **Threshold rule** (paper Section II-A, "T can be determined based on the previous pattern scan"): the next
//! scan of the same pattern and axis uses
//! `T' = round(pmin + alpha (pmax - pmin))`, clamped to 0 ..= 16383, from this scan's darkest and brightest
//! pixel; `alpha` in [0, 1) (default 1/4, see `TrackerConfig::alpha`: on the ring it lies between background and
//! column top, so the whole column passes; 1/2 would keep only the bright column walls), and follows brightness
//! changes.
//!
//! **Lost** (checked in this order; a lost record never yields a position):
//! 1. `sv = 0`: no pixel above the threshold ([`LostReason::NoPixelAboveThreshold`]);
//! 2. `pmax - pmin < min_contrast` ([`LostReason::LowContrast`]): the line shows no pattern, only noise;
//! 3. `nabove < min_above` ([`LostReason::TooFewAbove`]): the CoG rests on too few pixels to be a pattern;
//! 4. (per update, in the tracker) a measured move beyond the tracking range from the last known position
//!    ([`LostReason::JumpBeyondRange`]), per axis, default +-600 nm (paper Section II-A: "the +-0.6 um range should
//!    be used as a limit for tracking").

use scan_iface::{ResultRecord, CODE_MAX};

use crate::coords::Axis;

/// Why a pattern is no longer tracked. Never accompanied by a position.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LostReason {
    #[error("{axis:?} line: no pixel above the threshold T = {threshold} (sv = 0)")]
    NoPixelAboveThreshold { axis: Axis, threshold: u16 },
    #[error("{axis:?} line: contrast pmax - pmin = {contrast} LSB below the minimum {min} LSB")]
    LowContrast { axis: Axis, contrast: u16, min: u16 },
    #[error("{axis:?} line: only {nabove} pixels above the threshold, minimum {min}")]
    TooFewAbove { axis: Axis, nabove: u16, min: u16 },
    #[error("{axis:?}: measured move {jump_nm:.1} nm beyond the tracking range +-{range_nm} nm")]
    JumpBeyondRange { axis: Axis, jump_nm: f64, range_nm: f64 },
    #[error("the next line scan would leave the DAC range: {0}")]
    OutOfField(String),
    #[error("{axis:?} line: result record for a {count}-pixel line, planned {planned}")]
    BadRecord { axis: Axis, count: u16, planned: u32 },
    #[error(
        "{axis:?} line: the template fit's contrast {contrast_rel:.3} of the template's is below {min} (no pattern)"
    )]
    NoMatch { axis: Axis, contrast_rel: f64, min: f64 },
}

/// The threshold rule: `round(pmin + alpha (pmax - pmin))`, clamped to 0 ..= 16383.
pub fn next_threshold(pmin: u16, pmax: u16, alpha: f64) -> u16 {
    let (lo, hi) = (pmin.min(pmax) as f64, pmin.max(pmax) as f64);
    (lo + alpha * (hi - lo)).round().clamp(0.0, CODE_MAX as f64) as u16
}

/// Limits of the record checks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecordLimits {
    pub min_contrast: u16,
    pub min_above: u16,
}

/// The CoG of a record in pixel units, or why the record shows no pattern (checks 1-3 of the module doc).
pub fn checked_cog(rec: &ResultRecord, threshold: u16, axis: Axis, lim: RecordLimits) -> Result<f64, LostReason> {
    if rec.sv == 0 {
        return Err(LostReason::NoPixelAboveThreshold { axis, threshold });
    }
    let contrast = rec.pmax.saturating_sub(rec.pmin);
    if contrast < lim.min_contrast {
        return Err(LostReason::LowContrast { axis, contrast, min: lim.min_contrast });
    }
    if rec.nabove < lim.min_above {
        return Err(LostReason::TooFewAbove { axis, nabove: rec.nabove, min: lim.min_above });
    }
    Ok(rec.sw as f64 / rec.sv as f64)
}

/// The hardware's record of a line of pixel values (for tests and for checking a record): exactly SPEC
/// section 6's sums, with threshold `t`.
pub fn record_of_pixels(pixels: &[u16], t: u16, id: u8) -> ResultRecord {
    let mut r = ResultRecord { id, pmin: u16::MAX, count: pixels.len() as u16, ..ResultRecord::default() };
    for (i, &p) in pixels.iter().enumerate() {
        let v = if p >= t { (p - t) as u64 } else { 0 };
        r.sw += i as u64 * v;
        r.sv += v as u32;
        r.pmin = r.pmin.min(p);
        r.pmax = r.pmax.max(p);
        r.nabove += (p > t) as u16;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: RecordLimits = RecordLimits { min_contrast: 100, min_above: 2 };

    #[test]
    fn cog_of_a_synthetic_record() {
        // A symmetric bump centred on pixel 10.5 on a background of 1000, threshold 1500.
        let mut px = vec![1000u16; 32];
        for (i, v) in [(9, 2000), (10, 3000), (11, 3000), (12, 2000)] {
            px[i] = v;
        }
        let r = record_of_pixels(&px, 1500, 3);
        assert_eq!(r.sv, 500 + 1500 + 1500 + 500);
        assert_eq!(r.nabove, 4);
        assert_eq!((r.pmin, r.pmax), (1000, 3000));
        let c = checked_cog(&r, 1500, Axis::X, LIM).unwrap();
        assert!((c - 10.5).abs() < 1e-12, "{c}");
        // An asymmetric one: weights 1 at 4 and 3 at 8 -> (4 + 24)/4 = 7.
        let mut px = vec![0u16; 16];
        px[4] = 101;
        px[8] = 103;
        let r = record_of_pixels(&px, 100, 0);
        assert_eq!(checked_cog(&r, 100, Axis::Y, RecordLimits { min_contrast: 0, min_above: 1 }).unwrap(), 7.0);
    }

    #[test]
    fn threshold_rule() {
        assert_eq!(next_threshold(1000, 3000, 0.5), 2000);
        assert_eq!(next_threshold(1000, 3000, 0.0), 1000);
        assert_eq!(next_threshold(1000, 3001, 0.25), 1500); // 1500.25 rounds down
        assert_eq!(next_threshold(1000, 3003, 0.5), 2002); // 2001.5 rounds away from zero
        assert_eq!(next_threshold(0, 16383, 0.999), 16367);
        assert_eq!(next_threshold(5, 5, 0.5), 5);
        // Swapped extremes (not produced by hardware) still give a threshold inside them.
        assert_eq!(next_threshold(3000, 1000, 0.5), 2000);
    }

    #[test]
    fn lost_records_give_no_position() {
        // sv = 0: everything below the threshold.
        let r = record_of_pixels(&[100, 200, 300, 250], 1000, 0);
        assert_eq!(
            checked_cog(&r, 1000, Axis::X, LIM),
            Err(LostReason::NoPixelAboveThreshold { axis: Axis::X, threshold: 1000 })
        );
        // Low contrast: a flat noisy line.
        let r = record_of_pixels(&[1000, 1040, 1010, 1060, 1020], 1030, 0);
        assert!(r.sv > 0);
        assert_eq!(
            checked_cog(&r, 1030, Axis::Y, LIM),
            Err(LostReason::LowContrast { axis: Axis::Y, contrast: 60, min: 100 })
        );
        // One single pixel above the threshold: too few.
        let r = record_of_pixels(&[1000, 1000, 5000, 1000], 3000, 0);
        assert_eq!(
            checked_cog(&r, 3000, Axis::X, LIM),
            Err(LostReason::TooFewAbove { axis: Axis::X, nabove: 1, min: 2 })
        );
    }
}
