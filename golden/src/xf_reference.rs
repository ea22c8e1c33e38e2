//! Floating-point reference of the beam transform (SPEC section 12), and the way from physical parameters to
//! register values.
//!
//! The real-valued transform is `r = o + s R(theta) (p - c)`: rotation by `theta` (radians, counter-clockwise in
//! DAC coordinates: x right, y up) about the centre `c`, scaling by `s`, then the integer offset `o`. It is
//! computed with `nalgebra` ([`Rotation2`], [`Matrix2`], [`Vector2`]) in `f64`. The hardware computes the same
//! map in fixed point ([`XfSet::apply`]); [`XfParams::to_set`] says how the parameters become register values,
//! and [`XfParams::register_writes`] gives the `(reg_addr, reg_wdata)` writes that program them.
//!
//! # Quantisation of the parameters
//!
//! * Coefficients `M = s R(theta)`, i.e. `m00 = s cos`, `m01 = -s sin`, `m10 = s sin`, `m11 = s cos`, are each
//!   rounded to the nearest multiple of 2^-16 (ties away from zero, [`f64::round`]): error at most 2^-17.
//!   `|s| <= XF_SCALE_MAX = 1.99998` keeps every rounded coefficient inside the signed 2.16 range.
//! * The centre is rounded to the nearest 14.14 position (2^-14 LSB, ties away from zero) and must lie in
//!   `0 ..= 16383.99993896`. The error bounds below assume a centre that is exactly a 14.14 value.
//! * The offset is an integer and must fit a signed 16-bit register.
//!
//! # Error bound (SPEC section 12)
//!
//! For a 14.14 position `p` and a 14.14 centre `c`, the value the hardware floors, `w = o + m_q q` (rounded
//! coefficients `m_q`, truncated `q`), differs from `r` per axis by
//! `|w - r| <= |s| (|cos| + |sin|) 2^-3 + 2 * 2^-17 * 16384` (truncation of q: each component of `q - (p - c)` is
//! in `(-2^-3, 0]`; coefficient rounding: `|q| <= 16384`); see [`pre_floor_error_bound`]. For `|s| <= 1.99998`
//! that is `< 0.604`, so before saturation the DAC code `floor(w)` differs from `floor(r)` by at most 1 LSB.
//!
//! No IO, no dependency on the RTL.

use nalgebra::{Matrix2, Rotation2, Vector2};
use scan_iface::POS_MAX_RAW;

use crate::xf::{XfCoef, XfSet, XF_COEF_MAX_RAW, XF_COEF_MIN_RAW};
use crate::U18F14;

/// Largest `|scale|` the documented error bound and the coefficient range cover.
pub const XF_SCALE_MAX: f64 = 1.99998;

/// Largest `|q|` component in LSB: `p - c` lies in `(-16384, 16384)`, so `q = trunc_3(p - c)` in `-16384 ..= 16383.875`.
pub const XF_Q_MAX: f64 = 16384.0;

/// Physical parameters of the beam transform: `r = offset + scale * R(theta) * (p - centre)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct XfParams {
    /// Scale factor s, `|s| <= XF_SCALE_MAX` (a negative s is a rotation by theta + pi).
    pub scale: f64,
    /// Rotation angle in radians (any finite value).
    pub theta: f64,
    /// Centre of rotation and scaling in DAC LSB (x, y), each in `0 ..= 16383.99993896`.
    pub centre: (f64, f64),
    /// Offset in DAC LSB (x, y), each fitting a signed 16-bit register.
    pub offset: (i32, i32),
}

impl Default for XfParams {
    fn default() -> Self {
        XfParams::IDENTITY
    }
}

/// Why a parameter set cannot be programmed.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum XfParamError {
    #[error("scale {0} is not finite or |scale| > {XF_SCALE_MAX}")]
    Scale(f64),
    #[error("theta {0} is not finite")]
    Theta(f64),
    #[error("centre {axis} = {value} is not finite or outside 0 ..= 16383.99993896 after rounding to 2^-14")]
    Centre { axis: char, value: f64 },
    #[error("offset {axis} = {value} does not fit a signed 16-bit register")]
    Offset { axis: char, value: i32 },
}

impl XfParams {
    /// s = 1, theta = 0, centre 0, offset 0: [`XfSet::IDENTITY`].
    pub const IDENTITY: XfParams = XfParams { scale: 1.0, theta: 0.0, centre: (0.0, 0.0), offset: (0, 0) };

    /// The rotation R(theta).
    pub fn rotation(&self) -> Rotation2<f64> {
        Rotation2::new(self.theta)
    }

    /// The real-valued matrix M = s R(theta).
    pub fn matrix(&self) -> Matrix2<f64> {
        self.rotation().matrix() * self.scale
    }

