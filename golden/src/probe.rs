//! Read-only view of the model's internal state, for the testbench's functional coverage.
//!
//! A few cover points of the lockstep (which engine path a pop took, which sample of a pixel saturated, FIFO
//! occupancies, a TRACK task waiting for its result credit, whether an edge pairs `adc_i` with a sample) are not
//! visible at the ports. [`Golden::probe`] copies the state they depend on after an edge; the coverage monitor
//! compares two consecutive probes and the edge's inputs. It is a plain accessor: [`ScanCoreModel::step`] does
//! not know about it, so it costs nothing unless it is called (the lockstep benchmark never calls it).
//!
//! Nothing here changes the model or is part of the hardware contract; the port-level behaviour is checked by
//! the lockstep, the probe only tells the coverage monitor *what* was exercised.

use scan_iface::{HwTask, XfRegs};

use crate::{BeamState, Golden, ScanCoreModel, DONE_SLOTS, HIST_SLOTS, XF_LATENCY};

/// The beam engine's state (section 5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ProbeState {
    #[default]
    Idle,
    Settle,
    Scan,
}

/// Internal state of the model after one edge (see the module documentation).
#[derive(Clone, Copy, Debug, Default)]
pub struct Probe {
    pub state: ProbeState,
    /// Number of the sample in the position register (valid in `Scan`).
    pub k: u32,
    /// Samples of the current task, M = N*A.
    pub m: u32,
    /// log2 A of the current task.
    pub avg: u8,
    /// Position register, raw 14.14.
    pub pos: (u32, u32),
    /// Increment of the current task, raw 14.14 (sign-extended).
    pub d: (i32, i32),
    pub tasks_len: usize,
    /// The task at the head of the task FIFO.
    pub head: Option<HwTask>,
    pub res_len: usize,
    pub pix_len: usize,
    /// TRACK tasks popped whose record is not yet in the result FIFO (section 4).
    pub pending: usize,
    /// Popped valid tasks whose line is not complete (section 6).
    pub open_lines: u32,
    /// `(TASK_DEPTH, RES_DEPTH, PIX_DEPTH)`.
    pub depths: (usize, usize, usize),
    /// The next edge pairs `adc_i` with a sample (section 6): its code is part of a line.
    pub captures_next: bool,
    /// A completed pixel is pushed into the pixel FIFO (or dropped) at the next edge.
    pub pixel_due: bool,
    /// A TRACK line's record is pushed into the result FIFO at the next edge.
    pub record_due: bool,
    /// The active beam transform.
    pub xf: XfRegs,
}

impl Golden {
    /// The internal state after the last edge (see [`Probe`]). Not a port; for coverage only.
    pub fn probe(&self) -> Probe {
        let (state, k, m) = match self.beam.state {
            BeamState::Idle => (ProbeState::Idle, 0, 0),
            BeamState::Settle { .. } => (ProbeState::Settle, 0, self.beam.m),
            BeamState::Scan => (ProbeState::Scan, self.beam.k, self.beam.m),
        };
        let e = self.edge;
        let hslot = (e.wrapping_sub(XF_LATENCY as u32 + 1 + self.delay as u32) as usize) & (HIST_SLOTS - 1);
        let record_due = self.done[(e as usize) & (DONE_SLOTS - 1)]
            .is_some_and(|s| self.lines[s as usize].mode & scan_iface::MODE_TRACK != 0);
        Probe {
            state,
            k,
            m,
            avg: self.lines[self.beam.slot as usize].avg,
            pos: (self.beam.x.to_bits(), self.beam.y.to_bits()),
            d: (self.beam.dx.to_bits(), self.beam.dy.to_bits()),
            tasks_len: self.tasks.len(),
            head: self.tasks.front().copied(),
            res_len: self.res.len(),
            pix_len: self.pix.len(),
            pending: self.pending,
            open_lines: self.open_lines,
            depths: (self.task_depth, self.res_depth, self.pix_depth),
            captures_next: self.hist[hslot].valid,
            pixel_due: self.pix_sched.is_some(),
            record_due,
            xf: self.xf_active.to_regs(),
        }
    }

    /// The outputs after the last edge together with the probe (convenience for monitors).
    pub fn probe_with_outputs(&self) -> (scan_iface::Outputs, Probe) {
        (self.outputs(), self.probe())
    }
}
