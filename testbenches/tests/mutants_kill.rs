//! Directed tests for behaviour the mutation campaign (tools/mutants.py) found unchecked: each test is written
//! from rtl/SPEC.md (the section is cited), not from the mutant, and checks its expectations on the RTL's outputs
//! while the lockstep checker compares every output of RTL and golden model every cycle. The mutant each one was
//! written for is named in its doc comment; tools/mutants/equivalent.toml holds the survivors argued equivalent.

mod common;

use common::{raw_task, Tb};
use scan_iface::*;
use scan_testbench::source::{FnSource, SequenceSource};

fn constant(v: u16) -> SequenceSource {
    SequenceSource::new(vec![v])
}

/// Raise all five error flags (SPEC 7, 12), each with a non-zero counter, and return to idle with no event
/// pending: SAT (a path off the top of x), PIXDROP (an IMAGE line with the pixel consumer stalled), BADTASK
/// (N = 0), CFGERR (a reserved address), XFSAT (an offset that pushes x over 16383, then the identity again).
fn raise_every_flag(tb: &mut Tb) {
    tb.task(raw_task(16383.0, 10.0, 0.5, 0.0, 3, 0, 0, 0)); // 3 saturating steps (samples 1, 2, final)
    tb.c.drv.policy.pix_ready_per_mille = 0;
    let mut img = raw_task(100.0, 100.0, 1.0, 0.0, PIX_DEPTH as u16 + 2, 0, 0, 0);
    img.mode = MODE_IMAGE;
    tb.task(img);
    tb.task(raw_task(0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0));
    tb.run_until_busy_clear(400);
    tb.c.drv.policy.pix_ready_per_mille = 1000;
    tb.run(PIX_DEPTH as u64 + 4);
    tb.reg(0xC, 0);
    tb.run(1);
    tb.reg(REG_XF_OX, 16300);
    tb.run(1);
    tb.reg(REG_XF_COMMIT, 1);
    tb.run(6); // the beam rests at 100 + N - 1 + final step = 119: 16419 after the offset, clamped every edge
    tb.reg(REG_XF_OX, 0);
    tb.run(1);
    tb.reg(REG_XF_COMMIT, 1);
    tb.run(6);
}

trait IdleWait {
    fn run_until_busy_clear(&mut self, max: u64);
}

impl IdleWait for Tb {
    fn run_until_busy_clear(&mut self, max: u64) {
        for _ in 0..max {
            if self.c.drv.queued() == 0 && self.c.outputs().busy == 0 {
                return;
            }
            self.step();
        }
        panic!("core still busy after {max} cycles");
    }
}

fn counters(o: &Outputs) -> [u16; 5] {
    [o.cnt_sat, o.cnt_pixdrop, o.cnt_badtask, o.cnt_cfgerr, o.cnt_xfsat]
}

/// SPEC 8 (ERR_CLEAR): "for each set bit clear that flag and its counter" -- and nothing else. Each bit is cleared
/// alone, with all five flags up: only its own flag and counter go to 0. For the mutants that cross the clear
/// bits of the counters (rtl/status_regs.v:73 `cnt_next(cdrop_q, clr[0], ...)`: the PIXDROP counter cleared by
/// the SAT bit), which only the long random run caught, by chance of its ERR_CLEAR writes.
#[test]
fn err_clear_clears_exactly_the_flags_and_counters_of_its_set_bits() {
    for bit in 0..5u8 {
        let name = format!("err_clear_clears_exactly_the_flags_and_counters_of_its_set_bits_bit{bit}");
        let mut tb = Tb::new(&name, constant(700));
        raise_every_flag(&mut tb);
        let before = *tb.c.outputs();
        assert_eq!(before.err, 0x1F, "all five flags raised first");
        let cnt = counters(&before);
        assert!(cnt.iter().all(|&c| c > 0), "every counter non-zero first: {cnt:?}");
        tb.reg(REG_ERR_CLEAR, 1 << bit);
        tb.run(2);
        let after = *tb.c.outputs();
        assert_eq!(after.err, 0x1F & !(1 << bit), "bit {bit}: only its flag is cleared");
        for (k, (&b, &a)) in cnt.iter().zip(counters(&after).iter()).enumerate() {
            let want = if k == bit as usize { 0 } else { b };
            assert_eq!(a, want, "bit {bit}: counter {k} (SAT, PIXDROP, BADTASK, CFGERR, XFSAT)");
        }
        tb.assert_lockstep();
    }
}

