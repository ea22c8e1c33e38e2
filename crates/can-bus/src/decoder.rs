//! Bit-level decoder of CAN 2.0A frames, written from ISO 11898-1 / Bosch CAN 2.0A independently of the node
//! model: destuffing, field parsing, CRC-15 checked with the `crc` crate's `CRC_15_CAN`, delimiter and EOF
//! checks. Malformed streams are rejected with the bit position of the fault (index into the stuffed bit stream,
//! SOF = 0). Also a reference encoder (`encode`) of the same standard for tests.

use crc::{Crc, CRC_15_CAN};
use thiserror::Error;

use crate::frame::Frame;

/// The CAN CRC-15 (poly 0x4599, init 0, no reflection) from the `crc` crate's catalogue.
pub const CAN_CRC: Crc<u16> = Crc::<u16>::new(&CRC_15_CAN);

/// What is wrong with a bit stream, and where.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum DecodeError {
    #[error("bit {pos}: no start of frame (recessive)")]
    NoSof { pos: usize },
    #[error("bit {pos}: stuff error (6 equal bits)")]
    Stuff { pos: usize },
    #[error("bit {pos}: IDE recessive, an extended frame is not CAN 2.0A")]
    Extended { pos: usize },
    #[error("bit {pos}: CRC mismatch (computed {computed:#06x}, received {received:#06x})")]
    Crc { pos: usize, computed: u16, received: u16 },
    #[error("bit {pos}: {field} must be recessive")]
    Form { pos: usize, field: &'static str },
    #[error("bit {pos}: stream ends inside the frame")]
    Truncated { pos: usize },
}

impl DecodeError {
    /// The stuffed bit position of the fault.
    pub fn pos(&self) -> usize {
        match *self {
            DecodeError::NoSof { pos }
            | DecodeError::Stuff { pos }
            | DecodeError::Extended { pos }
            | DecodeError::Crc { pos, .. }
            | DecodeError::Form { pos, .. }
            | DecodeError::Truncated { pos } => pos,
        }
    }
}

/// A frame decoded from the bus.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Decoded {
    pub frame: Frame,
    pub rtr: bool,
    /// The ACK slot was dominant.
    pub acked: bool,
    /// Stuffed index of the 6th EOF bit: a receiver accepts the frame after it (ISO 11898-1: the last EOF bit
    /// does not matter to receivers).
    pub accept_bit: usize,
    /// The 7th EOF bit was dominant: receivers keep the frame, the transmitter will send it again.
    pub last_eof_dominant: bool,
    /// Number of stuff bits removed.
    pub stuff_bits: usize,
}

/// Destuffing reader over a stuffed stream.
struct Reader<'a> {
    bits: &'a [bool],
    pos: usize,
    run: usize,
    last: bool,
    stuffing: bool,
    stuff_bits: usize,
}

impl Reader<'_> {
    /// The next data bit, removing stuff bits while stuffing is on.
    fn next(&mut self) -> Result<bool, DecodeError> {
        if self.stuffing && self.run == 5 {
            let &s = self.bits.get(self.pos).ok_or(DecodeError::Truncated { pos: self.pos })?;
            if s == self.last {
                return Err(DecodeError::Stuff { pos: self.pos });
            }
            self.pos += 1;
            self.stuff_bits += 1;
            self.run = 1;
            self.last = s;
        }
        let &b = self.bits.get(self.pos).ok_or(DecodeError::Truncated { pos: self.pos })?;
        self.pos += 1;
        if self.run > 0 && b == self.last {
            self.run += 1;
        } else {
            self.run = 1;
            self.last = b;
        }
        Ok(b)
    }

    fn field(&mut self, n: usize) -> Result<u64, DecodeError> {
        let mut v = 0u64;
        for _ in 0..n {
            v = v << 1 | self.next()? as u64;
        }
        Ok(v)
    }
}

/// CRC-15 of a destuffed bit sequence (SOF .. last data bit) with the `crc` crate: the bits are packed MSB first
/// into bytes after leading zero bits (a CRC with initial value 0 is unchanged by leading zeros).
pub fn crc15_of_bits(bits: &[bool]) -> u16 {
    let pad = (8 - bits.len() % 8) % 8;
    let mut bytes = vec![0u8; (bits.len() + pad) / 8];
    for (k, &b) in bits.iter().enumerate() {
        let j = k + pad;
        if b {
            bytes[j / 8] |= 0x80 >> (j % 8);
        }
    }
    CAN_CRC.checksum(&bytes)
}

