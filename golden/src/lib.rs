//! Bit-exact, cycle-accurate golden model of the scan engine core `scan_core`.
//!
//! # What it is for
//!
//! [`Golden`] implements [`ScanCoreModel`]: one call of [`ScanCoreModel::step`] is one rising clock edge of
//! `scan_core`, and the returned [`Outputs`] are the values of every output port after that edge. The lockstep
//! testbenches drive the Verilated RTL and this model with the same inputs and compare every output port, every
//! cycle, bit for bit. The model is the executable reading of `rtl/SPEC.md`; where the two could disagree the
//! spec wins and the model is the bug.
//!
//! # What it is not for
//!
//! It is not a netlist and not a translation of the Verilog: it models the *behaviour* the spec describes
//! (a beam engine that emits one sample per cycle into a delay line keyed by the edge at which its ADC code is
//! captured, a collector that completes pixels and lines, and small event queues for the pushes at f+1 and f+4).
//! Nothing that is not observable at the ports (pipelining, encodings, FIFO implementation) is meant to match the
//! RTL. It models only `scan_core` (including its beam transform, section 12), not the board top or any interface.
//!
//! # Invariants
//!
//! * Written from `rtl/SPEC.md` alone; it has no dependency on the RTL and was not derived from it.
//! * No IO, no printing, no allocation after construction, no randomness: a pure function of the reset state and
//!   the sequence of inputs.
//! * Inputs are masked to their port widths ([`Inputs::masked`]) before use; bits above a port width never
//!   matter. Every decision at an edge uses the state before the edge; the outputs are Moore outputs, a function
//!   of the state after the edge only.
//! * Positions are 28-bit unsigned 14.14 ([`U18F14`] holding values `0 ..= 2^28-1` raw), increments 28-bit signed
//!   14.14 ([`I18F14`], sign-extended from the port). Every step is the exact sum, clamped to the 28-bit range.
//!
//! # Readings of the spec
//!
//! Where `rtl/SPEC.md` left room, the reading this model takes is written into SPEC.md itself (version 1.3
//! folded in the fourteen "SPEC READING"s this crate used to list; SPEC section 13 names them), and the code
//! cites the section that now says it:
//!
//! * an invalid TRACK task needs a credit to be popped but takes none: section 4;
//! * `DELAY` and every other register rule judge the whole 32-bit `reg_wdata`: sections 8 and 12;
//! * a saturating final step flags the following continue task's line, or no line: section 5;
//! * a mode-0 task keeps `busy_o` until its line is complete: sections 4 and 7;
//! * `RAIL` looks at every captured code, `pmin`/`pmax` at the averaged pixels: section 6;
//! * reset wins over everything, register writes and commits included: section 1;
//! * `ERR_CLEAR` clears `wdata[4:0]`, `XFSAT` and `cnt_xfsat_o` included: section 8;
//! * `XFSAT` events on every edge a clamped code is on the DAC; the record flag only for samples: section 12;
//! * the exact 37-bit sum `u` (the corner u = 2^35 saturates high): section 12;
//! * commit timing (the position held after the commit edge is the first with the new set): section 12,
//!   diagram 5 of section 10;
//! * pops, steps and credits run on held positions, not on the DAC: sections 1, 4 and 12;
//! * transform writes and commits never make the core busy: sections 7 and 12.
//!
//! # Beam transform (section 12)
//!
//! Between the position registers and the DAC sits `dac = sat14(o + floor(M trunc_3(p - c) / 2^19))` with signed
//! 2.16 coefficients M, a 14.14 centre c and a 16-bit offset o ([`XfSet`], its datapath [`XfSet::apply`], in the
//! fixed-point types [`XfCoef`] = `FixedI32<U16>`, [`XfQ`] = `FixedI32<U3>`, products [`XfAcc`] = `FixedI64<U19>`
//! from exact `wide_mul`; both roundings are arithmetic shifts). The model keeps the shadow and the active set,
//! and a four-entry ring holding the codes of the last positions: the code of the register after edge e is
//! computed with the set active after edge e and is on the DAC after edge e+3 (`XF_LATENCY`); the ADC pairing
//! (delay line) is keyed by the register edge and captures at e+3+1+D, so pixels and records follow the DAC.
//! Reset fills the ring with the identity's code of position 0 (DAC 0, no clamp).
//!
//! [`xf_reference`] is the floating-point reference (`nalgebra`): physical parameters [`xf_reference::XfParams`]
//! (scale s, angle theta, centre, offset) -> rounded register values -> the register writes that program them, and
//! the real-valued `r = o + s R(theta) (p - c)`.
//!
//! **Error bound** (as SPEC section 12 derives it; [`xf_reference::pre_floor_error_bound`]): for a 14.14 p and
//! c and coefficients rounded to the nearest 2^-16, the value the hardware floors, `w = o + m_q q`, satisfies
//! `w - r = M (q - (p - c)) + (m_q - M) q`. Each component of `q - (p - c)` lies in `(-2^-3, 0]`, so the first
//! term is below `|s| (|cos| + |sin|) 2^-3 <= 2 sqrt(2) / 8 = 0.354` per axis; `|m_q - M| <= 2^-17` per entry and
//! `|q| <= 16384`, so the second is at most `2 * 2^-17 * 16384 = 0.25`. So `|w - r| < 0.604`, and before
//! saturation the code `floor(w)` differs from `floor(r)` by at most one LSB (and lies in
//! `[floor(r - B), floor(r + B)]` for the case's own `B`, which the property tests check, tighter).
//!
//! **Round trip** ([`xf_reference::round_trip_bound`]): transform p with `(s, theta, c1, o1)`, take the DAC code
//! as a position, transform it with `(1/s, -theta, o1, c1)` (integer c1, o1: the real composition is the
//! identity). The first code is `r1 + e1 - f1` (`|e1| <= E1 = |s| (|cos| + |sin|) / 8 + 0.25`, floor remainder
//! `f1` in `[0, 1)`); the second stage sees integer inputs and an integer centre, so q is exact and only its
//! coefficient rounding `E2 = 0.25` remains. The second code is `floor(p + delta)` with
//! `|delta| < B = (|cos| + |sin|) / |s| * (1 + E1) + E2`; for s = 1, `B <= sqrt(2) (1 + sqrt(2)/8 + 0.25) + 0.25 =
//! 2.268`, so the second code is within 3 LSB of `floor(p)` at any angle (in 4 million random trials it stayed
//! within 2). Points mapped outside `0 ..= 16383` are clamped to the rail on their side, never wrapped.
//!
//! # Cost
//!
//! One `step` is a few dozen branches on fixed-size state (rings of 4/64/128 entries, no allocation) plus the
//! transform's four multiplies: about 20 ns on a typical server core for a stream of back-to-back N = 256 lines
//! (about 16 ns before the transform; `cargo run --release -p scan-golden --example step_rate [-- cycles xf]`).

