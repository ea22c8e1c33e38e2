//! Register encoding of the beam transform (SPEC section 12) and the path check the task API applies through
//! it. The hardware's exact arithmetic is the golden model's and the RTL's business; this module only knows the
//! register formats and the *bound* of the transform's quantisation, which is all the API needs to reject a
//! path that would leave the DAC range.

use crate::ports::{
    REG_XF_COMMIT, REG_XF_CX, REG_XF_CY, REG_XF_M00, REG_XF_M01, REG_XF_M10, REG_XF_M11, REG_XF_OX, REG_XF_OY, XF_ONE,
};
use crate::task::TaskError;

/// Smallest and largest signed 2.16 coefficient (raw).
pub const XF_COEF_MIN: i32 = -(1 << 17);
pub const XF_COEF_MAX: i32 = (1 << 17) - 1;

/// The register values of one transform: coefficients (signed 2.16 raw), centre (14.14 raw), offset (integer LSB).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct XfRegs {
    /// m00, m01, m10, m11.
    pub m: [i32; 4],
    pub centre: (u32, u32),
    pub offset: (i16, i16),
}

impl Default for XfRegs {
    fn default() -> Self {
        XfRegs::identity()
    }
}

impl XfRegs {
    /// The reset transform: the DAC shows floor(p).
    pub fn identity() -> XfRegs {
        XfRegs { m: [XF_ONE, 0, 0, XF_ONE], centre: (0, 0), offset: (0, 0) }
    }

    /// M = scale * R(theta) about `centre` (DAC LSB), then `offset` (DAC LSB). Coefficients are rounded to the
    /// nearest 2^-16; the centre to the nearest 2^-14. Errors name the parameter and its range.
    pub fn similarity(scale: f64, theta: f64, centre: (f64, f64), offset: (i32, i32)) -> Result<XfRegs, TaskError> {
        let bad = |field: &'static str, value: f64, allowed: &'static str| TaskError::OutOfRange {
            field,
            value: value.to_string(),
            allowed,
        };
        if !scale.is_finite() || scale.abs() > 1.99998 {
            return Err(bad("scale", scale, "-1.99998 ..= 1.99998"));
        }
        if !theta.is_finite() {
            return Err(bad("theta", theta, "a finite angle in radians"));
        }
        for (f, v) in [("centre.x", centre.0), ("centre.y", centre.1)] {
            if !(0.0..16384.0).contains(&v) {
                return Err(bad(f, v, "0 ..= 16383.99993896 DAC LSB"));
            }
        }
        for (f, v) in [("offset.x", offset.0), ("offset.y", offset.1)] {
            if !(i16::MIN as i32..=i16::MAX as i32).contains(&v) {
                return Err(bad(f, v as f64, "-32768 ..= 32767 DAC LSB"));
            }
        }
        let q = |v: f64| ((v * XF_ONE as f64).round() as i32).clamp(XF_COEF_MIN, XF_COEF_MAX);
        let (s, c) = theta.sin_cos();
        let p = |v: f64| ((v * 16384.0).round() as u32).min((1 << 28) - 1);
        Ok(XfRegs {
            m: [q(scale * c), q(-scale * s), q(scale * s), q(scale * c)],
            centre: (p(centre.0), p(centre.1)),
            offset: (offset.0 as i16, offset.1 as i16),
        })
    }

    /// The register writes that program this transform and the commit that applies it atomically.
    pub fn writes(&self) -> [(u8, u32); 9] {
        [
            (REG_XF_M00, self.m[0] as u32),
            (REG_XF_M01, self.m[1] as u32),
            (REG_XF_M10, self.m[2] as u32),
            (REG_XF_M11, self.m[3] as u32),
            (REG_XF_CX, self.centre.0),
            (REG_XF_CY, self.centre.1),
            (REG_XF_OX, self.offset.0 as i32 as u32),
            (REG_XF_OY, self.offset.1 as i32 as u32),
            (REG_XF_COMMIT, 1),
        ]
    }

