//! The readings SPEC 1.3 folded in (they used to be "SPEC READING"s of the golden crate), each driven on the
//! RTL and the golden model in lockstep, with the expectation worked out by hand from the SPEC section named in
//! the test. The lockstep proves both models do the same; the assertions prove that what they do is what the
//! section says.

mod common;

use common::{raw_task, Tb};
use rtl_sim::RtlCore;
use scan_golden::Golden;
use scan_iface::*;
use scan_testbench::source::{FnSource, SequenceSource};
use scan_testbench::{Lockstep, RunInfo};

/// Raw port values, edge by edge, into RTL and golden model in lockstep.
struct Raw {
    ls: Lockstep<RtlCore, Golden>,
}

impl Raw {
    fn new(name: &str) -> Raw {
        let info = RunInfo {
            name: name.into(),
            seed: 0,
            replay: format!("cargo test --release -p scan-testbench --test spec_readings -- {name} --exact"),
        };
        let mut r = Raw { ls: Lockstep::new(RtlCore::new().expect("rtl-sim layout"), Golden::new(), info) };
        r.step(Inputs { rst: 1, ..Inputs::default() });
        r
    }
    fn idle() -> Inputs {
        Inputs { res_ready: 1, pix_ready: 1, adc: 700, ..Inputs::default() }
    }
    fn step(&mut self, i: Inputs) -> Outputs {
        self.ls.step(&i)
    }
    fn write(&mut self, addr: u8, data: u32) -> Outputs {
        self.step(Inputs { reg_we: 1, reg_addr: addr, reg_wdata: data, ..Raw::idle() })
    }
    fn run(&mut self, n: u64) -> Outputs {
        let mut o = self.ls.dut.outputs();
        for _ in 0..n {
            o = self.step(Raw::idle());
        }
        o
    }
    fn finish(mut self) {
        self.ls.finish().assert_clean();
    }
}

fn constant(v: u16) -> SequenceSource {
    SequenceSource::new(vec![v])
}

fn track(x: f64, dx: f64, n: u16) -> HwTask {
    raw_task(x, 100.0, dx, 0.0, n, 0, 0, 0)
}

/// Section 4: an invalid TRACK task must pass the credit check to be popped, but takes no credit.
#[test]
fn invalid_track_task_takes_no_credit() {
    let mut tb = Tb::new("invalid_track_task_takes_no_credit", constant(700));
    tb.c.drv.policy.res_ready_per_mille = 0;
    for x in [1000.0, 2000.0, 3000.0] {
        tb.task(track(x, 0.0, 1));
    }
    tb.task(HwTask { n: 0, ..track(4000.0, 0.0, 1) }); // invalid, TRACK
    tb.task(track(5000.0, 0.0, 1));
    tb.task(track(6000.0, 0.0, 1));
    tb.run(80);
    let o = *tb.out(tb.edge() - 1);
    // Credits: T1..T3 take three, the invalid task passes (3 < 4) and takes none, T5 takes the fourth, T6 waits.
    assert_eq!((o.cnt_badtask, o.res_valid), (1, 1));
    assert_eq!(o.dac_x, 5000, "T5 ran; T6 (6000) waits for a credit");
    assert!(tb.outs.iter().all(|o| o.dac_x != 6000 && o.dac_x != 4000));
    tb.assert_lockstep();
}

/// Section 5: a saturating final step is sample 0 of a continue task popped at L+1 (SAT on the continue line),
/// and flags no line when followed by nothing or by an invalid task; it is counted either way.
#[test]
fn saturating_final_step_flags_the_continue_line_or_none() {
    let mut tb = Tb::new("saturating_final_step_flags_the_continue_line_or_none", constant(700));
    tb.task(track(16383.0, 1.0, 1)); // sample 16383.0, final step 16384.0 -> saturates
    tb.task(HwTask { cont: true, ..track(0.0, 0.0, 1) }); // its sample 0 is that final step
    tb.run(30);
    tb.task(track(16383.0, 1.0, 1)); // the same, followed by an invalid task (popped at L+1)
    tb.task(HwTask { n: 0, ..track(0.0, 0.0, 1) });
    tb.run(30);
    let flags: Vec<u8> = tb.c.drv.log.results.iter().map(|r| r.1.flags).collect();
    assert_eq!(flags, [0, RFLAG_SAT, 0], "records of A, its continue task C, and A2");
    let o = *tb.out(tb.edge() - 1);
    assert_eq!((o.cnt_sat, o.cnt_badtask, o.dac_x), (2, 1, 16383));
    tb.assert_lockstep();
}