#![forbid(unsafe_code)]

mod probe;
mod ring;
#[cfg(test)]
mod tests;
mod xf;
pub mod xf_reference;

pub use fixed::types::{I18F14, U18F14};
pub use probe::{Probe, ProbeState};
pub use scan_iface::{Inputs, Outputs, ScanCoreModel};
pub use xf::{XfAcc, XfCode, XfCoef, XfQ, XfSet, XfSetError, XF_COEF_MAX_RAW, XF_COEF_MIN_RAW};

use ring::Ring;
use scan_iface::{
    sext28, HwTask, Pixel, RefineSums, ResultRecord, AVG_LOG2_MAX, CODE_MAX, ERR_BADTASK, ERR_CFGERR, ERR_PIXDROP,
    ERR_SAT, ERR_XFSAT, MODE_IMAGE, MODE_TRACK, N_MAX, PIX_DEPTH, POS_MAX_RAW, REF_H_MAX, REF_TEMPLATE_LEN, REG_DELAY,
    REG_ERR_CLEAR, REG_REF_CFG, REG_REF_TADDR, REG_REF_TDATA, REG_XF_COMMIT, RES_DEPTH, RFLAG_PIXDROP, RFLAG_RAIL,
    RFLAG_SAT, RFLAG_XFSAT, TASK_DEPTH, XF_LATENCY,
};

/// Number of flags an `ERR_CLEAR` write may clear: `wdata[4:0]`, XFSAT included (SPEC section 8).
const ERR_CLEAR_BITS: u32 = 5;

/// Capacity of every FIFO ring: the largest legal depth parameter (section 3: a power of two in 2..=64).
const FIFO_CAP: usize = 64;

/// Slots of the delay line, keyed by the edge number (mod 128) at which a sample entered the position register.
/// A sample in the register after edge e is on the DAC after e+3 and captured at edge e+3+1+D <= e+67, so 128
/// slots never alias.
const HIST_SLOTS: usize = 128;

/// Slots of the line table, keyed by a per-valid-pop sequence number. A line's last sample is in the position
/// register at the latest at the edge its successor is popped, on the DAC 3 edges later, captured 1+D after that,
/// and the line is complete 4 edges later; valid pops are at least one edge apart, so at most 8+D+1 <= 72 lines
/// are in flight at once.
const LINE_SLOTS: usize = 128;

