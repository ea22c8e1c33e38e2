//! Golden model of the CAN node `can_tx` (rtl/can/can_tx.v), written from rtl/CAN_SPEC.md: cycle-accurate and
//! bit-exact at the ports (section 6). `Node::step` follows the cycle model of CAN_SPEC section 1.

use std::collections::VecDeque;

use crate::frame::Frame;
use crate::timing::BitTiming;

/// Inputs of one clock edge (CAN_SPEC section 6).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CanInputs {
    pub q_data: u64,
    pub cfg: u32,
    pub q_id: u16,
    pub rst: u8,
    pub rx: u8,
    pub cfg_we: u8,
    pub q_we: u8,
    pub q_dlc: u8,
    pub flags_clr: u8,
}

/// Outputs after one clock edge (CAN_SPEC section 6).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CanOutputs {
    pub tec: u16,
    pub txok_cnt: u16,
    pub rxok_cnt: u16,
    pub tx: u8,
    pub state: u8,
    pub rec: u8,
    pub q_level: u8,
    pub flags: u8,
    pub ovf_cnt: u8,
    pub rej_cnt: u8,
    pub arb_cnt: u8,
    pub bit_cnt: u8,
    pub ack_cnt: u8,
    pub stuff_cnt: u8,
    pub form_cnt: u8,
    pub crc_cnt: u8,
    pub busoff_cnt: u8,
    pub mode: u8,
}

impl CanInputs {
    /// Idle inputs with the bus level `rx`.
    pub fn idle(rx: bool) -> CanInputs {
        CanInputs { rx: rx as u8, ..Default::default() }
    }
    /// Queue write of `f` (the DLC as given, so that a too-long DLC can be tested).
    pub fn with_frame(mut self, f: &Frame) -> CanInputs {
        self.q_we = 1;
        self.q_id = f.id;
        self.q_dlc = f.dlc;
        self.q_data = f.data_word();
        self
    }
}

/// Sticky flag bits of `CanOutputs::flags` (CAN_SPEC section 6).
pub mod flag {
    pub const OVF: u8 = 1;
    pub const DLCERR: u8 = 2;
    pub const CFGERR: u8 = 4;
}

/// Error state (`CanOutputs::state`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorState {
    Active = 0,
    Passive = 1,
    BusOff = 2,
}

impl CanOutputs {
    pub fn error_state(&self) -> ErrorState {
        match self.state {
            0 => ErrorState::Active,
            1 => ErrorState::Passive,
            _ => ErrorState::BusOff,
        }
    }
}

/// A model of the node at its ports: the golden model here, the Verilated RTL in `crate::rtl`.
pub trait CanNodeModel {
    fn step(&mut self, i: &CanInputs) -> CanOutputs;
}

/// Modes of CAN_SPEC section 4 (values of `mode_o`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Integ = 0,
    Idle = 1,
    Frame = 2,
    EFlag = 3,
    EWait = 4,
    EDelim = 5,
    Interm = 6,
    Suspend = 7,
    BusOff = 8,
}

/// Queue depth (CAN_SPEC section 3).
pub const QDEPTH: usize = 8;

/// Error detected at a sample (CAN_SPEC section 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Fault {
    Bit,
    Ack,
    Stuff,
    Form,
    Crc,
}

/// The golden node.
#[derive(Clone, Debug)]
pub struct Node {
    timing: BitTiming,
    presc: u32,
    pos: u32,
    ext: u32,
    shr: u32,
    sync_done: bool,
    prev_rx: bool,
    tx: bool,
    mode: Mode,
    cnt: u32,
    boc: u32,
    txing: bool,
    i: u32,
    run: u32,
    last: bool,
    crc: u16,
    crc_ok: bool,
    rtr: bool,
    dlc: u8,
    eflag_dom: bool,
    tec: u16,
    rec: u8,
    queue: VecDeque<Frame>,
    flags: u8,
    ovf_cnt: u8,
    rej_cnt: u8,
    txok_cnt: u16,
    rxok_cnt: u16,
    arb_cnt: u8,
    bit_cnt: u8,
    ack_cnt: u8,
    stuff_cnt: u8,
    form_cnt: u8,
    crc_cnt: u8,
    busoff_cnt: u8,
    /// Set by a successful transmission at this edge; the head leaves after the edge's processing.
    pending_pop: bool,
    /// Test knob, not part of CAN_SPEC (the RTL has no such input): a node with `ack = false` never drives the
    /// ACK slot, the bus model's "second node withholds ACK". Always true in lockstep runs.
    pub ack: bool,
}

impl Default for Node {
    fn default() -> Self {
        Node::new()
    }
}

fn inc8(v: &mut u8) {
    *v = v.saturating_add(1);
}

