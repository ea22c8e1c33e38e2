//! Seeded random task streams: mostly legal tasks planned through [`BeamPlanner`] (so continue tasks start
//! where the beam really is), with a controlled share of illegal raw tasks, forced overflows, register writes,
//! consumer backpressure and resets, to reach every branch of the spec.

use scan_iface::{
    enc28, AdcSource, BeamPlanner, HwTask, Incr, Pos, ScanTask, Start, TaskSpec, XfRegs, MODE_IMAGE, MODE_TRACK,
    REG_DELAY, REG_ERR_CLEAR,
};

use crate::driver::{Driver, ReadyPolicy, RegWrite};
use crate::source::XorShift;

/// Shape of a random stream. Probabilities are per mille.
#[derive(Clone, Debug)]
pub struct StreamConfig {
    /// Largest pixel count of a random task (most tasks are much shorter).
    pub max_n: u32,
    /// Largest log2 averaging of a random task.
    pub max_avg_log2: u8,
    pub max_settle: u16,
    pub continue_per_mille: u32,
    pub image_per_mille: u32,
    /// Raw tasks with N = 0, N > 16384 or avg > 14.
    pub invalid_per_mille: u32,
    /// Raw tasks whose path leaves the DAC range (the RTL must saturate and flag).
    pub overflow_per_mille: u32,
    /// Register writes per cycle, per mille.
    pub regwrite_per_mille: u32,
    /// Share of register-write events that program and commit a random rotation/scaling transform, per mille.
    pub transform_per_mille: u32,
    /// Resets per million cycles.
    pub resets_per_million: u32,
    pub policy: ReadyPolicy,
}

impl Default for StreamConfig {
    fn default() -> Self {
        StreamConfig {
            max_n: 128,
            max_avg_log2: 3,
            max_settle: 12,
            continue_per_mille: 250,
            image_per_mille: 300,
            invalid_per_mille: 20,
            overflow_per_mille: 20,
            regwrite_per_mille: 2,
            transform_per_mille: 200,
            resets_per_million: 5,
            policy: ReadyPolicy { res_ready_per_mille: 700, pix_ready_per_mille: 900 },
        }
    }
}

/// Generator of random tasks and register writes.
pub struct RandomStream {
    pub cfg: StreamConfig,
    rng: XorShift,
    planner: BeamPlanner,
    /// The next task must jump (after an overflow or a reset the planned beam position is unknown).
    must_jump: bool,
    next_id: u8,
    pub n_invalid: u64,
    pub n_overflow: u64,
}

impl RandomStream {
    pub fn new(cfg: StreamConfig, seed: u64) -> RandomStream {
        RandomStream {
            cfg,
            rng: XorShift::new(seed),
            planner: BeamPlanner::new(),
            must_jump: true,
            next_id: 0,
            n_invalid: 0,
            n_overflow: 0,
        }
    }

    fn chance(&mut self, per_mille: u32) -> bool {
        self.rng.below(1000) < per_mille
    }

    /// Forget the planned beam position (the core was reset).
    pub fn on_reset(&mut self) {
        self.planner = BeamPlanner::new(); // the reset restores the identity transform too
        self.must_jump = true;
    }

    /// Pixel count: mostly short lines, sometimes up to `max_n`.
    fn pick_n(&mut self) -> u32 {
        match self.rng.below(8) {
            0 => 1,
            1..=4 => 1 + self.rng.below(16.min(self.cfg.max_n)),
            _ => 1 + self.rng.below(self.cfg.max_n),
        }
    }

    /// The next task for the core.
    pub fn next_task(&mut self) -> HwTask {
        self.next_id = self.next_id.wrapping_add(1);
        let id = self.next_id;
        if self.chance(self.cfg.invalid_per_mille) {
            self.n_invalid += 1;
            let mut t = self.legal_jump_task(id);
            match self.rng.below(3) {
                0 => t.n = 0,
                1 => t.n = 16385 + self.rng.below(16384 - 1) as u16,
                _ => t.avg = 15,
            }
            return t;
        }
        if self.chance(self.cfg.overflow_per_mille) {
            self.n_overflow += 1;
            self.must_jump = true;
            let mut t = self.legal_jump_task(id);
            // Start near an edge and run well past it.
            let high = self.rng.below(2) == 0;
            let step = (1 + self.rng.below(4)) << 14; // 1..4 LSB per sample
            t.x = if high { (16380 << 14) + self.rng.below(1 << 14) } else { (3 << 14) + self.rng.below(1 << 14) };
            t.dx = enc28(if high { step as i64 } else { -(step as i64) });
            t.n = 8 + self.rng.below(32) as u16;
            t.avg = 0;
            return t;
        }
        loop {
            let cont = !self.must_jump && self.chance(self.cfg.continue_per_mille);
            let spec = self.random_spec(id, cont);
            let task = ScanTask::new(spec).expect("random spec is legal by construction");
            if let Ok(hw) = self.planner.plan(&task) {
                self.must_jump = false;
                return hw;
            }
            // Path would leave the range from here: try again (the planner did not move).
        }
    }

