//! The USB host path as a [`CoreLoop`]: tasks and register writes are encoded by the host library
//! ([`scan_host::HostLink`]) into the board's FX2 packet protocol, the board top is co-simulated cycle by cycle
//! ([`scan_host::BoardTransport`]) with the simulated SEM on its DAC/ADC pins, and result records and pixels come
//! back decoded from EP6. `scangen acquire --link usb` runs the whole acquisition (images and the tracker's
//! priming) this way; every experiment that takes a `&mut dyn CoreLoop` could.
//!
//! # What the loop shows of the core
//! Only what a host sees: results and pixels at the cycle they were decoded on the host (after the PHY, the FX2
//! and its packet commit: at least the 10 us PKTEND timeout for a short packet), and the core's status from
//! STATUS packets. [`CoreLoop::outputs`] is that host view: `busy`, `err`, `delay` and the counters of the newest
//! STATUS, `dac_x`/`dac_y` the DAC pins; `res_valid`/`pix_valid` are 1 until the link is *drained* (a STATUS
//! requested after every submitted word says not busy, and no packet arrived for [`DRAIN_CYCLES`]: longer than
//! the core's output FIFOs take to empty plus the FX2's PKTEND commit), so an idle wait never leaves packets of
//! one image in flight into the next. While tasks are unconfirmed or the core is busy, a STATUS is requested
//! every [`STATUS_PERIOD_CYCLES`] at most (9 words; the pixel stream's bandwidth is barely touched).
//! [`CoreLoop::queued_tasks`] counts tasks submitted after the newest answered STATUS request.
//!
//! # Lockstep
//! A board that shows its core's ports ([`BoardSim::core_ports`]: the Verilated board top through board-sim's
//! `core_*` wrapper outputs, and the golden board) runs in lockstep: [`BoardTransport`] steps the core's golden
//! model on the inputs of the core inside the board and compares every output port every clock
//! ([`CoreLoop::compares`] is true). The first difference stops the run (the step panics with the cycle and
//! the ports, see below), so [`CoreLoop::mismatching_cycles`] is 0 whenever it returns.
//!
//! # Panics
//! Like [`rtl_sim::RtlCore`] on an RTL assertion, [`CoreLoop::step`] panics when the co-simulation itself
//! fails (the board model reports an error, the core in the board differs from the golden model, or a packet
//! from the board is malformed) and `push_task` panics on a
//! task that fails [`scan_host::proto::check_task`] (the firmware plans every task through a `BeamPlanner`, so
//! that is a bug, and an invalid task must never reach the wire).

use std::collections::VecDeque;
use std::time::Duration;

use scan_host::{BoardSim, BoardTransport, HostLink, Wait};
use scan_iface::{HwTask, Outputs, Pixel, ResultRecord};
use scan_testbench::driver::RegWrite;
use scan_testbench::{Lockstep, Report, RunInfo, Unchecked};
use sem_sim::Sem;

use crate::rig::{setting, CoreLoop, ExpError};

/// With the core not busy, this many board clocks without a packet mean nothing is in flight (40 us: the
/// PKTEND commit of a short packet after 250 idle cycles, plus the 4 + 16 records and pixels the core's FIFOs
/// can hold, at 2 cycles per word, with margin).
pub const DRAIN_CYCLES: u64 = 1000;
/// Shortest spacing of automatic STATUS requests (10 us).
pub const STATUS_PERIOD_CYCLES: u64 = 250;

/// The board the host path talks to.
pub type Board = Box<dyn BoardSim>;

/// The host path over a co-simulated board, as a [`CoreLoop`].
pub struct UsbCore {
    link: HostLink<BoardTransport<Board, Sem>>,
    info: RunInfo,
    results: Vec<(u64, ResultRecord)>,
    pixels: Vec<(u64, Pixel)>,
    regs: VecDeque<RegWrite>,
    view: Outputs,
    /// Tasks submitted since the last STATUS request / since the one before it was answered.
    unconfirmed_new: usize,
    unconfirmed_asked: usize,
    last_request: u64,
    last_packet: u64,
    /// The newest STATUS answered a request sent after every submitted word.
    fresh: bool,
    tasks: u64,
}

impl UsbCore {
    /// The host path over `board` with `sem` on its pins; the board's power-up reset is clocked out.
    pub fn new(board: Board, sem: Sem, info: RunInfo) -> Result<UsbCore, ExpError> {
        let lockstep = board.core_ports().is_some();
        let t = BoardTransport::new(board, sem, lockstep).map_err(|e| setting("link", e, "a co-simulated board"))?;
        let mut c = UsbCore {
            link: HostLink::new(t),
            info,
            results: Vec::new(),
            pixels: Vec::new(),
            regs: VecDeque::new(),
            view: Outputs { task_ready: 1, ..Outputs::default() },
            unconfirmed_new: 0,
            unconfirmed_asked: 0,
            last_request: 0,
            last_packet: 0,
            fresh: false,
            tasks: 0,
        };
        for _ in 0..16 {
            c.step();
        }
        Ok(c)
    }

    /// The host library's link (for STATUS reads and raw access).
    pub fn link(&mut self) -> &mut HostLink<BoardTransport<Board, Sem>> {
        &mut self.link
    }

    /// Tasks sent over the link so far.
    pub fn tasks_sent(&self) -> u64 {
        self.tasks
    }

    /// Board clocks as simulated time.
    pub fn now(&self) -> Duration {
        Duration::from_nanos(40 * self.cycle())
    }

    fn drained(&self) -> bool {
        self.fresh && self.view.busy == 0 && self.cycle() - self.last_packet >= DRAIN_CYCLES
    }

