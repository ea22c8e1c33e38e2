//! Tests of the beam transform (SPEC section 12): hand-computed codes, saturation and its flags, commit atomicity
//! and latency, write validation, reset; and properties against the `nalgebra` reference
//! ([`crate::xf_reference`]) with the error bounds derived in the crate documentation.

use super::*;
use crate::xf_reference::{pre_floor_error_bound, reference_dac, reference_dac_set, round_trip_bound, XfParams};
use scan_iface::{
    REG_XF_COMMIT, REG_XF_CX, REG_XF_CY, REG_XF_M00, REG_XF_M01, REG_XF_M10, REG_XF_M11, REG_XF_OX, REG_XF_OY, XF_ONE,
};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_6, PI};

/// Step the nine writes that load `set` and commit it; returns the commit edge.
fn program(s: &mut Sim, set: &XfSet) -> i64 {
    for (a, d) in set.register_writes() {
        s.step(write(a, d));
    }
    s.next - 1
}

/// A one-sample task at raw position `p`, TRACK, threshold 0.
fn at(p: (u32, u32)) -> HwTask {
    HwTask { x: p.0, y: p.1, ..task(0.0, 0.0, 1, 0, 0) }
}

/// A fresh core with `set` programmed (writes at edges 0..=8, commit at 8) and a one-sample TRACK task at `p`
/// pushed at 9, popped at 10: the sample is on the DAC after edge 13 (D = 0: captured at 14, record at 18). Runs
/// to edge 20 with the consumers not ready.
fn show(set: &XfSet, p: (u32, u32)) -> Sim {
    let mut s = Sim::new(0);
    assert_eq!(program(&mut s, set), 8);
    s.step(push(&at(p)));
    s.run_to(20, |_| base());
    s
}

/// The edge after which the sample of [`show`] is on the DAC.
const SHOWN: i64 = 13;

/// Raw 14.14 pair.
fn pp(x: f64, y: f64) -> (u32, u32) {
    (pos(x), pos(y))
}

/// The exact datapath of section 12 written with plain integers (floor division), independent of the
/// fixed-point types the model uses: `(ox + floor(u / 2^19), oy + floor(v / 2^19))`.
fn formula(m: [[i32; 2]; 2], c: (u32, u32), o: (i16, i16), p: (u32, u32)) -> (i128, i128) {
    let q = |p: u32, c: u32| (p as i128 - c as i128).div_euclid(1 << 11);
    let (qx, qy) = (q(p.0, c.0), q(p.1, c.1));
    let u = m[0][0] as i128 * qx + m[0][1] as i128 * qy;
    let v = m[1][0] as i128 * qx + m[1][1] as i128 * qy;
    (o.0 as i128 + u.div_euclid(1 << 19), o.1 as i128 + v.div_euclid(1 << 19))
}

fn raw_m(set: &XfSet) -> [[i32; 2]; 2] {
    let m = set.m();
    [[m[0][0].to_bits(), m[0][1].to_bits()], [m[1][0].to_bits(), m[1][1].to_bits()]]
}

fn raw_c(set: &XfSet) -> (u32, u32) {
    (set.c().0.to_bits(), set.c().1.to_bits())
}

// ---------------------------------------------------------------------------------------------------------------
// Identity, reset
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn identity_passes_codes_through_exactly() {
    assert_eq!(XfParams::IDENTITY.to_set().unwrap(), XfSet::IDENTITY);
    assert_eq!(XfSet::default(), XfSet::IDENTITY);
    assert_eq!(
        XfSet::IDENTITY.register_writes(),
        [
            (REG_XF_M00, 0x1_0000),
            (REG_XF_M01, 0),
            (REG_XF_M10, 0),
            (REG_XF_M11, 0x1_0000),
            (REG_XF_CX, 0),
            (REG_XF_CY, 0),
            (REG_XF_OX, 0),
            (REG_XF_OY, 0),
            (REG_XF_COMMIT, 1)
        ]
    );
    for p in [0, 1, 2047, 2048, (1 << 14) - 1, 1 << 14, 12345 << 14 | 0x3fff, POS_MAX_RAW - 1, POS_MAX_RAW] {
        let c = XfSet::IDENTITY.apply((U18F14::from_bits(p), U18F14::from_bits(POS_MAX_RAW - p)));
        assert_eq!(c, XfCode { x: (p >> 14) as u16, y: ((POS_MAX_RAW - p) >> 14) as u16, clamped: false }, "{p:#x}");
    }
    // The reset core holds the identity in both sets.
    let g = Golden::new();
    assert_eq!((g.xf_active(), g.xf_shadow()), (XfSet::IDENTITY, XfSet::IDENTITY));
    // Programming the identity explicitly changes nothing at all.
    let s = show(&XfSet::IDENTITY, pp(3000.75, 16383.5));
    assert_eq!((s.o(SHOWN).dac_x, s.o(SHOWN).dac_y), (3000, 16383));
    assert!(s.col(0..=20, |o| (o.cnt_cfgerr, o.cnt_xfsat, o.err)).iter().all(|&v| v == (0, 0, 0)));
}