/// Sections 4 and 7: a mode-0 task emits nothing but keeps busy_o until its line is complete at f+4.
#[test]
fn mode0_task_keeps_busy_until_its_line_completes() {
    let mut tb = Tb::new("mode0_task_keeps_busy_until_its_line_completes", constant(700));
    tb.task(HwTask { mode: 0, ..track(100.0, 1.0, 4) });
    tb.run(30);
    let j = tb.accepted(0) + 1;
    // Samples held after j..j+3, shown after j+3..j+6, the last captured at f = j+7 (D = 0), complete at j+11.
    assert_eq!(tb.out(j + 10).busy, 1);
    assert_eq!(tb.out(j + 11).busy, 0);
    assert!(tb.outs.iter().all(|o| o.res_valid == 0 && o.pix_valid == 0));
    tb.assert_lockstep();
}

/// Section 6: RAIL looks at every captured code, not at the averaged pixel.
#[test]
fn rail_on_a_middle_sample_of_an_averaged_pixel() {
    // Reset edge 0, task accepted at 1, popped at j = 2; sample k shown after j+3+k, captured at j+4+k (D = 0).
    // Sample 1 of pixel 0 (A = 4) is captured at edge 7: code 0 there, 8000 elsewhere; p0 = 6000.
    let mut tb = Tb::new("rail_on_a_middle_sample", FnSource::new(|e| if e == 7 { 0 } else { 8000 }));
    tb.task(raw_task(100.0, 100.0, 0.0, 0.0, 2, 2, 0, 0));
    tb.run(40);
    assert_eq!(tb.accepted(0) + 1, 2);
    let r = tb.c.drv.log.results[0].1;
    assert_eq!((r.pmin, r.pmax, r.flags), (6000, 8000, RFLAG_RAIL));
    tb.assert_lockstep();
}

/// Section 1: a reset edge ignores register writes (transform shadow writes included) and task pushes.
#[test]
fn reset_edge_ignores_writes_and_tasks() {
    let mut r = Raw::new("reset_edge_ignores_writes_and_tasks");
    let o = r.step(Inputs { rst: 1, reg_we: 1, reg_addr: REG_DELAY, reg_wdata: 5, ..Raw::idle() });
    assert_eq!((o.delay, o.cnt_cfgerr), (0, 0));
    let t = track(500.0, 0.0, 1);
    let o = r.step(Inputs { rst: 1, reg_we: 1, reg_addr: REG_XF_OX, reg_wdata: 100, ..Raw::idle().with_task(&t) });
    assert_eq!((o.busy, o.task_ready, o.cnt_cfgerr), (0, 1, 0));
    r.write(REG_XF_COMMIT, 1); // commits the shadow set: identity if the write at the reset edge was ignored
    let o = r.run(10);
    assert_eq!((o.dac_x, o.busy, o.cnt_cfgerr), (0, 0, 0), "no offset, no task");
    r.finish();
}

/// Section 12: XFSAT counts every edge a clamped code is on the DAC, also for a resting beam; section 8:
/// ERR_CLEAR bit 4 clears it (the clear first, then the edge's event).
#[test]
fn xfsat_counts_every_edge_of_a_clamped_resting_beam() {
    let mut r = Raw::new("xfsat_counts_every_edge_of_a_clamped_resting_beam");
    r.write(REG_XF_OX, (-5i32) as u32); // edge 1
    let o = r.write(REG_XF_COMMIT, 1); // edge 2 = c; position 0 now maps to -5, clamped, on the DAC after c+3
    assert_eq!(o.cnt_xfsat, 0);
    let outs: Vec<Outputs> = (0..6).map(|_| r.step(Raw::idle())).collect(); // edges 3..8
    let cnt: Vec<u16> = outs.iter().map(|o| o.cnt_xfsat).collect();
    assert_eq!(cnt, [0, 0, 1, 2, 3, 4]);
    assert!(outs.iter().all(|o| o.dac_x == 0 && o.busy == 0));
    assert_eq!(outs[5].err & ERR_XFSAT, ERR_XFSAT);
    let o = r.write(REG_ERR_CLEAR, ERR_XFSAT as u32);
    assert_eq!((o.cnt_xfsat, o.err & ERR_XFSAT, o.cnt_cfgerr), (1, ERR_XFSAT, 0), "clear first, then the event");
    r.finish();
}

