//! The CAN link as the closed-loop experiments use it: the firmware queues each tracked position in the node at
//! the cycle it is ready, the bus runs (golden node by default, or RTL and golden model in lockstep), and the
//! robot controller's receiver hands back the position when it accepts the frame. Reports what the issue asks:
//! frames, lost, duplicated, CRC errors and the position age (ready -> accepted).

use std::collections::HashMap;

use thiserror::Error;

use crate::bus::{Bus, Faults};
use crate::controller::{ControllerRx, PositionUpdate};
use crate::frame::{PositionError, PositionFrame};
use crate::node::{CanInputs, CanNodeModel, CanOutputs, Node};
use crate::rtl::{Lockstep, Mismatch};
use crate::timing::BitTiming;

/// Which model of the node drives the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodeModel {
    /// The golden model alone (fast, the default).
    Golden,
    /// The Verilated RTL in lockstep with the golden model; the RTL drives the bus.
    RtlLockstep,
}

/// Either model behind one type.
pub enum AnyNode {
    Golden(Node),
    Lockstep(Box<Lockstep>),
}

impl CanNodeModel for AnyNode {
    fn step(&mut self, i: &CanInputs) -> CanOutputs {
        match self {
            AnyNode::Golden(n) => n.step(i),
            AnyNode::Lockstep(l) => l.step(i),
        }
    }
}

/// A link that cannot go on.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LinkError {
    #[error("CAN link: {0}")]
    Position(#[from] PositionError),
    #[error("CAN link: RTL and golden model differ at node cycle {}: rtl {:?}, golden {:?}", .0.cycle, .0.rtl, .0.golden)]
    Mismatch(Box<Mismatch>),
}

/// Median and maximum of the position age, ms.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AgeMs {
    pub median: f64,
    pub max: f64,
}

/// What the link did (the JSON `can` object of `scangen square --link can`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LinkReport {
    /// Position frames delivered to the controller.
    pub frames: u64,
    /// Frames the firmware handed over that the node dropped (queue full: OVF); frames still queued at the end
    /// are `in_flight`, not lost.
    pub lost: u64,
    /// Positions delivered more than once to the controller's software.
    pub duplicated: u64,
    /// Segments the controller's receiver rejected for a CRC mismatch.
    pub crc_errors: u64,
    /// Segments rejected otherwise (error frames).
    pub rejected: u64,
    /// Repeats on the wire dropped by the sequence number.
    pub repeats_dropped: u64,
    pub in_flight: u64,
    /// Tracking result ready -> frame accepted by the controller.
    pub position_age_ms: AgeMs,
    /// Node counters at the end.
    pub tec: u16,
    pub bit_errors: u8,
    pub ack_errors: u8,
    pub overflows: u8,
    /// Node clock cycles stepped in lockstep (0 for the golden model alone).
    pub lockstep_cycles: u64,
}

/// Nominal time (s) from queueing a position frame on an idle bus to its acceptance by a receiver: the stuffed
/// length from SOF through the 6th EOF bit of the position frame at the origin (reference encoder) plus one bit
/// for the wait to the next bit boundary, at `timing` and `clock_hz`. Used by the controller's look-ahead.
pub fn nominal_frame_s(timing: &BitTiming, clock_hz: f64) -> f64 {
    let f = PositionFrame { pattern: 0, x_nm: 0.0, y_nm: 0.0, seq: 0, status: crate::frame::status::VALID }
        .encode()
        .expect("the origin is in range");
    let bits = crate::decoder::encode(&f, true).len() - 1 + 1;
    bits as f64 * timing.clocks_per_bit() as f64 / clock_hz
}

/// Longest `send` runs the bus waiting for its position, in node clocks (10 ms); a position not accepted by then
/// stays queued and arrives with a later call.
pub const MAX_WAIT_CLOCKS: u64 = 250_000;

/// The link.
pub struct CanLink {
    bus: Bus<AnyNode>,
    clock_hz: f64,
    rx: ControllerRx,
    seq: [u8; 16],
    /// Ready clock of each (pattern, seq) not yet delivered.
    waiting: HashMap<(u8, u8), u64>,
    ages_ms: Vec<f64>,
    sent: u64,
    dropped_full: u64,
    duplicated: u64,
    /// The node cycle at which bus cycle 0 happened, in the caller's clock (the node is reset and configured in
    /// the first two cycles of the bus).
    origin: u64,
}

impl CanLink {
    /// A link at `timing` with `faults` on the bus, the node model `model`, clocked at `clock_hz`. Its clock 0
    /// is the caller's cycle `origin`.
    pub fn new(model: NodeModel, timing: BitTiming, faults: Faults, clock_hz: f64, origin: u64) -> CanLink {
        let node = match model {
            NodeModel::Golden => AnyNode::Golden(Node::new()),
            NodeModel::RtlLockstep => AnyNode::Lockstep(Box::default()),
        };
        CanLink {
            bus: Bus::new(node, timing, faults),
            clock_hz,
            rx: ControllerRx::new(),
            seq: [0; 16],
            waiting: HashMap::new(),
            ages_ms: Vec::new(),
            sent: 0,
            dropped_full: 0,
            duplicated: 0,
            origin,
        }
    }