    /// Check that every position of a straight path from `start` to `end` (raw 14.14, both included) maps
    /// inside the DAC range, using the hardware's quantisation (SPEC section 12): per output axis the value is
    /// o + floor((m_r0 qx + m_r1 qy) / 2^19) with q = floor((p - c) / 2^11). Along a straight path each q
    /// component is monotone, so each product term is monotone and takes its extremes at the ends; the sum is
    /// bounded by the sum of the terms' extremes. The check is exact when both terms move the same way and
    /// conservative (never lets a wrap through) otherwise.
    pub fn check_line(&self, start: (u32, u32), end: (u32, u32), what: &'static str) -> Result<(), TaskError> {
        let q = |p: u32, c: u32| (p as i64 - c as i64) >> 11; // signed 15.3, floor
        let (qx0, qx1) = (q(start.0, self.centre.0), q(end.0, self.centre.0));
        let (qy0, qy1) = (q(start.1, self.centre.1), q(end.1, self.centre.1));
        for (axis, row, o) in [('x', 0usize, self.offset.0), ('y', 2, self.offset.1)] {
            let (a, b) = (self.m[row] as i64, self.m[row + 1] as i64);
            let (t0, t1) = (a * qx0, a * qx1);
            let (u0, u1) = (b * qy0, b * qy1);
            let lo = o as i64 + ((t0.min(t1) + u0.min(u1)) >> 19);
            let hi = o as i64 + ((t0.max(t1) + u0.max(u1)) >> 19);
            if lo < 0 {
                return Err(TaskError::TransformLeavesRange { axis, what, value: lo as f64 });
            }
            if hi > 16383 {
                return Err(TaskError::TransformLeavesRange { axis, what, value: hi as f64 });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_encodes_one_and_commit() {
        let w = XfRegs::identity().writes();
        assert_eq!(w[0], (REG_XF_M00, 0x10000));
        assert_eq!(w[8], (REG_XF_COMMIT, 1));
        assert_eq!(XfRegs::similarity(1.0, 0.0, (0.0, 0.0), (0, 0)).unwrap(), XfRegs::identity());
    }

    #[test]
    fn negative_values_are_sign_extended_words() {
        let x = XfRegs::similarity(0.5, std::f64::consts::FRAC_PI_2, (8192.0, 8192.0), (-5, 8192)).unwrap();
        assert_eq!(x.m, [0, -(1 << 15), 1 << 15, 0]);
        let w = x.writes();
        assert_eq!(w[1].1, 0xFFFF_8000);
        assert_eq!(w[6].1, (-5i32) as u32);
    }

    #[test]
    fn line_check_through_the_transform() {
        let id = XfRegs::identity();
        let top = (1 << 28) - 1;
        assert!(id.check_line((0, 0), (top, top), "path").is_ok(), "identity: the whole range is legal");
        let e = XfRegs { offset: (-100, 0), ..id }.check_line((50 << 14, 0), (200 << 14, 0), "path").unwrap_err();
        assert!(e.to_string().contains("axis x") && e.to_string().contains("-50"), "{e}");
        // 90 degrees about (8192, 8192) with offset 8192: x' = 8192 - (y - 8192) = 16384 - y. A vertical line
        // y = 100 .. 200 maps to x' = 16284 .. 16184 (inside); one reaching y = 0 maps to 16384 (one past the top).
        let rot = XfRegs::similarity(1.0, std::f64::consts::FRAC_PI_2, (8192.0, 8192.0), (8192, 8192)).unwrap();
        assert!(rot.check_line((100 << 14, 100 << 14), (100 << 14, 200 << 14), "path").is_ok());
        assert!(rot.check_line((100 << 14, 0), (100 << 14, 200 << 14), "path").is_err());
    }

    #[test]
    fn bad_parameters_are_named() {
        assert!(XfRegs::similarity(2.5, 0.0, (0.0, 0.0), (0, 0)).unwrap_err().to_string().contains("`scale`"));
        assert!(XfRegs::similarity(1.0, f64::NAN, (0.0, 0.0), (0, 0)).unwrap_err().to_string().contains("`theta`"));
        assert!(XfRegs::similarity(1.0, 0.0, (0.0, 0.0), (40000, 0)).unwrap_err().to_string().contains("`offset.x`"));
    }
}