/// Section 12: the record flag XFSAT only for samples; a clamped final step flags no line unless it is sample 0
/// of a continue task popped at L+1.
#[test]
fn xfsat_record_flag_only_for_samples() {
    let mut tb = Tb::new("xfsat_record_flag_only_for_samples", constant(700));
    tb.reg(REG_XF_OX, 1);
    tb.run(1);
    tb.reg(REG_XF_COMMIT, 1);
    tb.run(5);
    // With o = +1: samples 16381, 16382 show 16382, 16383; the final step 16383.0 maps to 16384, clamped.
    tb.task(track(16381.0, 1.0, 2));
    tb.task(HwTask { cont: true, ..track(0.0, -2.0, 1) }); // C: sample 0 = that final step; final step 16381
    tb.run(30);
    let a = tb.edge();
    tb.task(track(16381.0, 1.0, 2)); // A2: the clamped final step rests on the DAC
    tb.run(30);
    let flags: Vec<u8> = tb.c.drv.log.results.iter().map(|r| r.1.flags).collect();
    assert_eq!(flags, [0, RFLAG_XFSAT, 0]);
    assert_eq!(tb.out(a).cnt_xfsat, 1, "C's sample 0 was on the DAC for one edge");
    let o = *tb.out(tb.edge() - 1);
    assert_eq!((o.dac_x, o.cnt_sat), (16383, 0));
    assert!(o.cnt_xfsat > 10, "A2's final step counts on every edge it rests");
    tb.assert_lockstep();
}

/// Section 12: u is the exact (37-bit) sum; at m00 = m01 = -2.0, qx = qy = -16384 it is 2^35, +65536 LSB,
/// which clamps high (a 36-bit sum would wrap to -65536 and show 0).
#[test]
fn the_37_bit_corner_of_the_transform_clamps_high() {
    let mut r = Raw::new("the_37_bit_corner_of_the_transform_clamps_high");
    let minus2 = (-(1i32 << 17)) as u32; // -2.0 in signed 2.16, sign-extended to 32 bits
    for a in [REG_XF_M00, REG_XF_M01, REG_XF_M10, REG_XF_M11] {
        r.write(a, minus2);
    }
    r.write(REG_XF_CX, POS_MAX_RAW); // c at the top: p - c = -16383.99993896, q = -16384.0
    r.write(REG_XF_CY, POS_MAX_RAW);
    let o = r.write(REG_XF_COMMIT, 1);
    assert_eq!(o.cnt_cfgerr, 0, "all writes legal");
    let o = r.run(3);
    assert_eq!((o.dac_x, o.dac_y, o.cnt_xfsat), (16383, 16383, 1));
    r.finish();
}

/// Sections 8 and 12: every write rule judges the whole 32-bit wdata; transform writes are accepted while busy
/// and never make the core busy.
#[test]
fn write_rules_judge_all_32_bits() {
    let mut r = Raw::new("write_rules_judge_all_32_bits");
    let cases: [(u8, u32, bool); 12] = [
        (REG_DELAY, 0x105, false), // low 6 bits 5, but wdata >= 64
        (REG_DELAY, 0x40, false),
        (REG_DELAY, 7, true),
        (REG_ERR_CLEAR, 0x20, false),
        (REG_ERR_CLEAR, 0x17, true), // every flag but CFGERR (which would clear the count kept here)
        (REG_XF_M00, 0x0002_0000, false), // low 18 bits are -2.0, but not sign-extended
        (REG_XF_M00, 0xfffe_0000, true),
        (REG_XF_CX, 1 << 28, false),
        (REG_XF_OX, 0x0000_8000, false), // low 16 bits -32768, not sign-extended
        (REG_XF_OX, 0xffff_8000, true),
        (REG_XF_COMMIT, 2, false),
        (0xB, 0, false),
    ];
    let mut cfg = 0;
    for (a, d, ok) in cases {
        let o = r.write(a, d);
        cfg += !ok as u16;
        assert_eq!(o.cnt_cfgerr, cfg, "write {a:#x} <- {d:#x}: accepted = {ok}");
        assert_eq!(o.busy, 0, "a register write never makes the core busy");
    }
    assert_eq!(r.ls.dut.outputs().delay, 7);
    // While busy: transform shadow writes and a commit are accepted, DELAY is refused.
    let t = track(100.0, 1.0, 50);
    r.step(Inputs { task_valid: 1, ..Raw::idle().with_task(&t) });
    r.run(3);
    for (a, d, ok) in
        [(REG_XF_OX, 0, true), (REG_XF_M00, XF_ONE as u32, true), (REG_XF_COMMIT, 1, true), (REG_DELAY, 1, false)]
    {
        let o = r.write(a, d);
        cfg += !ok as u16;
        assert_eq!((o.busy, o.cnt_cfgerr), (1, cfg), "busy write {a:#x} <- {d:#x}");
    }
    r.run(100);
    assert_eq!(r.ls.dut.outputs().delay, 7);
    r.finish();
}
