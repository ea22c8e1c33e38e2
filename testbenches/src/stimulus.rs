//! Seeded random task streams: mostly legal tasks planned through [`BeamPlanner`] (so continue tasks start
//! where the beam really is), with a controlled share of illegal raw tasks, forced overflows, register writes,
//! consumer backpressure and resets, to reach every branch of the spec.

use scan_iface::{
    enc28, AdcSource, BeamPlanner, HwTask, Incr, Outputs, Pos, ScanTask, Start, TaskSpec, XfRegs, MODE_IMAGE,
    MODE_TRACK, POS_MAX_RAW, REF_H_MAX, REF_TEMPLATE_LEN, REG_DELAY, REG_ERR_CLEAR, REG_REF_CFG, REG_REF_TADDR,
    REG_REF_TDATA,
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
    /// Raw tasks whose path leaves the DAC range (the RTL must saturate and flag): either or both axes, either
    /// direction, averaged pixels, half of them followed at once by a raw continue task.
    pub overflow_per_mille: u32,
    /// Raw valid tasks with mode 0 (executed, emit nothing).
    pub mode0_per_mille: u32,
    /// Raw jump tasks anywhere in the range, not checked through the active transform (XFSAT on samples).
    pub unchecked_per_mille: u32,
    /// Large tasks: N in 2049 ..= 16384, or A in 256 ..= 16384, with at most `big_max_samples` samples.
    pub big_per_mille: u32,
    pub big_max_samples: u32,
    /// Jumps with a settle of 201 ..= `long_settle_max` cycles (65535 on one in eight when the maximum is 65535).
    pub long_settle_per_mille: u32,
    pub long_settle_max: u16,
    /// After a task, stop feeding until the core is idle, then leave a gap of 1 ..= 40 idle cycles.
    pub idle_gap_per_mille: u32,
    /// Share of idle gaps that start with a DELAY write (accepted: the core is idle), per mille.
    pub gap_delay_per_mille: u32,
    /// ADC samples stuck at a rail (0 or 16383) in the synthetic source, per mille.
    pub rail_per_mille: u32,
    /// Register writes per cycle, per mille.
    pub regwrite_per_mille: u32,
    /// Share of register-write events that program and commit a transform, per mille.
    pub transform_per_mille: u32,
    /// Share of transform programs with an arbitrary (non-similarity) matrix, centre and offset, per mille; the
    /// rest are scaled rotations about the middle of the range.
    pub general_transform_per_mille: u32,
    /// Share of idle gaps that program the refinement unit (SPEC section 14) while the core is idle, per mille:
    /// a REF_TADDR, a run of REF_TDATA writes (random entries, sometimes all zero, sometimes across the wrap at
    /// 255), a REF_CFG with a random EN (mostly 1), H (0 ..= 15, 15 on one in four) and B, and now and then a refused REF_CFG or
    /// REF_TADDR. With `max_avg_log2` >= 5 the lines that follow have A >= K and A < K.
    pub refine_per_mille: u32,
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
            mode0_per_mille: 5,
            unchecked_per_mille: 0,
            big_per_mille: 0,
            big_max_samples: 1 << 16,
            long_settle_per_mille: 5,
            long_settle_max: 2000,
            idle_gap_per_mille: 20,
            gap_delay_per_mille: 700,
            rail_per_mille: 1,
            regwrite_per_mille: 2,
            transform_per_mille: 200,
            general_transform_per_mille: 500,
            refine_per_mille: 0,
            resets_per_million: 5,
            policy: ReadyPolicy { res_ready_per_mille: 700, pix_ready_per_mille: 900 },
        }
    }
}

/// Where the stream is with respect to idle gaps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Gap {
    /// Keep two tasks queued.
    Off,
    /// Queue nothing until the core is idle.
    WaitIdle,
    /// Idle until this cycle.
    Hold(u64),
}

