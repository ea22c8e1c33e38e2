//! The robot controller's end of the link: its CAN receiver turns the frames the bus monitor decoded into
//! position updates for `scan-control`, drops the repeats CAN produces (sequence number), and counts what went
//! wrong.

use crate::bus::Segment;
use crate::decoder::DecodeError;
use crate::frame::{PositionFrame, MAX_PATTERN, POSITION_ID_BASE};

/// One position update as the controller's software receives it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionUpdate {
    pub position: PositionFrame,
    /// Clock (of the node's clock domain) at which the receiver accepted the frame.
    pub accept_clock: u64,
}

/// Counters of the controller's receiver.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RxStats {
    /// Position frames delivered (each sequence number once).
    pub frames: u64,
    /// Sequence numbers skipped (frames lost).
    pub lost: u64,
    /// Position frames delivered twice (a repeat not caught; 0 by construction of the sequence check, counted
    /// from the delivered stream by the caller's check).
    pub duplicated: u64,
    /// Repeats on the wire dropped by the sequence number (a disturbed last EOF bit).
    pub repeats_dropped: u64,
    /// Segments whose CRC check failed.
    pub crc_errors: u64,
    /// Segments rejected for any other reason (stuff, form, truncated): error frames.
    pub rejected: u64,
    /// Valid frames that are not position frames (other nodes' traffic).
    pub other_frames: u64,
    /// Position frames with a bad layout (wrong status bits).
    pub bad_layout: u64,
}

/// The controller's receiver.
#[derive(Clone, Debug, Default)]
pub struct ControllerRx {
    last_seq: [Option<u8>; MAX_PATTERN as usize + 1],
    pub stats: RxStats,
}

impl ControllerRx {
    pub fn new() -> ControllerRx {
        ControllerRx::default()
    }

    /// Processes one decoded segment; a position update when it carries a new one.
    pub fn accept(&mut self, seg: &Segment) -> Option<PositionUpdate> {
        let d = match &seg.result {
            Ok(d) => d,
            Err(DecodeError::Crc { .. }) => {
                self.stats.crc_errors += 1;
                return None;
            }
            Err(_) => {
                self.stats.rejected += 1;
                return None;
            }
        };
        if !(POSITION_ID_BASE..=POSITION_ID_BASE + MAX_PATTERN as u16).contains(&d.frame.id) {
            self.stats.other_frames += 1;
            return None;
        }
        let Ok(p) = PositionFrame::decode(&d.frame) else {
            self.stats.bad_layout += 1;
            return None;
        };
        let slot = &mut self.last_seq[p.pattern as usize];
        if let Some(last) = *slot {
            if p.seq == last {
                self.stats.repeats_dropped += 1;
                return None;
            }
            self.stats.lost += u64::from(p.seq.wrapping_sub(last).wrapping_sub(1));
        }
        *slot = Some(p.seq);
        self.stats.frames += 1;
        Some(PositionUpdate { position: p, accept_clock: seg.accept_clock.unwrap_or(seg.start) })
    }
}
