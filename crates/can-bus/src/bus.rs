//! Wired-AND CAN bus at clock level: the node under test (golden model, RTL, or both in lockstep), a second node
//! (the golden model: the robot controller's CAN controller, which ACKs, can withhold its ACK and compete in
//! arbitration with frames of its own), bit-error injection (the bus forced dominant for one bit time), and a
//! monitor that cuts the bus into frames and decodes each with the independent decoder.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::decoder::{decode, encode, DecodeError, Decoded};
use crate::frame::Frame;
use crate::node::{CanInputs, CanNodeModel, CanOutputs, Node};
use crate::timing::BitTiming;

/// Disturbances and the second node's behaviour, drawn per frame on the bus (seeded).
#[derive(Clone, Debug, PartialEq)]
pub struct Faults {
    /// Probability that a frame gets one bit forced dominant.
    pub p_bit_error: f64,
    /// Probability that the forced bit is the last EOF bit (the case that makes CAN repeat a frame).
    pub p_last_eof: f64,
    /// Probability that the second node withholds its ACK for a frame.
    pub p_no_ack: f64,
    /// Probability per frame that the second node queues a frame of its own (competes in arbitration).
    pub p_compete: f64,
    /// Identifiers the second node sends (drawn uniformly).
    pub compete_ids: Vec<u16>,
    pub seed: u64,
}

impl Default for Faults {
    /// No faults.
    fn default() -> Self {
        Faults { p_bit_error: 0.0, p_last_eof: 0.0, p_no_ack: 0.0, p_compete: 0.0, compete_ids: vec![0x080], seed: 1 }
    }
}

/// A frame-sized piece of bus traffic, from a SOF to the next 11 recessive bits (or to a dominant bit after 10
/// recessive ones, the next SOF), as the monitor decoded it.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// Clock of the SOF edge.
    pub start: u64,
    /// Clock at which a receiver accepts the frame (after the 6th EOF bit), for a decoded frame.
    pub accept_clock: Option<u64>,
    pub result: Result<Decoded, DecodeError>,
    /// Stuffed bit index the bus model forced dominant in this segment, if any.
    pub forced_bit: Option<usize>,
    pub raw_bits: usize,
}

/// Longest segment kept by the monitor, in bits (a frame with error frames after it stays far below: a frame is
/// at most 135 bits, an error frame at most 6 + 8 + 3 plus the dominant bits of an error wait).
pub const MAX_SEGMENT_BITS: usize = 1024;

/// The bus.
pub struct Bus<M: CanNodeModel> {
    pub dut: M,
    pub peer: Node,
    pub faults: Faults,
    timing: BitTiming,
    rng: ChaCha8Rng,
    clock: u64,
    wire: bool,
    dut_out: CanOutputs,
    peer_out: CanOutputs,
    /// Pending DUT inputs for the next edge (queue writes, flag clears).
    pending: CanInputs,
    // Monitor.
    seg_start: Option<u64>,
    bits: Vec<bool>,
    next_sample: u64,
    recessive_run: usize,
    force: Option<(usize, bool)>,
    forced_bit: Option<usize>,
    segments: Vec<Segment>,
    /// The frames the DUT holds, as the bus saw them queued and sent (`txok_cnt`).
    shadow: VecDeque<Frame>,
    peer_pending: Option<Frame>,
    /// Frames the second node was given to send.
    pub peer_sent: u64,
}

impl<M: CanNodeModel> Bus<M> {
    /// A bus with `dut` and the second node, both reset (default timing) and then configured with `timing`.
    pub fn new(dut: M, timing: BitTiming, faults: Faults) -> Bus<M> {
        let rng = ChaCha8Rng::seed_from_u64(faults.seed);
        let mut bus = Bus {
            dut,
            peer: Node::new(),
            faults,
            timing,
            rng,
            clock: 0,
            wire: true,
            dut_out: CanOutputs::default(),
            peer_out: CanOutputs::default(),
            pending: CanInputs::default(),
            seg_start: None,
            bits: Vec::new(),
            next_sample: 0,
            recessive_run: 0,
            force: None,
            forced_bit: None,
            segments: Vec::new(),
            shadow: VecDeque::new(),
            peer_pending: None,
            peer_sent: 0,
        };
        let rst = CanInputs { rst: 1, rx: 1, ..Default::default() };
        bus.dut_out = bus.dut.step(&rst);
        bus.peer_out = bus.peer.step(&rst);
        let cfg = CanInputs { cfg_we: 1, cfg: timing.to_reg(), rx: 1, ..Default::default() };
        bus.dut_out = bus.dut.step(&cfg);
        bus.peer_out = bus.peer.step(&cfg);
        bus
    }

    /// Clock edges so far.
    pub fn clock(&self) -> u64 {
        self.clock
    }

    /// The DUT's outputs after the last edge.
    pub fn dut_outputs(&self) -> &CanOutputs {
        &self.dut_out
    }

    /// Queues `f` in the DUT at the next edge (the caller checks `q_level` to avoid overflow, or tests it).
    pub fn queue(&mut self, f: &Frame) {
        self.pending = self.pending.with_frame(f);
    }