/// Stages of the DAC pipeline ring: `XF_LATENCY` + 1 (the entry on the DAC and the three behind it).
const PIPE_SLOTS: usize = 4;
const _: () = assert!(PIPE_SLOTS as u64 == XF_LATENCY + 1);

/// Slots of the line-completion queue, keyed by the edge (mod 64) at which the line completes (f+4, or f+4+K
/// with the refinement unit enabled, K <= 31: SPEC section 14). Lines complete at distinct edges.
const DONE_SLOTS: usize = 64;

/// Largest number of refinement candidates K = 2H+1 (SPEC section 14).
const REF_K_MAX: usize = 2 * REF_H_MAX as usize + 1;

/// Largest raw position as a fixed-point value.
const POS_MAX: I18F14 = I18F14::from_bits(POS_MAX_RAW as i32);

/// The state of the beam engine (section 5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum BeamState {
    /// No task; the beam rests at its position.
    Idle,
    /// After a jump, before sample 0; `left` more settle edges follow this one.
    Settle { left: u16 },
    /// Sample `k` of the current task is held (SPEC section 1: in the position register; on the DAC 3 edges
    /// later).
    Scan,
}

/// The beam engine: position, the task being executed and where in it we are.
#[derive(Clone, Copy, Debug)]
struct Beam {
    state: BeamState,
    x: U18F14,
    y: U18F14,
    dx: I18F14,
    dy: I18F14,
    /// Number of the sample held (valid in `Scan`).
    k: u32,
    /// Samples of the current task, M = N*A.
    m: u32,
    /// Line-table slot of the current task.
    slot: u8,
}

impl Beam {
    const RESET: Beam = Beam {
        state: BeamState::Idle,
        x: U18F14::ZERO,
        y: U18F14::ZERO,
        dx: I18F14::ZERO,
        dy: I18F14::ZERO,
        k: 0,
        m: 0,
        slot: 0,
    };

    /// One step P -> P + d on both axes; returns whether either axis saturated (one event per step).
    #[inline]
    fn advance(&mut self) -> bool {
        let (x, sx) = sat_step(self.x, self.dx);
        let (y, sy) = sat_step(self.y, self.dy);
        self.x = x;
        self.y = y;
        sx | sy
    }
}

/// The exact sum of a 28-bit unsigned 14.14 position and a sign-extended 28-bit 14.14 increment, clamped to
/// `0 ..= 2^28-1` raw; the flag says whether it was clamped. (|p| < 2^14 and |d| < 2^13 in integer LSBs, so the
/// sum is exact in `I18F14`, whose integer range is +-2^17.)
#[inline]
fn sat_step(p: U18F14, d: I18F14) -> (U18F14, bool) {
    let s = I18F14::from_bits(p.to_bits() as i32) + d;
    if s < I18F14::ZERO {
        (U18F14::ZERO, true)
    } else if s > POS_MAX {
        (U18F14::from_bits(POS_MAX_RAW), true)
    } else {
        (U18F14::from_bits(s.to_bits() as u32), false)
    }
}

/// A sample in the delay line: which line, which sample number of it, and whether its DAC code is clamped.
#[derive(Clone, Copy, Debug, Default)]
struct Tag {
    valid: bool,
    slot: u8,
    xfsat: bool,
    k: u32,
}

/// Everything about one popped valid task's line: its constant fields and the accumulating record.
#[derive(Clone, Copy, Debug, Default)]
struct Line {
    id: u8,
    mode: u8,
    n: u16,
    avg: u8,
    thresh: u16,
    flags: u8,
    sw: u64,
    sv: u32,
    pmin: u16,
    pmax: u16,
    nabove: u16,
    /// Refinement fields (SPEC section 14), final at the line's last pixel; zero if not refined.
    refine: RefineSums,
}

/// The refinement unit's registers and template (SPEC section 14).
#[derive(Clone, Copy, Debug)]
struct RefUnit {
    en: bool,
    h: u8,
    b: u16,
    taddr: u8,
    /// (f_j, g_j); kept over a reset.
    tpl: [(i16, i16); REF_TEMPLATE_LEN],
    /// Running F_k, G_k (slot k + H) and P of the refined line being collected.
    f: [i64; REF_K_MAX],
    g: [i64; REF_K_MAX],
    p: u32,
}

impl RefUnit {
    const POWER_UP: RefUnit = RefUnit {
        en: false,
        h: 0,
        b: 0,
        taddr: 0,
        tpl: [(0, 0); REF_TEMPLATE_LEN],
        f: [0; REF_K_MAX],
        g: [0; REF_K_MAX],
        p: 0,
    };