#[test]
fn reset_restores_the_identity_and_flushes_the_pipeline() {
    // A set that maps the resting position 0 outside the range (x = -5): XFSAT on every edge from commit + 3.
    let clamp = XfSet::from_raw([[XF_ONE, 0], [0, XF_ONE]], (0, 0), (-5, 0)).unwrap();
    let mut s = Sim::new(0);
    assert_eq!(program(&mut s, &clamp), 8);
    s.run_to(13, |_| base());
    assert_eq!(s.col(10..=13, |o| o.cnt_xfsat), [0, 1, 2, 3]);
    // An uncommitted shadow write, and the beam somewhere else: then reset at edge 15.
    s.step(write(REG_XF_M00, 0x8000)); // 14
    assert_eq!(s.g.xf_shadow().m()[0][0].to_bits(), 0x8000);
    let r = Inputs { rst: 1, ..write(REG_XF_COMMIT, 1) };
    assert_eq!(s.step(r), reset_outputs()); // 15: reset wins over the commit
    assert_eq!((s.g.xf_active(), s.g.xf_shadow()), (XfSet::IDENTITY, XfSet::IDENTITY));
    // The pipeline was flushed: DAC 0 and no XFSAT event after the reset although clamped codes were in flight.
    s.run_to(20, |_| base());
    assert!(s.col(15..=20, |o| *o == reset_outputs()).iter().all(|&b| b));
    // A commit with no writes keeps the identity (the shadow was reset too); a task shows floor(p) 3 edges on.
    s.step(write(REG_XF_COMMIT, 1)); // 21
    s.step(push(&at(pp(777.5, 12.25)))); // 22, popped at 23
    s.run_to(30, |_| base());
    assert_eq!(s.g.xf_active(), XfSet::IDENTITY);
    assert_eq!(s.col(25..=26, |o| (o.dac_x, o.dac_y)), [(0, 0), (777, 12)]);
    assert_eq!((s.o(30).cnt_xfsat, s.o(30).err, s.o(30).cnt_cfgerr), (0, 0, 0));
}

// ---------------------------------------------------------------------------------------------------------------
// Hand-computed transforms
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn rotation_by_90_degrees_hand_computed() {
    // theta = 90 deg about (8192, 8192), offset (8192, 8192): M = [[0, -1], [1, 0]];
    // x = 8192 + floor(-qy), y = 8192 + floor(qx), with q = trunc_3(p - c).
    let params = XfParams { scale: 1.0, theta: FRAC_PI_2, centre: (8192.0, 8192.0), offset: (8192, 8192) };
    let set = params.to_set().unwrap();
    assert_eq!(raw_m(&set), [[0, -65536], [65536, 0]], "cos(pi/2) = 6e-17 rounds to 0");
    assert_eq!(
        params.register_writes().unwrap(),
        [
            (REG_XF_M00, 0),
            (REG_XF_M01, 0xffff_0000),
            (REG_XF_M10, 0x0001_0000),
            (REG_XF_M11, 0),
            (REG_XF_CX, 0x0800_0000),
            (REG_XF_CY, 0x0800_0000),
            (REG_XF_OX, 0x2000),
            (REG_XF_OY, 0x2000),
            (REG_XF_COMMIT, 1)
        ]
    );
    // (p, code, floor of the real-valued r = (8192 - (py - 8192), 8192 + (px - 8192))):
    let cases = [
        // p - c = (100.5, 8.25) is a multiple of 1/8: q exact; u = -8.25 -> -9, v = 100.5 -> 100.
        ((8292.5, 8200.25), (8183, 8292), (8183, 8292)),
        // p - c = (1/16, 1/16) truncates to q = (0, 0): code (8192, 8192), but r = (8191.9375, 8192.0625):
        // the code is one LSB above floor(r) in x (the truncation of q_y, seen through -1).
        ((8192.0625, 8192.0625), (8192, 8192), (8191, 8192)),
        // p - c = (-1/16, -1/16) -> q = (-1/8, -1/8): u = +1/8 -> 0, v = -1/8 -> -1.
        ((8191.9375, 8191.9375), (8192, 8191), (8192, 8191)),
        // The corner of the range: p - c = (-8192, 8191.99993896) -> q = (-8192, 8191.875);
        // u = -8191.875 -> -8192, v = -8192.
        ((0.0, 16384.0 - 1.0 / 16384.0), (0, 0), (0, 0)),
    ];
    for ((px, py), code, fl) in cases {
        let p = pp(px, py);
        let c = set.apply((U18F14::from_bits(p.0), U18F14::from_bits(p.1)));
        assert_eq!((c.x, c.y, c.clamped), (code.0, code.1, false), "p = ({px}, {py})");
        let r = reference_dac(&params, (px, py));
        assert_eq!((r.0.floor() as u16, r.1.floor() as u16), fl, "r = {r:?}");
        // Through the core: programmed by the register writes, on the DAC 3 edges after the pop.
        let s = show(&set, p);
        assert_eq!((s.o(SHOWN).dac_x, s.o(SHOWN).dac_y), code);
        // (The resting position 0 maps to x = 16384 and is clamped before the task: no event at the sample.)
        assert_eq!(s.o(SHOWN).cnt_xfsat, s.o(SHOWN - 1).cnt_xfsat);
    }
}

#[test]
fn rotation_by_30_degrees_rounds_the_coefficients() {
    // cos 30 = 0.8660254 -> 56755.84 -> 56756 (2^-16), sin 30 = 0.5 -> 32768 exactly.
    let params = XfParams { scale: 1.0, theta: FRAC_PI_6, centre: (5000.0, 5000.0), offset: (5000, 5000) };
    let set = params.to_set().unwrap();
    assert_eq!(raw_m(&set), [[56756, -32768], [32768, 56756]]);
    // p - c = (100, 0): q raw = 800 (2^-3); u = 56756 * 800 = 45404800 (2^-19) = 86.6027 -> 86;
    // v = 32768 * 800 = 26214400 = 50.0 -> 50. Real: r = (5086.6025, 5050.0).
    let s = show(&set, pp(5100.0, 5000.0));
    assert_eq!((s.o(SHOWN).dac_x, s.o(SHOWN).dac_y), (5086, 5050));
}

