//! CAN base data frames and the position-frame layout of CAN_SPEC section 7.

use thiserror::Error;

/// A base (11-bit identifier) data frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Frame {
    /// Identifier, 0..=0x7FF.
    pub id: u16,
    /// Data length code 0..=8 (the node rejects 9..=15: "frame too long").
    pub dlc: u8,
    /// Data bytes; only the first `dlc` are sent, the rest must be 0.
    pub data: [u8; 8],
}

/// A frame the node would refuse.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FrameError {
    #[error("frame field {field} = {value} is out of range: allowed 0..={max}")]
    Field { field: &'static str, value: i64, max: i64 },
}

impl Frame {
    /// A checked frame: `id` <= 0x7FF, `data.len()` <= 8.
    pub fn new(id: u16, data: &[u8]) -> Result<Frame, FrameError> {
        if id > 0x7FF {
            return Err(FrameError::Field { field: "id", value: id as i64, max: 0x7FF });
        }
        if data.len() > 8 {
            return Err(FrameError::Field { field: "dlc", value: data.len() as i64, max: 8 });
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Ok(Frame { id, dlc: data.len() as u8, data: d })
    }

    /// The data as the queue port `q_data_i` holds it: byte 0 in bits 63..56.
    pub fn data_word(&self) -> u64 {
        u64::from_be_bytes(self.data)
    }

    /// The payload bytes.
    pub fn payload(&self) -> &[u8] {
        &self.data[..self.dlc.min(8) as usize]
    }
}

/// Identifier of pattern 0's position frames (CAN_SPEC section 7); pattern `p` uses `POSITION_ID_BASE + p`.
pub const POSITION_ID_BASE: u16 = 0x100;
/// Largest pattern id a position frame carries.
pub const MAX_PATTERN: u8 = 15;
/// Position unit: 1/16 nm (signed 24-bit, CAN_SPEC section 7).
pub const POSITION_LSB_NM: f64 = 1.0 / 16.0;
/// Largest magnitude of a position coordinate, nm.
pub const POSITION_MAX_NM: f64 = ((1 << 23) - 1) as f64 * POSITION_LSB_NM;

/// Status bits of a position frame.
pub mod status {
    pub const VALID: u8 = 1;
    pub const LOST: u8 = 2;
    pub const CLIPPED: u8 = 4;
}

/// One tracked position as the firmware sends it to the robot controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionFrame {
    pub pattern: u8,
    /// Position in nm (quantised to 1/16 nm on the wire).
    pub x_nm: f64,
    pub y_nm: f64,
    pub seq: u8,
    pub status: u8,
}

/// A position that cannot be put into a position frame.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PositionError {
    #[error("position frame field {field} = {value} is out of range: allowed {min}..={max}")]
    Range { field: &'static str, value: f64, min: f64, max: f64 },
    #[error("frame id {0:#x} / dlc {1} is not a position frame (ids 0x100..=0x10f, dlc 8)")]
    NotPosition(u16, u8),
    #[error("position frame status {0:#04x} has reserved bits 3..7 set")]
    Status(u8),
}

fn coord(field: &'static str, v: f64) -> Result<i32, PositionError> {
    if !v.is_finite() || v.abs() > POSITION_MAX_NM {
        return Err(PositionError::Range { field, value: v, min: -POSITION_MAX_NM, max: POSITION_MAX_NM });
    }
    Ok((v / POSITION_LSB_NM).round() as i32)
}

impl PositionFrame {
    /// Encodes into a CAN frame (CAN_SPEC section 7), refusing out-of-range fields by name.
    pub fn encode(&self) -> Result<Frame, PositionError> {
        if self.pattern > MAX_PATTERN {
            return Err(PositionError::Range {
                field: "pattern",
                value: self.pattern as f64,
                min: 0.0,
                max: MAX_PATTERN as f64,
            });
        }
        if self.status & !7 != 0 {
            return Err(PositionError::Status(self.status));
        }
        let x = coord("x_nm", self.x_nm)?.to_be_bytes();
        let y = coord("y_nm", self.y_nm)?.to_be_bytes();
        let data = [x[1], x[2], x[3], y[1], y[2], y[3], self.seq, self.status];
        Ok(Frame { id: POSITION_ID_BASE + self.pattern as u16, dlc: 8, data })
    }

    /// Decodes a position frame.
    pub fn decode(f: &Frame) -> Result<PositionFrame, PositionError> {
        if !(POSITION_ID_BASE..=POSITION_ID_BASE + MAX_PATTERN as u16).contains(&f.id) || f.dlc != 8 {
            return Err(PositionError::NotPosition(f.id, f.dlc));
        }
        let d = f.data;
        let s24 = |a: u8, b: u8, c: u8| (i32::from_be_bytes([a, b, c, 0]) >> 8) as f64 * POSITION_LSB_NM;
        if d[7] & !7 != 0 {
            return Err(PositionError::Status(d[7]));
        }
        Ok(PositionFrame {
            pattern: (f.id - POSITION_ID_BASE) as u8,
            x_nm: s24(d[0], d[1], d[2]),
            y_nm: s24(d[3], d[4], d[5]),
            seq: d[6],
            status: d[7],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_layout_by_hand() {
        let p = PositionFrame { pattern: 3, x_nm: 1.5, y_nm: -0.0625, seq: 7, status: status::VALID };
        let f = p.encode().unwrap();
        assert_eq!(f.id, 0x103);
        // x = 1.5 nm = 24 LSB = 0x000018; y = -1 LSB = 0xFFFFFF.
        assert_eq!(f.data, [0x00, 0x00, 0x18, 0xFF, 0xFF, 0xFF, 7, 1]);
        assert_eq!(PositionFrame::decode(&f).unwrap(), p);
        assert_eq!(f.data_word(), 0x0000_18FF_FFFF_0701);
    }

    #[test]
    fn out_of_range_fields_are_named() {
        let p = PositionFrame { pattern: 0, x_nm: 600_000.0, y_nm: 0.0, seq: 0, status: 0 };
        let e = p.encode().unwrap_err();
        assert!(e.to_string().contains("x_nm"), "{e}");
        let p = PositionFrame { pattern: 16, x_nm: 0.0, y_nm: 0.0, seq: 0, status: 0 };
        assert!(p.encode().unwrap_err().to_string().contains("pattern"));
        let p = PositionFrame { pattern: 0, x_nm: 0.0, y_nm: f64::NAN, seq: 0, status: 0 };
        assert!(p.encode().unwrap_err().to_string().contains("y_nm"));
        assert!(Frame::new(0x800, &[]).is_err());
        assert!(Frame::new(0x10, &[0; 9]).unwrap_err().to_string().contains("dlc"));
    }
}
