//! The board's word protocol (rtl/board/README.md, "Word protocol"): encoding of the host -> FPGA packets (EP2)
//! and a streaming decoder of the FPGA -> host packets (EP6). The one codec of the tree: `scan-host` re-exports
//! it as `scan_host::proto` (the host library), `board-sim`'s tests drive the Verilated board top with it.
//! It sits in its own crate because scan-host depends on board-sim (its `rtl` feature), not the other way.
//!
//! Words are 16 bits, little-endian on USB (FD[7:0] is the first byte). Every packet starts with a header
//! `[15:12] 0xA, [11:8] opcode / type, [7:0] length (host -> FPGA) or tag (FPGA -> host)`; multi-word fields are
//! most significant word first.
//!
//! The encoder refuses every field that does not fit its bits (a task field is never truncated on the wire): a
//! [`scan_iface::HwTask`] from [`scan_iface::BeamPlanner::plan`] always fits. The decoder checks what the README
//! fixes about FPGA -> host packets: the sync nibble, the type, the bits documented as 0, the ranges of the
//! refinement fields, the RESULT check word and the protocol version in STATUS; a violation is a
//! [`DecodeError`] with the byte offset of the offending word in the stream, the field and its allowed values.

use scan_iface::{HwTask, Pixel, RefineSums, ResultRecord, AVG_LOG2_MAX, CODE_MAX, N_MAX, POS_MAX_RAW};
use thiserror::Error;

/// Sync nibble of every header.
pub const SYNC: u16 = 0xA;
/// Host -> FPGA opcodes.
pub const OP_NOP: u16 = 0x0;
pub const OP_TASK: u16 = 0x1;
pub const OP_REG_WRITE: u16 = 0x2;
pub const OP_STATUS_REQ: u16 = 0x3;
pub const OP_CAN_FRAME: u16 = 0x4;
pub const OP_CAN_STATUS_REQ: u16 = 0x5;
/// Payload lengths (words) of the host -> FPGA packets.
pub const LEN_TASK: u16 = 12;
pub const LEN_REG_WRITE: u16 = 3;
pub const LEN_CAN_FRAME: u16 = 5;
/// FPGA -> host packet types.
pub const TY_RESULT: u16 = 0x1;
pub const TY_PIXEL: u16 = 0x2;
pub const TY_STATUS: u16 = 0x3;
pub const TY_CAN_STATUS: u16 = 0x4;
/// Payload lengths (words) of the FPGA -> host packets (RESULT: p0 .. p18 and the check word p19).
pub const LEN_RESULT: usize = 20;
pub const LEN_PIXEL: usize = 2;
pub const LEN_STATUS: usize = 8;
pub const LEN_CAN_STATUS: usize = 9;
/// The protocol version this library speaks (STATUS p7 low byte): 2 since RESULT carries the refinement fields.
pub const PROTO_VERSION: u8 = 2;
/// Largest P of a refined line (SPEC section 14: 16384 pixels of at most 16383).
pub const REFINE_P_MAX: u32 = 16384 * 16383;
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

/// The 6 words of a CAN_FRAME packet: a frame for the CAN node's transmit queue (rtl/CAN_SPEC.md), `id` 11
/// bits, `dlc` 4 bits (the node itself refuses and counts a DLC above 8), `data` byte 0 in bits 63..56.
pub fn encode_can_frame(id: u16, dlc: u8, data: u64) -> Result<[u16; 6], EncodeError> {
    if id > 0x7ff {
        return Err(enc_err("can id", format!("{id:#x}"), "11 bits: 0 ..= 0x7FF"));
    }
    if dlc > 15 {
        return Err(enc_err("can dlc", dlc, "4 bits: 0 ..= 15 (the node refuses and counts a DLC above 8)"));
    }
    Ok([
        header(OP_CAN_FRAME, LEN_CAN_FRAME),
        ((dlc as u16) << 11) | id,
        (data >> 48) as u16,
        (data >> 32) as u16,
        (data >> 16) as u16,
        data as u16,
    ])
}