#[test]
fn scale_one_half_hand_computed() {
    // s = 0.5, theta = 0, centre (1000, 2000), offset (5000, 6000): m00 = m11 = 0x8000.
    let params = XfParams { scale: 0.5, theta: 0.0, centre: (1000.0, 2000.0), offset: (5000, 6000) };
    let set = params.to_set().unwrap();
    assert_eq!(raw_m(&set), [[0x8000, 0], [0, 0x8000]]);
    assert_eq!(raw_c(&set), (1000 << 14, 2000 << 14));
    // p - c = (3.875, -9.75): q exact; u = 1.9375 -> 1, v = -4.875 -> -5.
    let s = show(&set, pp(1003.875, 1990.25));
    assert_eq!((s.o(SHOWN).dac_x, s.o(SHOWN).dac_y), (5001, 5995));
    // p - c = (3 * 2^-14, -2^-14): q = (0, -1/8); u = 0 -> 0; v = -1/16 -> -1 (floor, not toward zero).
    // Real: r = (5000.00009, 5999.99997), floor (5000, 5999).
    let p = (pos(1000.0) + 3, pos(2000.0) - 1);
    let s = show(&set, p);
    assert_eq!((s.o(SHOWN).dac_x, s.o(SHOWN).dac_y), (5000, 5999));
    // The raw products: 0x8000 * 31 (3.875 in 2^-3) = 1015808 (2^-19) = 1.9375.
    assert_eq!(set.unclamped((U18F14::from_num(1003.875), U18F14::from_num(1990.25))), (5001, 5995));
}

#[test]
fn offset_only_and_centre_only() {
    // Identity matrix with offset (-100, 250): codes shift by whole LSBs, fractions still floor.
    let set = XfSet::from_raw([[XF_ONE, 0], [0, XF_ONE]], (0, 0), (-100, 250)).unwrap();
    let s = show(&set, pp(1000.5, 2000.75));
    assert_eq!((s.o(SHOWN).dac_x, s.o(SHOWN).dac_y), (900, 2250));
    // Centre (500.5, 0), no offset: x = floor(1000.25 - 500.5) = floor(499.75) = 499.
    let set = XfSet::from_raw([[XF_ONE, 0], [0, XF_ONE]], (pos(500.5), 0), (0, 0)).unwrap();
    let s = show(&set, pp(1000.25, 3.0));
    assert_eq!((s.o(SHOWN).dac_x, s.o(SHOWN).dac_y), (499, 3));
    // p < c: x = floor(100 - 500.5) = -401 -> clamped to 0.
    let s = show(&set, pp(100.0, 3.0));
    assert_eq!((s.o(SHOWN).dac_x, s.o(SHOWN).dac_y), (0, 3));
    assert_eq!(s.o(SHOWN).err & ERR_XFSAT, ERR_XFSAT);
}

// ---------------------------------------------------------------------------------------------------------------
// Saturation
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn saturation_clamps_counts_per_edge_and_flags_only_lines_with_clamped_samples() {
    // o = (0, 15383), identity matrix: y codes are y + 15383, clamped above y = 1000.
    let set = XfSet::from_raw([[XF_ONE, 0], [0, XF_ONE]], (0, 0), (0, 15383)).unwrap();
    // A (id 1): y = 997 + k, N = 4: samples 16380..16383 (none clamped), final step y = 1001 -> 16384 (clamped).
    let a = HwTask { id: 1, x: pos(100.0), y: pos(997.0), dy: inc(1.0), ..task(0.0, 0.0, 4, 0, 0) };
    // C (id 3): y = 900 + k, N = 2, started while the clamped resting code is still in the pipeline: 16283, 16284.
    let c = HwTask { id: 3, x: pos(300.0), y: pos(900.0), dy: inc(1.0), ..task(0.0, 0.0, 2, 0, 0) };
    // B (id 2): y = 1005 - 4k, N = 3: samples 16388 and 16384 (clamped), 16380; final step 993 -> 16376.
    let b = HwTask { id: 2, x: pos(200.0), y: pos(1005.0), dy: inc(-4.0), ..task(0.0, 0.0, 3, 0, 0) };
    let mut s = Sim::new(0);
    assert_eq!(program(&mut s, &set), 8);
    s.step(push(&a)); // 9, popped at 10: samples in the register after 10..13, final step at 14
    s.run_to(45, |e| match e {
        19 => push(&c), // popped at 20: samples after 20, 21, final step at 22
        24 => push(&b), // popped at 25: samples after 25..27, final step at 28
        36 | 37 => Inputs { res_ready: 1, ..base() },
        40 => write(REG_ERR_CLEAR, ERR_XFSAT as u32),
        41 => write(REG_ERR_CLEAR, 0x20),
        _ => base(),
    });
    // Resting at (0, 0) after the commit: (0, 15383), in range.
    assert_eq!((s.o(12).dac_x, s.o(12).dac_y), (0, 15383));
    // A on the DAC after 13..16, its final step from 17 (resting until register edge 19, DAC edge 22); C after
    // 23, 24, its final step 25..27; B after 28..30, its final step from 31.
    assert_eq!(s.col(13..=17, |o| o.dac_y), [16380, 16381, 16382, 16383, 16383]);
    assert_eq!(s.col(22..=27, |o| o.dac_y), [16383, 16283, 16284, 16285, 16285, 16285]);
    assert_eq!(s.col(27..=31, |o| o.dac_y), [16285, 16383, 16383, 16380, 16376]);
    assert!(s.col(13..=22, |o| o.dac_x).iter().all(|&x| x == 100));
    assert!(s.col(23..=27, |o| o.dac_x).iter().all(|&x| x == 300));
    assert!(s.col(28..=45, |o| o.dac_x).iter().all(|&x| x == 200), "the other axis is not affected");
    // XFSAT: one event per edge whose DAC code is clamped: 17..=22 (A's final step, the beam resting there) and
    // 28, 29 (B's first two samples). Counted at the edge the clamped code reaches the DAC, never before.
    // The ERR_CLEAR of bit 4 at edge 40 restarts the counter at 0.
    let want: Vec<u16> =
        (0..=45).map(|e: i64| if e >= 40 { 0 } else { ((e - 16).clamp(0, 6) + (e - 27).clamp(0, 2)) as u16 }).collect();
    assert_eq!(s.col(0..=45, |o| o.cnt_xfsat), want);
    assert_eq!(s.col(16..=17, |o| o.err), [0, ERR_XFSAT]);
    assert!(s.col(0..=45, |o| o.cnt_sat).iter().all(|&c| c == 0), "the position registers never saturated");
    // Records: A (f = 17, at 21) has no clamped sample: no flag (its final step is not a sample). C (f = 25, at
    // 29): none either, although clamped codes were on the DAC while its samples were in the pipeline. B (f = 31,
    // at 35): XFSAT.
    let ra = ResultRecord::from_outputs(&s.o(21)).unwrap();
    assert_eq!((ra.id, ra.flags), (1, 0));
    assert_eq!(s.o(35).res_id, 1);
    let rc = ResultRecord::from_outputs(&s.o(36)).unwrap();
    assert_eq!((rc.id, rc.flags), (3, 0));
    let rb = ResultRecord::from_outputs(&s.o(37)).unwrap();
    assert_eq!((rb.id, rb.flags), (2, RFLAG_XFSAT));
    // ERR_CLEAR bit 4 clears XFSAT and its counter (no clamped code reaches the DAC at 40, so no new event);
    // bit 5 is outside the field: CFGERR, XFSAT stays clear.
    assert_eq!((s.o(40).err, s.o(40).cnt_cfgerr, s.o(40).cnt_xfsat), (0, 0, 0));
    assert_eq!((s.o(41).err, s.o(41).cnt_cfgerr, s.o(41).cnt_xfsat), (ERR_CFGERR, 1, 0));
}

