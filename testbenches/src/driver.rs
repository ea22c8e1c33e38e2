//! Bus-functional driver of `scan_core`: turns a queue of tasks, register writes and consumer policies into the
//! inputs of each edge, feeds the ADC from an [`AdcSource`], and records every transfer (tasks accepted,
//! results and pixels popped) as a transaction stream for the scoreboard.

use std::collections::VecDeque;

use scan_iface::{AdcSource, HwTask, Inputs, Outputs, Pixel, ResultRecord};

use crate::source::XorShift;

/// How often the consumers are ready, in per-mille per cycle (1000 = always).
#[derive(Clone, Copy, Debug)]
pub struct ReadyPolicy {
    pub res_ready_per_mille: u32,
    pub pix_ready_per_mille: u32,
}

impl Default for ReadyPolicy {
    fn default() -> Self {
        ReadyPolicy { res_ready_per_mille: 1000, pix_ready_per_mille: 1000 }
    }
}

/// A register write to issue at the first cycle at or after `at_cycle`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RegWrite {
    pub at_cycle: u64,
    pub addr: u8,
    pub data: u32,
}

/// What the driver observed crossing the core's ports.
#[derive(Clone, Debug, Default)]
pub struct Transactions {
    /// Tasks accepted by the core, with the edge of the transfer.
    pub tasks: Vec<(u64, HwTask)>,
    /// Result records popped, with the edge of the pop.
    pub results: Vec<(u64, ResultRecord)>,
    /// Pixels popped.
    pub pixels: Vec<(u64, Pixel)>,
}

/// Drives the inputs of the core, one edge at a time.
pub struct Driver<S: AdcSource> {
    pub source: S,
    pub policy: ReadyPolicy,
    /// Keep the transaction log (tests) or only count (long runs).
    pub keep_log: bool,
    tasks: VecDeque<HwTask>,
    regs: VecDeque<RegWrite>,
    resets: VecDeque<u64>,
    rng: XorShift,
    cycle: u64,
    pub log: Transactions,
    pub n_tasks: u64,
    pub n_results: u64,
    pub n_pixels: u64,
}

impl<S: AdcSource> Driver<S> {
    pub fn new(source: S, seed: u64) -> Self {
        Driver {
            source,
            policy: ReadyPolicy::default(),
            keep_log: true,
            tasks: VecDeque::new(),
            regs: VecDeque::new(),
            resets: VecDeque::new(),
            rng: XorShift::new(seed ^ 0xD21E_5EED),
            cycle: 0,
            log: Transactions::default(),
            n_tasks: 0,
            n_results: 0,
            n_pixels: 0,
        }
    }

    /// Queue a task for the task stream.
    pub fn push_task(&mut self, t: HwTask) {
        self.tasks.push_back(t);
    }

    /// Tasks still waiting to be accepted.
    pub fn queued(&self) -> usize {
        self.tasks.len()
    }

    /// Register writes still waiting to be issued.
    pub fn regs_queued(&self) -> usize {
        self.regs.len()
    }

    /// Queue a register write (writes are issued in order, each at or after its cycle).
    pub fn push_reg(&mut self, w: RegWrite) {
        self.regs.push_back(w);
    }

    /// Drop every task not yet accepted (after a reset their planned start positions are stale).
    pub fn clear_tasks(&mut self) {
        self.tasks.clear();
    }

    /// Assert reset at edge `cycle`.
    pub fn push_reset(&mut self, cycle: u64) {
        self.resets.push_back(cycle);
    }

    /// The edge the next call to [`Driver::inputs`] is for.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// The inputs of the next edge, given the outputs after the previous one (`prev`), and the bookkeeping of
    /// the transfers that happen at that edge.
    #[inline]
    pub fn inputs(&mut self, prev: &Outputs) -> Inputs {
        let mut i = Inputs { adc: self.source.sample(prev.dac_x, prev.dac_y), ..Inputs::default() };
        let e = self.cycle;
        self.cycle += 1;
        if self.resets.front() == Some(&e) {
            self.resets.pop_front();
            i.rst = 1;
            return i;
        }
        if let Some(t) = self.tasks.front() {
            i = i.with_task(t);
            if prev.task_ready != 0 {
                let t = self.tasks.pop_front().unwrap();
                self.n_tasks += 1;
                if self.keep_log {
                    self.log.tasks.push((e, t));
                }
            }
        }
        if let Some(w) = self.regs.front() {
            if w.at_cycle <= e {
                i.reg_we = 1;
                i.reg_addr = w.addr;
                i.reg_wdata = w.data;
                self.regs.pop_front();
            }
        }
        let r = self.rng.next_u64();
        i.res_ready = ((((r & 0xffff) * 1000) >> 16) < self.policy.res_ready_per_mille as u64) as u8;
        i.pix_ready = (((((r >> 16) & 0xffff) * 1000) >> 16) < self.policy.pix_ready_per_mille as u64) as u8;
        if i.res_ready != 0 {
            if let Some(rec) = ResultRecord::from_outputs(prev) {
                self.n_results += 1;
                if self.keep_log {
                    self.log.results.push((e, rec));
                }
            }
        }
        if i.pix_ready != 0 {
            if let Some(p) = Pixel::from_outputs(prev) {
                self.n_pixels += 1;
                if self.keep_log {
                    self.log.pixels.push((e, p));
                }
            }
        }
        i
    }
}
