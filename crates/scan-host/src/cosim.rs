//! The co-simulation transport: the host's bytes go into a simulated FX2's EP2, the board top is clocked cycle
//! by cycle with an [`AdcSource`] (the simulated SEM) on its DAC/ADC pins, and EP6's bytes come back.
//!
//! [`BoardSim`] is the board as the transport needs it: one clock with the ADC pins given and the DAC pins
//! returned, and the FX2's two endpoint buffers as bytes. Implementations: [`crate::golden_board::GoldenBoard`]
//! (the golden core behind a model of the host path written from rtl/board/README.md) and the Verilated
//! `xem3010_top` with its FX2 slave-FIFO model.
//!
//! When the board can show the core's ports ([`BoardSim::core_ports`]), the transport runs the core's golden
//! model ([`scan_golden::Golden`]) on the same inputs, edge by edge, and compares every output port: the first
//! difference stops the run with a [`TransportError::Cosim`] naming the cycle and the ports.

use std::collections::VecDeque;
use std::time::Duration;

use scan_golden::Golden;
use scan_iface::{AdcSource, Inputs, Outputs, ScanCoreModel, OUTPUT_PORTS};

use crate::transport::{Transport, TransportError, Wait};

/// One board clock period (25 MHz).
pub const CYCLE: Duration = Duration::from_nanos(40);

/// A simulated board with an FX2 on its host bus.
pub trait BoardSim {
    /// One board clock with `adc` on the ADC pins during the cycle; returns the DAC pins `(x, y)` after it.
    fn clock(&mut self, adc: u16) -> Result<(u16, u16), TransportError>;
    /// Offer host bytes to EP2 OUT; returns how many the FX2 took (its buffers are bounded; 0 when full).
    fn ep2_write(&mut self, bytes: &[u8]) -> usize;
    /// Take bytes the FPGA has sent on EP6 IN (at most `buf.len()`); returns how many.
    fn ep6_read(&mut self, buf: &mut [u8]) -> usize;
    /// The core's inputs sampled at the last clock edge and its outputs after it, if the board shows them.
    fn core_ports(&self) -> Option<(Inputs, Outputs)> {
        None
    }
    /// A short name for reports ("golden board", "xem3010_top (Verilator)").
    fn name(&self) -> &'static str;
}

impl<B: BoardSim + ?Sized> BoardSim for Box<B> {
    fn clock(&mut self, adc: u16) -> Result<(u16, u16), TransportError> {
        (**self).clock(adc)
    }
    fn ep2_write(&mut self, bytes: &[u8]) -> usize {
        (**self).ep2_write(bytes)
    }
    fn ep6_read(&mut self, buf: &mut [u8]) -> usize {
        (**self).ep6_read(buf)
    }
    fn core_ports(&self) -> Option<(Inputs, Outputs)> {
        (**self).core_ports()
    }
    fn name(&self) -> &'static str {
        (**self).name()
    }
}

/// Largest number of host bytes queued for EP2 and not yet taken by the FX2 (16 MiB).
pub const MAX_PENDING_OUT: usize = 16 << 20;

/// The transport over a simulated board; the source `S` closes the DAC -> ADC loop at the pins.
pub struct BoardTransport<B: BoardSim, S: AdcSource> {
    board: B,
    source: S,
    cycles: u64,
    dac: (u16, u16),
    out: VecDeque<u8>,
    chunk: Vec<u8>,
    golden: Option<Golden>,
    mismatch: Option<String>,
    compared_cycles: u64,
}

impl<B: BoardSim, S: AdcSource> BoardTransport<B, S> {
    /// `lockstep`: run the core's golden model beside the board's core (needs [`BoardSim::core_ports`]).
    pub fn new(board: B, source: S, lockstep: bool) -> Result<BoardTransport<B, S>, TransportError> {
        let golden = if lockstep {
            if board.core_ports().is_none() {
                return Err(TransportError::Setting {
                    field: "lockstep",
                    value: format!("true for {}", board.name()),
                    allowed: "false: this board does not show its core's ports",
                });
            }
            Some(Golden::new())
        } else {
            None
        };
        Ok(BoardTransport {
            board,
            source,
            cycles: 0,
            dac: (0, 0),
            out: VecDeque::new(),
            chunk: Vec::with_capacity(512),
            golden,
            mismatch: None,
            compared_cycles: 0,
        })
    }

    pub fn board(&self) -> &B {
        &self.board
    }
    pub fn board_mut(&mut self) -> &mut B {
        &mut self.board
    }
    pub fn source(&self) -> &S {
        &self.source
    }
    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }
    /// Board clocks so far.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }
    /// The DAC pins after the last clock.
    pub fn dac(&self) -> (u16, u16) {
        self.dac
    }
    /// Host bytes not yet taken by the FX2.
    pub fn pending_out(&self) -> usize {
        self.out.len()
    }
    /// Whether the board's core is compared with the golden model, and over how many edges so far.
    pub fn lockstep(&self) -> Option<u64> {
        self.golden.as_ref().map(|_| self.compared_cycles)
    }

    /// One board clock: queued host bytes go to EP2 as far as the FX2 takes them, the source turns the DAC pins
    /// into the ADC code of this cycle, the board is clocked, the golden model (if any) follows.
    pub fn step(&mut self) -> Result<(), TransportError> {
        if let Some(m) = &self.mismatch {
            return Err(TransportError::Cosim(m.clone()));
        }
        if !self.out.is_empty() {
            self.chunk.clear();
            self.chunk.extend(self.out.iter().take(512).copied());
            let n = self.board.ep2_write(&self.chunk);
            self.out.drain(..n);
        }
        let adc = self.source.sample(self.dac.0, self.dac.1);
        self.dac = self.board.clock(adc)?;
        self.cycles += 1;
        if let Some(g) = &mut self.golden {
            let (inp, rtl) = self.board.core_ports().expect("checked at construction");
            let gold = g.step(&inp);
            self.compared_cycles += 1;
            if gold != rtl {
                let diff: Vec<String> = OUTPUT_PORTS
                    .iter()
                    .filter(|p| (p.get)(&gold) != (p.get)(&rtl))
                    .map(|p| format!("{} board {:#x} golden {:#x}", p.name, (p.get)(&rtl), (p.get)(&gold)))
                    .collect();
                let m = format!(
                    "the core in {} differs from the golden model after board clock {}: {}",
                    self.board.name(),
                    self.cycles,
                    diff.join(", ")
                );
                self.mismatch = Some(m.clone());
                return Err(TransportError::Cosim(m));
            }
        }
        Ok(())
    }
}

impl<B: BoardSim, S: AdcSource> Transport for BoardTransport<B, S> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        if self.out.len() + bytes.len() > MAX_PENDING_OUT {
            return Err(TransportError::SendStalled { sent: 0, len: bytes.len(), waited: Duration::ZERO });
        }
        self.out.extend(bytes.iter().copied());
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8], wait: Wait) -> Result<usize, TransportError> {
        let n = self.board.ep6_read(buf);
        if n > 0 {
            return Ok(n);
        }
        let Wait::Timeout(d) = wait else { return Ok(0) };
        let cycles = d.as_nanos().div_ceil(CYCLE.as_nanos()) as u64;
        for _ in 0..cycles {
            self.step()?;
            let n = self.board.ep6_read(buf);
            if n > 0 {
                return Ok(n);
            }
        }
        Ok(0)
    }

    fn now(&self) -> Duration {
        Duration::from_nanos(40 * self.cycles)
    }
}
