//! [`GoldenBoard`]: the core's golden model ([`scan_golden::Golden`]) behind a model of the board's host path,
//! written from rtl/board/README.md (not from host_rx.v / host_tx.v / fx2_phy.v): FX2 endpoint buffers, the
//! packet decoder of host words (TASK, REG_WRITE, STATUS_REQ, NOP; bad headers discarded and counted), the
//! packet encoder of results (the refinement fields and the check word included), pixels and status (status
//! first, then a result, then a pixel, at packet boundaries), and the two pin registers (PIN_LATENCY = 2).
//!
//! It is a [`BoardSim`] without Verilator: the reference the Verilated board top is compared with at the packet
//! level, and the board the host library's own tests run on. It is not cycle-exact with the RTL's PHY (here a
//! word moves every cycle each way, the FX2 shows every EP6 word at once, with no packet commit); packet
//! contents and order rules are the README's.

use std::collections::VecDeque;

use scan_golden::Golden;
use scan_iface::{Inputs, Outputs, ScanCoreModel};

use crate::cosim::BoardSim;
use crate::proto::{self, PROTO_VERSION};
use crate::transport::TransportError;

/// The FX2's EP2 OUT buffering: 4 x 512 bytes.
pub const EP2_BYTES: usize = 2048;
/// The FX2's EP6 IN buffering: 4 x 512 bytes.
pub const EP6_BYTES: usize = 2048;
/// Register stages between the core and the DAC/ADC pins.
pub const PIN_LATENCY: u8 = 2;
/// Clocks of reset after power-up (board_rst_sync releases 4 edges after the last source).
pub const RESET_CYCLES: u32 = 4;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Rx {
    Header,
    Payload {
        op: u16,
        left: usize,
    },
    /// A decoded TASK waiting for `task_ready_o`.
    Task,
    /// A STATUS_REQ waiting for the transmitter to start the reply.
    Status,
}

/// The golden core on a modelled board.
pub struct GoldenBoard {
    core: Golden,
    ep2: VecDeque<u8>,
    ep6: VecDeque<u8>,
    rx: Rx,
    pay: Vec<u16>,
    bad_headers: u16,
    tx: VecDeque<u16>,
    seq: u8,
    reset_left: u32,
    adc_q: u16,
    dac_q: (u16, u16),
    last_in: Inputs,
    last_out: Outputs,
}

impl Default for GoldenBoard {
    fn default() -> Self {
        GoldenBoard::new()
    }
}

impl GoldenBoard {
    pub fn new() -> GoldenBoard {
        let core = Golden::new();
        let last_out = core.outputs();
        GoldenBoard {
            core,
            ep2: VecDeque::with_capacity(EP2_BYTES),
            ep6: VecDeque::with_capacity(EP6_BYTES),
            rx: Rx::Header,
            pay: Vec::with_capacity(12),
            bad_headers: 0,
            tx: VecDeque::with_capacity(21),
            seq: 0,
            reset_left: RESET_CYCLES,
            adc_q: 0,
            dac_q: (0, 0),
            last_in: Inputs::default(),
            last_out,
        }
    }

    /// Bad header words discarded so far (STATUS p6).
    pub fn bad_headers(&self) -> u16 {
        self.bad_headers
    }

    fn status_words(&self, o: &Outputs) -> [u16; 9] {
        [
            (proto::SYNC << 12) | (proto::TY_STATUS << 8) | self.seq as u16,
            ((o.busy as u16 & 1) << 15) | ((o.err as u16 & 0x1f) << 8) | (o.delay as u16 & 0x3f),
            o.cnt_sat,
            o.cnt_pixdrop,
            o.cnt_badtask,
            o.cnt_cfgerr,
            o.cnt_xfsat,
            self.bad_headers,
            ((PIN_LATENCY as u16) << 8) | PROTO_VERSION as u16,
        ]
    }
}

fn hdr(ty: u16, tag: u8) -> u16 {
    (proto::SYNC << 12) | (ty << 8) | tag as u16
}