    /// The register values: coefficients rounded to the nearest 2^-16, the centre to the nearest 2^-14 (both
    /// ties away from zero), the offset as is. Checks every range first.
    pub fn to_set(&self) -> Result<XfSet, XfParamError> {
        if !self.scale.is_finite() || self.scale.abs() > XF_SCALE_MAX {
            return Err(XfParamError::Scale(self.scale));
        }
        if !self.theta.is_finite() {
            return Err(XfParamError::Theta(self.theta));
        }
        let centre = |axis: char, value: f64| {
            let raw = (value * 16384.0).round();
            if raw.is_finite() && (0.0..=POS_MAX_RAW as f64).contains(&raw) {
                Ok(U18F14::from_bits(raw as u32))
            } else {
                Err(XfParamError::Centre { axis, value })
            }
        };
        let offset = |axis: char, value: i32| i16::try_from(value).map_err(|_| XfParamError::Offset { axis, value });
        let c = (centre('x', self.centre.0)?, centre('y', self.centre.1)?);
        let o = (offset('x', self.offset.0)?, offset('y', self.offset.1)?);
        let m = self.matrix();
        let q = |v: f64| {
            let raw = (v * 65536.0).round() as i32;
            debug_assert!(
                (XF_COEF_MIN_RAW..=XF_COEF_MAX_RAW).contains(&raw),
                "|s| <= {XF_SCALE_MAX} keeps {v} in range"
            );
            XfCoef::from_bits(raw)
        };
        let m = [[q(m[(0, 0)]), q(m[(0, 1)])], [q(m[(1, 0)]), q(m[(1, 1)])]];
        Ok(XfSet::new(m, c, o).expect("ranges checked above"))
    }

    /// The register writes that program this parameter set and commit it ([`XfSet::register_writes`]).
    pub fn register_writes(&self) -> Result<[(u8, u32); 9], XfParamError> {
        Ok(self.to_set()?.register_writes())
    }

    /// The real-valued transform of a point (no quantisation at all).
    pub fn apply(&self, p: Vector2<f64>) -> Vector2<f64> {
        let o = Vector2::new(self.offset.0 as f64, self.offset.1 as f64);
        let c = Vector2::new(self.centre.0, self.centre.1);
        o + self.matrix() * (p - c)
    }
}

/// `o + s R(theta) (p - c)` for position `p` in DAC LSB: the unquantised reference the DAC code approximates
/// (before saturation, `floor` of it is within one LSB of the code; see the module documentation).
pub fn reference_dac(params: &XfParams, p: (f64, f64)) -> (f64, f64) {
    let r = params.apply(Vector2::new(p.0, p.1));
    (r.x, r.y)
}

/// The real-valued transform with the *register* values of `set` (rounded coefficients, 14.14 centre):
/// `o + m_q (p - c)`, no truncation of q and no floor. Before saturation the DAC code is `floor` of a value
/// within `(|m_i0| + |m_i1|) 2^-3` below or above this (only the truncation of q separates them).
pub fn reference_dac_set(set: &XfSet, p: (f64, f64)) -> (f64, f64) {
    let m = set.m();
    let m = Matrix2::new(m[0][0].to_num(), m[0][1].to_num(), m[1][0].to_num(), m[1][1].to_num());
    let (cx, cy) = set.c();
    let d = Vector2::new(p.0, p.1) - Vector2::new(cx.to_num(), cy.to_num());
    let r = Vector2::new(set.o().0 as f64, set.o().1 as f64) + m * d;
    (r.x, r.y)
}

/// The bound of SPEC section 12 on `|w - r|` per axis for these parameters: `|s| (|cos| + |sin|) 2^-3` (truncation
/// of q) plus `2 * 2^-17 * 16384 = 0.25` (coefficient rounding), for a 14.14 centre. At most
/// `2 sqrt(2) / 8 + 0.25 < 0.604` over the documented range.
pub fn pre_floor_error_bound(params: &XfParams) -> f64 {
    let (s, c) = params.theta.sin_cos();
    params.scale.abs() * (c.abs() + s.abs()) / 8.0 + 2.0 * XF_Q_MAX / 131072.0
}

/// The bound on a round trip through the hardware: `p` transformed with `(s, theta, c1, o1)`, the DAC code taken
/// as a position and transformed with `(1/s, -theta, c2 = o1, o2 = c1)` (integer `c1`, `o1`; the real
/// composition is the identity). The second code is `floor(p + delta)` with, per axis,
/// `|delta| < (|cos| + |sin|) / |s| * (1 + E1) + E2`: the first code is `r1 + e1 - f1` with `|e1| <= E1 =
/// |s| (|cos| + |sin|) / 8 + 0.25` and the floor's `f1` in `[0, 1)`, an error the second rotation turns and
/// scales by `1/|s|`; the second stage has integer inputs and an integer centre, so only its coefficient rounding
/// remains, `E2 = 0.25`. Hence the second code lies in `[floor(p - B), floor(p + B)]` with `B` returned here.
/// For `s = 1`, `B <= sqrt(2) (1 + sqrt(2)/8 + 0.25) + 0.25 = 2.2678`: within 3 LSB of `floor(p)` at any angle.
pub fn round_trip_bound(scale: f64, theta: f64) -> f64 {
    let (s, c) = theta.sin_cos();
    let l1 = c.abs() + s.abs();
    let e1 = scale.abs() * l1 / 8.0 + 2.0 * XF_Q_MAX / 131072.0;
    l1 / scale.abs() * (1.0 + e1) + 2.0 * XF_Q_MAX / 131072.0
}