/// Positions (in DAC LSB) at which every coefficient of the transform shows: one LSB of m00 or m11 (2^-16) moves
/// 16000.0 below 16000, one LSB of m01 or m10 moves 16000.875 + 16000.875 * 2^-16 above 16001, one LSB of a
/// centre (2^-14) moves 100.0 below 100 after trunc_3, one LSB of an offset moves everything (SPEC 12).
const IDENTITY_PROBES: [(f64, f64); 4] = [(16000.0, 16000.0), (16000.875, 16000.875), (100.0, 200.0), (0.0, 8191.875)];

/// Scan one single-sample line at each probe position; the DAC shows floor(p) exactly under the identity.
fn assert_identity_on_probes(tb: &mut Tb, when: &str) {
    for &(x, y) in IDENTITY_PROBES.iter() {
        let k = tb.c.drv.log.tasks.len();
        tb.task(raw_task(x, y, 0.0, 0.0, 1, 0, 0, 0));
        tb.run_until_idle(200);
        let e = tb.accepted(k) + 1 + XF_LATENCY; // the sample on the DAC (SPEC 5, 12)
        let o = *tb.out(e);
        assert_eq!((o.dac_x, o.dac_y), (x.floor() as u16, y.floor() as u16), "{when}: DAC at ({x}, {y})");
        assert_eq!(o.err & ERR_XFSAT, 0, "{when}: no clamp at ({x}, {y})");
    }
}

/// SPEC 12: "Reset sets shadow and active sets to the identity", and the identity passes codes through exactly.
/// A non-identity set is written and committed, another written to the shadow registers only; a reset in the
/// middle of that must bring back the identity in the active set (checked before any commit) and in the shadow
/// set (checked after a commit of the untouched shadow registers). For the reset values of the transform's
/// shadow and active registers (rtl/beam_xform.v, e.g. `sh_m10_q <= 18'd1`).
#[test]
fn reset_restores_the_identity_in_the_shadow_and_active_transform() {
    let mut tb = Tb::new("reset_restores_the_identity_in_the_shadow_and_active_transform", constant(700));
    let set = |tb: &mut Tb, m: [u32; 4], c: [u32; 2], o: [u32; 2]| {
        for (i, v) in m.iter().enumerate() {
            tb.reg(REG_XF_M00 + i as u8, *v);
            tb.run(1);
        }
        for (i, v) in c.iter().chain(o.iter()).enumerate() {
            tb.reg(REG_XF_CX + i as u8, *v);
            tb.run(1);
        }
    };
    set(&mut tb, [0xE000, 0x0100, 0xFFFF_FF00, 0x12000], [5 << 14, 7 << 14], [300, 0xFFFF_FF00]);
    tb.reg(REG_XF_COMMIT, 1);
    tb.run(4);
    assert_eq!(tb.c.outputs().cnt_cfgerr, 0, "every transform write accepted");
    set(&mut tb, [0x8000, 0xFFFF_FFFF, 1, 0x1FFFF], [1, 3], [1, 0xFFFF_FFFF]);
    tb.run(4);
    assert_eq!(tb.c.outputs().cnt_cfgerr, 0, "every shadow write accepted");
    let e = tb.edge();
    tb.c.drv.push_reset(e);
    tb.step();
    assert_identity_on_probes(&mut tb, "after reset, before any commit");
    tb.reg(REG_XF_COMMIT, 1);
    tb.run(4);
    assert_identity_on_probes(&mut tb, "after committing the shadow set reset left");
    let o = *tb.c.outputs();
    assert_eq!((o.err, o.cnt_xfsat, o.cnt_cfgerr), (0, 0, 0), "no clamp and no refused write since the reset");
    tb.assert_lockstep();
}

