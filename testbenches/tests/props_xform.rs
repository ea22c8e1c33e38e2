//! Beam transform (SPEC section 12) properties, on RTL and golden model in lockstep: identity, the bound
//! against the nalgebra reference, rotate-and-back, saturation, and the task API's check through the transform.

mod common;

use common::{raw_task, Tb};
use proptest::prelude::*;
use scan_golden::xf_reference::{reference_dac, round_trip_bound, XfParams, XF_SCALE_MAX};
use scan_iface::*;
use scan_testbench::source::SequenceSource;

/// Program `writes` (shadow registers + commit) and let them settle.
fn program(tb: &mut Tb, writes: &[(u8, u32)]) {
    for &(addr, data) in writes {
        tb.reg(addr, data);
        tb.step();
    }
    tb.run(4);
}

/// The DAC code pair showing sample 0 of a single-pixel task at raw position `p` (settle 0).
fn code_at(tb: &mut Tb, p: (u32, u32)) -> (u16, u16, Outputs) {
    let k = tb.c.drv.log.tasks.len();
    let mut t = raw_task(0.0, 0.0, 0.0, 0.0, 1, 0, 0, 0);
    t.x = p.0;
    t.y = p.1;
    tb.task(t);
    tb.run(12);
    let j = tb.accepted(k) + 1 + XF_LATENCY;
    let o = *tb.out(j);
    (o.dac_x, o.dac_y, o)
}

/// SPEC section 12 by hand, for one axis pair: q = floor((p - c) / 2^11) in 2^-3 LSB, u = m_r0 qx + m_r1 qy in
/// 2^-19 LSB, code = o + floor(u / 2^19); returns the unclamped codes.
fn xf_by_hand(x: &XfRegs, p: (u32, u32)) -> (i64, i64) {
    let qx = (p.0 as i64 - x.centre.0 as i64) >> 11;
    let qy = (p.1 as i64 - x.centre.1 as i64) >> 11;
    let m = x.m.map(|v| v as i64);
    (x.offset.0 as i64 + ((m[0] * qx + m[1] * qy) >> 19), x.offset.1 as i64 + ((m[2] * qx + m[3] * qy) >> 19))
}

fn clamped(v: (i64, i64)) -> bool {
    !(0..=16383).contains(&v.0) || !(0..=16383).contains(&v.1)
}

fn sat14(v: (i64, i64)) -> (u16, u16) {
    (v.0.clamp(0, 16383) as u16, v.1.clamp(0, 16383) as u16)
}

/// Any register values: full-range coefficients (signed 2.16), centre anywhere (14.14), offset any 16-bit value
/// (biased towards the range so that not every code clamps).
fn any_regs() -> impl Strategy<Value = XfRegs> {
    let coef = XF_COEF_MIN..=XF_COEF_MAX;
    (
        [coef.clone(), coef.clone(), coef.clone(), coef],
        (0u32..1 << 28, 0u32..1 << 28),
        prop_oneof![(0i16..16384, 0i16..16384), (any::<i16>(), any::<i16>())],
    )
        .prop_map(|(m, centre, offset)| XfRegs { m, centre, offset })
}

