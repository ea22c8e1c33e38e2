//! A driver and a lockstep checker wired together, plus the seeded random run used by the tests, the CLI and
//! the benchmark.

use rtl_sim::RtlCore;
use scan_golden::Golden;
use scan_iface::{AdcSource, Outputs, ScanCoreModel};

use crate::driver::Driver;
use crate::lockstep::{Lockstep, Report, RunInfo, Unchecked};
use crate::source::SyntheticSource;
use crate::stimulus::{RandomStream, StreamConfig};

/// One co-simulation: a driver feeding two models in lockstep.
pub struct Cosim<S: AdcSource, D: ScanCoreModel = RtlCore, R: ScanCoreModel = Golden> {
    pub ls: Lockstep<D, R>,
    pub drv: Driver<S>,
    prev: Outputs,
}

impl<S: AdcSource> Cosim<S, RtlCore, Golden> {
    /// The Verilated RTL against the golden model, after one reset edge.
    pub fn rtl_vs_golden(source: S, info: RunInfo) -> Self {
        let rtl = RtlCore::new().expect("rtl-sim layout");
        Cosim::new(rtl, Golden::new(), source, info)
    }
}

impl<S: AdcSource> Cosim<S, Golden, Unchecked> {
    /// The golden model alone (no RTL, nothing compared): for fast parameter sweeps. Every figure meant to be
    /// the hardware's should use [`Cosim::rtl_vs_golden`].
    pub fn golden_only(source: S, info: RunInfo) -> Self {
        Cosim::new(Golden::new(), Unchecked, source, info)
    }
}

impl<S: AdcSource, D: ScanCoreModel, R: ScanCoreModel> Cosim<S, D, R> {
    /// Wire up and apply one reset edge (edge 0).
    pub fn new(dut: D, reference: R, source: S, info: RunInfo) -> Self {
        let seed = info.seed;
        let mut c =
            Cosim { ls: Lockstep::new(dut, reference, info), drv: Driver::new(source, seed), prev: Outputs::default() };
        c.drv.push_reset(0);
        c.step();
        c
    }

    /// One edge. Returns the device's outputs after it.
    #[inline]
    pub fn step(&mut self) -> Outputs {
        let i = self.drv.inputs(&self.prev);
        self.prev = self.ls.step(&i);
        self.prev
    }

    /// The outputs after the last edge.
    pub fn outputs(&self) -> &Outputs {
        &self.prev
    }

    pub fn run(&mut self, cycles: u64) {
        for _ in 0..cycles {
            self.step();
        }
    }

    /// Step until every queued task is accepted, the core is idle and both streams are drained, or `max_cycles`
    /// pass. Returns whether it became idle.
    pub fn run_until_idle(&mut self, max_cycles: u64) -> bool {
        for _ in 0..max_cycles {
            let o = self.prev;
            if self.drv.queued() == 0 && o.busy == 0 && o.res_valid == 0 && o.pix_valid == 0 {
                return true;
            }
            self.step();
        }
        false
    }

    /// Step until `pred` holds on the outputs (checked before each edge), at most `max_cycles`.
    pub fn run_until(&mut self, max_cycles: u64, mut pred: impl FnMut(&Outputs) -> bool) -> bool {
        for _ in 0..max_cycles {
            if pred(&self.prev) {
                return true;
            }
            self.step();
        }
        pred(&self.prev)
    }

    pub fn finish(&mut self) -> Report {
        self.ls.finish()
    }
}

/// Totals of a random run.
#[derive(Clone, Debug, Default)]
pub struct RandomRunStats {
    pub cycles: u64,
    pub tasks: u64,
    pub results: u64,
    pub pixels: u64,
    pub invalid_tasks: u64,
    pub overflow_tasks: u64,
    pub resets: u64,
    pub final_outputs: Outputs,
}

/// Run `cycles` edges of a seeded random task stream through RTL and golden model in lockstep.
pub fn run_random(cfg: StreamConfig, seed: u64, cycles: u64, info: RunInfo) -> (Report, RandomRunStats) {
    let src = SyntheticSource::new(seed, (seed % 8) as usize);
    let mut c = Cosim::rtl_vs_golden(src, info);
    let stats = drive_random(&mut c, cfg, seed, cycles);
    (c.finish(), stats)
}

/// The random stimulus loop on any pair of models.
pub fn drive_random<S: AdcSource, D: ScanCoreModel, R: ScanCoreModel>(
    c: &mut Cosim<S, D, R>,
    cfg: StreamConfig,
    seed: u64,
    cycles: u64,
) -> RandomRunStats {
    c.drv.policy = cfg.policy;
    c.drv.keep_log = false;
    let mut stream = RandomStream::new(cfg, seed);
    let mut resets = 0;
    let start = c.drv.cycle();
    while c.drv.cycle() < start + cycles {
        if stream.feed(&mut c.drv) {
            resets += 1;
        }
        c.step();
    }
    RandomRunStats {
        cycles,
        tasks: c.drv.n_tasks,
        results: c.drv.n_results,
        pixels: c.drv.n_pixels,
        invalid_tasks: stream.n_invalid,
        overflow_tasks: stream.n_overflow,
        resets,
        final_outputs: *c.outputs(),
    }
}