/// SPEC 9 (reset state: IDLE, all FIFOs empty, pending 0, flags and counters 0, every output 0 but task_ready_o)
/// and SPEC 1 (reset is synchronous and overrides everything at its edge): a reset at any edge of a TRACK+IMAGE
/// line -- at the pop, in the settle, while stepping, while its pixels and its record travel down the pipeline,
/// at the edge its record is pushed -- leaves the reset state after it, and nothing of the line may come out
/// afterwards. For the reset values of the pipeline's valid bits (e.g. rtl/cog_unit.v `rpush_q <= 1'b0;` deleted:
/// a record final at the reset edge was pushed after it).
#[test]
fn reset_at_any_edge_of_a_line_leaves_nothing_behind() {
    let line = || {
        let mut t = raw_task(100.0, 100.0, 1.0, 0.0, 3, 1, 2, 0);
        t.mode = MODE_TRACK | MODE_IMAGE;
        t
    };
    let mut probe = Tb::new("reset_at_any_edge_of_a_line_leaves_nothing_behind_probe", constant(700));
    probe.task(line());
    probe.run_until_idle(200);
    let (first, end) = (probe.accepted(0) + 1, probe.edge());
    assert_eq!(probe.c.drv.log.results.len(), 1, "without a reset the line has its record");
    for r in first..=end + 1 {
        let mut tb = Tb::new(&format!("reset_at_any_edge_of_a_line_leaves_nothing_behind_at_{r}"), constant(700));
        tb.task(line());
        while tb.edge() < r {
            tb.step();
        }
        tb.c.drv.push_reset(r);
        tb.step();
        assert_eq!(*tb.out(r), Outputs { task_ready: 1, ..Outputs::default() }, "reset at edge {r}: reset state");
        tb.run(40);
        for e in r..tb.edge() {
            let o = tb.out(e);
            assert_eq!((o.res_valid, o.pix_valid, o.busy), (0, 0, 0), "reset at edge {r}: quiet after edge {e}");
        }
        let n = (tb.c.drv.log.results.len(), tb.c.drv.log.pixels.len());
        let before = (
            tb.c.drv.log.results.iter().filter(|p| p.0 < r).count(),
            tb.c.drv.log.pixels.iter().filter(|p| p.0 < r).count(),
        );
        assert_eq!(n, before, "reset at edge {r}: no record or pixel after the reset");
        tb.assert_lockstep();
    }
}

fn by_edge(e: u64) -> u16 {
    (100 + (e * 37) % 9000) as u16
}

/// SPEC 6 and 8: DELAY is written while nothing is in flight, and from then on the sample shown after edge e pairs
/// with the ADC code of edge e+1+D. Raising D from 0 to 63 right after a line (the first edge busy_o is 0) must
/// not bring back samples of that line, which the delay line still holds: the second line gives exactly its N
/// pixels and one record, paired at the new delay. For rtl/sample_delay.v's age count (`if (delay_wr_i)` stuck
/// at 0: stale entries trusted after a DELAY change).
#[test]
fn delay_raised_between_lines_pairs_only_new_samples() {
    let mut tb = Tb::new("delay_raised_between_lines_pairs_only_new_samples", FnSource::new(by_edge));
    let mut first = raw_task(500.0, 500.0, 1.0, 0.0, 20, 0, 0, 150);
    first.mode = MODE_TRACK | MODE_IMAGE;
    tb.task(first);
    tb.run(3);
    tb.run_until_busy_clear(400);
    tb.reg(REG_DELAY, 63);
    tb.run(2);
    let o = *tb.c.outputs();
    assert_eq!((o.delay, o.cnt_cfgerr), (63, 0), "DELAY accepted at the first idle edge");
    let mut second = raw_task(900.0, 500.0, 1.0, 0.0, 4, 0, 0, 150);
    second.mode = MODE_TRACK | MODE_IMAGE;
    second.id = 0x77;
    tb.task(second);
    tb.run_until_idle(400);
    let px: Vec<(u16, u8)> = tb.c.drv.log.pixels.iter().map(|p| (p.1.index, p.1.id)).collect();
    let want: Vec<(u16, u8)> = (0..20).map(|i| (i, 0x5a)).chain((0..4).map(|i| (i, 0x77))).collect();
    assert_eq!(px, want, "20 pixels of the first line, then the 4 of the second, nothing stale");
    assert_eq!(tb.c.drv.log.results.len(), 2, "one record per line");
    let r = tb.c.drv.log.results[1].1;
    let j = tb.accepted(1) + 1 + XF_LATENCY; // first sample of the second line on the DAC (SPEC 5, 12)
    let p: Vec<u64> = (0..4).map(|k| by_edge(j + k + 1 + 63) as u64).collect();
    let t: Vec<u64> = p.iter().map(|&v| v.saturating_sub(150)).collect();
    assert_eq!((r.id, r.count), (0x77, 4));
    assert_eq!(r.sv as u64, t.iter().sum::<u64>(), "paired at D = 63");
    assert_eq!(r.sw, t.iter().enumerate().map(|(i, v)| i as u64 * v).sum::<u64>());
    assert_eq!((r.pmin as u64, r.pmax as u64), (*p.iter().min().unwrap(), *p.iter().max().unwrap()));
    tb.assert_lockstep();
}