fn params() -> impl Strategy<Value = XfParams> {
    (-XF_SCALE_MAX..XF_SCALE_MAX, -10.0f64..10.0, 0.0f64..16383.0, 0.0f64..16383.0, -20000i32..20000, -20000i32..20000)
        .prop_map(|(scale, theta, cx, cy, ox, oy)| XfParams {
            scale,
            theta,
            centre: (cx.floor(), cy.floor()),
            offset: (ox, oy),
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any angle and scale in the documented range: every code is within one LSB of floor(reference), except
    /// where the reference is within a bound of the range ends (there the code must be clamped, never wrapped).
    #[test]
    fn dac_within_one_lsb_of_nalgebra_reference(xf in params(), px in 0u32..1 << 28, py in 0u32..1 << 28) {
        let mut tb = Tb::new("prop_xf_reference", SequenceSource::new(vec![1000]));
        program(&mut tb, &xf.register_writes().unwrap());
        let (x, y, o) = code_at(&mut tb, (px, py));
        let r = reference_dac(&xf, (px as f64 / 16384.0, py as f64 / 16384.0));
        for (code, rv, axis) in [(x, r.0, 'x'), (y, r.1, 'y')] {
            if (1.0..16383.0).contains(&rv) {
                prop_assert!((code as f64 - rv.floor()).abs() <= 1.0, "{}: code {} reference {}", axis, code, rv);
            } else if rv < -1.0 {
                prop_assert_eq!(code, 0, "{}: below the range must clamp to 0 (reference {})", axis, rv);
            } else if rv >= 16385.0 {
                prop_assert_eq!(code, 16383, "{}: above the range must clamp (reference {})", axis, rv);
            }
        }
        // The record flag belongs to this sample alone (the sticky err bit may come from the resting beam).
        let flags = tb.c.drv.log.results.last().map(|r| r.1.flags).unwrap_or(0);
        let far = r.0 < -1.0 || r.0 >= 16385.0 || r.1 < -1.0 || r.1 >= 16385.0;
        if far {
            prop_assert!(flags & RFLAG_XFSAT != 0 && o.err & ERR_XFSAT != 0 && o.cnt_xfsat > 0, "a clamped code must flag XFSAT");
        }
        if (1.0..16383.0).contains(&r.0) && (1.0..16383.0).contains(&r.1) {
            prop_assert_eq!(flags & RFLAG_XFSAT, 0);
        }
        tb.assert_lockstep();
    }

    /// Rotate by theta (scale s), then by -theta (scale 1/s) about the first offset: back within the derived
    /// bound of floor(p).
    #[test]
    fn rotate_then_back_returns_within_bound(
        theta in -7.0f64..7.0, scale in 0.51f64..1.5, cx in 2000u32..14000, cy in 2000u32..14000,
        ox in 4500i32..11800, oy in 4500i32..11800, dx in -2000i32..2000, dy in -2000i32..2000,
    ) {
        // Integer centre and offset anywhere (the bound's derivation needs integers), the point within 2000 LSB
        // of the centre so that its image (within 1.5 sqrt(2) 2000 of the offset) is not clamped.
        let c1 = (cx as f64, cy as f64);
        let o1 = (ox, oy);
        let (px, py) = ((cx as i32 + dx) as u32, (cy as i32 + dy) as u32);
        let fwd = XfParams { scale, theta, centre: c1, offset: o1 };
        let back = XfParams { scale: 1.0 / scale, theta: -theta, centre: (o1.0 as f64, o1.1 as f64), offset: (c1.0 as i32, c1.1 as i32) };
        let p = ((px << 14) | 0x1234, (py << 14) | 0x2345);
        let mut tb = Tb::new("prop_xf_round_trip", SequenceSource::new(vec![1000]));
        program(&mut tb, &fwd.register_writes().unwrap());
        let (x1, y1, _) = code_at(&mut tb, p);
        program(&mut tb, &back.register_writes().unwrap());
        let (x2, y2, _) = code_at(&mut tb, ((x1 as u32) << 14, (y1 as u32) << 14));
        let b = round_trip_bound(scale, theta);
        for (code, orig) in [(x2, p.0 >> 14), (y2, p.1 >> 14)] {
            prop_assert!((code as f64 - orig as f64).abs() <= b.ceil(), "code {} vs floor(p) {} (bound {:.3})", code, orig, b);
        }
        tb.assert_lockstep();
    }

    /// A path the transform would push off the range is rejected by the task API; forced anyway it clamps and
    /// flags identically in RTL and golden, and the DAC never wraps.
    #[test]
    fn transformed_overflow_rejected_by_api_and_clamped_when_forced(theta in -3.2f64..3.2, len in 2000u32..8000) {
        // Rotation about (8192, 8192) onto an off-centre offset: a line from the centre along +x maps to
        // (12000 + t cos, 4000 + t sin), which leaves the range for some angles and lengths and not for others.
        let xf = XfRegs::similarity(1.0, theta, (8192.0, 8192.0), (12000, 4000)).unwrap();
        let task = ScanTask::line((8192.0, 8192.0), (8192.0 + len as f64, 8192.0), 64, 1, 0, 0, 1, MODE_TRACK).unwrap();
        let mut planner = BeamPlanner::new();
        planner.set_transform(xf);
        let verdict = planner.plan(&task);
        let mut tb = Tb::new("prop_xf_overflow", SequenceSource::new(vec![1000]));
        program(&mut tb, &xf.writes());
        let hw = task.to_hw();
        tb.task(hw);
        tb.run(64 + 20);
        let j = tb.accepted(0) + 1 + XF_LATENCY;
        let mut prev = (tb.out(j).dac_x as i64, tb.out(j).dac_y as i64);
        let (c, s) = (theta.cos(), theta.sin());
        for e in j + 1..=j + 64 {
            let cur = (tb.out(e).dac_x as i64, tb.out(e).dac_y as i64);
            // Along the rotated direction (c, s) each code moves monotonically (or sticks at a rail): a wrap
            // would jump by thousands of codes against the direction.
            prop_assert!((cur.0 - prev.0) as f64 * c.signum() >= -1.0 || c.abs() < 1e-3, "x wrapped at edge {}", e);
            prop_assert!((cur.1 - prev.1) as f64 * s.signum() >= -1.0 || s.abs() < 1e-3, "y wrapped at edge {}", e);
            prev = cur;
        }
        let o = *tb.out(tb.edge() - 1);
        // By hand (section 12): which of the 64 samples (k = 0..63) and the final step (k = 64) clamp. Every
        // code on the DAC is the hand-computed one, clamped.
        let path = |k: u64| ((hw.x as i64 + k as i64 * hw.dx_raw()) as u32, hw.y);
        let mut sample_clamps = 0u64;
        for k in 0..=64u64 {
            let v = xf_by_hand(&xf, path(k));
            prop_assert_eq!((tb.out(j + k).dac_x, tb.out(j + k).dac_y), sat14(v), "code of step {}", k);
            if k < 64 && clamped(v) {
                sample_clamps += 1;
            }
        }
        let final_clamps = clamped(xf_by_hand(&xf, path(64)));
        // The line's record flag: some sample of this line was clamped (the sticky err bit may also come from
        // the beam resting at the reset position, which this transform can map off the range).
        let flagged = tb.c.drv.log.results.last().map(|r| r.1.flags & RFLAG_XFSAT != 0).unwrap_or(false);
        prop_assert_eq!(flagged, sample_clamps > 0);
        // One XFSAT event per edge that shows a clamped code: over the 64 sample edges exactly the clamped ones.
        let events = tb.out(j + 63).cnt_xfsat as u64 - tb.out(j - 1).cnt_xfsat as u64;
        prop_assert_eq!(events, sample_clamps);
        // The API's check is exact for this path (one term of the sum is constant): it rejects the task iff a
        // sample or the final step would clamp.
        prop_assert_eq!(verdict.is_err(), sample_clamps > 0 || final_clamps, "API verdict {:?}", verdict);
        let g = tb.c.ls.reference.outputs();
        prop_assert_eq!((g.err, g.cnt_xfsat), (o.err, o.cnt_xfsat));
        tb.assert_lockstep();
    }
}

#[test]
fn identity_passes_codes_through_exactly() {
    let mut tb = Tb::new("xf_identity", SequenceSource::new(vec![1000]));
    for p in [(0u32, 0u32), (1, (1 << 28) - 1), (0x0123_4567, 0x00ab_cdef), ((1 << 28) - 1, 1 << 14)] {
        let (x, y, _) = code_at(&mut tb, p);
        assert_eq!((x as u32, y as u32), (p.0 >> 14, p.1 >> 14));
    }
    tb.assert_lockstep();
}

#[test]
fn scan_iface_and_golden_reference_encode_the_same_registers() {
    // Two encodings of the same parameters (the API's and the reference's) must agree bit for bit.
    for (s, th) in [(1.0, 0.0), (0.5, 1.0), (1.9, -2.5), (0.73, 3.1), (-1.2, 0.3)] {
        let a = XfRegs::similarity(s, th, (8000.25, 100.5), (-7, 300)).unwrap().writes();
        let b =
            XfParams { scale: s, theta: th, centre: (8000.25, 100.5), offset: (-7, 300) }.register_writes().unwrap();
        assert_eq!(a, b, "scale {s} theta {th}");
    }
}

#[test]
fn commit_switches_between_two_consecutive_edges() {
    // Shadow writes are invisible until the commit; the DAC changes XF_LATENCY edges after the commit edge, both
    // axes at once, to the code section 12 gives for a general matrix (not a scaled rotation), a fractional
    // centre and an offset unlike the centre.
    let mut tb = Tb::new("xf_commit_atomic", SequenceSource::new(vec![1000]));
    let p = (5000 << 14, 6000 << 14);
    let (x0, _, _) = code_at(&mut tb, p);
    assert_eq!(x0, 5000);
    let regs = XfRegs {
        m: [49152, -20480, 81920, 32768], // 0.75, -0.3125, 1.25, 0.5
        centre: ((5123 << 14) | 0x2000, (7000 << 14) | 0x1000),
        offset: (300, 1200),
    };
    // By hand: p - c = (-123.5, -1000.25) (exact in 2^-3 steps); u = 0.75 (-123.5) - 0.3125 (-1000.25) = 219.95,
    // v = 1.25 (-123.5) + 0.5 (-1000.25) = -654.5; codes 300 + floor(u) = 519, 1200 + floor(v) = 545.
    let want = sat14(xf_by_hand(&regs, p));
    assert_eq!(want, (519, 545), "hand arithmetic");
    let xf = regs.writes();
    for &(addr, data) in &xf[..8] {
        tb.reg(addr, data);
        tb.step();
    }
    tb.run(10);
    assert_eq!(dac(&tb), (5000, 6000), "shadow writes must not reach the DAC");
    tb.reg(xf[8].0, xf[8].1);
    let commit = tb.edge();
    tb.run(8);
    for e in commit..commit + XF_LATENCY {
        assert_eq!((tb.out(e).dac_x, tb.out(e).dac_y), (5000, 6000), "edge {e}: old set");
    }
    let e = commit + XF_LATENCY;
    assert_eq!((tb.out(e).dac_x, tb.out(e).dac_y), want, "edge {e}: new set, both axes at once");
    tb.assert_lockstep();
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Commit an arbitrary transform (any coefficients, centre and offset) at any edge of a scan that itself
    /// runs under another arbitrary transform: the DAC after edge e shows the transform of the position register
    /// after e-3 with the set active after e-3 (old before the commit edge, new from it on), as computed by hand
    /// from section 12; XFSAT counts each edge showing a clamped code and flags the line iff a sample clamped.
    #[test]
    fn commit_while_scanning_applies_from_the_next_position(
        old in any_regs(), new in any_regs(), s in (0u32..1 << 28, 0u32..1 << 28), e_pt in (0u32..1 << 28, 0u32..1 << 28),
        n in 2u16..48, at in 0u64..56,
    ) {
        let mut tb = Tb::new("prop_xf_commit_scanning", SequenceSource::new(vec![1000]));
        program(&mut tb, &old.writes());
        for &(addr, data) in &new.writes()[..8] {
            tb.reg(addr, data);
            tb.step();
        }
        let m = n as i64;
        let d = ((e_pt.0 as i64 - s.0 as i64) / m, (e_pt.1 as i64 - s.1 as i64) / m);
        let mut t = raw_task(0.0, 0.0, 0.0, 0.0, n, 0, 0, 0);
        (t.x, t.y, t.dx, t.dy) = (s.0, s.1, enc28(d.0), enc28(d.1));
        tb.task(t);
        let j0 = tb.edge() + 1; // the FIFO is empty and the engine idle: accepted now, popped at the next edge
        let commit = j0 + at;
        tb.c.drv.push_reg(scan_testbench::driver::RegWrite { at_cycle: commit, addr: REG_XF_COMMIT, data: 1 });
        tb.run(m as u64 + at + 16);
        prop_assert_eq!(tb.accepted(0) + 1, j0);
        // The position register after edge e (the beam rests at 0 before the pop: nothing moved it since reset).
        let reg_after = |e: u64| -> (u32, u32) {
            if e < j0 {
                (0, 0)
            } else {
                let k = (e - j0).min(m as u64) as i64;
                ((s.0 as i64 + k * d.0) as u32, (s.1 as i64 + k * d.1) as u32)
            }
        };
        let set_after = |e: u64| if e >= commit { &new } else { &old };
        let (first, last) = (j0, j0 + m as u64 + at + 8);
        let mut events = 0;
        let mut sample_clamp = false;
        for e in first..=last {
            let v = xf_by_hand(set_after(e - XF_LATENCY), reg_after(e - XF_LATENCY));
            prop_assert_eq!((tb.out(e).dac_x, tb.out(e).dac_y), sat14(v), "DAC after edge {} (commit at {}, pop at {})", e, commit, j0);
            events += clamped(v) as u64;
            let k = e - XF_LATENCY;
            if k >= j0 && k < j0 + m as u64 {
                sample_clamp |= clamped(v);
            }
        }
        let counted = tb.out(last).cnt_xfsat as u64 - tb.out(first - 1).cnt_xfsat as u64;
        prop_assert_eq!(counted, events, "one XFSAT event per edge showing a clamped code");
        let flags = tb.c.drv.log.results.first().map(|r| r.1.flags & RFLAG_XFSAT != 0);
        prop_assert_eq!(flags, Some(sample_clamp));
        tb.assert_lockstep();
    }
}

fn dac(tb: &Tb) -> (u16, u16) {
    let o = tb.out(tb.edge() - 1);
    (o.dac_x, o.dac_y)
}
