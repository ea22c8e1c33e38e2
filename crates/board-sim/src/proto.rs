//! The host word protocol of the board top (`rtl/board/README.md`, "Word protocol"), written from that table:
//! every packet is a header `[15:12] 0xA, [11:8] opcode/type, [7:0] length or tag`, then its payload, multi-word
//! fields most significant word first.

use std::collections::VecDeque;

use scan_iface::{HwTask, Pixel, ResultRecord};

const SYNC: u16 = 0xA;

fn header(op: u16, low: u16) -> u16 {
    (SYNC << 12) | ((op & 0xF) << 8) | (low & 0xFF)
}

/// TASK packet (13 words).
pub fn task(t: &HwTask) -> [u16; 13] {
    let hi = |v: u32| ((v >> 16) & 0x0FFF) as u16;
    let lo = |v: u32| (v & 0xFFFF) as u16;
    [
        header(0x1, 12),
        hi(t.x),
        lo(t.x),
        hi(t.y),
        lo(t.y),
        hi(t.dx),
        lo(t.dx),
        hi(t.dy),
        lo(t.dy),
        t.n & 0x7FFF,
        t.settle,
        t.thresh & 0x3FFF,
        ((t.id as u16) << 8) | (((t.avg & 0xF) as u16) << 4) | ((t.cont as u16) << 2) | (t.mode & 3) as u16,
    ]
}

/// REG_WRITE packet (4 words).
pub fn reg_write(addr: u8, wdata: u32) -> [u16; 4] {
    [header(0x2, 3), (addr & 0xF) as u16, (wdata >> 16) as u16, (wdata & 0xFFFF) as u16]
}

/// STATUS_REQ packet (1 word).
pub fn status_req() -> [u16; 1] {
    [header(0x3, 0)]
}

/// NOP packet (1 word).
pub fn nop() -> [u16; 1] {
    [header(0x0, 0)]
}

/// A STATUS packet's fields.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Status {
    pub seq: u8,
    pub busy: bool,
    pub err: u8,
    pub delay: u8,
    pub cnt_sat: u16,
    pub cnt_pixdrop: u16,
    pub cnt_badtask: u16,
    pub cnt_cfgerr: u16,
    pub cnt_xfsat: u16,
    /// Bad headers host_rx discarded (saturating).
    pub bad_headers: u16,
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

/// A word where a header was expected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BadHeader(pub u16);

impl std::fmt::Display for BadHeader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "EP6 word {:#06x} is not a RESULT (0xA1..), PIXEL (0xA2..) or STATUS (0xA3..) header", self.0)
    }
}

/// Splits the EP6 word stream into packets.
#[derive(Clone, Debug, Default)]
pub struct Decoder {
    buf: VecDeque<u16>,
}

impl Decoder {
    pub fn push(&mut self, words: &[u16]) {
        self.buf.extend(words.iter().copied());
    }

    /// The next complete packet, `None` if more words are needed, an error (and the word dropped) for a word
    /// that is not a header.
    pub fn next_packet(&mut self) -> Option<Result<Packet, BadHeader>> {
        let h = *self.buf.front()?;
        let kind = (h >> 8) & 0xF;
        let tag = (h & 0xFF) as u8;
        let len = match (h >> 12, kind) {
            (SYNC, 1) => 11,
            (SYNC, 2) => 3,
            (SYNC, 3) => 9,
            _ => {
                self.buf.pop_front();
                return Some(Err(BadHeader(h)));
            }
        };
        if self.buf.len() < len {
            return None;
        }
        let w: Vec<u16> = self.buf.drain(..len).collect();
        Some(Ok(match kind {
            1 => Packet::Result(ResultRecord {
                id: tag,
                flags: (w[1] & 0xF) as u8,
                sw: ((w[2] as u64) << 32) | ((w[3] as u64) << 16) | w[4] as u64,
                sv: ((w[5] as u32) << 16) | w[6] as u32,
                pmin: w[7] & 0x3FFF,
                pmax: w[8] & 0x3FFF,
                count: w[9] & 0x7FFF,
                nabove: w[10] & 0x7FFF,
                // The board's host link carries no refinement fields (rtl/board/host_tx.v, SPEC section 14).
                refine: Default::default(),
            }),
            2 => Packet::Pixel(Pixel { id: tag, last: w[1] & 0x8000 != 0, index: w[1] & 0x3FFF, value: w[2] & 0x3FFF }),
            _ => Packet::Status(Status {
                seq: tag,
                busy: w[1] & 0x8000 != 0,
                err: ((w[1] >> 8) & 0x1F) as u8,
                delay: (w[1] & 0x3F) as u8,
                cnt_sat: w[2],
                cnt_pixdrop: w[3],
                cnt_badtask: w[4],
                cnt_cfgerr: w[5],
                cnt_xfsat: w[6],
                bad_headers: w[7],
                pin_latency: (w[8] >> 8) as u8,
                proto_version: (w[8] & 0xFF) as u8,
            }),
        }))
    }

    /// Every complete packet in the buffer.
    pub fn drain(&mut self) -> Vec<Result<Packet, BadHeader>> {
        std::iter::from_fn(|| self.next_packet()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_packet_fields_as_the_readme_table() {
        let t = HwTask {
            x: 0x0ABC_DEF1,
            y: 0x0123_4567,
            dx: 0x0FFF_FFFF,
            dy: 1,
            n: 0x7FFF,
            avg: 3,
            settle: 0xBEEF,
            thresh: 0x3FFF,
            id: 0x42,
            mode: 3,
            cont: true,
        };
        let p = task(&t);
        assert_eq!(p[0], 0xA10C);
        assert_eq!(&p[1..9], &[0x0ABC, 0xDEF1, 0x0123, 0x4567, 0x0FFF, 0xFFFF, 0x0000, 0x0001]);
        assert_eq!(&p[9..13], &[0x7FFF, 0xBEEF, 0x3FFF, 0x4237]);
        assert_eq!(reg_write(0x1F, 0x1234_5678), [0xA203, 0x000F, 0x1234, 0x5678]);
        assert_eq!(status_req(), [0xA300]);
    }

    #[test]
    fn decoder_splits_and_reports_bad_headers() {
        let mut d = Decoder::default();
        d.push(&[0x1234, 0xA2_07, 0x8005, 0x1FFF, 0xA1_09, 0x0003, 0x0000, 0x0001]);
        assert_eq!(d.next_packet(), Some(Err(BadHeader(0x1234))));
        assert_eq!(d.next_packet(), Some(Ok(Packet::Pixel(Pixel { id: 7, last: true, index: 5, value: 0x1FFF }))));
        assert_eq!(d.next_packet(), None, "RESULT incomplete");
        d.push(&[0x0002, 0x0000, 0x0010, 0x0005, 0x0006, 0x0007, 0x0008]);
        match d.next_packet() {
            Some(Ok(Packet::Result(r))) => {
                assert_eq!((r.id, r.flags, r.sw, r.sv), (9, 3, 0x1_0002, 0x10));
                assert_eq!((r.pmin, r.pmax, r.count, r.nabove), (5, 6, 7, 8));
            }
            other => panic!("{other:?}"),
        }
    }
}
