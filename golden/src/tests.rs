//! Tests of the golden model against expectations worked out by hand from `rtl/SPEC.md` (edge numbers, DAC
//! codes, record fields are computed in the comments next to each assertion, never taken from the model).
//!
//! Convention: `Sim::new(first)` numbers the first edge it applies `first`; `s.o(e)` are the outputs after edge
//! e. A task pushed at edge e-1 is popped at edge e at the earliest, so "task popped at edge 0" of the SPEC
//! diagrams means "pushed at edge -1".
//!
//! Beam transform latency (section 12): a sample in the position register after edge e is on the DAC after edge
//! e+3 and pairs with the ADC code before edge e+3+1+D; pixels (f+1), records and line completion (f+4) follow
//! the pairing. With the reset (identity) transform the DAC shows `floor` of the register three edges later, and
//! 0 (the reset pipeline) before that. The diagrams of section 10 are written in terms of the DAC, so every DAC,
//! capture, pixel, record and busy edge below is the section-10 edge + 3; pops, steps, SAT events and
//! `task_ready` keep their section-10 edges.

use super::*;
use scan_iface::{
    enc28, ResultRecord, POS_MAX_RAW, REG_XF_CX, REG_XF_CY, REG_XF_M00, REG_XF_M11, REG_XF_OX, REG_XF_OY,
};

mod xf_tests;

const LSB: f64 = 16384.0;

/// Raw 14.14 position of `v` LSB (must be exactly representable).
fn pos(v: f64) -> u32 {
    let r = v * LSB;
    assert!(r.fract() == 0.0 && (0.0..=POS_MAX_RAW as f64).contains(&r), "{v} is not a 14.14 position");
    r as u32
}

/// 28-bit two's complement 14.14 increment of `v` LSB (must be exactly representable).
fn inc(v: f64) -> u32 {
    let r = v * LSB;
    assert!(r.fract() == 0.0, "{v} is not a 14.14 increment");
    enc28(r as i64)
}

/// A non-continue task at `x` (y = 1000) stepping `dx` (dy = 0), TRACK, threshold 0, id 0.
fn task(x: f64, dx: f64, n: u16, avg: u8, settle: u16) -> HwTask {
    HwTask {
        x: pos(x),
        y: pos(1000.0),
        dx: inc(dx),
        dy: 0,
        n,
        avg,
        settle,
        thresh: 0,
        id: 0,
        mode: MODE_TRACK,
        cont: false,
    }
}

/// A continue task stepping `dx`; start point and settle deliberately set to junk that must be ignored.
fn cont(dx: f64, n: u16, avg: u8) -> HwTask {
    HwTask { x: pos(12345.0), y: pos(54.0), settle: 7, cont: true, ..task(0.0, dx, n, avg, 0) }
}

/// Idle inputs with a harmless ADC code (not a rail code) and both consumers not ready.
fn base() -> Inputs {
    Inputs { adc: 1000, ..Inputs::default() }
}

fn push(t: &HwTask) -> Inputs {
    base().with_task(t)
}

fn write(addr: u8, data: u32) -> Inputs {
    Inputs { reg_we: 1, reg_addr: addr, reg_wdata: data, ..base() }
}

fn reset_outputs() -> Outputs {
    Outputs { task_ready: 1, ..Outputs::default() }
}

struct Sim {
    g: Golden,
    first: i64,
    next: i64,
    outs: Vec<Outputs>,
}

impl Sim {
    fn new(first: i64) -> Sim {
        Sim::with(Golden::new(), first)
    }

    fn with(g: Golden, first: i64) -> Sim {
        Sim { g, first, next: first, outs: Vec::new() }
    }

    fn step(&mut self, i: Inputs) -> Outputs {
        let o = self.g.step(&i);
        assert_eq!(o, self.g.outputs(), "outputs() must return what step() returned");
        self.outs.push(o);
        self.next += 1;
        o
    }

    /// Apply `f(e)` at every edge from the next one up to and including `last`.
    fn run_to(&mut self, last: i64, mut f: impl FnMut(i64) -> Inputs) {
        while self.next <= last {
            let i = f(self.next);
            self.step(i);
        }
    }

    fn o(&self, e: i64) -> Outputs {
        self.outs[(e - self.first) as usize]
    }