    /// K = 2H+1.
    fn k(&self) -> usize {
        2 * self.h as usize + 1
    }

    /// Whether a line with this mode and log2 averaging is refined: EN, TRACK and A >= K (SPEC section 14).
    fn refines(&self, mode: u8, avg: u8) -> bool {
        self.en && mode & MODE_TRACK != 0 && (1usize << avg) >= self.k()
    }

    /// Pixel `i` of value `p` of a refined line: the sums of SPEC section 14 (restart at pixel 0).
    fn add_pixel(&mut self, i: u16, p: u16) {
        let k = self.k();
        if i == 0 {
            self.f = [0; REF_K_MAX];
            self.g = [0; REF_K_MAX];
            self.p = 0;
        }
        self.p += p as u32;
        for s in 0..k {
            let cand = s as i64 - self.h as i64;
            let j = i as i64 - self.b as i64 - cand;
            if (0..REF_TEMPLATE_LEN as i64).contains(&j) {
                let (f, g) = self.tpl[j as usize];
                self.f[s] += p as i64 * f as i64;
                self.g[s] += p as i64 * g as i64;
            }
        }
    }

    /// The record fields after the last pixel: k* the smallest k with the largest F_k.
    fn result(&self) -> RefineSums {
        let mut best = 0;
        for s in 1..self.k() {
            if self.f[s] > self.f[best] {
                best = s;
            }
        }
        RefineSums { ok: true, k: best as i8 - self.h as i8, p: self.p, f: self.f[best], g: self.g[best] }
    }
}

/// Bit-exact, cycle-accurate model of `scan_core` (see the crate documentation).
#[derive(Clone, Debug)]
pub struct Golden {
    task_depth: usize,
    res_depth: usize,
    pix_depth: usize,

    /// Edge counter (wrapping); only its low bits are used, to key the delay line and the completion queue.
    edge: u32,

    // Registers and status.
    delay: u8,
    err: u8,
    /// Counters in `err_o` bit order: SAT, PIXDROP, BADTASK, CFGERR, XFSAT.
    cnt: [u16; 5],

    /// Beam transform (section 12): the shadow registers and the active set.
    xf_shadow: XfSet,
    xf_active: XfSet,
    /// DAC pipeline: `pipe[e % 4]` is the transform of the position register after edge e with the set active
    /// after edge e; it is on the DAC after edge e+3, i.e. the outputs after edge e show `pipe[(e+1) % 4]`.
    pipe: [XfCode; PIPE_SLOTS],

    tasks: Ring<HwTask, FIFO_CAP>,
    beam: Beam,

    lines: [Line; LINE_SLOTS],
    next_slot: u8,
    /// Popped valid tasks whose line is not complete yet (section 6, "line completion").
    open_lines: u32,
    /// Popped valid TRACK tasks whose record is not yet in the result FIFO (section 4, credit scheme).
    pending: usize,

    /// Delay line: `hist[e % 128]` is the sample held after edge e (shown after e+3), taken when its ADC code is
    /// captured at e+3+1+D (SPEC sections 6 and 12).
    hist: [Tag; HIST_SLOTS],
    /// Running sum of the ADC codes of the pixel being collected.
    pix_sum: u32,
    /// Pixel completed at the previous edge, to be pushed (or dropped) at this one (f+1), with its line slot.
    pix_sched: Option<(Pixel, u8)>,
    /// `done[e % 8]`: the line (slot) that completes at edge e (f+4).
    done: [Option<u8>; DONE_SLOTS],

    res: Ring<ResultRecord, FIFO_CAP>,
    pix: Ring<Pixel, FIFO_CAP>,

    /// The refinement unit (SPEC section 14).
    refu: Box<RefUnit>,
}

impl Default for Golden {
    fn default() -> Self {
        Golden::new()
    }
}

impl Golden {
    /// A core with the default depths (`TASK_DEPTH`, `RES_DEPTH`, `PIX_DEPTH`), in its reset state.
    pub fn new() -> Golden {
        Golden::with_depths(TASK_DEPTH, RES_DEPTH, PIX_DEPTH)
    }

