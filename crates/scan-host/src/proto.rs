//! The board's word protocol (rtl/board/README.md, "Word protocol"): encoding of the host -> FPGA packets (EP2)
//! and a streaming decoder of the FPGA -> host packets (EP6).
//!
//! Words are 16 bits, little-endian on USB (FD[7:0] is the first byte). Every packet starts with a header
//! `[15:12] 0xA, [11:8] opcode / type, [7:0] length (host -> FPGA) or tag (FPGA -> host)`; multi-word fields are
//! most significant word first.
//!
//! The encoder refuses every field that does not fit its bits (a task field is never truncated on the wire): a
//! [`scan_iface::HwTask`] from [`scan_iface::BeamPlanner::plan`] always fits. The decoder checks what the README
//! fixes about FPGA -> host packets: the sync nibble, the type, the bits documented as 0, and the protocol
//! version in STATUS; a violation is a [`DecodeError`] with the byte offset of the offending word in the stream.

use scan_iface::{HwTask, Pixel, ResultRecord, AVG_LOG2_MAX, CODE_MAX, N_MAX, POS_MAX_RAW};
use thiserror::Error;

/// Sync nibble of every header.
pub const SYNC: u16 = 0xA;
/// Host -> FPGA opcodes.
pub const OP_NOP: u16 = 0x0;
pub const OP_TASK: u16 = 0x1;
pub const OP_REG_WRITE: u16 = 0x2;
pub const OP_STATUS_REQ: u16 = 0x3;
/// Payload lengths (words) of the host -> FPGA packets.
pub const LEN_TASK: u16 = 12;
pub const LEN_REG_WRITE: u16 = 3;
/// FPGA -> host packet types.
pub const TY_RESULT: u16 = 0x1;
pub const TY_PIXEL: u16 = 0x2;
pub const TY_STATUS: u16 = 0x3;
/// Payload lengths (words) of the FPGA -> host packets.
pub const LEN_RESULT: usize = 10;
pub const LEN_PIXEL: usize = 2;
pub const LEN_STATUS: usize = 8;
/// The protocol version this library speaks (STATUS p7 low byte).
pub const PROTO_VERSION: u8 = 1;
/// Register addresses are 4 bits.
pub const REG_ADDR_MAX: u8 = 15;

fn header(op: u16, len_or_tag: u16) -> u16 {
    (SYNC << 12) | (op << 8) | len_or_tag
}

/// A field that does not fit the wire format (or the core's legal range, for the checks a raw task must pass).
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("host packet field `{field}` = {value} is out of range: allowed {allowed}")]
pub struct EncodeError {
    pub field: &'static str,
    pub value: String,
    pub allowed: &'static str,
}

fn enc_err(field: &'static str, value: impl std::fmt::Display, allowed: &'static str) -> EncodeError {
    EncodeError { field, value: value.to_string(), allowed }
}

/// Checks that a raw task holds what the core accepts (SPEC section 4's BADTASK rules on the fields alone) and
/// that every field fits its packet bits, so nothing is truncated on the wire. The path check (the beam stays in
/// the DAC range) is [`scan_iface::BeamPlanner::plan`]'s; tasks from it always pass.
pub fn check_task(t: &HwTask) -> Result<(), EncodeError> {
    for (f, v) in [("x", t.x), ("y", t.y), ("dx", t.dx), ("dy", t.dy)] {
        if v > POS_MAX_RAW {
            return Err(enc_err(f, format!("{v:#x}"), "28 bits: 0 ..= 0xFFFFFFF"));
        }
    }
    if t.n == 0 || t.n as u32 > N_MAX {
        return Err(enc_err("n", t.n, "1 ..= 16384"));
    }
    if t.avg > AVG_LOG2_MAX {
        return Err(enc_err("avg", t.avg, "log2 of samples per pixel, 0 ..= 14"));
    }
    if t.thresh > CODE_MAX {
        return Err(enc_err("thresh", t.thresh, "0 ..= 16383"));
    }
    if t.mode == 0 || t.mode > 3 {
        return Err(enc_err("mode", t.mode, "1 (TRACK), 2 (IMAGE) or 3"));
    }
    Ok(())
}