    fn random_spec(&mut self, id: u8, cont: bool) -> TaskSpec {
        let n = self.pick_n();
        let avg_log2 = self.rng.below(self.cfg.max_avg_log2 as u32 + 1);
        let m = (n as u64) << avg_log2;
        // Increments: a line of up to ~2000 LSB in any direction, sometimes tiny sub-LSB steps.
        let span = if self.rng.below(4) == 0 { self.rng.below(64) as i64 } else { self.rng.below(2048) as i64 };
        let mut d = || {
            let num = (self.rng.below(2 * span as u32 + 1) as i64 - span) << 14;
            Incr::from_bits((num / m as i64) as i32)
        };
        let (dx, dy) = (d(), d());
        let mut mode = match self.rng.below(1000) {
            r if r < self.cfg.image_per_mille / 3 => MODE_IMAGE,
            r if r < self.cfg.image_per_mille => MODE_TRACK | MODE_IMAGE,
            _ => MODE_TRACK,
        };
        if mode == 0 {
            mode = MODE_TRACK;
        }
        let start = if cont {
            Start::Continue
        } else {
            Start::Jump {
                x: Pos::from_bits(2048 << 14) + Pos::from_bits(self.rng.below(12288 << 14)),
                y: Pos::from_bits(2048 << 14) + Pos::from_bits(self.rng.below(12288 << 14)),
                settle: self.rng.below(self.cfg.max_settle as u32 + 1),
            }
        };
        TaskSpec { start, dx, dy, n, avg: 1 << avg_log2, thresh: self.rng.below(12000), id, mode }
    }

    fn legal_jump_task(&mut self, id: u8) -> HwTask {
        let spec = self.random_spec(id, false);
        ScanTask::new(spec).expect("legal").to_hw()
    }

    /// Random register writes starting at `cycle` (usually none): a single write, or with probability
    /// `transform_per_mille` a whole transform program (eight shadow writes and the commit). Programmed
    /// transforms keep the central region inside the DAC range (scale 0.4 .. 0.9 about the centre), and the
    /// planner checks later tasks through them.
    pub fn maybe_regs(&mut self, cycle: u64) -> Vec<RegWrite> {
        if !self.chance(self.cfg.regwrite_per_mille) {
            return Vec::new();
        }
        if self.chance(self.cfg.transform_per_mille) {
            let scale = 0.4 + 0.5 * self.rng.below(1 << 16) as f64 / 65536.0;
            let theta = self.rng.below(1 << 16) as f64 / 65536.0 * std::f64::consts::TAU;
            let xf = XfRegs::similarity(scale, theta, (8192.0, 8192.0), (8192, 8192)).expect("legal transform");
            self.planner.set_transform(xf);
            return xf.writes().iter().map(|&(addr, data)| RegWrite { at_cycle: cycle, addr, data }).collect();
        }
        let (addr, data) = match self.rng.below(10) {
            0..=5 => (REG_DELAY, self.rng.below(64)),
            6 => (REG_DELAY, 64 + self.rng.below(1000)),
            7 | 8 => (REG_ERR_CLEAR, self.rng.below(32)),
            _ => (2 + self.rng.below(14) as u8, self.rng.next_u64() as u32),
        };
        vec![RegWrite { at_cycle: cycle, addr, data }]
    }

    /// Feed `drv` for its next edge: keep two tasks queued, maybe queue register writes, maybe a reset (which
    /// drops the queued tasks, whose planned starts are stale then). Returns whether a reset was queued.
    pub fn feed<S: AdcSource>(&mut self, drv: &mut Driver<S>) -> bool {
        let e = drv.cycle();
        if drv.queued() < 2 {
            drv.push_task(self.next_task());
        }
        for w in self.maybe_regs(e) {
            drv.push_reg(w);
        }
        if self.maybe_reset() {
            drv.clear_tasks();
            self.on_reset();
            drv.push_reset(e);
            return true;
        }
        false
    }

    /// Whether to reset at this cycle.
    pub fn maybe_reset(&mut self) -> bool {
        self.cfg.resets_per_million > 0 && self.rng.below(1_000_000) < self.cfg.resets_per_million
    }
}
