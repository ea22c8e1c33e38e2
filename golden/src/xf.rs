//! The beam transform of SPEC section 12, bit-exact: one coefficient set ([`XfSet`]) and the integer datapath
//! that maps a 14.14 position pair to a DAC code pair ([`XfSet::apply`]).
//!
//! ```text
//! q     = trunc_3(p - c)                    signed 15.3 (18 bits), p - c rounded toward -inf to 2^-3 LSB
//! u     = m00*qx + m01*qy                   m..: signed 2.16 (18 bits); each product signed 17.19 (36 bits)
//! v     = m10*qx + m11*qy
//! dac_x = sat14(ox + floor(u / 2^19))       o.: signed 16-bit integer offset; sat14: clamp to 0 ..= 16383
//! dac_y = sat14(oy + floor(v / 2^19))
//! ```
//!
//! The formats are carried by the types: coefficients are [`XfCoef`] (`FixedI32<U16>`, holding 18-bit values),
//! q is [`XfQ`] (`FixedI32<U3>`, 18-bit values), each product is a [`FixedI32::wide_mul`] into [`XfAcc`]
//! (`FixedI64<U19>`), exact; the sum of the two products is exact in 64 bits (|u| <= 2^35). Both roundings are
//! arithmetic shifts (toward minus infinity).

use fixed::types::extra::{U16, U19, U3};
use fixed::{FixedI32, FixedI64};
use scan_iface::{
    XfRegs, CODE_MAX, POS_MAX_RAW, REG_XF_COMMIT, REG_XF_CX, REG_XF_CY, REG_XF_M00, REG_XF_M01, REG_XF_M10, REG_XF_M11,
    REG_XF_OX, REG_XF_OY, XF_ONE,
};

use crate::{I18F14, U18F14};

/// A transform coefficient, signed 2.16: an 18-bit value (`-2.0 ..= 1.99998474`) in a 32-bit fixed-point type.
pub type XfCoef = FixedI32<U16>;
/// `q = trunc_3(p - c)`, signed 15.3: an 18-bit value (`-16384.0 ..= 16383.875`) in a 32-bit fixed-point type.
pub type XfQ = FixedI32<U3>;
/// A product or sum of products `m * q`, signed 17.19 (a product fits 36 bits, a sum of two 37).
pub type XfAcc = FixedI64<U19>;

/// Raw bounds of an 18-bit signed coefficient.
pub const XF_COEF_MIN_RAW: i32 = -(1 << 17);
pub const XF_COEF_MAX_RAW: i32 = (1 << 17) - 1;

/// The DAC codes the transform produces for one position pair, and whether either axis was clamped (an `XFSAT`
/// event when it is on the DAC).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct XfCode {
    pub x: u16,
    pub y: u16,
    /// `ox + floor(u / 2^19)` or `oy + floor(v / 2^19)` was outside `0 ..= 16383`.
    pub clamped: bool,
}

/// Why a value cannot be a transform register.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum XfSetError {
    #[error("coefficient m{row}{col} = {raw} raw is outside the signed 2.16 range -131072 ..= 131071")]
    Coef { row: usize, col: usize, raw: i32 },
    #[error("centre {axis} = {raw} raw is outside the 14.14 range 0 ..= 2^28-1")]
    Centre { axis: char, raw: u32 },
}

/// One coefficient set of the beam transform: the matrix `m` (row-major: `m[0] = [m00, m01]`, `m[1] = [m10, m11]`),
/// the centre `c` (14.14 positions) and the integer offset `o`. Always holds register-representable values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct XfSet {
    m: [[XfCoef; 2]; 2],
    c: (U18F14, U18F14),
    o: (i16, i16),
}

impl Default for XfSet {
    fn default() -> Self {
        XfSet::IDENTITY
    }
}