/// One step of the CAN CRC-15 register (polynomial 0x4599) with bit `b`, CAN_SPEC section 3.
fn crc15_step(crc: u16, b: bool) -> u16 {
    let feedback = ((crc >> 14) & 1 == 1) ^ b;
    let shifted = (crc << 1) & 0x7FFF;
    if feedback {
        shifted ^ 0x4599
    } else {
        shifted
    }
}

impl Node {
    /// The node in its reset state.
    pub fn new() -> Node {
        Node {
            timing: BitTiming::default(),
            presc: 0,
            pos: 0,
            ext: 0,
            shr: 0,
            sync_done: false,
            prev_rx: true,
            tx: true,
            mode: Mode::Integ,
            cnt: 0,
            boc: 0,
            txing: false,
            i: 0,
            run: 0,
            last: false,
            crc: 0,
            crc_ok: false,
            rtr: false,
            dlc: 0,
            eflag_dom: false,
            tec: 0,
            rec: 0,
            queue: VecDeque::with_capacity(QDEPTH),
            flags: 0,
            ovf_cnt: 0,
            rej_cnt: 0,
            txok_cnt: 0,
            rxok_cnt: 0,
            arb_cnt: 0,
            bit_cnt: 0,
            ack_cnt: 0,
            stuff_cnt: 0,
            form_cnt: 0,
            crc_cnt: 0,
            busoff_cnt: 0,
            pending_pop: false,
            ack: true,
        }
    }

    /// The bit timing in force.
    pub fn timing(&self) -> BitTiming {
        self.timing
    }

    /// The protocol mode (for the bus model and tests; `mode_o`).
    pub fn mode(&self) -> Mode {
        self.mode
    }

    fn passive(&self) -> bool {
        self.tec > 127 || self.rec > 127
    }

    /// `D`, the destuffed index of the first CRC bit (CAN_SPEC section 3), from the received RTR and DLC.
    fn d_end(&self) -> u32 {
        if self.rtr {
            19
        } else {
            19 + 8 * u32::from(self.dlc.min(8))
        }
    }

    fn stuff_position(&self) -> bool {
        self.run == 5 && self.i <= self.d_end() + 15
    }

    /// Bit `k` of the head frame (transmitter), CAN_SPEC sections 3 and 5.
    fn frame_bit(&self, k: u32) -> bool {
        let Some(f) = self.queue.front() else { return true };
        let d = self.d_end();
        match k {
            0 => false,
            1..=11 => (f.id >> (11 - k)) & 1 == 1,
            12..=14 => false,
            15..=18 => (f.dlc >> (18 - k)) & 1 == 1,
            _ if k < d => (f.data_word() >> (82 - k)) & 1 == 1,
            _ if k <= d + 14 => (self.crc >> (d + 14 - k)) & 1 == 1,
            _ => true,
        }
    }

    /// The level the node drives in a new bit (CAN_SPEC section 5).
    fn driven_bit(&self) -> bool {
        match self.mode {
            Mode::EFlag => !self.eflag_dom,
            Mode::Idle => self.queue.is_empty(),
            Mode::Frame if self.txing => {
                if self.stuff_position() {
                    !self.last
                } else {
                    self.frame_bit(self.i)
                }
            }
            Mode::Frame => !(self.ack && self.i == self.d_end() + 16 && self.crc_ok),
            _ => true,
        }
    }

    fn start_frame(&mut self, txing: bool) {
        self.mode = Mode::Frame;
        self.i = 1;
        self.run = 1;
        self.last = false;
        self.crc = 0;
        self.crc_ok = true;
        self.rtr = false;
        self.dlc = 0;
        self.txing = txing;
    }

    fn enter_busoff(&mut self) {
        self.mode = Mode::BusOff;
        self.cnt = 0;
        self.boc = 0;
        self.txing = false;
        inc8(&mut self.busoff_cnt);
    }

    fn error(&mut self, fault: Fault) {
        let passive_before = self.passive();
        match fault {
            Fault::Bit => inc8(&mut self.bit_cnt),
            Fault::Ack => inc8(&mut self.ack_cnt),
            Fault::Stuff => inc8(&mut self.stuff_cnt),
            Fault::Form => inc8(&mut self.form_cnt),
            Fault::Crc => inc8(&mut self.crc_cnt),
        }
        if self.txing {
            if !(fault == Fault::Ack && passive_before) {
                self.tec += 8;
            }
        } else {
            self.rec = self.rec.saturating_add(1);
        }
        if self.tec >= 256 {
            self.enter_busoff();
        } else {
            self.mode = Mode::EFlag;
            self.cnt = 0;
            self.eflag_dom = !self.passive();
        }
    }