impl BoardSim for GoldenBoard {
    fn clock(&mut self, adc: u16) -> Result<(u16, u16), TransportError> {
        let o = self.core.outputs();
        let mut inp = Inputs { adc: self.adc_q, ..Inputs::default() };
        if self.reset_left > 0 {
            self.reset_left -= 1;
            inp.rst = 1;
            self.rx = Rx::Header;
            self.pay.clear();
            self.tx.clear();
            self.bad_headers = 0;
            self.seq = 0;
        } else {
            // Host path, receive side: one word per cycle when the decoder can take it.
            match self.rx {
                Rx::Header | Rx::Payload { .. } if self.ep2.len() >= 2 => {
                    let w = u16::from_le_bytes([self.ep2.pop_front().unwrap(), self.ep2.pop_front().unwrap()]);
                    match self.rx {
                        Rx::Header => {
                            let (sync, op, len) = (w >> 12, (w >> 8) & 0xf, w & 0xff);
                            self.rx = match (sync, op, len) {
                                (proto::SYNC, proto::OP_TASK, proto::LEN_TASK) => {
                                    Rx::Payload { op, left: proto::LEN_TASK as usize }
                                }
                                (proto::SYNC, proto::OP_REG_WRITE, proto::LEN_REG_WRITE) => {
                                    Rx::Payload { op, left: proto::LEN_REG_WRITE as usize }
                                }
                                (proto::SYNC, proto::OP_STATUS_REQ, 0) => Rx::Status,
                                (proto::SYNC, proto::OP_NOP, 0) => Rx::Header,
                                _ => {
                                    self.bad_headers = self.bad_headers.saturating_add(1);
                                    Rx::Header
                                }
                            };
                            self.pay.clear();
                        }
                        Rx::Payload { op, left } => {
                            self.pay.push(w);
                            self.rx = if left > 1 {
                                Rx::Payload { op, left: left - 1 }
                            } else if op == proto::OP_TASK {
                                Rx::Task
                            } else {
                                // REG_WRITE: p0 low 4 bits = addr, p1:p2 = data; applied at this edge.
                                inp.reg_we = 1;
                                inp.reg_addr = (self.pay[0] & 0xf) as u8;
                                inp.reg_wdata = ((self.pay[1] as u32) << 16) | self.pay[2] as u32;
                                Rx::Header
                            };
                        }
                        _ => unreachable!(),
                    }
                }
                _ => {}
            }
            if self.rx == Rx::Task && inp.reg_we == 0 {
                let p = &self.pay;
                let f28 = |h: u16, l: u16| (((h as u32) & 0x0fff) << 16) | l as u32;
                inp.task_valid = 1;
                inp.task_x = f28(p[0], p[1]);
                inp.task_y = f28(p[2], p[3]);
                inp.task_dx = f28(p[4], p[5]);
                inp.task_dy = f28(p[6], p[7]);
                inp.task_n = p[8] & 0x7fff;
                inp.task_settle = p[9];
                inp.task_thresh = p[10] & 0x3fff;
                inp.task_id = (p[11] >> 8) as u8;
                inp.task_avg = ((p[11] >> 4) & 0xf) as u8;
                inp.task_cont = ((p[11] >> 2) & 1) as u8;
                inp.task_mode = (p[11] & 3) as u8;
                if o.task_ready != 0 {
                    self.rx = Rx::Header;
                }
            }
            // Transmit side: at a packet boundary with room for a whole packet (at most a RESULT, 21 words) in
            // EP6: status, result, pixel.
            if self.tx.is_empty() && self.ep6.len() + 2 * (proto::LEN_RESULT + 1) <= EP6_BYTES {
                if self.rx == Rx::Status {
                    self.tx.extend(self.status_words(&o));
                    self.seq = self.seq.wrapping_add(1);
                    self.rx = Rx::Header;
                } else if o.res_valid != 0 {
                    inp.res_ready = 1;
                    let sw = o.res_sw;
                    // README RESULT: the CoG fields, the refinement fields (raw port bits), the check word.
                    let mut w = [
                        hdr(proto::TY_RESULT, o.res_id),
                        o.res_flags as u16 & 0xf,
                        (sw >> 32) as u16,
                        (sw >> 16) as u16,
                        sw as u16,
                        (o.res_sv >> 16) as u16,
                        o.res_sv as u16,
                        o.res_pmin,
                        o.res_pmax,
                        o.res_count,
                        o.res_nabove,
                        ((o.res_rok as u16 & 1) << 15) | (o.res_rk as u16 & 0x1f),
                        (o.res_rp >> 16) as u16 & 0x0fff,
                        o.res_rp as u16,
                        (o.res_rf >> 32) as u16 & 0xff,
                        (o.res_rf >> 16) as u16,
                        o.res_rf as u16,
                        (o.res_rg >> 32) as u16 & 0xff,
                        (o.res_rg >> 16) as u16,
                        o.res_rg as u16,
                        0,
                    ];
                    // p19: XOR of header[11:0] and p0 .. p18 (the sync nibble left out).
                    w[20] = w[..20].iter().fold(0, |a, x| a ^ x) ^ (proto::SYNC << 12);
                    self.tx.extend(w);
                } else if o.pix_valid != 0 {
                    inp.pix_ready = 1;
                    self.tx.extend([
                        hdr(proto::TY_PIXEL, o.pix_id),
                        ((o.pix_last as u16) << 15) | (o.pix_index & 0x3fff),
                        o.pix_value,
                    ]);
                }
            }
            if let Some(w) = self.tx.pop_front() {
                self.ep6.extend(w.to_le_bytes());
            }
        }
        self.last_in = inp;
        self.last_out = self.core.step(&inp);
        // Pin registers: the ADC pins of this cycle reach the core at the next edge; the DAC pins show the
        // core's codes of the previous edge.
        self.adc_q = adc;
        let dac = self.dac_q;
        self.dac_q = (self.last_out.dac_x, self.last_out.dac_y);
        Ok(dac)
    }

    fn ep2_write(&mut self, bytes: &[u8]) -> usize {
        let n = bytes.len().min(EP2_BYTES - self.ep2.len());
        self.ep2.extend(&bytes[..n]);
        n
    }

    fn ep6_read(&mut self, buf: &mut [u8]) -> usize {
        let n = buf.len().min(self.ep6.len());
        for (b, v) in buf.iter_mut().zip(self.ep6.drain(..n)) {
            *b = v;
        }
        n
    }

    fn core_ports(&self) -> Option<(Inputs, Outputs)> {
        Some((self.last_in, self.last_out))
    }

    fn name(&self) -> &'static str {
        "golden board (Rust host-path model)"
    }
}