    fn request_status(&mut self) {
        self.link.request_status().unwrap_or_else(|e| panic!("USB link: {e}"));
        self.unconfirmed_asked += self.unconfirmed_new;
        self.unconfirmed_new = 0;
        self.last_request = self.cycle();
    }
}

impl CoreLoop for UsbCore {
    fn step(&mut self) {
        let now = self.cycle();
        while self.regs.front().is_some_and(|r| r.at_cycle <= now) {
            let r = self.regs.pop_front().unwrap();
            self.link.write_reg(r.addr, r.data).unwrap_or_else(|e| panic!("USB link: {e}"));
            self.unconfirmed_new += 1;
            self.fresh = false;
        }
        // Keep the host's view of the core fresh while anything is in flight.
        let want = self.unconfirmed_new > 0 || self.view.busy != 0 || !self.fresh;
        if want && self.link.status_outstanding() == 0 && now - self.last_request >= STATUS_PERIOD_CYCLES {
            self.request_status();
        }
        self.link.transport_mut().step().unwrap_or_else(|e| panic!("USB link co-simulation: {e}"));
        let got = self.link.poll(Wait::Poll).unwrap_or_else(|e| panic!("USB link: {e}"));
        let at = self.cycle();
        if got > 0 {
            self.last_packet = at;
        }
        while let Some(r) = self.link.take_result() {
            self.results.push((at, r));
        }
        while let Some(p) = self.link.take_pixel() {
            self.pixels.push((at, p));
        }
        while let Some(s) = self.link.take_status() {
            let v = &mut self.view;
            v.busy = s.busy as u8;
            v.err = s.err;
            v.delay = s.delay;
            v.cnt_sat = s.cnt_sat;
            v.cnt_pixdrop = s.cnt_pixdrop;
            v.cnt_badtask = s.cnt_badtask;
            v.cnt_cfgerr = s.cnt_cfgerr;
            v.cnt_xfsat = s.cnt_xfsat;
            if self.link.status_outstanding() == 0 {
                self.unconfirmed_asked = 0;
                self.fresh = self.unconfirmed_new == 0;
            }
        }
        let (x, y) = self.link.transport().dac();
        self.view.dac_x = x;
        self.view.dac_y = y;
        let pending = (!self.drained()) as u8;
        self.view.res_valid = pending;
        self.view.pix_valid = pending;
    }

    fn cycle(&self) -> u64 {
        self.link.transport().cycles()
    }
    fn sem(&mut self) -> &mut Sem {
        self.link.transport_mut().source_mut()
    }
    fn sem_ref(&self) -> &Sem {
        self.link.transport().source()
    }
    fn push_task(&mut self, t: HwTask) {
        self.link.submit_planned(&t).unwrap_or_else(|e| panic!("USB link refused a task: {e}"));
        self.unconfirmed_new += 1;
        self.fresh = false;
        self.tasks += 1;
    }
    fn push_reg(&mut self, w: RegWrite) {
        // Kept in cycle order; sent at the first step at or after `at_cycle`.
        let k = self.regs.partition_point(|r| r.at_cycle <= w.at_cycle);
        self.regs.insert(k, w);
    }
    fn results(&self) -> &[(u64, ResultRecord)] {
        &self.results
    }
    fn pixels(&self) -> &[(u64, Pixel)] {
        &self.pixels
    }
    fn outputs(&self) -> &Outputs {
        &self.view
    }
    fn compares(&self) -> bool {
        self.link.transport().lockstep().is_some()
    }
    fn finish(&mut self) -> Report {
        let mut r = Lockstep::new(Unchecked, Unchecked, self.info.clone()).finish();
        r.cycles = self.cycle();
        r
    }
    fn mismatching_cycles(&mut self) -> u64 {
        0
    }
    fn queued_tasks(&self) -> usize {
        self.unconfirmed_new + self.unconfirmed_asked
    }
    fn set_pix_ready_per_mille(&mut self, _per_mille: u32) {
        // The host reads EP6 as fast as it arrives; the consumer rate is the link's.
    }
}

/// Build the host path over `board` for `sem`, program DELAY = the SEM's lag + the board's PIN_LATENCY (read from
/// STATUS) and check it took, then hand it to `f`.
pub fn with_usb_core<T>(
    board: Board,
    sem: Sem,
    info: RunInfo,
    f: impl FnOnce(&mut dyn CoreLoop) -> Result<T, ExpError>,
) -> Result<T, ExpError> {
    let mut c = UsbCore::open(board, sem, info)?;
    f(&mut c)
}

impl UsbCore {
    /// [`UsbCore::new`], then DELAY = the SEM's lag + the board's PIN_LATENCY (read from STATUS), checked.
    pub fn open(board: Board, sem: Sem, info: RunInfo) -> Result<UsbCore, ExpError> {
        let lag = sem.total_lag_samples();
        let mut c = UsbCore::new(board, sem, info)?;
        let to = Duration::from_millis(1);
        let s = c.link.status(to).map_err(|e| setting("link", e, "a board answering STATUS"))?;
        let delay = lag + s.pin_latency as u32;
        c.link.set_delay(delay).map_err(|e| setting("delay", e, "0 ..= 63 cycles (SEM lag + PIN_LATENCY)"))?;
        let s = c.link.status(to).map_err(|e| setting("link", e, "a board answering STATUS"))?;
        if s.delay as u32 != delay {
            return Err(ExpError::Delay { wanted: delay, got: s.delay });
        }
        c.last_request = c.cycle();
        c.fresh = true;
        c.view.delay = s.delay;
        Ok(c)
    }
}