    /// A core with the given FIFO depth parameters, in its reset state.
    ///
    /// # Panics
    /// If a depth is not a power of two in 2..=64 (section 3).
    pub fn with_depths(task: usize, res: usize, pix: usize) -> Golden {
        for (name, d) in [("TASK_DEPTH", task), ("RES_DEPTH", res), ("PIX_DEPTH", pix)] {
            assert!(
                d.is_power_of_two() && (2..=FIFO_CAP).contains(&d),
                "{name} = {d}: must be a power of two in 2..=64"
            );
        }
        Golden {
            task_depth: task,
            res_depth: res,
            pix_depth: pix,
            edge: 0,
            delay: 0,
            err: 0,
            cnt: [0; 5],
            xf_shadow: XfSet::IDENTITY,
            xf_active: XfSet::IDENTITY,
            // After reset the pipeline holds position 0 transformed by the identity: the DAC shows 0.
            pipe: [XfCode { x: 0, y: 0, clamped: false }; PIPE_SLOTS],
            tasks: Ring::new(),
            beam: Beam::RESET,
            lines: [Line::default(); LINE_SLOTS],
            next_slot: 0,
            open_lines: 0,
            pending: 0,
            hist: [Tag::default(); HIST_SLOTS],
            pix_sum: 0,
            pix_sched: None,
            done: [None; DONE_SLOTS],
            res: Ring::new(),
            pix: Ring::new(),
            refu: Box::new(RefUnit::POWER_UP),
        }
    }

    /// The depth parameters `(TASK_DEPTH, RES_DEPTH, PIX_DEPTH)`.
    pub fn depths(&self) -> (usize, usize, usize) {
        (self.task_depth, self.res_depth, self.pix_depth)
    }

    /// The exact beam position register after the last edge (x, y), 14.14. Not a port: for tests that check the
    /// fractional bits of the accumulators. The DAC shows its transform three edges later (with the identity
    /// transform, its integer parts).
    pub fn position(&self) -> (U18F14, U18F14) {
        (self.beam.x, self.beam.y)
    }

    /// The active transform set after the last edge (the one applied to [`Golden::position`]). Not a port.
    pub fn xf_active(&self) -> XfSet {
        self.xf_active
    }

    /// The shadow transform registers after the last edge (what the next `XF_COMMIT` makes active). Not a port.
    pub fn xf_shadow(&self) -> XfSet {
        self.xf_shadow
    }

    /// Synchronous reset (section 9): everything but the depth parameters back to the reset state.
    /// Cold and out of line: the reset state is a large temporary that must not burden every `step`.
    #[cold]
    #[inline(never)]
    fn reset(&mut self) {
        // SPEC section 14: reset does not change the refinement template.
        let tpl = self.refu.tpl;
        *self = Golden::with_depths(self.task_depth, self.res_depth, self.pix_depth);
        self.refu.tpl = tpl;
    }

    /// The refinement template entry j (f_j, g_j) after the last edge (SPEC section 14). Not a port.
    pub fn ref_template(&self, j: usize) -> (i16, i16) {
        self.refu.tpl[j]
    }

    /// `busy_o` as a function of the current state (section 7; mode-0 lines count, section 4).
    #[inline]
    fn busy(&self) -> bool {
        self.beam.state != BeamState::Idle || self.tasks.len() != 0 || self.open_lines != 0
    }

    #[inline(always)]
    fn compute_outputs(&self) -> Outputs {
        let r = self.res.front().copied().unwrap_or_default();
        let p = self.pix.front().copied().unwrap_or_default();
        let rb = r.refine.to_bits();
        // The entry written three edges ago (`edge` is already the number of the next edge).
        let dac = self.pipe[(self.edge as usize) & (PIPE_SLOTS - 1)];
        Outputs {
            res_sw: r.sw,
            res_sv: r.sv,
            dac_x: dac.x,
            dac_y: dac.y,
            res_pmin: r.pmin,
            res_pmax: r.pmax,
            res_count: r.count,
            res_nabove: r.nabove,
            pix_value: p.value,
            pix_index: p.index,
            cnt_sat: self.cnt[0],
            cnt_pixdrop: self.cnt[1],
            cnt_badtask: self.cnt[2],
            cnt_cfgerr: self.cnt[3],
            cnt_xfsat: self.cnt[4],
            res_rok: rb.0,
            res_rk: rb.1,
            res_rp: rb.2,
            res_rf: rb.3,
            res_rg: rb.4,
            task_ready: (self.tasks.len() < self.task_depth) as u8,
            res_valid: (self.res.len() != 0) as u8,
            res_id: r.id,
            res_flags: r.flags,
            pix_valid: (self.pix.len() != 0) as u8,
            pix_id: p.id,
            pix_last: p.last as u8,
            busy: self.busy() as u8,
            err: self.err,
            delay: self.delay,
            _pad: [0; 2],
        }
    }

