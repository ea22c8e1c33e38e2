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
    fn rotate_then_back_returns_within_bound(theta in -7.0f64..7.0, scale in 0.51f64..1.5, px in 4000u32..12000, py in 4000u32..12000) {
        let c1 = (8192.0, 8192.0);
        let o1 = (8192, 8192);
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
        // The line's record flag: a sample of this line was clamped (the sticky err bit may also come from
        // the beam resting at the reset position, which this transform maps off the range).
        let flagged = tb.c.drv.log.results.last().map(|r| r.1.flags & RFLAG_XFSAT != 0).unwrap_or(false);
        if verdict.is_ok() {
            prop_assert!(!flagged, "the API accepted a path that saturated through the transform");
        }
        if flagged {
            prop_assert!(verdict.is_err(), "saturation must have been predicted by the API");
        }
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
    // Shadow writes are invisible until the commit; the DAC changes XF_LATENCY edges after the commit edge.
    let mut tb = Tb::new("xf_commit_atomic", SequenceSource::new(vec![1000]));
    let (x0, _, _) = code_at(&mut tb, (5000 << 14, 6000 << 14));
    assert_eq!(x0, 5000);
    let xf = XfRegs::similarity(1.0, 0.0, (0.0, 0.0), (100, -50)).unwrap().writes();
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
    assert_eq!((tb.out(e).dac_x, tb.out(e).dac_y), (5100, 5950), "edge {e}: new set, both axes at once");
    tb.assert_lockstep();
}

fn dac(tb: &Tb) -> (u16, u16) {
    let o = tb.out(tb.edge() - 1);
    (o.dac_x, o.dac_y)
}