#[test]
fn extreme_products_saturate_and_never_wrap() {
    let p = |x: u32, y: u32| (U18F14::from_bits(x), U18F14::from_bits(y));
    // m = -2.0 everywhere, c at the top, p = 0: q = (-16384, -16384) (-2^17 raw each), u = v = 2 * 2^34 = 2^35
    // (2^-19 units) = 65536 LSB. Exactly: far above the range -> 16383. (A 36-bit sum would wrap to -2^35.)
    let neg = XfSet::from_raw([[-131072; 2]; 2], (POS_MAX_RAW, POS_MAX_RAW), (0, 0)).unwrap();
    assert_eq!(neg.q(p(0, 0)), (XfQ::from_num(-16384), XfQ::from_num(-16384)));
    assert_eq!(neg.unclamped(p(0, 0)), (65536, 65536));
    assert_eq!(neg.apply(p(0, 0)), XfCode { x: 16383, y: 16383, clamped: true });
    // m = 1.99998 everywhere, p at the top, c = 0, o = -32768: q = 16383.875 (131071 raw);
    // u = 2 * 131071^2 = 34359214082 (2^-19) = 65535.5 -> 65535; -32768 + 65535 = 32767 -> 16383.
    let pos_ = XfSet::from_raw([[131071; 2]; 2], (0, 0), (-32768, -32768)).unwrap();
    assert_eq!(pos_.unclamped(p(POS_MAX_RAW, POS_MAX_RAW)), (32767, 32767));
    assert_eq!(pos_.apply(p(POS_MAX_RAW, POS_MAX_RAW)), XfCode { x: 16383, y: 16383, clamped: true });
    // m00 = -2.0, p at the top: u = -131072 * 131071 (2^-19) = -32767.75 -> -32768; o = -32768: -65536 -> 0.
    let low = XfSet::from_raw([[-131072, 0], [0, XF_ONE]], (0, 0), (-32768, 0)).unwrap();
    assert_eq!(low.unclamped(p(POS_MAX_RAW, 5 << 14)), (-65536, 5));
    assert_eq!(low.apply(p(POS_MAX_RAW, 5 << 14)), XfCode { x: 0, y: 5, clamped: true });
    // Through the core: the 2^35 corner with a task at (0, 0) and c at the top.
    let s = show(&neg, (0, 0));
    assert_eq!((s.o(SHOWN).dac_x, s.o(SHOWN).dac_y, s.o(SHOWN).err), (16383, 16383, ERR_XFSAT));
    assert_eq!(ResultRecord::from_outputs(&s.o(18)).unwrap().flags, RFLAG_XFSAT);
    // Exact limits: 0 and 16383 are not clamped, -1 and 16384 are.
    let off = |o: i16| XfSet::from_raw([[XF_ONE, 0], [0, XF_ONE]], (0, 0), (o, o)).unwrap();
    assert_eq!(off(0).apply(p(0, 0)), XfCode { x: 0, y: 0, clamped: false });
    assert_eq!(off(-1).apply(p(0, 0)), XfCode { x: 0, y: 0, clamped: true });
    assert_eq!(off(1).apply(p(16382 << 14, 16382 << 14)), XfCode { x: 16383, y: 16383, clamped: false });
    assert_eq!(off(2).apply(p(16382 << 14, 0)), XfCode { x: 16383, y: 2, clamped: true });
}

#[test]
fn xfsat_counter_saturates_at_65535() {
    // o = (-1, 0): the resting position 0 is clamped on every edge from commit + 3 = 11 on.
    let set = XfSet::from_raw([[XF_ONE, 0], [0, XF_ONE]], (0, 0), (-1, 0)).unwrap();
    let mut g = Golden::new();
    for (a, d) in set.register_writes() {
        g.step(&write(a, d));
    }
    for e in 9..70_000u32 {
        let o = g.step(&base());
        assert_eq!(o.cnt_xfsat as u32, (e as i64 - 10).clamp(0, 65535) as u32, "edge {e}");
    }
    assert_eq!(g.outputs().err, ERR_XFSAT);
}