impl XfSet {
    /// m = 1 (0x10000 on the diagonal), c = 0, o = 0: the DAC shows `floor(p)` exactly (the reset set).
    pub const IDENTITY: XfSet = XfSet {
        m: [[XfCoef::from_bits(XF_ONE), XfCoef::ZERO], [XfCoef::ZERO, XfCoef::from_bits(XF_ONE)]],
        c: (U18F14::ZERO, U18F14::ZERO),
        o: (0, 0),
    };

    /// A set from fixed-point values; every coefficient must be an 18-bit signed 2.16 value and every centre a
    /// 28-bit 14.14 position.
    pub fn new(m: [[XfCoef; 2]; 2], c: (U18F14, U18F14), o: (i16, i16)) -> Result<XfSet, XfSetError> {
        for (row, r) in m.iter().enumerate() {
            for (col, v) in r.iter().enumerate() {
                let raw = v.to_bits();
                if !(XF_COEF_MIN_RAW..=XF_COEF_MAX_RAW).contains(&raw) {
                    return Err(XfSetError::Coef { row, col, raw });
                }
            }
        }
        for (axis, v) in [('x', c.0), ('y', c.1)] {
            if v.to_bits() > POS_MAX_RAW {
                return Err(XfSetError::Centre { axis, raw: v.to_bits() });
            }
        }
        Ok(XfSet { m, c, o })
    }

    /// A set from raw register values: coefficients as signed integers in units of 2^-16, centres in 2^-14 LSB.
    pub fn from_raw(m: [[i32; 2]; 2], c: (u32, u32), o: (i16, i16)) -> Result<XfSet, XfSetError> {
        let f = XfCoef::from_bits;
        XfSet::new(
            [[f(m[0][0]), f(m[0][1])], [f(m[1][0]), f(m[1][1])]],
            (U18F14::from_bits(c.0), U18F14::from_bits(c.1)),
            o,
        )
    }

    /// The set held by `scan_iface`'s register encoding (the one the task API checks paths through).
    pub fn from_regs(r: &XfRegs) -> Result<XfSet, XfSetError> {
        XfSet::from_raw([[r.m[0], r.m[1]], [r.m[2], r.m[3]]], r.centre, r.offset)
    }

    /// The same registers in `scan_iface`'s encoding.
    pub fn to_regs(&self) -> XfRegs {
        let m = |r: usize, c: usize| self.m[r][c].to_bits();
        XfRegs {
            m: [m(0, 0), m(0, 1), m(1, 0), m(1, 1)],
            centre: (self.c.0.to_bits(), self.c.1.to_bits()),
            offset: self.o,
        }
    }

    /// The matrix, row-major.
    pub fn m(&self) -> [[XfCoef; 2]; 2] {
        self.m
    }

    /// The centre (x, y).
    pub fn c(&self) -> (U18F14, U18F14) {
        self.c
    }

    /// The offset (x, y) in DAC LSB.
    pub fn o(&self) -> (i16, i16) {
        self.o
    }

    /// The register writes `(reg_addr, reg_wdata)` that load this set into the shadow registers, in address
    /// order `XF_M00 ..= XF_OY`, followed by the `XF_COMMIT` that makes it active. Every `wdata` passes the
    /// write validation of section 12 (coefficients and offsets sign-extended to 32 bits, centres < 2^28).
    pub fn register_writes(&self) -> [(u8, u32); 9] {
        let m = |r: usize, c: usize| self.m[r][c].to_bits() as u32;
        [
            (REG_XF_M00, m(0, 0)),
            (REG_XF_M01, m(0, 1)),
            (REG_XF_M10, m(1, 0)),
            (REG_XF_M11, m(1, 1)),
            (REG_XF_CX, self.c.0.to_bits()),
            (REG_XF_CY, self.c.1.to_bits()),
            (REG_XF_OX, self.o.0 as i32 as u32),
            (REG_XF_OY, self.o.1 as i32 as u32),
            (REG_XF_COMMIT, 1),
        ]
    }