/// Generator of random tasks and register writes.
pub struct RandomStream {
    pub cfg: StreamConfig,
    rng: XorShift,
    planner: BeamPlanner,
    /// The next task must jump (after an overflow or a reset the planned beam position is unknown).
    must_jump: bool,
    /// A non-identity transform is active: jump starts are drawn near its centre so that paths map in range.
    xf_active: bool,
    next_id: u8,
    /// A task to queue right behind the last one (a continue task after a forced overflow).
    follow: Option<HwTask>,
    gap: Gap,
    pub n_invalid: u64,
    pub n_overflow: u64,
    /// Idle gaps taken, and DELAY writes issued at their start.
    pub n_gaps: u64,
    pub n_gap_delays: u64,
    /// Idle gaps that programmed the refinement unit.
    pub n_refine_programs: u64,
}

impl RandomStream {
    pub fn new(cfg: StreamConfig, seed: u64) -> RandomStream {
        RandomStream {
            cfg,
            rng: XorShift::new(seed),
            planner: BeamPlanner::new(),
            must_jump: true,
            xf_active: false,
            next_id: 0,
            follow: None,
            gap: Gap::Off,
            n_invalid: 0,
            n_overflow: 0,
            n_gaps: 0,
            n_gap_delays: 0,
            n_refine_programs: 0,
        }
    }

    fn chance(&mut self, per_mille: u32) -> bool {
        self.rng.below(1000) < per_mille
    }

    /// Forget the planned beam position (the core was reset).
    pub fn on_reset(&mut self) {
        self.planner = BeamPlanner::new(); // the reset restores the identity transform too
        self.must_jump = true;
        self.xf_active = false;
        self.follow = None;
        self.gap = Gap::Off;
    }

    /// Pixel count: mostly short lines, sometimes up to `max_n`.
    fn pick_n(&mut self) -> u32 {
        match self.rng.below(8) {
            0 => 1,
            1..=4 => 1 + self.rng.below(16.min(self.cfg.max_n)),
            _ => 1 + self.rng.below(self.cfg.max_n),
        }
    }

    fn random_mode(&mut self) -> u8 {
        match self.rng.below(1000) {
            r if r < self.cfg.image_per_mille / 3 => MODE_IMAGE,
            r if r < self.cfg.image_per_mille => MODE_TRACK | MODE_IMAGE,
            _ => MODE_TRACK,
        }
    }