/// SPEC 12 (register table) and SPEC 8 ("a refused write never changes any register"): each transform register's
/// rule at both edges of its accepted range -- the matrix and offsets must be the sign extension of their low 18
/// and 16 bits, the centres below 2^28, XF_COMMIT exactly 1 -- counted as CFGERR exactly when refused; then the
/// shadow set is set to the identity, every register gets a refused value, and a commit must still give the
/// identity. For the field checks of rtl/beam_xform.v (`reg_wdata_i[31:16]` instead of `[31:15]` in o_ok: an
/// offset of 0x8000 accepted), which only the Icarus smoke testbench caught.
#[test]
fn transform_register_rules_at_their_boundaries() {
    let mut tb = Tb::new("transform_register_rules_at_their_boundaries", constant(700));
    let m = [(0x0001_FFFF, true), (0x0002_0000, false), (0xFFFE_0000, true), (0xFFFD_FFFF, false)];
    let c = [(0x0FFF_FFFF, true), (0x1000_0000, false), (0, true), (0xFFFF_FFFF, false)];
    let o = [(0x0000_7FFF, true), (0x0000_8000, false), (0xFFFF_8000, true), (0xFFFF_7FFF, false)];
    let mut cases: Vec<(u8, u32, bool)> = Vec::new();
    for a in [REG_XF_M00, REG_XF_M01, REG_XF_M10, REG_XF_M11] {
        cases.extend(m.iter().map(|&(d, ok)| (a, d, ok)));
    }
    for a in [REG_XF_CX, REG_XF_CY] {
        cases.extend(c.iter().map(|&(d, ok)| (a, d, ok)));
    }
    for a in [REG_XF_OX, REG_XF_OY] {
        cases.extend(o.iter().map(|&(d, ok)| (a, d, ok)));
    }
    cases.extend([(REG_XF_COMMIT, 0, false), (REG_XF_COMMIT, 2, false), (REG_XF_COMMIT, 0x8000_0001, false)]);
    let mut refused = 0u16;
    for &(a, d, ok) in &cases {
        tb.reg(a, d);
        tb.run(1);
        refused += u16::from(!ok);
        assert_eq!(tb.c.outputs().cnt_cfgerr, refused, "write {d:#010x} to {a:#x}: accepted = {ok}");
    }
    // The identity in the shadow set, then a refused value for every register, then a commit.
    let identity = [(REG_XF_M00, 0x10000), (REG_XF_M01, 0), (REG_XF_M10, 0), (REG_XF_M11, 0x10000)];
    for (a, d) in identity.into_iter().chain([(REG_XF_CX, 0), (REG_XF_CY, 0), (REG_XF_OX, 0), (REG_XF_OY, 0)]) {
        tb.reg(a, d);
        tb.run(1);
    }
    for (a, d) in [(REG_XF_M00, 0x0002_0000), (REG_XF_M01, 0xFFFD_FFFF), (REG_XF_M10, 0x0002_0000)]
        .into_iter()
        .chain([(REG_XF_M11, 0xFFFD_FFFF), (REG_XF_CX, 0x1000_0000), (REG_XF_CY, 0xFFFF_FFFF)])
        .chain([(REG_XF_OX, 0x0000_8000), (REG_XF_OY, 0xFFFF_7FFF)])
    {
        tb.reg(a, d);
        tb.run(1);
    }
    assert_eq!(tb.c.outputs().cnt_cfgerr, refused + 8, "the eight refused writes counted");
    tb.reg(REG_XF_COMMIT, 1);
    tb.run(4);
    assert_identity_on_probes(&mut tb, "after refused writes and a commit");
    tb.assert_lockstep();
}

/// The DAC codes of a single-sample line at (x, y) (SPEC 5, 12: on the DAC 1 + L edges after its acceptance).
fn dac_at(tb: &mut Tb, x: f64, y: f64) -> (u16, u16) {
    let k = tb.c.drv.log.tasks.len();
    tb.task(raw_task(x, y, 0.0, 0.0, 1, 0, 0, 0));
    tb.run_until_idle(200);
    let o = *tb.out(tb.accepted(k) + 1 + XF_LATENCY);
    (o.dac_x, o.dac_y)
}