    /// Start executing valid task `t` (popped at this edge): allocate its line, take its credit if TRACK
    /// (section 4).
    /// The caller has already set the position (jump, or the final step / current position for a continue task).
    #[inline]
    fn start_line(&mut self, t: &HwTask) {
        let slot = self.next_slot;
        self.next_slot = self.next_slot.wrapping_add(1) & (LINE_SLOTS as u8 - 1);
        self.lines[slot as usize] =
            Line { id: t.id, mode: t.mode, n: t.n, avg: t.avg, thresh: t.thresh, ..Line::default() };
        self.open_lines += 1;
        if t.mode & MODE_TRACK != 0 {
            self.pending += 1;
        }
        self.beam.slot = slot;
        self.beam.k = 0;
        self.beam.m = (t.n as u32) << t.avg;
        self.beam.dx = I18F14::from_bits(sext28(t.dx) as i32);
        self.beam.dy = I18F14::from_bits(sext28(t.dy) as i32);
    }

    /// The collector: the ADC code `adc` captured at edge `e` belongs to sample `tag`.
    #[inline]
    fn collect(&mut self, tag: Tag, adc: u16, e: u32) {
        let slot = tag.slot;
        let l = &mut self.lines[slot as usize];
        // RAIL looks at every captured code, not at the averaged pixel (SPEC section 6).
        if adc == 0 || adc == CODE_MAX {
            l.flags |= RFLAG_RAIL;
        }
        if tag.xfsat {
            // The sample was on the DAC clamped (four or more edges ago; the record is pushed later still; SPEC
            // section 12, saturation).
            l.flags |= RFLAG_XFSAT;
        }
        let amask = (1u32 << l.avg) - 1;
        if tag.k & amask == 0 {
            self.pix_sum = 0;
        }
        self.pix_sum += adc as u32;
        if tag.k & amask != amask {
            return;
        }
        // Pixel i complete at f = e; p_i = floor(sum / A); pmin/pmax over the p_i (SPEC section 6).
        let p = (self.pix_sum >> l.avg) as u16;
        let i = (tag.k >> l.avg) as u16;
        let t = p.saturating_sub(l.thresh); // t(p) = p - T if p >= T else 0
        l.sw += i as u64 * t as u64;
        l.sv += t as u32;
        if i == 0 {
            l.pmin = p;
            l.pmax = p;
        } else {
            l.pmin = l.pmin.min(p);
            l.pmax = l.pmax.max(p);
        }
        if p > l.thresh {
            l.nabove += 1;
        }
        let last = i + 1 == l.n;
        if self.refu.refines(l.mode, l.avg) {
            self.refu.add_pixel(i, p);
            if last {
                l.refine = self.refu.result();
            }
        }
        if l.mode & MODE_IMAGE != 0 {
            self.pix_sched = Some((Pixel { value: p, index: i, id: l.id, last }, slot));
        }
        if last {
            // Complete at f+4, or f+4+K with the refinement unit enabled (SPEC sections 6, 14).
            let lat = 4 + if self.refu.en { self.refu.k() as u32 } else { 0 };
            self.done[(e.wrapping_add(lat) as usize) & (DONE_SLOTS - 1)] = Some(slot);
        }
    }
}

/// Whether the raw (masked) task fields are executable (section 4).
#[inline]
fn task_is_valid(t: &HwTask) -> bool {
    t.n != 0 && (t.n as u32) <= N_MAX && t.avg <= AVG_LOG2_MAX
}

#[inline]
fn task_from_inputs(i: &Inputs) -> HwTask {
    HwTask {
        x: i.task_x,
        y: i.task_y,
        dx: i.task_dx,
        dy: i.task_dy,
        n: i.task_n,
        avg: i.task_avg,
        settle: i.task_settle,
        thresh: i.task_thresh,
        id: i.task_id,
        mode: i.task_mode,
        cont: i.task_cont != 0,
    }
}