    /// The next task for the core (and maybe one to queue right behind it, see `follow`).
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
            return self.overflow_task(id);
        }
        if self.chance(self.cfg.mode0_per_mille) {
            let mut t = self.legal_jump_task(id);
            t.mode = 0;
            self.must_jump = true; // not planned: the beam ends where the planner does not know
            return t;
        }
        if self.chance(self.cfg.unchecked_per_mille) {
            // Anywhere in the position range, not checked through the active transform: may clamp on the DAC.
            self.must_jump = true;
            let mut t = self.legal_jump_task(id);
            t.x = self.rng.below(1 << 28);
            t.y = self.rng.below(1 << 28);
            t.dx = enc28(self.rng.below(257) as i64 - 128);
            t.dy = enc28(self.rng.below(257) as i64 - 128);
            t.n = 1 + self.rng.below(32) as u16;
            t.avg = self.rng.below(3) as u8;
            return t;
        }
        let big = self.chance(self.cfg.big_per_mille);
        let long_settle = self.chance(self.cfg.long_settle_per_mille);
        for _ in 0..64 {
            let cont = !self.must_jump && !long_settle && self.chance(self.cfg.continue_per_mille);
            let mut spec = self.random_spec(id, cont);
            if big {
                self.make_big(&mut spec);
            }
            if long_settle {
                if let Start::Jump { settle, .. } = &mut spec.start {
                    let max = self.cfg.long_settle_max.max(201) as u32;
                    *settle =
                        if max == 65535 && self.rng.below(8) == 0 { 65535 } else { 201 + self.rng.below(max - 200) };
                }
            }
            let task = ScanTask::new(spec).expect("random spec is legal by construction");
            if let Ok(hw) = self.planner.plan(&task) {
                self.must_jump = false;
                return hw;
            }
            // Path would leave the range from here: try again (the planner did not move).
        }
        // A transform that leaves little room: jump onto its centre (which maps onto its offset) and rest there.
        let c = self.planner.transform().centre;
        let spec = TaskSpec {
            start: Start::Jump { x: Pos::from_bits(c.0), y: Pos::from_bits(c.1), settle: 0 },
            dx: Incr::ZERO,
            dy: Incr::ZERO,
            n: 1 + self.rng.below(16),
            avg: 1,
            thresh: 100,
            id,
            mode: MODE_TRACK,
        };
        let hw = self.planner.plan(&ScanTask::new(spec).expect("legal")).expect("the centre maps onto the offset");
        self.must_jump = false;
        hw
    }

    /// Turn a spec into a large one: a long line (N > 2048, mostly imaged) or heavy averaging (A >= 256), at
    /// most `big_max_samples` samples; the increment is rescaled so that the path keeps its length.
    fn make_big(&mut self, spec: &mut TaskSpec) {
        let m_old = spec.n as i64 * spec.avg as i64;
        let budget = self.cfg.big_max_samples.max(1 << 14);
        if self.rng.below(2) == 0 {
            spec.n = if self.rng.below(4) == 0 { 16384 } else { 2049 + self.rng.below(16384 - 2049) };
            spec.avg = 1;
            if self.rng.below(4) != 0 {
                spec.mode |= MODE_IMAGE;
            }
        } else {
            let top = (budget.ilog2()).min(14);
            let a = 8 + self.rng.below(top - 7);
            spec.avg = 1 << a;
            spec.n = 1 + self.rng.below((budget >> a).max(1));
        }
        let m_new = spec.n as i64 * spec.avg as i64;
        spec.dx = Incr::from_bits((spec.dx.to_bits() as i64 * m_old / m_new) as i32);
        spec.dy = Incr::from_bits((spec.dy.to_bits() as i64 * m_old / m_new) as i32);
    }

    /// A raw task that runs off the DAC range: on x, y or both, towards 0 or the top, starting within a few LSB
    /// of the edge so that the first saturating step falls on any sample of an averaged pixel. Half of them are
    /// followed at once by a raw continue task (popped at L+1: its sample 0 is the saturating final step).
    fn overflow_task(&mut self, id: u8) -> HwTask {
        let mut t = self.legal_jump_task(id);
        let axes = self.rng.below(3); // 0: x, 1: y, 2: both (same distance and speed: one event per step)
        let dist = if self.rng.below(2) == 0 { self.rng.below(4 << 14) } else { self.rng.below(64 << 14) };
        let step = (1 + self.rng.below(4 << 14)) as i64; // up to 4 LSB per sample
        let place = |rng: &mut XorShift| {
            let high = rng.below(2) == 0;
            if high {
                (POS_MAX_RAW - dist, enc28(step))
            } else {
                (dist, enc28(-step))
            }
        };
        if axes != 1 {
            (t.x, t.dx) = place(&mut self.rng);
        }
        if axes != 0 {
            (t.y, t.dy) = place(&mut self.rng);
        }
        t.avg = self.rng.below(5) as u8;
        t.n = (4 + self.rng.below(40)) as u16;
        t.mode = self.random_mode();
        if self.rng.below(2) == 0 {
            let d = |rng: &mut XorShift| enc28(rng.below(8 << 14) as i64 - (4 << 14));
            self.next_id = self.next_id.wrapping_add(1);
            self.follow = Some(HwTask {
                x: 0,
                y: 0,
                dx: d(&mut self.rng),
                dy: d(&mut self.rng),
                n: (1 + self.rng.below(16)) as u16,
                avg: self.rng.below(3) as u8,
                settle: 0,
                thresh: self.rng.below(12000) as u16,
                id: self.next_id,
                mode: self.random_mode(),
                cont: true,
            });
        }
        t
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
        let mode = self.random_mode();
        let start = if cont {
            Start::Continue
        } else {
            let (x, y) = if self.xf_active {
                // Near the centre of the active transform, which maps onto its offset (inside the range).
                let c = self.planner.transform().centre;
                let near = |rng: &mut XorShift, c: u32| {
                    (c as i64 + rng.below(5000 << 14) as i64 - (2500 << 14)).clamp(0, POS_MAX_RAW as i64) as u32
                };
                (near(&mut self.rng, c.0), near(&mut self.rng, c.1))
            } else {
                ((2048 << 14) + self.rng.below(12288 << 14), (2048 << 14) + self.rng.below(12288 << 14))
            };
            Start::Jump {
                x: Pos::from_bits(x),
                y: Pos::from_bits(y),
                settle: self.rng.below(self.cfg.max_settle as u32 + 1),
            }
        };
        TaskSpec { start, dx, dy, n, avg: 1 << avg_log2, thresh: self.rng.below(12000), id, mode }
    }

    fn legal_jump_task(&mut self, id: u8) -> HwTask {
        let spec = self.random_spec(id, false);
        ScanTask::new(spec).expect("legal").to_hw()
    }

    /// A transform program: either a scaled rotation about the middle of the range (scale 0.4 .. 0.9), or an
    /// arbitrary matrix (entries in -0.7 .. 0.7, so any 2500-LSB neighbourhood of the centre maps within 3500
    /// LSB of the offset) with a random centre and a random offset, both in 3000 .. 13383.
    fn random_transform(&mut self) -> XfRegs {
        if self.chance(self.cfg.general_transform_per_mille) {
            let coef = |rng: &mut XorShift| rng.below(2 * 45875 + 1) as i32 - 45875; // +-0.7 in 2.16
            let pos = |rng: &mut XorShift| (3000 << 14) + rng.below(10383 << 14);
            let off = |rng: &mut XorShift| (3000 + rng.below(10384)) as i16;
            let m = [coef(&mut self.rng), coef(&mut self.rng), coef(&mut self.rng), coef(&mut self.rng)];
            XfRegs {
                m,
                centre: (pos(&mut self.rng), pos(&mut self.rng)),
                offset: (off(&mut self.rng), off(&mut self.rng)),
            }
        } else {
            let scale = 0.4 + 0.5 * self.rng.below(1 << 16) as f64 / 65536.0;
            let theta = self.rng.below(1 << 16) as f64 / 65536.0 * std::f64::consts::TAU;
            XfRegs::similarity(scale, theta, (8192.0, 8192.0), (8192, 8192)).expect("legal transform")
        }
    }

    /// Random register writes starting at `cycle` (usually none): a single write, or with probability
    /// `transform_per_mille` a whole transform program (eight shadow writes and the commit); the planner checks
    /// later tasks through it.
    pub fn maybe_regs(&mut self, cycle: u64) -> Vec<RegWrite> {
        if !self.chance(self.cfg.regwrite_per_mille) {
            return Vec::new();
        }
        if self.chance(self.cfg.transform_per_mille) {
            let xf = self.random_transform();
            self.planner.set_transform(xf);
            self.xf_active = xf != XfRegs::identity();
            // Tasks already queued were planned through the old transform; the beam's planned position is
            // unchanged, but the next task jumps so that its start is drawn for the new one.
            self.must_jump = true;
            return xf.writes().iter().map(|&(addr, data)| RegWrite { at_cycle: cycle, addr, data }).collect();
        }
        let (addr, data) = match self.rng.below(12) {
            0..=5 => (REG_DELAY, self.rng.below(64)),
            6 => (REG_DELAY, 64 + self.rng.below(1000)),
            7 | 8 => (REG_ERR_CLEAR, self.rng.below(32)),
            9 => (REG_ERR_CLEAR, self.rng.next_u64() as u32 | 1 << (5 + self.rng.below(27))),
            _ => (2 + self.rng.below(14) as u8, self.rng.next_u64() as u32),
        };
        vec![RegWrite { at_cycle: cycle, addr, data }]
    }

    /// The register writes of one refinement program (see [`StreamConfig::refine_per_mille`]), from `cycle`.
    fn refine_program(&mut self, cycle: u64) -> Vec<RegWrite> {
        let mut w = Vec::new();
        let mut reg = |addr, data| w.push(RegWrite { at_cycle: cycle, addr, data });
        let taddr = self.rng.below(REF_TEMPLATE_LEN as u32);
        reg(REG_REF_TADDR, taddr);
        let count = match self.rng.below(4) {
            0 => 0,
            1 => REF_TEMPLATE_LEN as u32,
            _ => 1 + self.rng.below(REF_TEMPLATE_LEN as u32),
        };
        let zero = self.rng.below(8) == 0;
        for _ in 0..count {
            let d = if zero { 0 } else { self.rng.next_u64() as u32 };
            reg(REG_REF_TDATA, d);
        }
        match self.rng.below(8) {
            0 => reg(REG_REF_TADDR, REF_TEMPLATE_LEN as u32 + self.rng.below(1 << 20)),
            1 => reg(REG_REF_CFG, self.rng.next_u64() as u32 | 1 << (19 + self.rng.below(13))),
            _ => {}
        }
        let en = self.rng.below(4) != 0;
        // H: the largest (K = 31, refined only at A = 32) on one in four, else uniform.
        let h = if self.rng.below(4) == 0 { REF_H_MAX as u32 } else { self.rng.below(REF_H_MAX as u32 + 1) };
        // B: mostly near the start of a line (the template meets the pixels), sometimes far beyond it.
        let b = if self.rng.below(8) == 0 { self.rng.below(1 << 14) } else { self.rng.below(64) };
        reg(REG_REF_CFG, en as u32 | h << 1 | b << 5);
        w
    }

    /// Feed `drv` for its next edge without looking at the core (no idle gaps): see [`RandomStream::feed_after`].
    pub fn feed<S: AdcSource>(&mut self, drv: &mut Driver<S>) -> bool {
        self.feed_after(drv, None)
    }

    /// Feed `drv` for its next edge, given the outputs after the previous edge (`None`: no idle gaps): keep two
    /// tasks queued, or, in an idle gap, queue nothing until the core is idle and then hold it idle for a few
    /// cycles (starting with a DELAY write, which the idle core accepts); maybe queue register writes; maybe a
    /// reset (which drops the queued tasks, whose planned starts are stale then). Returns whether a reset was
    /// queued.
    pub fn feed_after<S: AdcSource>(&mut self, drv: &mut Driver<S>, prev: Option<&Outputs>) -> bool {
        let e = drv.cycle();
        match self.gap {
            Gap::Off => {
                if drv.queued() < 2 {
                    drv.push_task(self.next_task());
                    if let Some(t) = self.follow.take() {
                        drv.push_task(t);
                    }
                    if prev.is_some() && self.chance(self.cfg.idle_gap_per_mille) {
                        self.gap = Gap::WaitIdle;
                    }
                }
            }
            Gap::WaitIdle => {
                let idle = prev.is_some_and(|o| o.busy == 0);
                if idle && drv.queued() == 0 && drv.regs_queued() == 0 {
                    self.n_gaps += 1;
                    self.gap = Gap::Hold(e + 1 + self.rng.below(40) as u64);
                    if self.chance(self.cfg.gap_delay_per_mille) {
                        self.n_gap_delays += 1;
                        // Mostly the edge values; one write in 20 is out of range, so that a refusal while
                        // idle (CFGERR, delay unchanged) is reached by design rather than by a random register
                        // write that happens to land in an idle gap.
                        let d = match self.rng.below(20) {
                            0..=3 => 0,
                            4..=7 => 1,
                            8..=11 => 63,
                            12 => 64 + self.rng.below(1000),
                            _ => self.rng.below(64),
                        };
                        drv.push_reg(RegWrite { at_cycle: e, addr: REG_DELAY, data: d });
                    }
                    if self.chance(self.cfg.refine_per_mille) {
                        let writes = self.refine_program(e);
                        self.n_refine_programs += 1;
                        // Hold the core idle until every write is issued (one per edge), so none is refused.
                        self.gap = Gap::Hold(e + 2 + writes.len() as u64 + self.rng.below(20) as u64);
                        for w in writes {
                            drv.push_reg(w);
                        }
                    }
                }
            }
            Gap::Hold(until) => {
                if e >= until {
                    self.gap = Gap::Off;
                }
            }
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