// ---------------------------------------------------------------------------------------------------------------
// Commit, latency
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn commit_is_atomic_and_switches_sets_exactly_three_edges_later() {
    // A 64-sample scan, mode 0, popped at 0: the register holds (1000 + k, 3000) after edge k (k = 0..63).
    let t = HwTask { mode: 0, y: pos(3000.0), ..task(1000.0, 1.0, 64, 0, 0) };
    let new = XfSet::from_raw([[XF_ONE, 0], [0, XF_ONE]], (0, 0), (2000, -1000)).unwrap();
    let mut s = Sim::new(-1);
    s.step(push(&t));
    // Shadow writes at 5..=12 while busy (accepted: section 12), a refused commit at 13, the commit at 14.
    let writes: Vec<(u8, u32)> = new.register_writes()[..8].to_vec();
    s.run_to(30, |e| match e {
        5..=12 => write(writes[(e - 5) as usize].0, writes[(e - 5) as usize].1),
        13 => write(REG_XF_COMMIT, 2),
        14 => write(REG_XF_COMMIT, 1),
        20 => write(REG_XF_OX, 0), // a shadow write after the commit: no effect until the next commit
        25 => write(REG_XF_COMMIT, 1),
        _ => base(),
    });
    assert!(s.col(0..=30, |o| o.busy).iter().all(|&b| b == 1));
    assert_eq!(s.col(12..=14, |o| o.cnt_cfgerr), [0, 1, 1]);
    // The shadow follows each write; the active set only each commit.
    assert_eq!(s.g.xf_shadow(), XfSet::from_raw([[XF_ONE, 0], [0, XF_ONE]], (0, 0), (0, -1000)).unwrap());
    assert_eq!(s.g.xf_active(), s.g.xf_shadow());
    // DAC after e: transform of the register after e-3 with the set active after e-3: the identity up to
    // register edge 13, offset (2000, -1000) from register edge 14 (DAC edge 17), offset (0, -1000) from
    // register edge 25 (DAC edge 28). No DAC edge ever shows a mix.
    for e in 3..=30i64 {
        let r = e - 3;
        let (x, y) = (1000 + r, 3000);
        let want = if r >= 25 {
            (x, y - 1000)
        } else if r >= 14 {
            (x + 2000, y - 1000)
        } else {
            (x, y)
        };
        assert_eq!((s.o(e).dac_x as i64, s.o(e).dac_y as i64), want, "DAC after edge {e}");
    }
    assert_eq!(s.col(15..=18, |o| o.dac_x), [1012, 1013, 3014, 3015]);
    assert_eq!(s.col(26..=29, |o| o.dac_x), [3023, 3024, 1025, 1026]);
}

#[test]
fn a_commit_while_idle_shows_three_edges_later() {
    // Beam at rest (reset position 0); commit o = (7, 9) at 8: DAC (0, 0) through 10, (7, 9) from 11 on.
    let set = XfSet::from_raw([[XF_ONE, 0], [0, XF_ONE]], (0, 0), (7, 9)).unwrap();
    let mut s = Sim::new(0);
    assert_eq!(program(&mut s, &set), 8);
    s.run_to(12, |_| base());
    assert_eq!(s.col(8..=12, |o| (o.dac_x, o.dac_y)), [(0, 0), (0, 0), (0, 0), (7, 9), (7, 9)]);
    assert!(s.col(0..=12, |o| o.busy).iter().all(|&b| b == 0), "register writes do not make the core busy");
}

// ---------------------------------------------------------------------------------------------------------------
// Write validation
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn write_validation_refuses_and_counts_every_illegal_write() {
    let mut s = Sim::new(-1);
    // Busy or not does not matter: a long task runs throughout.
    s.step(push(&HwTask { mode: 0, ..task(10.0, 0.0, 2000, 0, 0) }));
    // (addr, wdata, accepted, the shadow raw value after it: m, c or o of that address).
    let cases: &[(u8, u32, bool, i64)] = &[
        (REG_XF_M00, 0x0001_ffff, true, 131071),
        (REG_XF_M00, 0x0002_0000, false, 131071), // +2.0 is not 2.16: low 18 bits sign-extend to 0xfffe0000
        (REG_XF_M00, 0xfffe_0000, true, -131072),
        (REG_XF_M00, 0x0004_0000, false, -131072),
        (REG_XF_M00, 0x8000_0000, false, -131072),
        (REG_XF_M00, 0x7fff_ffff, false, -131072),
        (REG_XF_M00, 0xfffd_ffff, false, -131072),
        (REG_XF_M01, 0xffff_0000, true, -65536),
        (REG_XF_M10, 0x0000_0001, true, 1),
        (REG_XF_M11, 0xffff_ffff, true, -1),
        (REG_XF_M11, 0x0003_ffff, false, -1),
        (REG_XF_CX, 0x0fff_ffff, true, 0x0fff_ffff),
        (REG_XF_CX, 0x1000_0000, false, 0x0fff_ffff),
        (REG_XF_CX, 0xffff_ffff, false, 0x0fff_ffff),
        (REG_XF_CY, 0x0800_0000, true, 0x0800_0000),
        (REG_XF_CY, 0x8000_0000, false, 0x0800_0000),
        (REG_XF_OX, 0x0000_7fff, true, 32767),
        (REG_XF_OX, 0x0000_8000, false, 32767), // not the sign extension of 0x8000
        (REG_XF_OX, 0xffff_8000, true, -32768),
        (REG_XF_OX, 0x0001_0000, false, -32768),
        (REG_XF_OX, 0xffff_7fff, false, -32768),
        (REG_XF_OY, 0xffff_ffff, true, -1),
        (REG_XF_OY, 0x0000_ffff, false, -1),
    ];
    let field = |set: &XfSet, addr: u8| -> i64 {
        match addr {
            REG_XF_M00..=REG_XF_M11 => {
                let i = (addr - REG_XF_M00) as usize;
                set.m()[i >> 1][i & 1].to_bits() as i64
            }
            REG_XF_CX => set.c().0.to_bits() as i64,
            REG_XF_CY => set.c().1.to_bits() as i64,
            REG_XF_OX => set.o().0 as i64,
            REG_XF_OY => set.o().1 as i64,
            _ => unreachable!(),
        }
    };
    let mut cfgerr = 0;
    for &(addr, wdata, ok, after) in cases {
        let before = s.g.xf_shadow();
        let o = s.step(write(addr, wdata));
        cfgerr += !ok as u16;
        assert_eq!(o.cnt_cfgerr, cfgerr, "write {addr:#x} <- {wdata:#010x}");
        assert_eq!(field(&s.g.xf_shadow(), addr), after, "write {addr:#x} <- {wdata:#010x}");
        if !ok {
            assert_eq!(s.g.xf_shadow(), before, "a refused write never changes any register");
        }
        assert_eq!(s.g.xf_active(), XfSet::IDENTITY, "nothing is active before a commit");
    }
    // COMMIT with anything but 1, and the reserved addresses: CFGERR, no commit.
    for (addr, wdata) in [(REG_XF_COMMIT, 0), (REG_XF_COMMIT, 2), (REG_XF_COMMIT, 0x8000_0001), (REG_XF_COMMIT, !0)]
        .into_iter()
        .chain((0xb..=0xf).map(|a| (a, 1)))
    {
        let o = s.step(write(addr, wdata));
        cfgerr += 1;
        assert_eq!((o.cnt_cfgerr, o.err & ERR_CFGERR), (cfgerr, ERR_CFGERR), "write {addr:#x} <- {wdata:#x}");
        assert_eq!(s.g.xf_active(), XfSet::IDENTITY);
    }
    // The legal commit copies all eight at once.
    let o = s.step(write(REG_XF_COMMIT, 1));
    assert_eq!(o.cnt_cfgerr, cfgerr);
    let want = XfSet::from_raw([[-131072, -65536], [1, -1]], (0x0fff_ffff, 0x0800_0000), (-32768, -1)).unwrap();
    assert_eq!((s.g.xf_active(), s.g.xf_shadow()), (want, want));
}

