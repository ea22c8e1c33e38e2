//! A driver and a lockstep checker wired together, plus the seeded random run used by the tests, the CLI and
//! the benchmark.

use rtl_sim::RtlCore;
use scan_golden::Golden;
use scan_iface::{AdcSource, Outputs, ScanCoreModel};

use crate::coverage::Coverage;
use crate::driver::Driver;
use crate::lockstep::{LeadLockstep, Lockstep, OverlapLockstep, Piped, Report, RunInfo, Unchecked};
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

    /// One edge, sampled by the coverage monitor `cov` (which reads the golden model's probe). The plain
    /// [`Cosim::step`] does not pay for this.
    #[inline]
    pub fn step_covered(&mut self, cov: &mut Coverage) -> Outputs
    where
        Lockstep<D, R>: GoldenSide,
    {
        let i = self.drv.inputs(&self.prev);
        let pre = self.prev;
        self.prev = self.ls.step(&i);
        cov.sample(&i, &pre, &self.prev, self.ls.golden());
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

/// A driver feeding an overlapped lockstep ([`Piped`]: [`OverlapLockstep`], the device on this thread and the
/// reference and compare on a second one, or [`LeadLockstep`], the reference here and the device and compare
/// there). The same driving API as [`Cosim`]; the mismatch count lags until [`OverlapCosim::sync`] or
/// [`OverlapCosim::finish`].
pub struct OverlapCosim<S: AdcSource, L: Piped = OverlapLockstep<RtlCore, Golden>> {
    pub ls: L,
    pub drv: Driver<S>,
    prev: Outputs,
}

impl<S: AdcSource> OverlapCosim<S, OverlapLockstep<RtlCore, Golden>> {
    /// The Verilated RTL against the golden model (on a second thread), after one reset edge.
    pub fn rtl_vs_golden(source: S, info: RunInfo) -> Self {
        let rtl = RtlCore::new().expect("rtl-sim layout");
        let seed = info.seed;
        OverlapCosim::new(OverlapLockstep::new(rtl, Golden::new(), info), source, seed)
    }
}

impl<S: AdcSource> OverlapCosim<S, LeadLockstep<RtlCore, Golden>> {
    /// The golden model leading the environment, the Verilated RTL and the compare on a second thread, after
    /// one reset edge.
    pub fn golden_leads_rtl(source: S, info: RunInfo) -> Self {
        let rtl = RtlCore::new().expect("rtl-sim layout");
        let seed = info.seed;
        OverlapCosim::new(LeadLockstep::new(rtl, Golden::new(), info), source, seed)
    }
}

impl<S: AdcSource, L: Piped> OverlapCosim<S, L> {
    /// Wire up and apply one reset edge (edge 0); `seed` seeds the driver (the run's seed, as in [`Cosim::new`]).
    pub fn new(ls: L, source: S, seed: u64) -> Self {
        let mut c = OverlapCosim { ls, drv: Driver::new(source, seed), prev: Outputs::default() };
        c.drv.push_reset(0);
        c.step();
        c
    }

    /// One edge. Returns the outputs of the model on this thread after it.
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

    /// Wait until the checker has compared every edge so far.
    pub fn sync(&mut self) {
        self.ls.sync();
    }

    pub fn finish(&mut self) -> Report {
        self.ls.finish()
    }
}

/// A lockstep pair one side of which is the golden model (whose probe the coverage monitor reads).
pub trait GoldenSide {
    fn golden(&self) -> &Golden;
}

impl<D: ScanCoreModel> GoldenSide for Lockstep<D, Golden> {
    fn golden(&self) -> &Golden {
        &self.reference
    }
}

impl GoldenSide for Lockstep<Golden, Unchecked> {
    fn golden(&self) -> &Golden {
        &self.dut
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
    /// Idle gaps in the task stream, and DELAY writes issued at their start.
    pub gaps: u64,
    pub gap_delays: u64,
    pub final_outputs: Outputs,
}

/// The synthetic source of a random run: seeded, detector lag `seed % 8`, rail codes as `cfg` asks.
pub fn random_source(cfg: &StreamConfig, seed: u64) -> SyntheticSource {
    let mut src = SyntheticSource::new(seed, (seed % 8) as usize);
    src.rail_per_mille = cfg.rail_per_mille;
    src
}

/// Run `cycles` edges of a seeded random task stream through RTL and golden model in lockstep.
pub fn run_random(cfg: StreamConfig, seed: u64, cycles: u64, info: RunInfo) -> (Report, RandomRunStats) {
    let mut c = Cosim::rtl_vs_golden(random_source(&cfg, seed), info);
    let stats = drive_random(&mut c, cfg, seed, cycles);
    (c.finish(), stats)
}

/// As [`run_random`], with functional coverage.
pub fn run_random_covered(
    cfg: StreamConfig,
    seed: u64,
    cycles: u64,
    info: RunInfo,
) -> (Report, RandomRunStats, Coverage) {
    let mut c = Cosim::rtl_vs_golden(random_source(&cfg, seed), info);
    let mut cov = Coverage::new();
    let stats = drive_random_covered(&mut c, cfg, seed, cycles, &mut cov);
    (c.finish(), stats, cov)
}

/// The random stimulus loop on any pair of models.
pub fn drive_random<S: AdcSource, D: ScanCoreModel, R: ScanCoreModel>(
    c: &mut Cosim<S, D, R>,
    cfg: StreamConfig,
    seed: u64,
    cycles: u64,
) -> RandomRunStats {
    drive(c, cfg, seed, cycles, |c| {
        c.step();
    })
}

/// The random stimulus loop with every edge sampled by `cov`.
pub fn drive_random_covered<S: AdcSource, D: ScanCoreModel, R: ScanCoreModel>(
    c: &mut Cosim<S, D, R>,
    cfg: StreamConfig,
    seed: u64,
    cycles: u64,
    cov: &mut Coverage,
) -> RandomRunStats
where
    Lockstep<D, R>: GoldenSide,
{
    drive(c, cfg, seed, cycles, |c| {
        c.step_covered(cov);
    })
}

#[inline(always)]
fn drive<S: AdcSource, D: ScanCoreModel, R: ScanCoreModel>(
    c: &mut Cosim<S, D, R>,
    cfg: StreamConfig,
    seed: u64,
    cycles: u64,
    mut step: impl FnMut(&mut Cosim<S, D, R>),
) -> RandomRunStats {
    c.drv.policy = cfg.policy;
    c.drv.keep_log = false;
    let mut stream = RandomStream::new(cfg, seed);
    let mut resets = 0;
    let start = c.drv.cycle();
    while c.drv.cycle() < start + cycles {
        let prev = c.prev;
        if stream.feed_after(&mut c.drv, Some(&prev)) {
            resets += 1;
        }
        step(c);
    }
    RandomRunStats {
        cycles,
        tasks: c.drv.n_tasks,
        results: c.drv.n_results,
        pixels: c.drv.n_pixels,
        invalid_tasks: stream.n_invalid,
        overflow_tasks: stream.n_overflow,
        resets,
        gaps: stream.n_gaps,
        gap_delays: stream.n_gap_delays,
        final_outputs: *c.outputs(),
    }
}
