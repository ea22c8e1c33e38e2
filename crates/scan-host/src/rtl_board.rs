//! [`RtlBoard`]: the Verilated XEM3010 board top with its FX2 slave-FIFO model (`board-sim`) as a [`BoardSim`]
//! (cargo feature `rtl`, on by default).
//!
//! The FX2 model's EP2 is bounded here to the real chip's 4 x 512 bytes ([`EP2_BYTES`]): host bytes beyond it
//! wait in the transport. The host sees EP6 words when the FX2 commits their packet (256 words, or the FPGA's
//! PKTEND after 250 idle cycles), as on USB. Every FX2 bus-protocol violation the model detects (a read of an
//! empty FIFO, a write into a full one, two drivers on FD, ...) fails the next clock with its message.
//!
//! The board shows its core's ports ([`BoardSim::core_ports`], from board-sim's `core_*` wrapper outputs: the
//! inputs `u_top.u_core` sampled at the edge, its outputs after it), so a [`crate::BoardTransport`] made with
//! `lockstep = true` runs the core's golden model beside the core inside the board top and compares every
//! output port every clock.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU16, Ordering};
use std::sync::Arc;

use board_sim::Board;

use scan_iface::{Inputs, Outputs};

use crate::cosim::BoardSim;
use crate::transport::TransportError;

/// EP2 OUT buffering of the FX2: 4 x 512 bytes.
pub const EP2_BYTES: usize = 2048;

/// The Verilated board top on the FX2 model.
pub struct RtlBoard {
    board: Board,
    adc: Arc<AtomicU16>,
    /// An odd host byte waiting for its partner (words are little-endian).
    half: Option<u8>,
    rx: VecDeque<u8>,
    errors_seen: u64,
}

impl RtlBoard {
    /// The board after configuration (its power-up reset chain releases after 4 clocks).
    pub fn new() -> Result<RtlBoard, TransportError> {
        let mut board = Board::new().map_err(TransportError::Cosim)?;
        let adc = Arc::new(AtomicU16::new(0));
        let a = adc.clone();
        board.set_adc(move |_, _| a.load(Ordering::Relaxed));
        Ok(RtlBoard { board, adc, half: None, rx: VecDeque::new(), errors_seen: 0 })
    }

    pub fn board(&self) -> &Board {
        &self.board
    }
    pub fn board_mut(&mut self) -> &mut Board {
        &mut self.board
    }
}

impl BoardSim for RtlBoard {
    fn clock(&mut self, adc: u16) -> Result<(u16, u16), TransportError> {
        self.adc.store(adc, Ordering::Relaxed);
        let p = self.board.step();
        let dac = (p.dac_x_o, p.dac_y_o);
        let fx2 = self.board.fx2();
        if fx2.errors() > self.errors_seen {
            self.errors_seen = fx2.errors();
            return Err(TransportError::Cosim(format!(
                "FX2 bus protocol violation by the board top: {}",
                fx2.messages().join("; ")
            )));
        }
        let words = self.board.host_read();
        for w in words {
            self.rx.extend(w.to_le_bytes());
        }
        Ok(dac)
    }

    fn ep2_write(&mut self, bytes: &[u8]) -> usize {
        let room = EP2_BYTES.saturating_sub(2 * self.board.fx2().ep2_len() + self.half.is_some() as usize);
        let n = bytes.len().min(room);
        let mut words = Vec::with_capacity(n / 2 + 1);
        for &b in &bytes[..n] {
            match self.half.take() {
                None => self.half = Some(b),
                Some(lo) => words.push(u16::from_le_bytes([lo, b])),
            }
        }
        self.board.host_write(&words);
        n
    }

    fn ep6_read(&mut self, buf: &mut [u8]) -> usize {
        let n = buf.len().min(self.rx.len());
        for (b, v) in buf.iter_mut().zip(self.rx.drain(..n)) {
            *b = v;
        }
        n
    }

    fn core_ports(&self) -> Option<(Inputs, Outputs)> {
        Some(self.board.core_ports())
    }

    fn name(&self) -> &'static str {
        "xem3010_top (Verilator, board-sim)"
    }
}