// ---------------------------------------------------------------------------------------------------------------
// Parameters -> registers
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn parameter_ranges_are_checked() {
    use crate::xf_reference::XfParamError;
    let ok = XfParams { scale: 1.99998, theta: 0.3, centre: (0.0, 16384.0 - 1.0 / 16384.0), offset: (-32768, 32767) };
    let set = ok.to_set().unwrap();
    assert_eq!(raw_c(&set), (0, POS_MAX_RAW));
    assert_eq!(XfParams { scale: -1.99998, theta: PI / 4.0, ..ok }.to_set().map(|_| ()), Ok(()));
    assert_eq!(XfParams { scale: 2.0, ..ok }.to_set(), Err(XfParamError::Scale(2.0)));
    assert!(matches!(XfParams { scale: f64::NAN, ..ok }.to_set(), Err(XfParamError::Scale(_))));
    assert!(matches!(XfParams { theta: f64::INFINITY, ..ok }.to_set(), Err(XfParamError::Theta(_))));
    assert!(matches!(XfParams { centre: (-0.001, 0.0), ..ok }.to_set(), Err(XfParamError::Centre { axis: 'x', .. })));
    assert!(matches!(XfParams { centre: (0.0, 16384.0), ..ok }.to_set(), Err(XfParamError::Centre { axis: 'y', .. })));
    assert_eq!(XfParams { offset: (0, 32768), ..ok }.to_set(), Err(XfParamError::Offset { axis: 'y', value: 32768 }));
    // Rounding to the nearest 2^-14 for the centre: 100.00003 -> 100 + 2^-14 (0.000061) is further than 100.
    let c = XfParams { centre: (100.00003, 100.00004), ..ok }.to_set().unwrap();
    assert_eq!(raw_c(&c), (100 << 14, (100 << 14) + 1));
    assert!(XfSet::from_raw([[131072, 0], [0, 0]], (0, 0), (0, 0)).is_err());
    assert!(XfSet::from_raw([[0, 0], [0, -131073]], (0, 0), (0, 0)).is_err());
    assert!(XfSet::from_raw([[0; 2]; 2], (0, POS_MAX_RAW + 1), (0, 0)).is_err());
}

// ---------------------------------------------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------------------------------------------

mod props {
    use super::*;
    use proptest::prelude::*;

    fn fx(p: (u32, u32)) -> (U18F14, U18F14) {
        (U18F14::from_bits(p.0), U18F14::from_bits(p.1))
    }

    fn lsb(p: (u32, u32)) -> (f64, f64) {
        (p.0 as f64 / 16384.0, p.1 as f64 / 16384.0)
    }

    fn raw_pos() -> impl Strategy<Value = u32> {
        prop_oneof![1 => Just(0u32), 1 => Just(POS_MAX_RAW), 1 => Just(1u32 << 27), 12 => 0..=POS_MAX_RAW]
    }

    fn raw_coef() -> impl Strategy<Value = i32> {
        prop_oneof![
            1 => Just(XF_COEF_MIN_RAW),
            1 => Just(XF_COEF_MAX_RAW),
            1 => Just(0),
            1 => Just(XF_ONE),
            1 => Just(-1),
            10 => XF_COEF_MIN_RAW..=XF_COEF_MAX_RAW
        ]
    }

    fn raw_off() -> impl Strategy<Value = i16> {
        prop_oneof![1 => Just(i16::MIN), 1 => Just(i16::MAX), 1 => Just(0i16), 8 => any::<i16>()]
    }