    fn col<T>(&self, edges: std::ops::RangeInclusive<i64>, f: impl Fn(&Outputs) -> T) -> Vec<T> {
        edges.map(|e| f(&self.o(e))).collect()
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Reset
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn reset_state_and_synchronous_reset() {
    let g = Golden::new();
    assert_eq!(g.outputs(), reset_outputs());
    assert_eq!(g.depths(), (4, 4, 16));
    assert_eq!(g.position(), (U18F14::ZERO, U18F14::ZERO));

    // Build up state everywhere: a delay, errors, a running task, a queued task, a result and pixels.
    let mut s = Sim::new(0);
    s.step(write(REG_DELAY, 3));
    s.step(write(0xb, 0)); // CFGERR (reserved)
    let t = HwTask { mode: MODE_TRACK | MODE_IMAGE, ..task(500.0, 1.0, 8, 0, 0) };
    s.run_to(20, |e| if e < 6 { push(&t) } else { base() });
    let o = s.o(20);
    assert!(o.busy == 1 && o.err != 0 && o.delay == 3 && o.pix_valid == 1 && o.dac_x != 0, "{o:?}");

    // A reset edge wins over every other input, a register write and a task included.
    let r = Inputs { rst: 1, reg_we: 1, reg_addr: REG_DELAY, reg_wdata: 5, res_ready: 1, pix_ready: 1, ..push(&t) };
    assert_eq!(s.step(r), reset_outputs());
    assert_eq!(s.g.position(), (U18F14::ZERO, U18F14::ZERO));

    // Afterwards it behaves exactly like a fresh core.
    let mut fresh = Golden::new();
    for e in 0..60i64 {
        let i = if e < 3 { push(&t) } else { Inputs { adc: 100 + e as u16, pix_ready: 1, ..base() } };
        assert_eq!(s.step(i), fresh.step(&i), "edge {e} after reset");
    }
}

#[test]
fn inputs_are_masked_to_port_widths() {
    // task_n = 0x8002 is N = 2 on a 15-bit port; adc bits above 14 are ignored; reg_addr 0x10 is DELAY.
    let t = HwTask { n: 0x8002, x: pos(10.0) | 0xf000_0000, ..task(10.0, 1.0, 2, 0, 0) };
    let mut s = Sim::new(-2);
    s.step(Inputs { reg_we: 1, reg_addr: 0x10, reg_wdata: 1, ..base() });
    assert_eq!(s.o(-2).delay, 1);
    s.step(push(&t));
    // Samples in the register after 0 and 1, on the DAC after 3 and 4, captured at 5 and 6 (D = 1); last pixel
    // f = 6, record at 10.
    s.run_to(11, |e| Inputs { adc: 0xc000 | (100 + e as u16), ..base() });
    assert_eq!(s.o(3).dac_x, 10);
    assert_eq!(s.o(4).dac_x, 11);
    assert_eq!(s.o(9).res_valid, 0);
    let r = ResultRecord::from_outputs(&s.o(10)).expect("record at f+4 = 10");
    assert_eq!((r.count, r.pmin, r.pmax, r.flags), (2, 105, 106, 0));
    assert_eq!(s.g.cnt, [0; 5]);
}

// ---------------------------------------------------------------------------------------------------------------
// SPEC section 10: timing diagrams
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn diagram_jump_settle_stepping_final_step() {
    // S = (100.75, 200.25), d = (+1.5, -0.5), s = 2, N = 3, A = 1, popped at edge 0.
    let t = HwTask { y: pos(200.25), dy: inc(-0.5), ..task(100.75, 1.5, 3, 0, 2) };
    let mut s = Sim::new(-1);
    s.step(push(&t));
    assert_eq!((s.o(-1).busy, s.o(-1).task_ready, s.o(-1).dac_x), (1, 1, 0));
    s.run_to(15, |_| base());
    // register:    0    1    2(s0) 3(s1)  4(s2)  5(E)   6(E)
    // DAC edge:    3    4    5     6      7      8      9
    // x:        100.75 100.75 100.75 102.25 103.75 105.25 105.25
    // y:        200.25 200.25 200.25 199.75 199.25 198.75 198.75
    assert_eq!(s.col(0..=9, |o| o.dac_x), [0, 0, 0, 100, 100, 100, 102, 103, 105, 105]);
    assert_eq!(s.col(0..=9, |o| o.dac_y), [0, 0, 0, 200, 200, 200, 199, 199, 198, 198]);
    assert_eq!(s.g.position(), (U18F14::from_num(105.25), U18F14::from_num(198.75)));
    // Last sample on the DAC after 7, captured at 8 (D = 0) = f; record and line completion at f+4 = 12.
    assert_eq!(s.col(-1..=12, |o| o.busy), [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0]);
    assert_eq!(s.col(10..=13, |o| o.res_valid), [0, 0, 1, 1]);
    assert_eq!(s.o(15), Outputs { res_valid: 1, res_count: 3, res_id: 0, ..s.o(15) });
}

#[test]
fn diagram_delayed_sampling_and_result_at_f_plus_4() {
    // D = 2; TRACK, s = 0, N = 2, A = 1, T = 100, popped at edge 0.
    let t = HwTask { thresh: 100, id: 0x5a, ..task(300.0, 2.0, 2, 0, 0) };
    let mut s = Sim::new(-2);
    s.step(write(REG_DELAY, 2));
    s.step(push(&t));
    // s0 on the DAC after 3: a0 = adc before edge 6 (3+1+D), a1 = adc before edge 7; every other edge carries a
    // different code.
    s.run_to(15, |e| match e {
        6 => Inputs { adc: 500, ..base() },
        7 => Inputs { adc: 1234, ..base() },
        _ => Inputs { adc: 7000 + e as u16, ..base() },
    });
    assert_eq!(s.o(-2).delay, 2);
    // s0 s1 E E from edge 3.
    assert_eq!(s.col(0..=6, |o| o.dac_x), [0, 0, 0, 300, 302, 304, 304]);
    // p0 = 500, p1 = 1234; t = 400, 1134; sv = 1534; sw = 0*400 + 1*1134; both above T. f = 7, record at 11.
    assert_eq!(s.col(9..=12, |o| o.res_valid), [0, 0, 1, 1]);
    assert_eq!(s.o(10), Outputs { res_valid: 0, ..reset_outputs_with(&s.o(10)) });
    let r = ResultRecord::from_outputs(&s.o(11)).unwrap();
    assert_eq!(
        r,
        ResultRecord {
            id: 0x5a,
            sw: 1134,
            sv: 1534,
            pmin: 500,
            pmax: 1234,
            count: 2,
            nabove: 2,
            flags: 0,
            ..Default::default()
        }
    );
}

/// The outputs `o` with every res_*/pix_* field zero (what an empty FIFO must show).
fn reset_outputs_with(o: &Outputs) -> Outputs {
    Outputs {
        res_sw: 0,
        res_sv: 0,
        res_pmin: 0,
        res_pmax: 0,
        res_count: 0,
        res_nabove: 0,
        res_id: 0,
        res_flags: 0,
        res_valid: 0,
        pix_value: 0,
        pix_index: 0,
        pix_id: 0,
        pix_last: 0,
        pix_valid: 0,
        ..*o
    }
}

/// Whether the res_* fields are 0 when res_valid is 0 and the pix_* fields when pix_valid is 0.
fn empty_fifos_show_zeros(o: &Outputs) -> bool {
    let z = reset_outputs_with(o);
    (o.res_valid == 1
        || (o.res_sw, o.res_sv, o.res_pmin, o.res_pmax, o.res_count, o.res_nabove, o.res_id, o.res_flags)
            == (z.res_sw, z.res_sv, z.res_pmin, z.res_pmax, z.res_count, z.res_nabove, z.res_id, z.res_flags))
        && (o.pix_valid == 1 || (o.pix_value, o.pix_index, o.pix_id, o.pix_last) == (0, 0, 0, 0))
}

#[test]
fn diagram_averaging() {
    // A = 2, N = 2, D = 0, IMAGE|TRACK, T = 8, popped at edge 0: samples in the register after 0..3, on the DAC
    // after 3..6, captured at 4..7.
    let t = HwTask { mode: MODE_TRACK | MODE_IMAGE, thresh: 8, id: 3, ..task(50.0, 0.25, 2, 1, 0) };
    let mut s = Sim::new(-1);
    s.step(push(&t));
    let adc = [10u16, 13, 7, 8]; // p0 = floor(23/2) = 11, p1 = floor(15/2) = 7
    s.run_to(15, |e| Inputs {
        adc: if (4..=7).contains(&e) { adc[e as usize - 4] } else { 3000 },
        pix_ready: (e == 9 || e == 10) as u8,
        ..base()
    });
    // dac: s0 50.0, s1 50.25, s2 50.5, s3 50.75, E 51.0 from edge 3
    assert_eq!(s.col(0..=8, |o| o.dac_x), [0, 0, 0, 50, 50, 50, 50, 51, 51]);
    // p0 complete at 5, pushed at 6; p1 complete at 7, pushed at 8; pops at 9 and 10.
    assert_eq!(s.col(4..=11, |o| o.pix_valid), [0, 0, 1, 1, 1, 1, 0, 0]);
    let p0 = Pixel { value: 11, index: 0, id: 3, last: false };
    let p1 = Pixel { value: 7, index: 1, id: 3, last: true };
    assert_eq!(Pixel::from_outputs(&s.o(6)), Some(p0));
    assert_eq!(Pixel::from_outputs(&s.o(8)), Some(p0), "head stays until popped");
    assert_eq!(Pixel::from_outputs(&s.o(9)), Some(p1));
    assert_eq!((s.o(10).pix_value, s.o(10).pix_index, s.o(10).pix_id, s.o(10).pix_last), (0, 0, 0, 0));
    // Record at f+4 = 11: t(11) = 3, t(7) = 0; sv = 3, sw = 0*3 + 1*0 = 0; nabove = 1 (7 is not > 8).
    assert_eq!(s.o(10).res_valid, 0);
    let r = ResultRecord::from_outputs(&s.o(11)).unwrap();
    assert_eq!(
        r,
        ResultRecord { id: 3, sw: 0, sv: 3, pmin: 7, pmax: 11, count: 2, nabove: 1, flags: 0, ..Default::default() }
    );
}

#[test]
fn diagram_back_to_back_non_continue() {
    // A: x = 1000, d = +2, N = 3, mode 0, popped at 0 (samples after 0, 1, 2; L = 2).
    // B: x = 5000, d = +1, N = 2, settle 1, pushed at 0, popped at L+1 = 3: jump replaces A's final step.
    let a = HwTask { mode: 0, ..task(1000.0, 2.0, 3, 0, 0) };
    let b = task(5000.0, 1.0, 2, 0, 1);
    let mut s = Sim::new(-1);
    s.step(push(&a));
    s.step(push(&b));
    s.run_to(20, |_| base());
    // register: 0(A:s0) 1(A:s1) 2(A:s2) 3(B:S) 4(B:s0) 5(B:s1) 6(E) 7; on the DAC 3 edges later.
    assert_eq!(s.col(0..=10, |o| o.dac_x), [0, 0, 0, 1000, 1002, 1004, 5000, 5000, 5001, 5002, 5002]);
    assert!(s.col(0..=20, |o| o.dac_x).iter().all(|&x| x != 1006), "A's final step is never taken");
    // Only B (TRACK) gives a record: last sample on the DAC after 8, f = 9, record at 13.
    assert_eq!(s.col(12..=14, |o| o.res_valid), [0, 1, 1]);
    assert_eq!(s.o(14).res_count, 2);
}

#[test]
fn diagram_back_to_back_continue() {
    // A as above; C continue, d = -3, N = 2: C:s0 = A's final step P_A(3) = 1006, shown after L+1 = 3.
    let a = task(1000.0, 2.0, 3, 0, 0);
    let c = cont(-3.0, 2, 0);
    let mut s = Sim::new(-1);
    s.step(push(&a));
    s.step(push(&c));
    s.run_to(20, |_| base());
    // register: 0  1  2  3(C:s0) 4(C:s1) 5(E)  6; on the DAC 3 edges later.
    assert_eq!(s.col(3..=9, |o| o.dac_x), [1000, 1002, 1004, 1006, 1003, 1000, 1000]);
    assert_eq!(s.col(3..=9, |o| o.dac_y), [1000; 7], "the continue task's y field is ignored");
    // A: on the DAC until 5, f = 6, record at 10; C: last sample on the DAC after 7, f = 8, record at 12 (no idle
    // cycle between).
    assert_eq!(s.col(9..=12, |o| o.res_valid), [0, 1, 1, 1]);
    assert_eq!(s.o(12).busy, 0);
    assert_eq!(s.o(11).busy, 1);
}

#[test]
fn continue_task_from_idle_starts_at_the_resting_position() {
    // A: x = 200, d = +0.5, N = 1: s0 in the register after 0, E = 200.5 after 1, IDLE.
    // C: pushed at 3, popped at 4 while IDLE: C:s0 = 200.5 (no step) after 4, s1 = 201.25 after 5, E = 202.0
    // after 6; on the DAC after 7, 8, 9.
    let a = task(200.0, 0.5, 1, 0, 0);
    let c = HwTask { thresh: 10, ..cont(0.75, 2, 0) };
    let mut s = Sim::new(-1);
    s.step(push(&a));
    s.run_to(2, |_| base());
    assert_eq!(s.g.position().0, U18F14::from_num(200.5));
    s.step(push(&c)); // edge 3
    s.step(Inputs { adc: 9, ..base() }); // edge 4: C popped (A: captured at 4 = f, its record comes at 8)
    assert_eq!(s.g.position().0, U18F14::from_num(200.5), "sample 0 of a continue task from IDLE: no step");
    s.step(base()); // edge 5
    assert_eq!(s.g.position().0, U18F14::from_num(201.25));
    s.step(base()); // edge 6
    assert_eq!(s.g.position().0, U18F14::from_num(202.0));
    // Edge 8 captures C:s0 (on the DAC after 7), edge 9 C:s1: f = 9. A's record (at 8) is popped at 9.
    s.run_to(15, |e| Inputs {
        adc: match e {
            8 => 30,
            9 => 40,
            _ => 9,
        },
        res_ready: (e >= 9) as u8,
        ..base()
    });
    assert_eq!(s.col(3..=9, |o| o.dac_x), [200, 200, 200, 200, 200, 201, 202]);
    // A's record at 8 (popped at 9), C's at f+4 = 13: p = 30, 40; t = 20, 30; sv = 50, sw = 0*20 + 1*30.
    assert_eq!(s.col(8..=13, |o| o.res_valid), [1, 0, 0, 0, 0, 1]);
    let r = ResultRecord::from_outputs(&s.o(13)).unwrap();
    assert_eq!((r.count, r.sv, r.sw, r.pmin, r.pmax, r.nabove), (2, 50, 30, 30, 40, 2));
}

#[test]
fn diagram_result_backpressure_releases_at_e_plus_1() {
    // Nine TRACK tasks N = 1 at x = 1000*i; T_i (i = 1..=8) is offered at edge i-1; T9 is held valid at edges
    // 8..=14. res_ready = 0 except a single pop at edge 12, then 1 from edge 30.
    let t = |i: u16| HwTask { id: i as u8, ..task(1000.0 * i as f64, 0.5, 1, 0, 0) };
    let mut s = Sim::new(0);
    s.run_to(60, |e| {
        let mut i = match e {
            0..=7 => push(&t(e as u16 + 1)),
            8..=14 => push(&t(9)),
            _ => base(),
        };
        i.res_ready = (e == 12 || e >= 30) as u8;
        i
    });
    // T1..T4 popped at 1..4 (the DAC shows x_i after edge i+3). At 5 pending = 4: T5 waits, T4 takes its final
    // step.
    assert_eq!(s.col(3..=8, |o| o.dac_x), [0, 1000, 2000, 3000, 4000, 4000]);
    // Records of T1..T4 pushed at f+4 = 9..12 (f = pop+3+1).
    assert_eq!(s.col(8..=12, |o| o.res_valid), [0, 1, 1, 1, 1]);
    // Task FIFO: T5 pushed at 4, T6 at 5, T7 at 6, T8 at 7 -> full after edge 7.
    assert_eq!(s.col(4..=7, |o| o.task_ready), [1, 1, 1, 0]);
    assert!(s.col(7..=12, |o| o.task_ready).iter().all(|&r| r == 0));
    // Engine IDLE at T4's end point until the pop at edge 12 makes a credit (T4's record enters the FIFO at the
    // same edge: before edge 13 pending 0 + res_count 3); T5 is popped at 13, on the DAC after 16.
    assert!(s.col(8..=15, |o| o.dac_x).iter().all(|&x| x == 4000));
    assert_eq!(s.o(16).dac_x, 5000);
    assert_eq!((s.o(11).res_id, s.o(12).res_id), (1, 2));
    // T5 popped at 13 frees a FIFO entry: ready after 13, T9 pushed at 14 (once), full again after 14.
    assert_eq!(s.col(13..=15, |o| o.task_ready), [1, 0, 0]);
    // T5's credit makes pending + res_count = 4 again: T6 waits until results are consumed (pop at 30, T6 popped
    // at 31, on the DAC after 34).
    assert!(s.col(16..=33, |o| o.dac_x).iter().all(|&x| x == 5000));
    assert_eq!(s.o(34).dac_x, 6000);
    // Everything is eventually executed, each record exactly once, in order: the records popped are the heads
    // shown before each edge with res_ready = 1 (edge 12 and 30..).
    let popped: Vec<u8> = std::iter::once(12)
        .chain(30..=60)
        .filter_map(|e| ResultRecord::from_outputs(&s.o(e - 1)).map(|r| r.id))
        .collect();
    assert_eq!(popped, (1..=9).collect::<Vec<u8>>());
    assert_eq!(s.o(60).busy, 0);
}

#[test]
fn credit_check_applies_only_to_track_tasks() {
    // T1..T4 TRACK N = 1 popped at 1..4 take all four credits; T5 (IMAGE only, x = 5000) at the head at edge 5
    // is popped anyway (its jump replaces T4's final step); T6 (TRACK) then waits for ever (res_ready = 0).
    let t = |i: u16| HwTask { id: i as u8, ..task(1000.0 * i as f64, 0.5, 1, 0, 0) };
    let t5 = HwTask { mode: MODE_IMAGE, ..t(5) };
    let mut s = Sim::new(0);
    s.run_to(43, |e| match e {
        0..=3 => push(&t(e as u16 + 1)),
        4 => push(&t5),
        5 => push(&t(6)),
        _ => base(),
    });
    assert_eq!(s.col(4..=9, |o| o.dac_x), [1000, 2000, 3000, 4000, 5000, 5000]);
    assert!(s.col(9..=43, |o| o.dac_x).iter().all(|&x| x == 5000), "T6 must not be popped");
    assert_eq!(s.o(40).res_valid, 1);
    assert_eq!(s.o(40).busy, 1);
    assert_eq!(s.o(40).task_ready, 1);
}

#[test]
fn single_pixel_line() {
    // N = 1, A = 1, TRACK|IMAGE, T = 50, D = 0, popped at 0: s0 in the register after 0, on the DAC after 3,
    // captured at 4 = f.
    let t = HwTask { mode: MODE_TRACK | MODE_IMAGE, thresh: 50, id: 9, ..task(77.0, 3.0, 1, 0, 0) };
    let mut s = Sim::new(-1);
    s.step(push(&t));
    s.run_to(11, |e| Inputs { adc: if e == 4 { 80 } else { 16383 }, ..base() });
    assert_eq!(s.col(2..=5, |o| o.dac_x), [0, 77, 80, 80]);
    // Pixel pushed at f+1 = 5; record at f+4 = 8: sw = 0*30, sv = 30, one pixel above.
    assert_eq!(s.col(4..=6, |o| o.pix_valid), [0, 1, 1]);
    assert_eq!(Pixel::from_outputs(&s.o(5)), Some(Pixel { value: 80, index: 0, id: 9, last: true }));
    assert_eq!(s.col(7..=8, |o| o.res_valid), [0, 1]);
    let r = ResultRecord::from_outputs(&s.o(8)).unwrap();
    assert_eq!(
        r,
        ResultRecord { id: 9, sw: 0, sv: 30, pmin: 80, pmax: 80, count: 1, nabove: 1, flags: 0, ..Default::default() }
    );
    assert_eq!(s.col(7..=8, |o| o.busy), [1, 0]);
}

#[test]
fn hand_computed_line_statistics() {
    // N = 5, A = 2, T = 100, D = 1, settle 3, TRACK|IMAGE, popped at 0. Sample k is in the register after edge
    // 3+k, on the DAC after 6+k and captured at 6+k+1+D = 8+k; pixel i completes at 9+2i, is pushed at 10+2i
    // (pix_ready = 1: popped at 11+2i).
    let t = HwTask { mode: MODE_TRACK | MODE_IMAGE, thresh: 100, id: 0xc3, ..task(2000.0, 0.5, 5, 1, 3) };
    let codes = [99u16, 100, 100, 100, 300, 303, 16383, 16381, 150, 151];
    let mut s = Sim::new(-2);
    s.step(write(REG_DELAY, 1));
    s.step(push(&t));
    s.run_to(27, |e| Inputs {
        adc: if (8..=17).contains(&e) { codes[e as usize - 8] } else { 5000 },
        pix_ready: 1,
        ..base()
    });
    // Pixels: 199/2 = 99, 200/2 = 100, 603/2 = 301, 32764/2 = 16382, 301/2 = 150.
    // t(p): 0, 0 (p == T), 201, 16282, 50.  nabove: 301, 16382, 150 -> 3 (100 is not > 100).
    // sv = 201 + 16282 + 50 = 16533;  sw = 2*201 + 3*16282 + 4*50 = 402 + 48846 + 200 = 49448.
    let px = [99u16, 100, 301, 16382, 150];
    for e in 0..=27 {
        let want = (0..5).find(|&i| e == 10 + 2 * i as i64).map(|i| Pixel {
            value: px[i],
            index: i as u16,
            id: 0xc3,
            last: i == 4,
        });
        assert_eq!(Pixel::from_outputs(&s.o(e)), want, "pixel after edge {e}");
    }
    // DAC: 0 (reset pipeline) after 0..2, settle at 2000 after 3..5, then 2000 + 0.5k after 6+k, final step 2005
    // after 16.
    assert_eq!(s.col(0..=2, |o| o.dac_x), [0, 0, 0]);
    assert_eq!(
        s.col(3..=17, |o| o.dac_x),
        [2000, 2000, 2000, 2000, 2000, 2001, 2001, 2002, 2002, 2003, 2003, 2004, 2004, 2005, 2005]
    );
    // Last pixel f = 17, record at 21 (RAIL: a code 16383 was captured).
    assert_eq!(s.col(20..=21, |o| o.res_valid), [0, 1]);
    let r = ResultRecord::from_outputs(&s.o(21)).unwrap();
    assert_eq!(
        r,
        ResultRecord {
            id: 0xc3,
            sw: 49448,
            sv: 16533,
            pmin: 99,
            pmax: 16382,
            count: 5,
            nabove: 3,
            flags: RFLAG_RAIL,
            ..Default::default()
        }
    );
    assert_eq!(s.col(20..=21, |o| o.busy), [1, 0]);
}

#[test]
fn rail_flag_on_code_zero() {
    // N = 2, A = 2: one sample captured as 0 within an otherwise ordinary pixel flags RAIL.
    let t = task(10.0, 1.0, 2, 1, 0);
    let mut s = Sim::new(-1);
    s.step(push(&t));
    s.run_to(15, |e| Inputs { adc: if e == 5 { 0 } else { 400 }, ..base() });
    // Captured at 4..7; p0 = (400+0)/2 = 200, p1 = 400; f = 7, record at 11.
    assert_eq!(s.o(10).res_valid, 0);
    let r = ResultRecord::from_outputs(&s.o(11)).unwrap();
    assert_eq!((r.pmin, r.pmax, r.flags, r.sv, r.sw), (200, 400, RFLAG_RAIL, 600, 400));
}

// ---------------------------------------------------------------------------------------------------------------
// Saturation
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn saturation_at_zero_counts_per_step_and_flags_the_record() {
    // x = 1.5, d = -1, N = 4, popped at 0: 1.5, 0.5, -0.5 -> 0 (SAT), 0-1 -> 0 (SAT); final step 0-1 -> 0 (SAT).
    // SAT is an event of the step (the beam engine's timing, not the DAC's).
    let t = task(1.5, -1.0, 4, 0, 0);
    let mut s = Sim::new(-1);
    s.step(push(&t));
    s.run_to(13, |_| base());
    assert_eq!(s.col(3..=7, |o| o.dac_x), [1, 0, 0, 0, 0]);
    assert_eq!(s.col(0..=5, |o| o.cnt_sat), [0, 0, 1, 2, 3, 3]);
    assert_eq!(s.col(0..=2, |o| o.err), [0, 0, ERR_SAT]);
    assert_eq!(s.g.position().0, U18F14::ZERO);
    // Last sample on the DAC after 6, f = 7, record at 11 with SAT (and no XFSAT: the identity never clamps).
    assert_eq!(s.o(10).res_valid, 0);
    assert_eq!(ResultRecord::from_outputs(&s.o(11)).unwrap().flags, RFLAG_SAT);
    assert_eq!(s.o(13).cnt_xfsat, 0);
}

#[test]
fn saturation_at_the_top_in_both_axes_counts_once() {
    // (16383.5, 16383.75) + (0.5, 0.5): both axes clamp to 2^28-1 at edge 1 (one event), again at the final step.
    let t = HwTask { y: pos(16383.75), dy: inc(0.5), ..task(16383.5, 0.5, 2, 0, 0) };
    let mut s = Sim::new(-1);
    s.step(push(&t));
    s.step(base());
    s.step(base());
    let max = U18F14::from_bits(POS_MAX_RAW);
    assert_eq!(s.g.position(), (max, max));
    s.run_to(11, |_| base());
    assert_eq!(s.col(0..=3, |o| o.cnt_sat), [0, 1, 2, 2]);
    assert_eq!(s.col(3..=5, |o| (o.dac_x, o.dac_y)), [(16383, 16383); 3]);
    assert_eq!(s.o(2).err, ERR_SAT);
    // Last sample on the DAC after 4, f = 5, record at 9 with SAT. 16383.99993896 passes the identity transform
    // as 16383: no XFSAT.
    assert_eq!(s.o(8).res_valid, 0);
    assert_eq!(ResultRecord::from_outputs(&s.o(9)).unwrap().flags, RFLAG_SAT);
    assert_eq!(s.o(11).cnt_xfsat, 0);
}

#[test]
fn exact_range_ends_do_not_saturate() {
    // Bottom: 10 - 4*2.5 = 0.0 exactly. Top: (2^28-1 - 2000) + 2*1000 = 2^28-1 exactly.
    let lo = task(10.0, -2.5, 4, 0, 0);
    let hi = HwTask { x: POS_MAX_RAW - 2000, dx: 1000, ..task(0.0, 0.0, 2, 0, 0) };
    let mut s = Sim::new(-1);
    s.step(push(&lo));
    s.run_to(10, |_| base());
    assert_eq!(s.g.position().0, U18F14::ZERO);
    s.step(push(&hi));
    s.run_to(20, |_| base());
    assert_eq!(s.g.position().0.to_bits(), POS_MAX_RAW);
    assert_eq!((s.o(20).cnt_sat, s.o(20).err), (0, 0));
    assert!(s.col(0..=20, |o| o.res_flags & RFLAG_SAT).iter().all(|&f| f == 0));
}

#[test]
fn saturating_final_step_followed_by_nothing_flags_no_record() {
    // 9, 6.5, 4, 1.5; final step -1 -> 0 at edge 4: counted, but not a sample of any line.
    let t = task(9.0, -2.5, 4, 0, 0);
    let mut s = Sim::new(-1);
    s.step(push(&t));
    s.run_to(13, |_| base());
    assert_eq!(s.col(3..=7, |o| o.dac_x), [9, 6, 4, 1, 0]);
    assert_eq!(s.col(3..=4, |o| o.cnt_sat), [0, 1]);
    assert_eq!(s.o(4).err, ERR_SAT);
    assert_eq!(s.o(10).res_valid, 0);
    assert_eq!(ResultRecord::from_outputs(&s.o(11)).unwrap().flags, 0); // f = 7, record at 11
}

#[test]
fn saturating_final_step_into_a_continue_task_flags_the_continue_record() {
    // A (id 1) as above; C (id 2) continue d = +1, N = 2 popped at 4: C:s0 = sat(1.5 - 2.5) = 0, C:s1 = 1.
    let a = HwTask { id: 1, ..task(9.0, -2.5, 4, 0, 0) };
    let c = HwTask { id: 2, ..cont(1.0, 2, 0) };
    let mut s = Sim::new(-1);
    s.step(push(&a));
    s.step(push(&c));
    s.run_to(17, |e| Inputs { res_ready: (e == 14) as u8, ..base() });
    assert_eq!(s.col(6..=9, |o| o.dac_x), [1, 0, 1, 2]);
    assert_eq!(s.col(3..=6, |o| o.cnt_sat), [0, 1, 1, 1]);
    // A: f = 7, record at 11, no SAT (its samples never saturated). C: f = 9, record at 13, SAT.
    assert_eq!(s.col(10..=12, |o| o.res_valid), [0, 1, 1]);
    let ra = ResultRecord::from_outputs(&s.o(13)).unwrap();
    assert_eq!((ra.id, ra.flags), (1, 0));
    let rc = ResultRecord::from_outputs(&s.o(14)).unwrap();
    assert_eq!((rc.id, rc.flags), (2, RFLAG_SAT));
}

#[test]
fn final_step_replaced_by_a_jump_cannot_saturate() {
    let a = task(9.0, -2.5, 4, 0, 0);
    let b = task(100.0, 1.0, 1, 0, 0);
    let mut s = Sim::new(-1);
    s.step(push(&a));
    s.step(push(&b));
    s.run_to(15, |_| base());
    assert_eq!(s.col(6..=8, |o| o.dac_x), [1, 100, 101]);
    assert!(s.col(0..=15, |o| o.cnt_sat).iter().all(|&c| c == 0));
    assert_eq!(s.o(15).err, 0);
}

// ---------------------------------------------------------------------------------------------------------------
// Invalid tasks
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn invalid_tasks_are_popped_counted_and_not_executed() {
    let bad = [
        HwTask { n: 0, mode: MODE_TRACK | MODE_IMAGE, ..task(5000.0, 1.0, 1, 0, 0) },
        HwTask { n: 16385, mode: MODE_TRACK | MODE_IMAGE, ..task(5000.0, 1.0, 1, 0, 0) },
        HwTask { avg: 15, mode: MODE_TRACK | MODE_IMAGE, ..task(5000.0, 1.0, 1, 0, 0) },
    ];
    let mut s = Sim::new(-1);
    s.run_to(30, |e| if e <= 1 { push(&bad[(e + 1) as usize]) } else { base() });
    assert_eq!(s.col(-1..=3, |o| o.cnt_badtask), [0, 1, 2, 3, 3]);
    assert_eq!(s.col(-1..=0, |o| o.err), [0, ERR_BADTASK]);
    assert_eq!(s.col(-1..=3, |o| o.busy), [1, 1, 1, 0, 0], "no line: busy drops as soon as the FIFO is empty");
    assert!(s.col(-1..=30, |o| (o.dac_x, o.res_valid, o.pix_valid)).iter().all(|&v| v == (0, 0, 0)));

    // The largest legal N and avg are valid.
    let ok = [
        HwTask { n: 16384, mode: 0, ..task(1.0, 0.0, 1, 0, 0) },
        HwTask { avg: 14, mode: 0, ..task(1.0, 0.0, 1, 0, 0) },
    ];
    let mut s = Sim::new(0);
    s.run_to(5, |e| if e < 2 { push(&ok[e as usize]) } else { base() });
    assert_eq!((s.o(5).cnt_badtask, s.o(5).busy, s.o(5).dac_x), (0, 1, 1));
}

#[test]
fn invalid_task_at_line_end_lets_the_final_step_happen() {
    // A: 100 + k, N = 2, popped at 0 (L = 1). The invalid task is popped at L+1 = 2: A's final step (102) is
    // taken and the engine is IDLE after 2, so B (pushed at 1) is popped at 3.
    let a = task(100.0, 1.0, 2, 0, 0);
    let bad = HwTask { n: 0, cont: true, ..task(7000.0, 1.0, 1, 0, 0) };
    let b = task(3000.0, 1.0, 1, 0, 0);
    let mut s = Sim::new(-1);
    s.step(push(&a));
    s.step(push(&bad));
    s.step(push(&b));
    s.run_to(9, |_| base());
    assert_eq!(s.col(3..=7, |o| o.dac_x), [100, 101, 102, 3000, 3001]);
    assert_eq!(s.col(1..=2, |o| o.cnt_badtask), [0, 1]);
}

#[test]
fn invalid_track_task_waits_for_a_credit_but_takes_none() {
    // SPEC section 4 (an invalid TRACK task takes no credit). T1..T4 TRACK take the credits (records at 9..12); T5 invalid with TRACK waits at the head;
    // the result pop at edge 12 gives a credit, T5 is popped at 13 (BADTASK), and since it took no credit T6
    // (TRACK, x = 6000) is popped at 14 (pending 0 + res_count 3 < 4), on the DAC after 17.
    let t = |i: u16| HwTask { id: i as u8, ..task(1000.0 * i as f64, 0.5, 1, 0, 0) };
    let t5 = HwTask { n: 0, ..t(5) };
    let mut s = Sim::new(0);
    s.run_to(20, |e| {
        let mut i = match e {
            0..=3 => push(&t(e as u16 + 1)),
            4 => push(&t5),
            5 => push(&t(6)),
            _ => base(),
        };
        i.res_ready = (e == 12) as u8;
        i
    });
    assert_eq!(s.col(11..=14, |o| o.cnt_badtask), [0, 0, 1, 1]);
    assert_eq!(s.col(15..=18, |o| o.dac_x), [4000, 4000, 6000, 6000]);
}

// ---------------------------------------------------------------------------------------------------------------
// Registers, flags, counters
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn delay_register_write_rules() {
    let mut s = Sim::new(0);
    s.step(write(REG_DELAY, 64)); // 0: refused
    s.step(write(REG_DELAY, 0x100)); // 1: refused (SPEC section 8: the whole wdata must be < 64)
    s.step(write(REG_DELAY, 63)); // 2: accepted
    s.step(write(REG_DELAY, 0)); // 3: accepted
    assert_eq!(s.col(0..=3, |o| o.delay), [0, 0, 63, 0]);
    assert_eq!(s.col(0..=3, |o| o.cnt_cfgerr), [1, 2, 2, 2]);
    assert_eq!(s.o(0).err, ERR_CFGERR);

    // 4: a task push and a DELAY write at the same edge: busy_o was 0 before it, so the write is accepted.
    let t = task(10.0, 1.0, 1, 0, 0);
    s.step(Inputs { reg_we: 1, reg_addr: REG_DELAY, reg_wdata: 5, ..push(&t) });
    assert_eq!((s.o(4).delay, s.o(4).busy, s.o(4).cnt_cfgerr), (5, 1, 2));
    // 5: busy_o was 1: refused, ignored. The task is popped at 5, its sample on the DAC after 8, captured at
    // 8+1+5 = 14 = f, the line is complete at 18.
    s.step(write(REG_DELAY, 9));
    assert_eq!((s.o(5).delay, s.o(5).cnt_cfgerr), (5, 3));
    s.run_to(17, |e| Inputs { adc: if e == 14 { 777 } else { 2000 }, ..base() });
    s.step(write(REG_DELAY, 2)); // 18: busy_o after 17 was 1: refused
    s.step(write(REG_DELAY, 2)); // 19: busy_o after 18 was 0: accepted
    assert_eq!(s.col(17..=19, |o| o.busy), [1, 0, 0]);
    assert_eq!(s.col(17..=19, |o| o.delay), [5, 5, 2]);
    assert_eq!(s.col(17..=19, |o| o.cnt_cfgerr), [3, 4, 4]);
    let r = ResultRecord::from_outputs(&s.o(18)).unwrap();
    assert_eq!(r.pmin, 777, "D = 5 pairs the sample on the DAC after 8 with adc before 14");

    // Reserved addresses (0xB..0xC; 0x2..0xA are the transform registers, 0xD..0xF the refinement unit's) and a
    // bad ERR_CLEAR (bit 5 set: only wdata[4:0] is a field): CFGERR, nothing else changes.
    let before = s.o(19);
    s.step(write(0xb, 1));
    s.step(write(0xc, 0));
    s.step(write(REG_ERR_CLEAR, 0x20 | ERR_CFGERR as u32));
    let after = s.o(22);
    assert_eq!(after, Outputs { cnt_cfgerr: 7, ..before });
}

#[test]
fn err_clear_clears_flags_and_counters_first_then_events() {
    let bad = HwTask { n: 0, ..task(0.0, 0.0, 1, 0, 0) };
    let mut s = Sim::new(0);
    s.step(write(0xc, 0)); // 0: CFGERR
    s.step(write(0xc, 0)); // 1: CFGERR
    s.step(push(&bad)); // 2: pushed
    s.step(push(&bad)); // 3: popped (BADTASK 1), pushed
    s.step(base()); // 4: popped (BADTASK 2)
    assert_eq!((s.o(4).err, s.o(4).cnt_cfgerr, s.o(4).cnt_badtask), (ERR_CFGERR | ERR_BADTASK, 2, 2));
    s.step(write(REG_ERR_CLEAR, 0)); // 5: legal, clears nothing
    assert_eq!(s.o(5), s.o(4));
    s.step(write(REG_ERR_CLEAR, ERR_CFGERR as u32)); // 6
    assert_eq!((s.o(6).err, s.o(6).cnt_cfgerr, s.o(6).cnt_badtask), (ERR_BADTASK, 0, 2));
    // 7: push another invalid task; 8: ERR_CLEAR BADTASK at the edge that pops it: flag 1, counter 1.
    s.step(push(&bad));
    s.step(write(REG_ERR_CLEAR, ERR_BADTASK as u32));
    assert_eq!((s.o(8).err, s.o(8).cnt_badtask), (ERR_BADTASK, 1));
    s.step(write(REG_ERR_CLEAR, 0xf)); // 9
    assert_eq!(s.o(9), reset_outputs());
}

#[test]
fn counters_saturate_at_65535() {
    // CFGERR: one event per edge at edges 0..; after edge 65534 the counter is 65535.
    let mut g = Golden::new();
    for e in 0..65540u32 {
        let o = g.step(&write(0xb, 0));
        assert_eq!(o.cnt_cfgerr as u32, (e + 1).min(65535));
    }
    assert_eq!(g.step(&write(REG_ERR_CLEAR, ERR_CFGERR as u32)).cnt_cfgerr, 0);

    // BADTASK: an invalid task pushed at every edge from 0 is popped at every edge from 1.
    let bad = HwTask { n: 0, ..task(0.0, 0.0, 1, 0, 0) };
    let mut g = Golden::new();
    for e in 0..65540u32 {
        assert_eq!(g.step(&push(&bad)).cnt_badtask as u32, e.min(65535));
    }

    // SAT: x = 0, d = -1, M = 16384*8: every step k -> k+1 (edges 1..M-1) and the final step (edge M) saturates.
    let t = task(0.0, -1.0, 16384, 3, 0);
    let mut g = Golden::new();
    g.step(&push(&t)); // edge -1
    for e in 0..=131075u32 {
        let o = g.step(&base());
        assert_eq!(o.cnt_sat as u32, e.min(131072).min(65535), "edge {e}");
    }

    // PIXDROP: five connected IMAGE lines of 16384 pixels, pix_ready = 0: sample g in the register after edge g,
    // on the DAC after g+3, captured at g+4, pixel pushed at g+5; pixels 0..15 fit, drop c (c = 0, 1, ..) happens
    // at edge 21+c, so after edge e there were e-20 drops.
    let first = HwTask { mode: MODE_IMAGE, ..task(100.0, 0.0, 16384, 0, 0) };
    let next = HwTask { mode: MODE_IMAGE, ..cont(0.0, 16384, 0) };
    let mut g = Golden::new();
    g.step(&push(&first)); // -1
    for e in 0..5 * 16384 + 10 {
        let o = g.step(&if e < 4 { push(&next) } else { base() });
        let drops = (e - 20).clamp(0, 5 * 16384 - 16);
        assert_eq!(o.cnt_pixdrop as i64, drops.min(65535), "edge {e}");
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Pixel FIFO
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn pixel_fifo_overflow_drops_and_a_same_edge_pop_makes_no_room() {
    // N = 20, A = 1, D = 0, IMAGE|TRACK: pixel k is in the register after k, on the DAC after k+3, completes at
    // k+4, is pushed at k+5 if occupancy < 16. pix_ready only at edge 21 (one pop) and from edge 33.
    let t = HwTask { mode: MODE_TRACK | MODE_IMAGE, id: 4, ..task(0.0, 1.0, 20, 0, 0) };
    let mut s = Sim::new(-1);
    s.step(push(&t));
    s.run_to(63, |e| Inputs { pix_ready: (e == 21 || e >= 33) as u8, adc: 100 + e as u16, ..base() });
    // 5..20: pixels 0..15 pushed. 21: pixel 16 dropped (full before the edge; the pop does not help).
    // 22: pixel 17 pushed (15 before). 23, 24: pixels 18, 19 dropped.
    assert_eq!(s.col(19..=25, |o| o.cnt_pixdrop), [0, 0, 1, 1, 2, 3, 3]);
    assert_eq!(s.col(20..=21, |o| o.err), [0, ERR_PIXDROP]);
    // Record at f+4 = 27 (f = 23) with PIXDROP.
    assert_eq!(s.o(26).res_valid, 0);
    assert_eq!(ResultRecord::from_outputs(&s.o(27)).unwrap().flags, RFLAG_PIXDROP);
    // Heads: pixel 0 until the pop at 21, then 1; from 33 one pop per edge: 1..=15, 17, then empty.
    assert_eq!(s.o(20).pix_index, 0);
    let heads: Vec<u16> = (32..=49).filter_map(|e| Pixel::from_outputs(&s.o(e)).map(|p| p.index)).collect();
    let mut want: Vec<u16> = (1..=15).collect();
    want.push(17);
    assert_eq!(heads, want);
    let o = s.o(48);
    assert_eq!((o.pix_valid, o.pix_value, o.pix_index, o.pix_id, o.pix_last), (0, 0, 0, 0, 0));
    // Pixel value = its ADC code: pixel k captured at edge k+4, code 100 + k + 4.
    assert_eq!((s.o(47).pix_index, s.o(47).pix_value, s.o(48).pix_valid), (17, 121, 0));
    assert!(s.col(32..=49, |o| o.pix_last).iter().all(|&l| l == 0), "the last pixel was dropped");
}

#[test]
fn dropping_the_last_pixel_still_flags_the_record() {
    // N = 17: pixels 0..15 fill the FIFO, pixel 16 (last, complete at f = 16+3+1 = 20) is dropped at f+1 = 21,
    // before the record is pushed at f+4 = 24.
    let t = HwTask { mode: MODE_TRACK | MODE_IMAGE, ..task(0.0, 1.0, 17, 0, 0) };
    let mut s = Sim::new(-1);
    s.step(push(&t));
    s.run_to(25, |_| base());
    assert_eq!(s.col(20..=21, |o| o.cnt_pixdrop), [0, 1]);
    assert_eq!(s.col(23..=24, |o| o.res_valid), [0, 1]);
    assert_eq!(s.o(24).res_flags, RFLAG_PIXDROP);
}

// ---------------------------------------------------------------------------------------------------------------
// Modes, depths, busy
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn mode_zero_moves_the_beam_and_emits_nothing() {
    let t = HwTask { mode: 0, ..task(100.0, 1.0, 3, 0, 0) };
    let mut s = Sim::new(-1);
    s.step(push(&t));
    s.run_to(13, |_| Inputs { adc: 0, ..base() });
    assert_eq!(s.col(3..=7, |o| o.dac_x), [100, 101, 102, 103, 103]);
    assert!(s.col(-1..=13, |o| (o.res_valid, o.pix_valid)).iter().all(|&v| v == (0, 0)));
    // Last sample on the DAC after 5, f = 6, line complete at 10 (SPEC sections 4 and 7: a mode-0 line keeps busy_o).
    assert_eq!(s.col(8..=11, |o| o.busy), [1, 1, 0, 0]);
}

#[test]
fn custom_depths() {
    // TASK_DEPTH = 2, RES_DEPTH = 2, PIX_DEPTH = 2.
    let long = HwTask { mode: 0, ..task(10.0, 0.0, 50, 0, 0) };
    let ta = HwTask { id: 1, mode: MODE_TRACK | MODE_IMAGE, ..task(1000.0, 0.5, 3, 0, 0) };
    let tb = HwTask { id: 2, ..task(2000.0, 0.5, 1, 0, 0) };
    let tc = HwTask { id: 3, ..task(3000.0, 0.5, 1, 0, 0) };
    let td = HwTask { id: 4, ..task(4000.0, 0.5, 1, 0, 0) };
    let mut s = Sim::with(Golden::with_depths(2, 2, 2), -1);
    assert_eq!(s.g.depths(), (2, 2, 2));
    s.run_to(83, |e| match e {
        -1 => push(&long),
        0 => push(&ta),
        1 => push(&tb),
        2..=5 => push(&tc), // never accepted: the FIFO is full until edge 50
        54 => push(&td),
        _ => base(),
    });
    assert_eq!(s.col(-1..=1, |o| o.task_ready), [1, 1, 0]);
    assert!(s.col(1..=49, |o| o.task_ready).iter().all(|&r| r == 0));
    // long: samples in the register after 0..49; TA popped at 50 (3 samples, 50..52), TB popped at 53, final
    // step at 54; all on the DAC 3 edges later.
    assert_eq!(s.col(52..=58, |o| o.dac_x), [10, 1000, 1000, 1001, 2000, 2000, 2000]);
    // TA: f = 56 (its 3 pixels pushed at 55, 56, 57: the third is dropped with PIX_DEPTH = 2), record at 60.
    assert_eq!(s.col(56..=57, |o| o.cnt_pixdrop), [0, 1]);
    // TD waits: pending + res_count = 2 = RES_DEPTH from edge 53 on, and nobody pops results.
    assert!(s.col(58..=83, |o| o.dac_x).iter().all(|&x| x == 2000));
    let o = s.o(83);
    assert_eq!((o.res_valid, o.res_id, o.res_flags, o.task_ready), (1, 1, RFLAG_PIXDROP, 1));
    assert!(s.col(0..=83, |o| o.res_id).iter().all(|&id| id != 3), "TC was never accepted");
}

#[test]
#[should_panic(expected = "power of two")]
fn depth_must_be_a_power_of_two() {
    Golden::with_depths(4, 3, 16);
}

#[test]
#[should_panic(expected = "power of two")]
fn depth_must_be_at_most_64() {
    Golden::with_depths(128, 4, 16);
}

// ---------------------------------------------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------------------------------------------

mod props {
    use super::*;
    use proptest::prelude::*;

    /// A legal task whose path, started at `from` (raw x) for a continue task, stays inside the range: the
    /// increment is drawn from the range that keeps the final step (and so, the path being linear, every
    /// sample) inside 0 ..= 2^28-1. Returns the task and its exact raw end point.
    fn legal(from: (i64, i64), r: [u64; 6], cont: bool) -> (HwTask, (i64, i64)) {
        let n = 1 + (r[0] % 64) as u16;
        let avg = (r[1] % 4) as u8;
        let m = (n as i64) << avg;
        let start = if cont {
            from
        } else {
            ((r[2] % (POS_MAX_RAW as u64 + 1)) as i64, (r[3] % (POS_MAX_RAW as u64 + 1)) as i64)
        };
        let pick = |s: i64, r: u64| {
            // d in [ceil(-s/m), floor((MAX-s)/m)], also a legal 28-bit increment.
            let lo = -(s.div_euclid(m)); // ceil(-s/m) = -floor(s/m)
            let lo = lo.max(-(1 << 27));
            let hi = (POS_MAX_RAW as i64 - s).div_euclid(m).min((1 << 27) - 1);
            lo + (r % (hi - lo + 1) as u64) as i64
        };
        let (dx, dy) = (pick(start.0, r[4]), pick(start.1, r[5]));
        let t = HwTask {
            x: if cont { 0 } else { start.0 as u32 },
            y: if cont { 0 } else { start.1 as u32 },
            dx: enc28(dx),
            dy: enc28(dy),
            n,
            avg,
            settle: if cont { 0 } else { (r[0] >> 8) as u16 % 5 },
            thresh: (r[1] >> 8) as u16 & CODE_MAX,
            id: r[2] as u8,
            mode: (r[3] >> 40) as u8 & 3,
            cont,
        };
        (t, (start.0 + m * dx, start.1 + m * dy))
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        /// For random legal task sequences (jumps and continue tasks, any mode, consumers ready), the position
        /// after the last final step equals start + sum of M*d exactly, the DAC shows its integer part, and
        /// nothing saturates.
        #[test]
        fn final_position_is_exact(seeds in prop::collection::vec((any::<[u64; 6]>(), any::<bool>()), 1..5)) {
            let mut tasks = Vec::new();
            let mut at = (0i64, 0i64);
            for (i, (r, c)) in seeds.iter().enumerate() {
                let (t, end) = legal(at, *r, i > 0 && *c);
                tasks.push(t);
                at = end;
            }
            let mut g = Golden::new();
            let mut o = g.outputs();
            let mut next = 0;
            for _ in 0..100_000 {
                let mut i = Inputs { adc: 5000, res_ready: 1, pix_ready: 1, ..Inputs::default() };
                if o.task_ready == 1 && next < tasks.len() {
                    i = i.with_task(&tasks[next]);
                    next += 1;
                }
                o = g.step(&i);
                if next == tasks.len() && o.busy == 0 {
                    break;
                }
            }
            prop_assert_eq!(o.busy, 0);
            let (x, y) = g.position();
            prop_assert_eq!((x.to_bits() as i64, y.to_bits() as i64), at);
            prop_assert_eq!((o.dac_x as i64, o.dac_y as i64), (at.0 >> 14, at.1 >> 14));
            prop_assert_eq!((x.int().to_num::<u16>(), y.int().to_num::<u16>()), (o.dac_x, o.dac_y));
            prop_assert_eq!((o.err, o.cnt_sat), (0, 0));
        }

        /// One task with random N, A, settle, D, threshold, mode and ADC codes: every output after every edge
        /// (DAC path, pixel stream, record, busy) equals what the SPEC's formulas give, computed here directly from
        /// the sample -> ADC pairing (sample k in the register after edge s+k is on the DAC after s+k+3 and is
        /// paired with adc before edge s+k+3+1+D).
        #[test]
        fn one_line_matches_the_spec_formulas(
            n in 1u16..=12, avg in 0u8..=2, settle in 0u16..=3, d in 0u32..=6, thresh in 0u16..=16383,
            // |dx| < 32 LSB and M <= 48: the path stays within 2000 -+ 1536 .. 14000 + 1536, never saturating.
            mode in 0u8..=3, dx in -(1i64 << 19)..(1i64 << 19), x in (2000u32 << 14)..(14000u32 << 14),
            adc in prop::collection::vec(prop_oneof![1 => Just(0u16), 1 => Just(16383u16), 8 => 0u16..=16383], 80),
        ) {
            let t = HwTask { x, y: pos(3.5), dx: enc28(dx), dy: 0, n, avg, settle, thresh, id: 0x77, mode, cont: false };
            let mut s = Sim::new(-1);
            // DELAY write and task push at the same edge (busy_o 0 before it); popped at 0.
            s.step(Inputs { reg_we: 1, reg_addr: REG_DELAY, reg_wdata: d, ..push(&t) });
            s.run_to(79, |e| Inputs { adc: adc[e as usize], res_ready: 1, pix_ready: 1, ..Inputs::default() });

            let (a, m, s0, d) = (1i64 << avg, (n as i64) << avg, settle as i64, d as i64);
            let lat = XF_LATENCY as i64;
            let code = |k: i64| adc[(s0 + k + lat + 1 + d) as usize] as u32;
            let f = |i: i64| s0 + i * a + a - 1 + lat + 1 + d; // completion edge of pixel i
            let p: Vec<u16> = (0..n as i64).map(|i| ((0..a).map(|j| code(i * a + j)).sum::<u32>() >> avg) as u16).collect();
            let tp = |v: u16| if v >= thresh { (v - thresh) as u64 } else { 0 };
            let rec = ResultRecord {
                id: 0x77,
                sw: p.iter().enumerate().map(|(i, &v)| i as u64 * tp(v)).sum(),
                sv: p.iter().map(|&v| tp(v)).sum::<u64>() as u32,
                pmin: *p.iter().min().unwrap(),
                pmax: *p.iter().max().unwrap(),
                count: n,
                nabove: p.iter().filter(|&&v| v > thresh).count() as u16,
                flags: if (0..m).any(|k| code(k) == 0 || code(k) == 16383) { RFLAG_RAIL } else { 0 },
                ..Default::default()
            };
            let done = f(n as i64 - 1) + 4;
            for e in 0..80i64 {
                let o = s.o(e);
                // The DAC shows the register after e-3: 0 before the pop (reset pipeline and position), S while
                // settling, then the samples and the final step.
                let r = e - lat;
                let want_x = if r < 0 { 0 } else if r < s0 { x as i64 } else { x as i64 + (r - s0).min(m) * dx };
                prop_assert_eq!(o.dac_x as i64, want_x >> 14, "dac after edge {}", e);
                let want_pix = (mode & MODE_IMAGE != 0)
                    .then(|| (0..n as i64).find(|&i| f(i) + 1 == e))
                    .flatten()
                    .map(|i| Pixel { value: p[i as usize], index: i as u16, id: 0x77, last: i == n as i64 - 1 });
                prop_assert_eq!(Pixel::from_outputs(&o), want_pix, "pixel after edge {}", e);
                let want_rec = (mode & MODE_TRACK != 0 && e == done).then_some(rec);
                prop_assert_eq!(ResultRecord::from_outputs(&o), want_rec, "record after edge {}", e);
                prop_assert_eq!(o.busy, (e < done) as u8, "busy after edge {}", e);
                prop_assert!(empty_fifos_show_zeros(&o), "empty FIFOs show zeros: {:?}", o);
                prop_assert_eq!((o.err, o.delay), (0, d as u8));
            }
        }

        /// Random raw port values (invalid tasks, saturating paths, random register writes, random consumers,
        /// rare resets): the model never panics and keeps the invariants the spec implies at every edge.
        #[test]
        fn random_stimulus_keeps_invariants(seed in any::<u64>(), depths in 0usize..4) {
            let (td, rd, pd) = [(4, 4, 16), (2, 2, 2), (64, 64, 64), (8, 2, 4)][depths];
            let mut g = Golden::with_depths(td, rd, pd);
            let mut r = seed | 1;
            let mut rnd = move || { r ^= r << 13; r ^= r >> 7; r ^= r << 17; r };
            let mut prev = g.outputs();
            // (position register, active set) after each edge, keyed by the edge count t mod 4.
            let mut regs = [(g.position(), g.xf_active()); 4];
            let (mut t, mut since_reset) = (0usize, 0usize);
            for _ in 0..4000 {
                let a = rnd();
                let b = rnd();
                let n = match a % 8 { 0 => 0, 1 => 16385, 2 => (b % 3000) as u16, _ => 1 + (b % 6) as u16 };
                // Register writes: any address, the transform registers often, with mostly legal data.
                let addr = match (a >> 35) % 8 {
                    0 => (a >> 37) as u8,
                    1..=3 => REG_XF_M00 + ((a >> 37) % 9) as u8,
                    _ => ((a >> 37) % 2) as u8,
                };
                let w = (b >> 7) as u32;
                let wdata = if (a >> 41) % 8 == 0 {
                    w
                } else {
                    match addr & 0xf {
                        REG_XF_M00..=REG_XF_M11 => (((w << 14) as i32) >> 14) as u32,
                        REG_XF_CX | REG_XF_CY => w & POS_MAX_RAW,
                        REG_XF_OX | REG_XF_OY => w as i16 as i32 as u32,
                        REG_XF_COMMIT => 1,
                        // DELAY 0..31; ERR_CLEAR of any of the five flags (SPEC section 8).
                        _ => w % 32,
                    }
                };
                let i = Inputs {
                    rst: (a % 3000 == 7) as u8,
                    task_valid: (a >> 8) as u8 & (a >> 9) as u8 & 1,
                    task_x: (b >> 4) as u32,
                    task_y: (b >> 20) as u32,
                    task_dx: if (a >> 10) & 1 == 1 { (b >> 36) as u32 } else { enc28(((b >> 40) % 2048) as i64 - 1024) },
                    task_dy: (b >> 30) as u32,
                    task_n: n,
                    task_avg: if (a >> 11) % 16 == 0 { 15 } else { ((a >> 15) % 3) as u8 },
                    task_settle: ((a >> 17) % 4) as u16,
                    task_thresh: (b >> 50) as u16,
                    task_id: (a >> 20) as u8,
                    task_mode: (a >> 28) as u8,
                    task_cont: (a >> 30) as u8,
                    reg_we: ((a >> 31) % 16 == 0) as u8,
                    reg_addr: addr,
                    reg_wdata: wdata,
                    adc: (b >> 45) as u16,
                    res_ready: ((a >> 45) % 3 != 0) as u8,
                    pix_ready: ((a >> 47) % 3 != 0) as u8,
                    _pad: [0xff; 2],
                };
                let o = g.step(&i);
                prop_assert_eq!(o, g.outputs());
                // Internal invariants: FIFO occupancies within their depths, the credit never overdrawn.
                prop_assert!(g.tasks.len() <= td && g.res.len() <= rd && g.pix.len() <= pd);
                prop_assert!(g.pending + g.res.len() <= rd);
                prop_assert!(g.open_lines as usize <= 72);
                // Port-level invariants.
                prop_assert!(empty_fifos_show_zeros(&o), "{:?}", o);
                prop_assert_eq!(o.task_ready, (g.tasks.len() < td) as u8);
                prop_assert!(o.busy == 1 || o.task_ready == 1);
                for (b, c) in [o.cnt_sat, o.cnt_pixdrop, o.cnt_badtask, o.cnt_cfgerr, o.cnt_xfsat].into_iter().enumerate() {
                    prop_assert_eq!(o.err >> b & 1 == 1, c != 0, "flag {} and its counter", b);
                }
                let cleared = i.rst == 1 || (i.reg_we == 1 && i.reg_addr & 0xf == REG_ERR_CLEAR);
                if !cleared {
                    prop_assert!(o.cnt_sat >= prev.cnt_sat && o.cnt_pixdrop >= prev.cnt_pixdrop);
                    prop_assert!(o.cnt_badtask >= prev.cnt_badtask && o.cnt_cfgerr >= prev.cnt_cfgerr);
                    prop_assert!(o.err & prev.err == prev.err, "flags are sticky");
                }
                // Section 12: the DAC shows the transform of the register three edges ago with the set active then
                // (0 from the reset pipeline for three edges after a reset), and a clamped code on the DAC is one
                // XFSAT event; a legal ERR_CLEAR with bit 4 set clears the flag and counter first (SPEC section 8).
                t += 1;
                since_reset = if i.rst == 1 { 0 } else { since_reset + 1 };
                regs[t % 4] = (g.position(), g.xf_active());
                let shown = if since_reset < 3 {
                    XfCode::default()
                } else {
                    let (p, set) = regs[(t - 3) % 4];
                    set.apply(p)
                };
                prop_assert_eq!((o.dac_x, o.dac_y), (shown.x, shown.y), "DAC = transform of the register 3 edges ago");
                if i.rst == 0 {
                    let clear_xf = i.reg_we == 1
                        && i.reg_addr & 0xf == REG_ERR_CLEAR
                        && i.reg_wdata >> 5 == 0
                        && i.reg_wdata & ERR_XFSAT as u32 != 0;
                    let (cnt0, err0) = if clear_xf { (0, 0) } else { (prev.cnt_xfsat, prev.err & ERR_XFSAT) };
                    prop_assert_eq!(o.cnt_xfsat, cnt0.saturating_add(shown.clamped as u16));
                    prop_assert_eq!(o.err & ERR_XFSAT, (err0 | if shown.clamped { ERR_XFSAT } else { 0 }) & ERR_XFSAT);
                }
                if i.rst == 1 {
                    prop_assert_eq!(o, reset_outputs());
                }
                prop_assert!(o.delay <= 63 && o.err <= 31 && o.res_flags <= 15 && o.dac_x <= CODE_MAX && o.dac_y <= CODE_MAX);
                prev = o;
            }
        }
    }
}