/// The 13 words of a TASK packet (after [`check_task`]).
pub fn encode_task(t: &HwTask) -> Result<[u16; 13], EncodeError> {
    check_task(t)?;
    let hi = |v: u32| ((v >> 16) & 0x0fff) as u16;
    let lo = |v: u32| (v & 0xffff) as u16;
    Ok([
        header(OP_TASK, LEN_TASK),
        hi(t.x),
        lo(t.x),
        hi(t.y),
        lo(t.y),
        hi(t.dx),
        lo(t.dx),
        hi(t.dy),
        lo(t.dy),
        t.n & 0x7fff,
        t.settle,
        t.thresh & 0x3fff,
        ((t.id as u16) << 8) | ((t.avg as u16 & 0xf) << 4) | ((t.cont as u16) << 2) | (t.mode as u16 & 3),
    ])
}

/// The 4 words of a REG_WRITE packet.
pub fn encode_reg_write(addr: u8, data: u32) -> Result<[u16; 4], EncodeError> {
    if addr > REG_ADDR_MAX {
        return Err(enc_err("reg addr", addr, "0 ..= 15"));
    }
    Ok([header(OP_REG_WRITE, LEN_REG_WRITE), addr as u16, (data >> 16) as u16, data as u16])
}

/// The one word of a STATUS_REQ packet.
pub fn encode_status_req() -> [u16; 1] {
    [header(OP_STATUS_REQ, 0)]
}

/// The one word of a NOP packet.
pub fn encode_nop() -> [u16; 1] {
    [header(OP_NOP, 0)]
}

/// Words to USB bytes (little-endian).
pub fn words_to_bytes(words: &[u16], out: &mut Vec<u8>) {
    for w in words {
        out.extend_from_slice(&w.to_le_bytes());
    }
}

/// A STATUS packet (README: STATUS).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Status {
    /// Reply sequence number (0, 1, ... mod 256).
    pub seq: u8,
    pub busy: bool,
    /// Sticky error flags (SPEC section 7; bit 4 XFSAT).
    pub err: u8,
    /// The beam-delay register D.
    pub delay: u8,
    pub cnt_sat: u16,
    pub cnt_pixdrop: u16,
    pub cnt_badtask: u16,
    pub cnt_cfgerr: u16,
    pub cnt_xfsat: u16,
    /// Host words host_rx discarded as bad headers (saturating).
    pub bad_headers: u16,
    /// Register stages between the core and the DAC/ADC pins (the firmware adds them to D).
    pub pin_latency: u8,
    pub proto_version: u8,
}

/// One FPGA -> host packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packet {
    Result(ResultRecord),
    Pixel(Pixel),
    Status(Status),
}

/// A malformed FPGA -> host packet: where (byte offset of the word in the EP6 stream since the decoder was
/// created), which field, its value and what is allowed.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("malformed packet at byte offset {offset}: field `{field}` = {value:#06x}, allowed {allowed}")]
pub struct DecodeError {
    pub offset: u64,
    pub field: &'static str,
    pub value: u16,
    pub allowed: &'static str,
}

/// Streaming decoder of the EP6 byte stream. Bytes may arrive in any chunking (an odd byte waits for its
/// partner). After a [`DecodeError`] the offending word is dropped and decoding resumes at the next word
/// (searching for a header), so one corrupted word costs at most the packet it is in.
///
/// Memory is bounded: at most one packet (11 words) plus the bytes of one [`Decoder::push`] call are held.
#[derive(Clone, Debug, Default)]
pub struct Decoder {
    bytes: std::collections::VecDeque<u8>,
    /// Stream offset of `bytes[0]`.
    offset: u64,
}

impl Decoder {
    pub fn new() -> Decoder {
        Decoder::default()
    }

    /// Bytes received so far, decoded or not.
    pub fn bytes_seen(&self) -> u64 {
        self.offset + self.bytes.len() as u64
    }

    /// Bytes waiting for the rest of their packet.
    pub fn pending_bytes(&self) -> usize {
        self.bytes.len()
    }

    pub fn push(&mut self, data: &[u8]) {
        self.bytes.extend(data.iter().copied());
    }

    fn word(&self, k: usize) -> u16 {
        u16::from_le_bytes([self.bytes[2 * k], self.bytes[2 * k + 1]])
    }

    fn drop_words(&mut self, n: usize) {
        self.bytes.drain(..2 * n);
        self.offset += 2 * n as u64;
    }