    /// The protocol engine at a sample point with bus value `b` (CAN_SPEC section 4).
    fn sample(&mut self, b: bool, queue_nonempty: bool) {
        match self.mode {
            Mode::Integ | Mode::BusOff => {
                if !b {
                    self.cnt = 0;
                    return;
                }
                self.cnt += 1;
                if self.cnt < 11 {
                    return;
                }
                self.cnt = 0;
                if self.mode == Mode::Integ {
                    self.mode = Mode::Idle;
                } else {
                    self.boc += 1;
                    if self.boc == 128 {
                        self.mode = Mode::Idle;
                        self.tec = 0;
                        self.rec = 0;
                        self.boc = 0;
                    }
                }
            }
            Mode::Idle => {
                if !b {
                    self.start_frame(queue_nonempty);
                }
            }
            Mode::Interm => {
                if !b {
                    if self.cnt == 2 {
                        let suspended = self.txing && self.passive();
                        self.start_frame(queue_nonempty && !suspended);
                    } else {
                        self.mode = Mode::Integ;
                        self.cnt = 0;
                    }
                } else {
                    self.cnt += 1;
                    if self.cnt == 3 {
                        self.mode = if self.txing && self.passive() { Mode::Suspend } else { Mode::Idle };
                        self.cnt = 0;
                    }
                }
            }
            Mode::Suspend => {
                if !b {
                    self.start_frame(false);
                } else {
                    self.cnt += 1;
                    if self.cnt == 8 {
                        self.mode = Mode::Idle;
                        self.cnt = 0;
                    }
                }
            }
            Mode::EFlag => {
                self.cnt += 1;
                if self.cnt == 6 {
                    self.mode = Mode::EWait;
                    self.cnt = 0;
                }
            }
            Mode::EWait => {
                if b {
                    self.mode = Mode::EDelim;
                    self.cnt = 1;
                } else {
                    self.cnt += 1;
                    // At 14, 22, 30, ... dominant bits: +8 (CAN_SPEC section 4).
                    if self.cnt >= 14 && (self.cnt - 14).is_multiple_of(8) {
                        if self.txing {
                            self.tec += 8;
                            if self.tec >= 256 {
                                self.enter_busoff();
                            }
                        } else {
                            self.rec = self.rec.saturating_add(8);
                        }
                    }
                }
            }
            Mode::EDelim => {
                if b {
                    self.cnt += 1;
                    if self.cnt == 8 {
                        self.mode = Mode::Interm;
                        self.cnt = 0;
                    }
                } else {
                    self.mode = Mode::EWait;
                    self.cnt = 0;
                }
            }
            Mode::Frame => self.frame_sample(b),
        }
    }

    fn frame_sample(&mut self, b: bool) {
        if self.stuff_position() {
            if b == self.last {
                self.error(Fault::Stuff);
            } else {
                self.run = 1;
                self.last = b;
            }
            return;
        }
        let d = self.d_end();
        let i = self.i;
        if self.txing {
            let t = self.frame_bit(i);
            if b != t {
                if (1..=12).contains(&i) && t {
                    self.txing = false;
                    inc8(&mut self.arb_cnt);
                } else if i == d + 16 {
                    // Recessive sent in the ACK slot, dominant seen: acknowledged.
                } else {
                    return self.error(Fault::Bit);
                }
            } else if i == d + 16 {
                return self.error(Fault::Ack);
            }
        } else {
            if i == 13 && b {
                return self.error(Fault::Form);
            }
            if i == d + 17 && !self.crc_ok {
                return self.error(Fault::Crc);
            }
            if !b && (i == d + 15 || i == d + 17 || (d + 18..=d + 23).contains(&i)) {
                return self.error(Fault::Form);
            }
            if !b && i == d + 24 {
                self.mode = Mode::Integ;
                self.cnt = 0;
                return;
            }
        }
        // The bit is taken.
        if i < d {
            self.crc = crc15_step(self.crc, b);
        }
        if i == 12 {
            self.rtr = b;
        }
        if (15..=18).contains(&i) {
            self.dlc = (self.dlc << 1 | b as u8) & 15;
        }
        if (d..=d + 14).contains(&i) && b != ((self.crc >> (d + 14 - i)) & 1 == 1) {
            self.crc_ok = false;
        }
        if i <= d + 14 {
            if b == self.last {
                self.run += 1;
            } else {
                self.run = 1;
                self.last = b;
            }
        }
        self.i = i + 1;
        if !self.txing && i == d + 23 {
            self.rxok_cnt = self.rxok_cnt.saturating_add(1);
            if self.rec > 127 {
                self.rec = 119;
            } else if self.rec > 0 {
                self.rec -= 1;
            }
        }
        if i == d + 24 {
            self.mode = Mode::Interm;
            self.cnt = 0;
            if self.txing {
                self.pending_pop = true;
                self.txok_cnt = self.txok_cnt.saturating_add(1);
                self.tec = self.tec.saturating_sub(1);
            }
        }
    }