/// SPEC 12 saturation at the far ends of the transform's range: with every coefficient at +1.99998 and both
/// offsets at +32767, the corner (16383.875, 16383.875) maps to about +98302 on both axes (the largest sum the
/// pipeline carries, section 12 bound -98304 .. 98303) and must clamp to 16383; with every coefficient at -2.0 and
/// both offsets at -32768, (16000, 16000) maps to -96768 and must clamp to 0 -- not wrap to its low bits. For the
/// clamp decode of rtl/beam_xform.v (`lo_y = sy_q[16]`: a sum above 65535 read as negative), which the Rust suite
/// never reached.
#[test]
fn transform_clamps_at_both_ends_of_its_range() {
    let mut tb = Tb::new("transform_clamps_at_both_ends_of_its_range", constant(700));
    for (m, o, p, want) in [(0x1FFFFu32, 0x7FFFu32, 16383.875, 16383u16), (0xFFFE_0000, 0xFFFF_8000, 16000.0, 0)] {
        for a in [REG_XF_M00, REG_XF_M01, REG_XF_M10, REG_XF_M11] {
            tb.reg(a, m);
            tb.run(1);
        }
        for a in [REG_XF_OX, REG_XF_OY] {
            tb.reg(a, o);
            tb.run(1);
        }
        tb.reg(REG_XF_COMMIT, 1);
        tb.run(4);
        assert_eq!(tb.c.outputs().cnt_cfgerr, 0, "every transform write accepted");
        let before = tb.c.outputs().cnt_xfsat;
        assert_eq!(dac_at(&mut tb, p, p), (want, want), "m = {m:#x}, o = {o:#x}, p = {p}: clamped");
        assert!(tb.c.outputs().cnt_xfsat > before, "XFSAT counted");
        assert_eq!(tb.c.outputs().err & ERR_XFSAT, ERR_XFSAT);
    }
    tb.assert_lockstep();
}

/// SPEC 5: after the jump the DAC shows floor(S) through the s settle cycles and sample k is shown s + k edges
/// after the first DAC edge of the jump, for any settle 0 .. 65535 -- here s = 32773, which needs bit 15 of the
/// settle field. For rtl/scan_core.v's task field slices (`task_head[145:131]` for the settle: bit 15 dropped);
/// the random streams keep settle below 200.
#[test]
fn long_settle_uses_every_bit_of_the_settle_field() {
    let mut tb = Tb::new("long_settle_uses_every_bit_of_the_settle_field", constant(500));
    let s = 32768 + 5;
    tb.task(raw_task(1000.0, 3000.0, 1.0, 0.0, 2, 0, s, 0));
    tb.run(s as u64 + 40);
    let j = tb.accepted(0) + 1 + XF_LATENCY; // first DAC edge of the jump (SPEC 5, 12)
    let s = s as u64;
    for e in [j, j + 6, j + 4096, j + s - 1, j + s] {
        assert_eq!(tb.out(e).dac_x, 1000, "edge j + {}: settling at S, or sample 0", e - j);
    }
    assert_eq!(tb.out(j + s + 1).dac_x, 1001, "sample 1 after j + s + 1");
    assert_eq!(tb.out(j + s + 2).dac_x, 1002, "final step after j + s + 2");
    tb.assert_lockstep();
}

/// SPEC 8 (DELAY): accepted iff busy_o was 0 and wdata < 64 -- all 32 bits: any write of 64 or more, including
/// values whose low six bits are a legal delay (bit 31 set), is refused as a CFGERR and leaves D unchanged. For
/// the field check of rtl/status_regs.v (`reg_wdata_i[30:6]`: bit 31 ignored).
#[test]
fn delay_write_checks_all_32_bits() {
    let mut tb = Tb::new("delay_write_checks_all_32_bits", constant(700));
    let mut refused = 0u16;
    let mut d = 0u8;
    for (w, ok) in [(63u32, true), (64, false), (0x8000_0005, false), (0x4000_0000, false), (17, true)]
        .into_iter()
        .chain([(0x8000_003F, false), (0xFFFF_FFFF, false), (0x0000_0100, false), (0, true), (0x8000_0000, false)])
    {
        tb.reg(REG_DELAY, w);
        tb.run(1);
        if ok {
            d = w as u8;
        } else {
            refused += 1;
        }
        let o = *tb.c.outputs();
        assert_eq!((o.delay, o.cnt_cfgerr), (d, refused), "DELAY write {w:#010x}: accepted = {ok}");
    }
    tb.assert_lockstep();
}