    /// The next complete packet, an error for a malformed one, or `None` when more bytes are needed.
    pub fn next_packet(&mut self) -> Option<Result<Packet, DecodeError>> {
        if self.bytes.len() < 2 {
            return None;
        }
        let h = self.word(0);
        // The offset is the word index within the packet until `fail` makes it a stream offset.
        let err = |k: usize, field, value, allowed| DecodeError { offset: k as u64, field, value, allowed };
        if h >> 12 != SYNC {
            let e = err(0, "header sync nibble [15:12]", h, "0xA");
            return Some(Err(self.fail(e)));
        }
        let len = match (h >> 8) & 0xf {
            TY_RESULT => LEN_RESULT,
            TY_PIXEL => LEN_PIXEL,
            TY_STATUS => LEN_STATUS,
            _ => {
                let e = err(0, "header type [11:8]", h, "1 (RESULT), 2 (PIXEL) or 3 (STATUS)");
                return Some(Err(self.fail(e)));
            }
        };
        if self.bytes.len() < 2 * (len + 1) {
            return None;
        }
        let tag = (h & 0xff) as u8;
        let p: Vec<u16> = (1..=len).map(|k| self.word(k)).collect();
        // (payload index, mask of bits that must be 0, field, allowed)
        let zero_checks: &[(usize, u16, &'static str, &'static str)] = match (h >> 8) & 0xf {
            TY_RESULT => &[
                (0, 0xfff0, "RESULT p0 reserved bits [15:4]", "0 (flags in [3:0])"),
                (6, 0xc000, "RESULT p6 pmin [15:14]", "0 (pmin 0 ..= 16383)"),
                (7, 0xc000, "RESULT p7 pmax [15:14]", "0 (pmax 0 ..= 16383)"),
                (8, 0x8000, "RESULT p8 count [15]", "0 (count 0 ..= 32767)"),
                (9, 0x8000, "RESULT p9 nabove [15]", "0 (nabove 0 ..= 32767)"),
            ],
            TY_PIXEL => &[
                (0, 0x4000, "PIXEL p0 reserved bit [14]", "0"),
                (1, 0xc000, "PIXEL p1 value [15:14]", "0 (value 0 ..= 16383)"),
            ],
            _ => &[
                (0, 0x6000, "STATUS p0 reserved bits [14:13]", "0"),
                (0, 0x00c0, "STATUS p0 reserved bits [7:6]", "0"),
            ],
        };
        for &(k, mask, field, allowed) in zero_checks {
            if p[k] & mask != 0 {
                let e = err(k + 1, field, p[k], allowed);
                return Some(Err(self.fail(e)));
            }
        }
        let pkt = match (h >> 8) & 0xf {
            TY_RESULT => Packet::Result(ResultRecord {
                id: tag,
                flags: p[0] as u8,
                sw: ((p[1] as u64) << 32) | ((p[2] as u64) << 16) | p[3] as u64,
                sv: ((p[4] as u32) << 16) | p[5] as u32,
                pmin: p[6],
                pmax: p[7],
                count: p[8],
                nabove: p[9],
                // The host protocol carries no refinement fields (SPEC section 14 is not on the board path).
                refine: Default::default(),
            }),
            TY_PIXEL => Packet::Pixel(Pixel { id: tag, last: p[0] & 0x8000 != 0, index: p[0] & 0x3fff, value: p[1] }),
            _ => {
                let version = (p[7] & 0xff) as u8;
                if version != PROTO_VERSION {
                    let e = err(8, "STATUS p7 protocol version [7:0]", p[7], "1");
                    return Some(Err(self.fail(e)));
                }
                Packet::Status(Status {
                    seq: tag,
                    busy: p[0] & 0x8000 != 0,
                    err: ((p[0] >> 8) & 0x1f) as u8,
                    delay: (p[0] & 0x3f) as u8,
                    cnt_sat: p[1],
                    cnt_pixdrop: p[2],
                    cnt_badtask: p[3],
                    cnt_cfgerr: p[4],
                    cnt_xfsat: p[5],
                    bad_headers: p[6],
                    pin_latency: (p[7] >> 8) as u8,
                    proto_version: version,
                })
            }
        };
        self.drop_words(len + 1);
        Some(Ok(pkt))
    }

    /// Fix the error's offset (word index `k` relative to the packet start), drop the offending word and
    /// everything before it.
    fn fail(&mut self, e: DecodeError) -> DecodeError {
        let k = e.offset as usize;
        let e = DecodeError { offset: self.offset + 2 * k as u64, ..e };
        self.drop_words(k + 1);
        e
    }
}