/// The one word of a CAN_STATUS_REQ packet (the FPGA answers with a CAN_STATUS and clears the node's sticky
/// flags).
pub fn encode_can_status_req() -> [u16; 1] {
    [header(OP_CAN_STATUS_REQ, 0)]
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

/// A CAN_STATUS packet's fields (the CAN node's outputs, rtl/CAN_SPEC.md section 6).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CanStatus {
    /// Reply sequence number, shared with STATUS.
    pub seq: u8,
    /// 0 error-active, 1 error-passive, 2 bus-off.
    pub state: u8,
    pub tec: u16,
    pub rec: u8,
    pub q_level: u8,
    pub flags: u8,
    pub mode: u8,
    pub txok: u16,
    pub rxok: u16,
    pub ovf: u8,
    pub rej: u8,
    pub arb: u8,
    pub bit: u8,
    pub ack: u8,
    pub stuff: u8,
    pub form: u8,
    pub crc: u8,
    pub busoff: u8,
}

/// One FPGA -> host packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packet {
    /// A result record, the refinement fields (SPEC section 14) included.
    Result(ResultRecord),
    Pixel(Pixel),
    Status(Status),
    CanStatus(CanStatus),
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
/// Memory is bounded: at most one packet (21 words) plus the bytes of one [`Decoder::push`] call are held.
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

    /// Words as they come off the FX2 bus (each is its two little-endian bytes on USB).
    pub fn push_words(&mut self, words: &[u16]) {
        for w in words {
            self.bytes.extend(w.to_le_bytes());
        }
    }

    /// Every packet (or error) the bytes so far complete.
    pub fn drain(&mut self) -> Vec<Result<Packet, DecodeError>> {
        std::iter::from_fn(|| self.next_packet()).collect()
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
            TY_CAN_STATUS => LEN_CAN_STATUS,
            _ => {
                let e = err(0, "header type [11:8]", h, "1 (RESULT), 2 (PIXEL), 3 (STATUS) or 4 (CAN_STATUS)");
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
                (10, 0x7fe0, "RESULT p10 reserved bits [14:5]", "0 ({rok, 10'b0, rk[4:0]})"),
                (11, 0xf000, "RESULT p11 rp [15:12]", "0 (P 0 ..= 268419072, 28 bits)"),
                (13, 0xff00, "RESULT p13 rf [15:8]", "0 (F[39:32] in [7:0])"),
                (16, 0xff00, "RESULT p16 rg [15:8]", "0 (G[39:32] in [7:0])"),
            ],
            TY_PIXEL => &[
                (0, 0x4000, "PIXEL p0 reserved bit [14]", "0"),
                (1, 0xc000, "PIXEL p1 value [15:14]", "0 (value 0 ..= 16383)"),
            ],
            TY_STATUS => &[
                (0, 0x6000, "STATUS p0 reserved bits [14:13]", "0"),
                (0, 0x00c0, "STATUS p0 reserved bits [7:6]", "0"),
            ],
            _ => &[
                (0, 0x2000, "CAN_STATUS p0 reserved bit [13]", "0"),
                (1, 0x0080, "CAN_STATUS p1 reserved bit [7]", "0"),
                (8, 0x00ff, "CAN_STATUS p8 reserved bits [7:0]", "0"),
            ],
        };
        if (h >> 8) & 0xf == TY_RESULT {
            // The check word first: a word corrupted anywhere in the packet fails it, and the error drops the
            // whole packet (the offset is the check word's), so decoding resumes at the next packet's header.
            let want = p[..LEN_RESULT - 1].iter().fold(h & 0x0fff, |a, w| a ^ w);
            if p[LEN_RESULT - 1] != want {
                let e = err(
                    LEN_RESULT,
                    "RESULT p19 check word",
                    p[LEN_RESULT - 1],
                    "the XOR of header[11:0] and p0 .. p18",
                );
                return Some(Err(self.fail(e)));
            }
        }
        for &(k, mask, field, allowed) in zero_checks {
            if p[k] & mask != 0 {
                let e = err(k + 1, field, p[k], allowed);
                return Some(Err(self.fail(e)));
            }
        }
        let pkt = match (h >> 8) & 0xf {
            TY_RESULT => {
                let refine = match refine_of(&p) {
                    Ok(r) => r,
                    Err((k, field, allowed)) => {
                        let e = err(k + 1, field, p[k], allowed);
                        return Some(Err(self.fail(e)));
                    }
                };
                Packet::Result(ResultRecord {
                    id: tag,
                    flags: p[0] as u8,
                    sw: ((p[1] as u64) << 32) | ((p[2] as u64) << 16) | p[3] as u64,
                    sv: ((p[4] as u32) << 16) | p[5] as u32,
                    pmin: p[6],
                    pmax: p[7],
                    count: p[8],
                    nabove: p[9],
                    refine,
                })
            }
            TY_PIXEL => Packet::Pixel(Pixel { id: tag, last: p[0] & 0x8000 != 0, index: p[0] & 0x3fff, value: p[1] }),
            TY_CAN_STATUS => Packet::CanStatus(CanStatus {
                seq: tag,
                state: (p[0] >> 14) as u8,
                tec: (p[0] >> 4) & 0x1ff,
                q_level: (p[0] & 0xf) as u8,
                rec: (p[1] >> 8) as u8,
                flags: ((p[1] >> 4) & 7) as u8,
                mode: (p[1] & 0xf) as u8,
                txok: p[2],
                rxok: p[3],
                ovf: (p[4] >> 8) as u8,
                rej: p[4] as u8,
                arb: (p[5] >> 8) as u8,
                bit: p[5] as u8,
                ack: (p[6] >> 8) as u8,
                stuff: p[6] as u8,
                form: (p[7] >> 8) as u8,
                crc: p[7] as u8,
                busoff: (p[8] >> 8) as u8,
            }),
            _ => {
                let version = (p[7] & 0xff) as u8;
                if version != PROTO_VERSION {
                    let e = err(8, "STATUS p7 protocol version [7:0]", p[7], "2");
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

/// The refinement fields of a RESULT payload `p` (p10 .. p18), checked against SPEC section 14's ranges:
/// k* in -15 ..= 15, P <= 16384 * 16383, |F|, |G| < 2^37 (the 40-bit fields' top bits are sign copies), and all
/// fields 0 on a record that was not refined. A violation: (payload index, field, allowed).
fn refine_of(p: &[u16]) -> Result<RefineSums, (usize, &'static str, &'static str)> {
    let ok = p[10] & 0x8000 != 0;
    let rk = (p[10] & 0x1f) as u8;
    let rp = ((p[11] as u32) << 16) | p[12] as u32;
    let f40 = ((p[13] as u64) << 32) | ((p[14] as u64) << 16) | p[15] as u64;
    let g40 = ((p[16] as u64) << 32) | ((p[17] as u64) << 16) | p[18] as u64;
    if !ok {
        if let Some(k) = (10..=18).find(|&k| p[k] != 0) {
            return Err((k, "RESULT refinement field of an unrefined record (rok = 0)", "0 (all of p10 .. p18)"));
        }
        return Ok(RefineSums::default());
    }
    if rk == 0x10 {
        return Err((10, "RESULT p10 rk [4:0]", "k* -15 ..= 15 (two's complement; 0x10 = -16 is not a candidate)"));
    }
    if rp > REFINE_P_MAX {
        return Err((11, "RESULT p11:p12 rp", "P 0 ..= 268419072 (16384 pixels of at most 16383)"));
    }
    // |F|, |G| < 2^37: bits 39 .. 37 are all equal (p13 / p16 bits [7:5]).
    for (k, v, field) in [(13, f40, "RESULT p13 rf [7:5]"), (16, g40, "RESULT p16 rg [7:5]")] {
        let top = (v >> 37) & 7;
        if top != 0 && top != 7 {
            return Err((k, field, "000 or 111: |F|, |G| < 2^37 (sign copies of bit 36)"));
        }
    }
    let s40 = |v: u64| ((v << 24) as i64) >> 24;
    Ok(RefineSums { ok, k: ((rk << 3) as i8) >> 3, p: rp, f: s40(f40), g: s40(g40) })
}