    /// A parameter set in the documented range whose offset puts `p` near `target` (no saturation), or `None` if
    /// that offset does not fit 16 bits.
    fn aimed(scale: f64, theta: f64, c: (u32, u32), p: (u32, u32), target: (i32, i32)) -> Option<XfParams> {
        let base = XfParams { scale, theta, centre: lsb(c), offset: (0, 0) };
        let r0 = reference_dac(&base, lsb(p));
        let o = (target.0 - r0.0.round() as i32, target.1 - r0.1.round() as i32);
        (i16::try_from(o.0).is_ok() && i16::try_from(o.1).is_ok()).then_some(XfParams { offset: o, ..base })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 4096, max_global_rejects: 100_000, ..ProptestConfig::default() })]

        /// The datapath equals the integer formula of section 12 (floor divisions, exact products and sums) for
        /// any register values and positions, extremes included; the clamp is a clamp (never a wrap).
        #[test]
        fn datapath_is_the_exact_integer_formula(
            m in [[raw_coef(), raw_coef()], [raw_coef(), raw_coef()]], c in (raw_pos(), raw_pos()),
            o in (raw_off(), raw_off()), p in (raw_pos(), raw_pos()),
        ) {
            let set = XfSet::from_raw(m, c, o).unwrap();
            let (x, y) = formula(m, c, o, p);
            prop_assert_eq!(set.unclamped(fx(p)), (x as i64, y as i64));
            let code = set.apply(fx(p));
            prop_assert_eq!((code.x as i128, code.y as i128), (x.clamp(0, 16383), y.clamp(0, 16383)));
            prop_assert_eq!(code.clamped, !(0..=16383).contains(&x) || !(0..=16383).contains(&y));
        }

        /// SPEC section 12 error bound: for any angle, |s| <= 1.99998, any 14.14 p and centre, and an offset
        /// with no saturation, the code differs from floor(nalgebra reference) by at most 1 LSB; more tightly,
        /// it lies in [floor(r - B), floor(r + B)] with B = pre_floor_error_bound (< 0.604).
        #[test]
        fn code_is_within_one_lsb_of_the_floored_reference(
            theta in -4.0 * PI..4.0 * PI, scale in -1.99998f64..=1.99998,
            c in (raw_pos(), raw_pos()), p in (raw_pos(), raw_pos()), target in (2i32..=16381, 2i32..=16381),
        ) {
            let params = aimed(scale, theta, c, p, target);
            prop_assume!(params.is_some());
            let params = params.unwrap();
            let set = params.to_set().unwrap();
            prop_assert_eq!(raw_c(&set), c, "a 14.14 centre is taken exactly");
            // Coefficients rounded to the nearest 2^-16.
            let mr = params.matrix();
            for (i, j) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                prop_assert!((set.m()[i][j].to_num::<f64>() - mr[(i, j)]).abs() <= 1.0 / 131072.0);
            }
            let code = set.apply(fx(p));
            prop_assert!(!code.clamped);
            let r = reference_dac(&params, lsb(p));
            let b = pre_floor_error_bound(&params);
            prop_assert!(b < 0.604);
            for (k, ri) in [(code.x, r.0), (code.y, r.1)] {
                let k = k as f64;
                prop_assert!((k - ri.floor()).abs() <= 1.0, "code {} vs floor(r) = {}", k, ri.floor());
                prop_assert!(((ri - b) - 1e-9).floor() <= k && k <= ((ri + b) + 1e-9).floor(), "code {} r {} B {}", k, ri, b);
            }
            // Against the real-valued transform with the register values: only the truncation of q remains.
            let rs = reference_dac_set(&set, lsb(p));
            let m = set.m();
            for (i, (k, ri)) in [(code.x, rs.0), (code.y, rs.1)].into_iter().enumerate() {
                let bi = (m[i][0].to_num::<f64>().abs() + m[i][1].to_num::<f64>().abs()) / 8.0;
                let k = k as f64;
                prop_assert!(((ri - bi) - 1e-9).floor() <= k && k <= ((ri + bi) + 1e-9).floor());
            }
            prop_assert_eq!(formula(raw_m(&set), c, set.o(), p), (code.x as i128, code.y as i128));
        }

        /// Points whose reference lies outside the DAC range by more than the error bound are clamped to the
        /// rail on their side (never wrapped) and flagged; an axis inside the range is unaffected.
        #[test]
        fn points_mapped_outside_saturate_on_their_side(
            theta in -PI..PI, scale in prop_oneof![-1.99998f64..=-0.05, 0.05f64..=1.99998],
            c in (raw_pos(), raw_pos()), p in (raw_pos(), raw_pos()),
            tx in prop_oneof![-32000i32..=-2, 16386i32..=48000], ty in -32000i32..=48000, swap in any::<bool>(),
        ) {
            let target = if swap { (ty, tx) } else { (tx, ty) };
            let params = aimed(scale, theta, c, p, target);
            prop_assume!(params.is_some());
            let params = params.unwrap();
            let set = params.to_set().unwrap();
            let code = set.apply(fx(p));
            let r = reference_dac(&params, lsb(p));
            prop_assert!(code.clamped);
            for (k, ri) in [(code.x, r.0), (code.y, r.1)] {
                if ri < -1.0 {
                    prop_assert_eq!(k, 0);
                } else if ri > 16385.0 {
                    prop_assert_eq!(k, 16383);
                } else if (1.0..=16382.0).contains(&ri) {
                    prop_assert!((k as f64 - ri.floor()).abs() <= 1.0);
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, max_global_rejects: 100_000, ..ProptestConfig::default() })]

        /// Through the core: programmed with `register_writes`, the sample's code on the DAC 3 edges after the
        /// pop is the datapath's, within one LSB of floor(reference) when not clamped; a clamped sample sets
        /// XFSAT and the record flag, an unclamped one flags no record.
        #[test]
        fn the_core_shows_the_transformed_sample(
            theta in -PI..PI, scale in -1.99998f64..=1.99998, c in (raw_pos(), raw_pos()),
            p in (raw_pos(), raw_pos()), target in (-3000i32..=19000, -3000i32..=19000),
        ) {
            let params = aimed(scale, theta, c, p, target);
            prop_assume!(params.is_some());
            let params = params.unwrap();
            let set = params.to_set().unwrap();
            let s = show(&set, p);
            let want = set.apply(fx(p));
            let o = s.o(SHOWN);
            prop_assert_eq!(s.g.xf_active(), set);
            prop_assert_eq!((o.dac_x, o.dac_y), (want.x, want.y));
            let r = reference_dac(&params, lsb(p));
            if !want.clamped {
                prop_assert!((o.dac_x as f64 - r.0.floor()).abs() <= 1.0 && (o.dac_y as f64 - r.1.floor()).abs() <= 1.0);
            } else {
                prop_assert_eq!(o.err & ERR_XFSAT, ERR_XFSAT);
            }
            let rec = ResultRecord::from_outputs(&s.o(18)).unwrap();
            prop_assert_eq!(rec.flags & RFLAG_XFSAT != 0, want.clamped);
            prop_assert_eq!(o.cnt_cfgerr, 0, "register_writes are all legal");
        }

        /// The parameter encoding here and `scan_iface::XfRegs::similarity` (which the task API checks paths
        /// through) give the same registers and the same writes, for any legal parameters.
        #[test]
        fn encoding_agrees_with_scan_iface(
            theta in -4.0 * PI..4.0 * PI, scale in -1.99998f64..=1.99998,
            c in (0.0f64..16383.99, 0.0f64..16383.99), o in (any::<i16>(), any::<i16>()),
        ) {
            let params = XfParams { scale, theta, centre: c, offset: (o.0 as i32, o.1 as i32) };
            let set = params.to_set().unwrap();
            let regs = scan_iface::XfRegs::similarity(scale, theta, c, params.offset).unwrap();
            prop_assert_eq!(set.to_regs(), regs);
            prop_assert_eq!(XfSet::from_regs(&regs), Ok(set));
            prop_assert_eq!(set.register_writes(), regs.writes());
        }

        /// Loading any register values through `register_writes` makes exactly them active.
        #[test]
        fn register_writes_load_any_set(
            m in [[raw_coef(), raw_coef()], [raw_coef(), raw_coef()]], c in (raw_pos(), raw_pos()),
            o in (raw_off(), raw_off()),
        ) {
            let set = XfSet::from_raw(m, c, o).unwrap();
            let mut g = Golden::new();
            for (a, d) in set.register_writes() {
                g.step(&write(a, d));
            }
            prop_assert_eq!((g.xf_active(), g.xf_shadow()), (set, set));
            prop_assert_eq!(g.outputs().cnt_cfgerr, 0);
        }

        /// Rotate by theta, then by -theta (centre and offset swapped so that the real composition is the
        /// identity), both through the core: the second code is within the derived bound of p,
        /// code2 in [floor(p - B), floor(p + B)] with B = round_trip_bound(1, theta) <= 2.268, so
        /// |code2 - floor(p)| <= 3 for every angle.
        #[test]
        fn rotating_back_returns_within_the_derived_bound(
            theta in -4.0 * PI..4.0 * PI, c1 in (2510i32..=13870, 2510i32..=13870),
            d in (-(2500i64 << 14)..=(2500i64 << 14), -(2500i64 << 14)..=(2500i64 << 14)),
            o1 in (7500i32..=8800, 7500i32..=8800), scaled in any::<bool>(), s in 0.5001f64..=1.99998, neg in any::<bool>(),
        ) {
            let s = if !scaled { 1.0 } else if neg { -s } else { s };
            let p = (((c1.0 as i64) << 14) + d.0, ((c1.1 as i64) << 14) + d.1);
            let p = (p.0 as u32, p.1 as u32);
            let t1 = XfParams { scale: s, theta, centre: (c1.0 as f64, c1.1 as f64), offset: o1 };
            let t2 = XfParams { scale: 1.0 / s, theta: -theta, centre: (o1.0 as f64, o1.1 as f64), offset: c1 };
            // Stage 1 through the core.
            let st1 = show(&t1.to_set().unwrap(), p);
            let code1 = (st1.o(SHOWN).dac_x, st1.o(SHOWN).dac_y);
            // Not clamped: no XFSAT event at the sample's edge (the resting position before it may be).
            prop_assert_eq!(st1.o(SHOWN).cnt_xfsat, st1.o(SHOWN - 1).cnt_xfsat);
            // Stage 2: the first code, as a position, through the core with the inverse parameters.
            let st2 = show(&t2.to_set().unwrap(), ((code1.0 as u32) << 14, (code1.1 as u32) << 14));
            let code2 = (st2.o(SHOWN).dac_x as f64, st2.o(SHOWN).dac_y as f64);
            prop_assert_eq!(st2.o(SHOWN).cnt_xfsat, st2.o(SHOWN - 1).cnt_xfsat);
            let b = round_trip_bound(s, theta);
            let pl = lsb(p);
            for (k, pi) in [(code2.0, pl.0), (code2.1, pl.1)] {
                prop_assert!((pi - b).floor() <= k && k <= (pi + b).floor(), "code2 {} p {} B {}", k, pi, b);
                if !scaled {
                    prop_assert!(b <= 2.268);
                    prop_assert!((k - pi.floor()).abs() <= 3.0);
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// The identity passes every position through exactly.
        #[test]
        fn identity_is_exact(p in (raw_pos(), raw_pos())) {
            let c = XfSet::IDENTITY.apply(fx(p));
            prop_assert_eq!(c, XfCode { x: (p.0 >> 14) as u16, y: (p.1 >> 14) as u16, clamped: false });
        }
    }
}