    /// Clears the DUT's sticky flags at the next edge.
    pub fn clear_flags(&mut self) {
        self.pending.flags_clr = 1;
    }

    /// Segments decoded since the last call.
    pub fn take_segments(&mut self) -> Vec<Segment> {
        std::mem::take(&mut self.segments)
    }

    /// One clock edge of every node, then the wire and the monitor.
    pub fn step(&mut self) {
        let mut di = std::mem::take(&mut self.pending);
        di.rx = self.wire as u8;
        let queued =
            if di.q_we != 0 { Some(Frame { id: di.q_id, dlc: di.q_dlc, data: di.q_data.to_be_bytes() }) } else { None };
        let (level, txok) = (self.dut_out.q_level, self.dut_out.txok_cnt);
        self.dut_out = self.dut.step(&di);
        if self.dut_out.txok_cnt != txok {
            self.shadow.pop_front();
        }
        if let Some(f) = queued {
            if self.dut_out.q_level as i32 - level as i32 + (self.dut_out.txok_cnt != txok) as i32 == 1 {
                self.shadow.push_back(f);
            }
        }
        let mut pi = CanInputs::idle(self.wire);
        if let Some(f) = self.peer_pending.take() {
            pi = pi.with_frame(&f);
        }
        self.peer_out = self.peer.step(&pi);
        self.clock += 1;
        let forced = self.force_now();
        self.wire = self.dut_out.tx != 0 && self.peer_out.tx != 0 && !forced;
        self.monitor();
    }

    fn bit_clocks(&self) -> u64 {
        self.timing.clocks_per_bit() as u64
    }

    /// Whether the bus is forced dominant at this clock: bit `k` of the current segment, all its clocks.
    fn force_now(&mut self) -> bool {
        let (Some(start), Some((k, _))) = (self.seg_start, self.force) else { return false };
        if self.clock == start {
            return false;
        }
        let bc = self.bit_clocks();
        let from = start + k as u64 * bc;
        (from..from + bc).contains(&self.clock)
    }

    fn monitor(&mut self) {
        let bc = self.bit_clocks();
        match self.seg_start {
            None => {
                if !self.wire {
                    self.begin_segment(self.clock);
                }
            }
            Some(_) => {
                if self.clock == self.next_sample {
                    if !self.wire && self.recessive_run >= 10 {
                        // A dominant bit after 10 recessive ones (after EOF or an error delimiter plus two
                        // intermission bits) is a start of frame (ISO 11898-1): a new segment begins with it.
                        self.end_segment();
                        self.begin_segment(self.clock - bc / 2);
                        self.bits.push(false);
                        self.next_sample += bc;
                        return;
                    }
                    self.bits.push(self.wire);
                    self.next_sample += bc;
                    self.recessive_run = if self.wire { self.recessive_run + 1 } else { 0 };
                    if self.recessive_run >= 11 || self.bits.len() >= MAX_SEGMENT_BITS {
                        self.end_segment();
                    }
                }
            }
        }
    }

    /// A SOF edge: draw this frame's faults.
    fn begin_segment(&mut self, start: u64) {
        let bc = self.bit_clocks();
        self.seg_start = Some(start);
        self.bits.clear();
        self.recessive_run = 0;
        self.next_sample = start + bc / 2;
        self.forced_bit = None;
        self.force = None;
        let f = &self.faults;
        if f.p_bit_error > 0.0 && self.rng.random_bool(f.p_bit_error) {
            let last_eof = f.p_last_eof > 0.0 && self.rng.random_bool(f.p_last_eof);
            // The last EOF bit of the frame the DUT is expected to send (its queue head); any bit 1..110 else.
            let k = match (last_eof, self.shadow.front()) {
                (true, Some(head)) => encode(head, true).len() - 1,
                _ => self.rng.random_range(1..110),
            };
            self.force = Some((k, last_eof));
            self.forced_bit = Some(k);
        }
        self.peer.ack = !(f.p_no_ack > 0.0 && self.rng.random_bool(f.p_no_ack));
        if f.p_compete > 0.0 && self.rng.random_bool(f.p_compete) && !f.compete_ids.is_empty() {
            let id = f.compete_ids[self.rng.random_range(0..f.compete_ids.len())];
            if (self.peer_out.q_level as usize) < crate::node::QDEPTH {
                self.peer_pending = Some(Frame { id, dlc: 2, data: [0xC0, 0xDE, 0, 0, 0, 0, 0, 0] });
                self.peer_sent += 1;
            }
        }
    }

    fn end_segment(&mut self) {
        let start = self.seg_start.take().unwrap_or(0);
        let result = decode(&self.bits);
        let bc = self.bit_clocks();
        let accept_clock = result.as_ref().ok().map(|d| start + (d.accept_bit as u64 + 1) * bc);
        self.segments.push(Segment {
            start,
            accept_clock,
            result,
            forced_bit: self.forced_bit,
            raw_bits: self.bits.len(),
        });
    }
}