    /// A shadow-register write (section 12) into this set: `Ok(true)` if `addr` is `XF_M00 ..= XF_OY` and `wdata`
    /// passes its rule (the field is stored), `Err(())` if it fails its rule (nothing changes, a `CFGERR`),
    /// `Ok(false)` for any other address. The rules look at all 32 bits of `wdata` (SPEC section 12, registers).
    #[inline]
    pub(crate) fn write(&mut self, addr: u8, wdata: u32) -> Result<bool, ()> {
        match addr {
            REG_XF_M00..=REG_XF_M11 => {
                // wdata must be the sign extension of its low 18 bits.
                let v = ((wdata << 14) as i32) >> 14;
                if v as u32 != wdata {
                    return Err(());
                }
                let i = (addr - REG_XF_M00) as usize;
                self.m[i >> 1][i & 1] = XfCoef::from_bits(v);
            }
            REG_XF_CX | REG_XF_CY => {
                if wdata > POS_MAX_RAW {
                    return Err(());
                }
                let c = U18F14::from_bits(wdata);
                if addr == REG_XF_CX {
                    self.c.0 = c;
                } else {
                    self.c.1 = c;
                }
            }
            REG_XF_OX | REG_XF_OY => {
                // wdata must be the sign extension of its low 16 bits.
                let v = wdata as i16;
                if v as i32 as u32 != wdata {
                    return Err(());
                }
                if addr == REG_XF_OX {
                    self.o.0 = v;
                } else {
                    self.o.1 = v;
                }
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// `q = trunc_3(p - c)` for both axes. `p - c` is exact in 14.14 (|p - c| < 2^14); dropping its 11 lowest
    /// fractional bits with an arithmetic shift rounds toward minus infinity.
    #[inline(always)]
    pub fn q(&self, p: (U18F14, U18F14)) -> (XfQ, XfQ) {
        #[inline(always)]
        fn q1(p: U18F14, c: U18F14) -> XfQ {
            let d = I18F14::from_bits(p.to_bits() as i32 - c.to_bits() as i32);
            XfQ::from_bits(d.to_bits() >> (14 - 3))
        }
        (q1(p.0, self.c.0), q1(p.1, self.c.1))
    }

    /// The unclamped codes `(ox + floor(u / 2^19), oy + floor(v / 2^19))`, exact (no intermediate rounding or
    /// wrap: every product is exact in 36 bits and the sums in 64; the one sum that needs 37 bits, u = 2^35 at
    /// m00 = m01 = -2.0, qx = qy = -16384, is +65536 LSB, not wrapped: SPEC section 12, "the sums are exact").
    #[inline(always)]
    pub fn unclamped(&self, p: (U18F14, U18F14)) -> (i64, i64) {
        let (qx, qy) = self.q(p);
        let [[m00, m01], [m10, m11]] = self.m;
        let u: XfAcc = m00.wide_mul(qx) + m01.wide_mul(qy);
        let v: XfAcc = m10.wide_mul(qx) + m11.wide_mul(qy);
        // floor(u / 2^19): the integer part of a 17.19 value, an arithmetic shift.
        (self.o.0 as i64 + (u.to_bits() >> 19), self.o.1 as i64 + (v.to_bits() >> 19))
    }

    /// The DAC codes of position `p`: [`XfSet::unclamped`] clamped to `0 ..= 16383`, with the clamp flag.
    #[inline(always)]
    pub fn apply(&self, p: (U18F14, U18F14)) -> XfCode {
        let (x, y) = self.unclamped(p);
        let max = CODE_MAX as i64;
        // Outside 0 ..= 16383 iff the value, as unsigned, exceeds 16383 (a negative one wraps to a huge one).
        let clamped = (x as u64).max(y as u64) > max as u64;
        XfCode { x: x.clamp(0, max) as u16, y: y.clamp(0, max) as u16, clamped }
    }
}