    fn now(&self) -> u64 {
        self.origin + self.bus.clock()
    }

    fn check(&self) -> Result<(), LinkError> {
        if let AnyNode::Lockstep(l) = &self.bus.dut {
            if let Some(m) = &l.mismatch {
                return Err(LinkError::Mismatch(Box::new(m.clone())));
            }
        }
        Ok(())
    }

    fn step(&mut self, out: &mut Vec<PositionUpdate>) {
        self.bus.step();
        for s in self.bus.take_segments() {
            if let Some(u) = self.rx.accept(&s) {
                let key = (u.position.pattern, u.position.seq);
                match self.waiting.remove(&key) {
                    Some(ready) => {
                        let accept = self.origin + u.accept_clock;
                        self.ages_ms.push(accept.saturating_sub(ready) as f64 / self.clock_hz * 1e3);
                    }
                    None => self.duplicated += 1,
                }
                out.push(PositionUpdate { accept_clock: self.origin + u.accept_clock, ..u });
            }
        }
    }

    /// Runs the bus up to the caller's cycle `until`; the positions the controller accepted meanwhile.
    pub fn advance_to(&mut self, until: u64) -> Result<Vec<PositionUpdate>, LinkError> {
        let mut out = Vec::new();
        while self.now() < until {
            self.step(&mut out);
        }
        self.check()?;
        Ok(out)
    }

    /// The firmware queues a position ready at cycle `ready` (the bus is first run up to it) and the bus runs
    /// until the controller has accepted it (or for at most [`MAX_WAIT_CLOCKS`]). The bus may then be ahead of
    /// the caller's next `ready`: that position is queued at the bus's time, its age still counted from `ready`. Returns every position the
    /// controller accepted meanwhile, this one last if it arrived.
    pub fn send(
        &mut self,
        ready: u64,
        pattern: u8,
        x_nm: f64,
        y_nm: f64,
        status: u8,
    ) -> Result<Vec<PositionUpdate>, LinkError> {
        let mut out = self.advance_to(ready)?;
        let seq = self.seq[pattern as usize & 15];
        let frame = PositionFrame { pattern, x_nm, y_nm, seq, status }.encode()?;
        self.seq[pattern as usize & 15] = seq.wrapping_add(1);
        self.sent += 1;
        if self.bus.dut_outputs().q_level as usize >= crate::node::QDEPTH {
            // The node drops it (OVF flag, counter); the controller will see the sequence gap.
            self.dropped_full += 1;
        } else {
            self.waiting.insert((pattern, seq), ready);
        }
        self.bus.queue(&frame);
        let deadline = self.now() + MAX_WAIT_CLOCKS;
        while self.waiting.contains_key(&(pattern, seq)) && self.now() < deadline {
            self.step(&mut out);
        }
        // Not there yet: it stays queued (and waiting); a later call delivers it.
        self.check()?;
        Ok(out)
    }

    /// The report so far.
    pub fn report(&self) -> LinkReport {
        let mut a = self.ages_ms.clone();
        a.sort_by(f64::total_cmp);
        let median = if a.is_empty() { 0.0 } else { a[a.len() / 2] };
        let o = self.bus.dut_outputs();
        let lockstep_cycles = match &self.bus.dut {
            AnyNode::Lockstep(l) => l.cycles,
            AnyNode::Golden(_) => 0,
        };
        LinkReport {
            frames: self.rx.stats.frames,
            lost: self.dropped_full,
            duplicated: self.duplicated,
            crc_errors: self.rx.stats.crc_errors,
            rejected: self.rx.stats.rejected,
            repeats_dropped: self.rx.stats.repeats_dropped,
            in_flight: self.waiting.len() as u64,
            position_age_ms: AgeMs { median, max: a.last().copied().unwrap_or(0.0) },
            tec: o.tec,
            bit_errors: o.bit_cnt,
            ack_errors: o.ack_cnt,
            overflows: o.ovf_cnt,
            lockstep_cycles,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nominal_frame_time_is_a_position_frame_at_1_mbit() {
        // 107 unstuffed bits from SOF to the 6th EOF bit plus the stuff bits of the origin frame plus one, 1 us each;
        // a frame has at most 23 stuff bits (CAN_SPEC section 8).
        let t = nominal_frame_s(&BitTiming::default(), 25e6);
        println!("nominal position frame time {:.1} us", t * 1e6);
        assert!((108e-6..=131e-6).contains(&t), "{t}");
    }
}