impl ScanCoreModel for Golden {
    fn step(&mut self, raw: &Inputs) -> Outputs {
        let i = raw.masked();
        if i.rst != 0 {
            // SPEC section 1: reset wins over every other input, register writes and commits included.
            self.reset();
            return self.compute_outputs();
        }
        let e = self.edge;

        // The state before the edge, as far as decisions need it.
        let busy_pre = self.busy();
        let res_len_pre = self.res.len();
        let pix_len_pre = self.pix.len();
        let task_len_pre = self.tasks.len();
        let pending_pre = self.pending;
        let delay_pre = self.delay as u32;

        // Error events of this edge (err_o bit positions) and the ERR_CLEAR mask (applied first).
        let mut ev = 0u8;
        let mut clear = 0u8;
        let mut delay_new = self.delay;

        // Registers (section 8).
        if i.reg_we != 0 {
            match i.reg_addr {
                REG_DELAY => {
                    // SPEC section 8: the whole 32-bit wdata must be < 64, and busy_o 0 before the edge.
                    if !busy_pre && i.reg_wdata < 64 {
                        delay_new = i.reg_wdata as u8;
                    } else {
                        ev |= ERR_CFGERR;
                    }
                }
                REG_ERR_CLEAR => {
                    // SPEC section 8: wdata[4:0] clear SAT, PIXDROP, BADTASK, CFGERR, XFSAT; wdata[31:5] must be 0.
                    if i.reg_wdata >> ERR_CLEAR_BITS == 0 {
                        clear = i.reg_wdata as u8;
                    } else {
                        ev |= ERR_CFGERR;
                    }
                }
                REG_XF_COMMIT => {
                    if i.reg_wdata == 1 {
                        // All eight at once, as they were before this edge; used from the position held after
                        // this edge on (SPEC section 12, commit timing: the transform below already uses it).
                        self.xf_active = self.xf_shadow;
                    } else {
                        ev |= ERR_CFGERR;
                    }
                }
                // SPEC section 14: the refinement registers need busy_o = 0 before the edge.
                REG_REF_CFG => {
                    if !busy_pre && i.reg_wdata >> 19 == 0 {
                        self.refu.en = i.reg_wdata & 1 != 0;
                        self.refu.h = ((i.reg_wdata >> 1) & 0xf) as u8;
                        self.refu.b = ((i.reg_wdata >> 5) & 0x3fff) as u16;
                    } else {
                        ev |= ERR_CFGERR;
                    }
                }
                REG_REF_TADDR => {
                    if !busy_pre && (i.reg_wdata as usize) < REF_TEMPLATE_LEN {
                        self.refu.taddr = i.reg_wdata as u8;
                    } else {
                        ev |= ERR_CFGERR;
                    }
                }
                REG_REF_TDATA => {
                    if !busy_pre {
                        let a = self.refu.taddr as usize;
                        self.refu.tpl[a] = (i.reg_wdata as u16 as i16, (i.reg_wdata >> 16) as u16 as i16);
                        self.refu.taddr = self.refu.taddr.wrapping_add(1);
                    } else {
                        ev |= ERR_CFGERR;
                    }
                }
                // XF_M00 ..= XF_OY: shadow registers, accepted busy or not (SPEC section 12); 0xB..0xC: reserved
                // (SPEC section 8).
                a => match self.xf_shadow.write(a, i.reg_wdata) {
                    Ok(true) => {}
                    Ok(false) | Err(()) => ev |= ERR_CFGERR,
                },
            }
        }

        // Stream pops (FWFT; the valid seen by the consumer is the one after the previous edge; SPEC sections 1, 6).
        if res_len_pre != 0 && i.res_ready != 0 {
            self.res.pop();
        }
        if pix_len_pre != 0 && i.pix_ready != 0 {
            self.pix.pop();
        }

        // Pixel push at f+1: room is judged on the occupancy before the edge (a pop now does not make room;
        // SPEC section 6, pixel stream).
        if let Some((px, slot)) = self.pix_sched.take() {
            if pix_len_pre < self.pix_depth {
                self.pix.push(px);
            } else {
                ev |= ERR_PIXDROP;
                self.lines[slot as usize].flags |= RFLAG_PIXDROP;
            }
        }

        // Line completion at f+4: the record of a TRACK line enters the result FIFO (never full: credit; SPEC
        // sections 4 and 6).
        if let Some(slot) = self.done[(e as usize) & (DONE_SLOTS - 1)].take() {
            let l = &self.lines[slot as usize];
            if l.mode & MODE_TRACK != 0 {
                self.res.push(ResultRecord {
                    id: l.id,
                    sw: l.sw,
                    sv: l.sv,
                    pmin: l.pmin,
                    pmax: l.pmax,
                    count: l.n,
                    nabove: l.nabove,
                    flags: l.flags,
                    refine: l.refine,
                });
                debug_assert!(self.res.len() <= self.res_depth);
                self.pending -= 1;
            }
            self.open_lines -= 1;
        }

        // Capture (SPEC sections 6 and 12): the sample on the DAC after edge e-1-D (held in the position register
        // after edge e-4-D) takes the ADC code presented before this edge.
        let hslot = (e.wrapping_sub(XF_LATENCY as u32 + 1 + delay_pre) as usize) & (HIST_SLOTS - 1);
        let tag = std::mem::take(&mut self.hist[hslot]);
        if tag.valid {
            self.collect(tag, i.adc, e);
        }

        // Task FIFO pop (SPEC section 4), decided on the state before the edge; "ready for a task" looks at the
        // held sample, not the one on the DAC (SPEC sections 1, 4, 12).
        let ready = match self.beam.state {
            BeamState::Idle => true,
            BeamState::Scan => self.beam.k + 1 == self.beam.m,
            BeamState::Settle { .. } => false,
        };
        let mut popped: Option<HwTask> = None;
        if ready && task_len_pre != 0 {
            let head = *self.tasks.front().expect("non-empty");
            // The credit check applies to every head task with TRACK set, valid or not (SPEC section 4).
            let credit = head.mode & MODE_TRACK == 0 || pending_pre + res_len_pre < self.res_depth;
            if credit {
                self.tasks.pop();
                if task_is_valid(&head) {
                    popped = Some(head);
                } else {
                    // SPEC section 4: popped, flagged, but no line and no credit taken.
                    ev |= ERR_BADTASK;
                }
            }
        }
        // Task FIFO push: task_ready_o after the previous edge (SPEC sections 1, 4).
        if i.task_valid != 0 && task_len_pre < self.task_depth {
            self.tasks.push(task_from_inputs(&i));
        }

        // Beam engine (SPEC section 5).
        let mut held = false;
        match self.beam.state {
            BeamState::Settle { left } => {
                if left == 0 {
                    self.beam.state = BeamState::Scan; // sample 0 = S, already in the position register
                    held = true;
                } else {
                    self.beam.state = BeamState::Settle { left: left - 1 };
                }
            }
            BeamState::Scan if !ready => {
                self.beam.k += 1;
                if self.beam.advance() {
                    ev |= ERR_SAT;
                    self.lines[self.beam.slot as usize].flags |= RFLAG_SAT;
                }
                held = true;
            }
            // IDLE, or SCAN with the last sample held: ready for a task (SPEC section 4).
            _ => {
                let finishing = self.beam.state == BeamState::Scan;
                match popped {
                    Some(t) if !t.cont => {
                        // Jump (replaces a finishing task's final step; never saturates).
                        self.beam.x = U18F14::from_bits(t.x);
                        self.beam.y = U18F14::from_bits(t.y);
                        self.start_line(&t);
                        if t.settle == 0 {
                            self.beam.state = BeamState::Scan;
                            held = true;
                        } else {
                            self.beam.state = BeamState::Settle { left: t.settle - 1 };
                        }
                    }
                    Some(t) => {
                        // Continue: from IDLE sample 0 is the current position; at L+1 it is the final step.
                        let sat = finishing && self.beam.advance();
                        self.start_line(&t);
                        if sat {
                            // SPEC section 5: the saturated position is sample 0 of the continue task.
                            ev |= ERR_SAT;
                            self.lines[self.beam.slot as usize].flags |= RFLAG_SAT;
                        }
                        self.beam.state = BeamState::Scan;
                        held = true;
                    }
                    None => {
                        if finishing {
                            // Final step, followed by nothing (or an invalid task): counted, but no record gets
                            // SAT (SPEC section 5).
                            if self.beam.advance() {
                                ev |= ERR_SAT;
                            }
                            self.beam.state = BeamState::Idle;
                        }
                    }
                }
            }
        }

        // Beam transform (SPEC section 12): the new position with the set active after this edge enters the DAC
        // pipeline; the entry written three edges ago goes onto the DAC, and a clamped code there is an event
        // (SPEC section 12, saturation: at the DAC edge, on every edge it is shown; only a sample's clamp
        // reaches its line's record, through its delay-line tag).
        let code = self.xf_active.apply((self.beam.x, self.beam.y));
        self.pipe[(e as usize) & (PIPE_SLOTS - 1)] = code;
        if self.pipe[(e.wrapping_add(1) as usize) & (PIPE_SLOTS - 1)].clamped {
            ev |= ERR_XFSAT;
        }
        self.hist[(e as usize) & (HIST_SLOTS - 1)] =
            Tag { valid: held, slot: self.beam.slot, xfsat: code.clamped, k: if held { self.beam.k } else { 0 } };

        // Sticky flags and saturating counters: the clear first, then this edge's events (SPEC section 7).
        if clear | ev != 0 {
            self.err = (self.err & !clear) | ev;
            for b in 0..5 {
                if clear & (1 << b) != 0 {
                    self.cnt[b] = 0;
                }
                if ev & (1 << b) != 0 {
                    self.cnt[b] = self.cnt[b].saturating_add(1);
                }
            }
        }
        self.delay = delay_new;

        self.edge = e.wrapping_add(1);
        // Moore outputs: built from the new state only (not stored: building them is cheaper than a copy).
        self.compute_outputs()
    }

    fn outputs(&self) -> Outputs {
        self.compute_outputs()
    }
}