    /// Time quanta and bit timing at a tick with bus value `rx` (CAN_SPEC section 2).
    fn tick(&mut self, rx: bool) {
        let edge = self.prev_rx && !rx;
        self.prev_rx = rx;
        let t = self.timing;
        let sp = 1 + t.tseg1 + self.ext;
        let bl = 1 + t.tseg1 + self.ext + t.tseg2 - self.shr;
        let hard_sync_mode =
            matches!(self.mode, Mode::Idle | Mode::Interm | Mode::Suspend | Mode::Integ | Mode::BusOff);
        let queue_nonempty = !self.queue.is_empty();
        let mut new_bit = false;
        if edge && hard_sync_mode {
            self.pos = 1;
            self.ext = 0;
            self.shr = 0;
            self.sync_done = true;
            return;
        }
        let mut normal = true;
        if edge && !self.sync_done && self.pos != 0 {
            let old = self.pos;
            if old < sp {
                // Late edge; a node driving dominant does not synchronise on it (its own edge).
                if self.tx {
                    self.ext = old.min(t.sjw);
                    self.sync_done = true;
                    self.pos = old + 1;
                    normal = false;
                }
            } else {
                normal = false;
                self.sync_done = true;
                let e = bl - old;
                if e <= t.sjw {
                    new_bit = true;
                } else {
                    self.shr = t.sjw;
                    let bl2 = bl - t.sjw;
                    if old + 1 == bl2 {
                        new_bit = true;
                    } else {
                        self.pos = old + 1;
                    }
                }
            }
        }
        if normal {
            let n = self.pos + 1;
            if n == sp {
                self.sync_done = false;
                self.sample(rx, queue_nonempty);
            }
            if n == bl {
                new_bit = true;
            } else {
                self.pos = n;
            }
        }
        if new_bit {
            self.pos = 0;
            self.ext = 0;
            self.shr = 0;
            self.tx = self.driven_bit();
        }
    }

    fn outputs(&self) -> CanOutputs {
        CanOutputs {
            tec: self.tec,
            txok_cnt: self.txok_cnt,
            rxok_cnt: self.rxok_cnt,
            tx: self.tx as u8,
            state: if self.mode == Mode::BusOff { 2 } else { self.passive() as u8 },
            rec: self.rec,
            q_level: self.queue.len() as u8,
            flags: self.flags,
            ovf_cnt: self.ovf_cnt,
            rej_cnt: self.rej_cnt,
            arb_cnt: self.arb_cnt,
            bit_cnt: self.bit_cnt,
            ack_cnt: self.ack_cnt,
            stuff_cnt: self.stuff_cnt,
            form_cnt: self.form_cnt,
            crc_cnt: self.crc_cnt,
            busoff_cnt: self.busoff_cnt,
            mode: self.mode as u8,
        }
    }
}

impl CanNodeModel for Node {
    fn step(&mut self, i: &CanInputs) -> CanOutputs {
        if i.rst != 0 {
            let ack = self.ack;
            *self = Node::new();
            self.ack = ack;
            return self.outputs();
        }
        let cfg = BitTiming::from_reg(i.cfg & 0x1_FFFF);
        let cfg_legal = i.cfg_we != 0 && cfg.validate().is_ok();
        let cfg_bad = i.cfg_we != 0 && !cfg_legal;
        let dlc_bad = i.q_we != 0 && (i.q_dlc & 15) > 8;
        let full = self.queue.len() == QDEPTH;
        let push = i.q_we != 0 && !dlc_bad && !full;
        let ovf = i.q_we != 0 && !dlc_bad && full;
        // Engine (or the configuration write that replaces it at this edge) on the queue before the edge.
        if cfg_legal {
            self.timing = cfg;
            self.presc = 0;
            self.pos = 0;
            self.ext = 0;
            self.shr = 0;
            self.sync_done = false;
            self.mode = Mode::Integ;
            self.cnt = 0;
            self.txing = false;
            self.tx = true;
        } else if self.presc == self.timing.brp - 1 {
            self.presc = 0;
            self.tick(i.rx != 0);
        } else {
            self.presc += 1;
        }
        if std::mem::take(&mut self.pending_pop) {
            self.queue.pop_front();
        }
        if push {
            self.queue.push_back(Frame { id: i.q_id & 0x7FF, dlc: i.q_dlc, data: i.q_data.to_be_bytes() });
        }
        if ovf {
            inc8(&mut self.ovf_cnt);
        }
        self.rej_cnt = self.rej_cnt.saturating_add(cfg_bad as u8 + dlc_bad as u8);
        if i.flags_clr != 0 {
            self.flags = 0;
        }
        self.flags |= ((ovf as u8) * flag::OVF) | ((dlc_bad as u8) * flag::DLCERR) | ((cfg_bad as u8) * flag::CFGERR);
        self.outputs()
    }
}