/// Decodes one frame from a stuffed bit stream starting at SOF (`true` = recessive).
pub fn decode(bits: &[bool]) -> Result<Decoded, DecodeError> {
    match bits.first() {
        None => return Err(DecodeError::Truncated { pos: 0 }),
        Some(true) => return Err(DecodeError::NoSof { pos: 0 }),
        Some(false) => {}
    }
    let mut r = Reader { bits, pos: 0, run: 0, last: false, stuffing: true, stuff_bits: 0 };
    let mut plain = Vec::with_capacity(96);
    let take = |r: &mut Reader, n: usize, plain: &mut Vec<bool>| -> Result<u64, DecodeError> {
        let v = r.field(n)?;
        for k in (0..n).rev() {
            plain.push((v >> k) & 1 == 1);
        }
        Ok(v)
    };
    take(&mut r, 1, &mut plain)?; // SOF
    let id = take(&mut r, 11, &mut plain)? as u16;
    let rtr = take(&mut r, 1, &mut plain)? == 1;
    let ide_pos = r.pos;
    if take(&mut r, 1, &mut plain)? == 1 {
        return Err(DecodeError::Extended { pos: ide_pos });
    }
    take(&mut r, 1, &mut plain)?; // r0: either value accepted
    let dlc = take(&mut r, 4, &mut plain)? as u8;
    let n = if rtr { 0 } else { dlc.min(8) as usize };
    let mut data = [0u8; 8];
    for byte in data.iter_mut().take(n) {
        *byte = take(&mut r, 8, &mut plain)? as u8;
    }
    let computed = crc15_of_bits(&plain);
    let crc_start = r.pos;
    let received = r.field(15)? as u16;
    // A stuff bit may follow the last CRC bit: read the delimiter through the destuffer, then stop stuffing.
    let delim_pos = if r.run == 5 { r.pos + 1 } else { r.pos };
    let crc_delim = r.next()?;
    r.stuffing = false;
    if received != computed {
        // ISO 11898-1: a CRC error is signalled after the ACK delimiter; its position here is the CRC field.
        return Err(DecodeError::Crc { pos: crc_start, computed, received });
    }
    if !crc_delim {
        return Err(DecodeError::Form { pos: delim_pos, field: "CRC delimiter" });
    }
    let ack_pos = r.pos;
    let acked = !r.next()?;
    let _ = ack_pos;
    let p = r.pos;
    if !r.next()? {
        return Err(DecodeError::Form { pos: p, field: "ACK delimiter" });
    }
    for _ in 0..6 {
        let p = r.pos;
        if !r.next()? {
            return Err(DecodeError::Form { pos: p, field: "end of frame" });
        }
    }
    let accept_bit = r.pos - 1;
    let last_eof_dominant = !r.next()?;
    Ok(Decoded { frame: Frame { id, dlc, data }, rtr, acked, accept_bit, last_eof_dominant, stuff_bits: r.stuff_bits })
}

/// Reference encoder: the stuffed bits of `f` as a data frame from SOF through EOF, the ACK slot as `ack`.
pub fn encode(f: &Frame, ack: bool) -> Vec<bool> {
    let mut plain = Vec::with_capacity(96);
    let push = |v: u64, n: usize, plain: &mut Vec<bool>| {
        for k in (0..n).rev() {
            plain.push((v >> k) & 1 == 1);
        }
    };
    push(0, 1, &mut plain);
    push(f.id as u64, 11, &mut plain);
    push(0, 3, &mut plain); // RTR, IDE, r0
    push(f.dlc as u64, 4, &mut plain);
    for &byte in f.payload() {
        push(byte as u64, 8, &mut plain);
    }
    let crc = crc15_of_bits(&plain);
    push(crc as u64, 15, &mut plain);
    let mut out = Vec::with_capacity(plain.len() + 40);
    let (mut run, mut last) = (0usize, false);
    for &b in &plain {
        if run == 5 {
            out.push(!last);
            run = 1;
            last = !last;
        }
        out.push(b);
        if run > 0 && b == last {
            run += 1;
        } else {
            run = 1;
            last = b;
        }
    }
    if run == 5 {
        out.push(!last);
    }
    out.push(true); // CRC delimiter
    out.push(!ack);
    out.extend(std::iter::repeat_n(true, 8)); // ACK delimiter + EOF
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_catalogue_check_value() {
        // The catalogue's check value of CRC-15/CAN over "123456789".
        assert_eq!(CAN_CRC.checksum(b"123456789"), 0x059e);
        // Leading zero bits do not change it (the padding used for bit streams).
        let bits: Vec<bool> = b"123456789".iter().flat_map(|&c| (0..8).rev().map(move |k| (c >> k) & 1 == 1)).collect();
        let mut padded = vec![false; 3];
        padded.extend(&bits);
        assert_eq!(crc15_of_bits(&padded), 0x059e);
    }

    #[test]
    fn round_trip_and_fault_positions() {
        let f = Frame::new(0x123, &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap();
        let bits = encode(&f, true);
        let d = decode(&bits).unwrap();
        assert_eq!(d.frame, f);
        assert!(d.acked && !d.last_eof_dominant);
        assert_eq!(d.accept_bit, bits.len() - 2);
        // Flip a data bit: CRC error (or a stuff error if the flip makes a run of 6), never a silent accept.
        for k in 1..bits.len() - 12 {
            let mut b = bits.clone();
            b[k] = !b[k];
            let e = decode(&b).unwrap_err();
            assert!(e.pos() <= bits.len(), "{e}");
        }
        // A dominant EOF bit 3: form error at that position.
        let mut b = bits.clone();
        let p = bits.len() - 5;
        b[p] = false;
        assert_eq!(decode(&b).unwrap_err(), DecodeError::Form { pos: p, field: "end of frame" });
        assert_eq!(decode(&bits[..30]).unwrap_err(), DecodeError::Truncated { pos: 30 });
        assert_eq!(decode(&[true]).unwrap_err(), DecodeError::NoSof { pos: 0 });
    }

    #[test]
    fn six_equal_bits_is_a_stuff_error_at_the_sixth() {
        // SOF + 5 dominant ID bits = 6 dominant: the 6th bit (index 5) must be a recessive stuff bit.
        let mut bits = vec![false; 6];
        bits.extend(vec![true; 40]);
        assert_eq!(decode(&bits).unwrap_err(), DecodeError::Stuff { pos: 5 });
    }
}
