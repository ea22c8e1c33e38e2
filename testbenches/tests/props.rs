//! Property tests (proptest) on RTL and golden model in lockstep.

mod common;

use common::Tb;
use proptest::prelude::*;
use scan_iface::*;
use scan_testbench::source::SequenceSource;

fn legal_task() -> impl Strategy<Value = (ScanTask, u32, u32)> {
    (
        0u32..16384 << 14,
        0u32..16384 << 14,
        -(40i32 << 14)..(40 << 14),
        -(40i32 << 14)..(40 << 14),
        1u32..=48,
        0u32..=3,
        0u32..=4,
    )
        .prop_filter_map("path must stay in range", |(x, y, dx, dy, n, a, s)| {
            let spec = TaskSpec {
                start: Start::Jump { x: Pos::from_bits(x), y: Pos::from_bits(y), settle: s },
                dx: Incr::from_bits(dx / (n << a) as i32),
                dy: Incr::from_bits(dy / (n << a) as i32),
                n,
                avg: 1 << a,
                thresh: 100,
                id: 1,
                mode: MODE_TRACK,
            };
            let t = ScanTask::new(spec).ok()?;
            t.end_from((0, 0)).ok()?;
            Some((t, s, 1 << a))
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Every accepted task: each sample shows floor(S + k d) exactly, the beam ends within one LSB of the exact
    /// end point S + N A d, never saturates and never wraps.
    #[test]
    fn accepted_task_ends_within_one_lsb_and_never_wraps((task, settle, _a) in legal_task()) {
        let hw = BeamPlanner::new().plan(&task).unwrap();
        let mut tb = Tb::new("prop_accepted_task", SequenceSource::new(vec![3000, 200]));
        tb.task(hw);
        let m = task.samples();
        tb.run(m + settle as u64 + 20);
        let j = tb.accepted(0) + 1 + XF_LATENCY + settle as u64;
        let (sx, sy) = (hw.x as i64, hw.y as i64);
        for k in 0..=m {
            let ex = sx + k as i64 * hw.dx_raw();
            let ey = sy + k as i64 * hw.dy_raw();
            let o = tb.out(j + k);
            prop_assert_eq!(o.dac_x as i64, ex >> 14, "x at sample {}", k);
            prop_assert_eq!(o.dac_y as i64, ey >> 14, "y at sample {}", k);
        }
        let end = task.end_from((0, 0)).unwrap();
        let o = *tb.out(j + m);
        prop_assert!((o.dac_x as f64 - end.0 as f64 / 16384.0).abs() < 1.0);
        prop_assert!((o.dac_y as f64 - end.1 as f64 / 16384.0).abs() < 1.0);
        prop_assert_eq!(o.err & ERR_SAT, 0);
        tb.assert_lockstep();
    }

    /// A forced path off the range saturates and flags identically in RTL and golden; the DAC never wraps.
    #[test]
    fn forced_overflow_saturates_and_flags_identically(
        x in 0u32..16384 << 14, y in 0u32..16384 << 14,
        dx in prop_oneof![(1i64 << 16)..(1 << 22), -(1i64 << 22)..-(1 << 16)],
        n in 2u16..200,
    ) {
        let hw = HwTask { x, y, dx: enc28(dx), dy: 0, n, avg: 0, settle: 0, thresh: 0, id: 3, mode: MODE_TRACK, cont: false };
        let exact_end = x as i64 + n as i64 * dx;
        let leaves = !(0..=POS_MAX_RAW as i64).contains(&exact_end);
        let mut tb = Tb::new("prop_forced_overflow", SequenceSource::new(vec![1000]));
        tb.task(hw);
        tb.run(n as u64 + 20);
        let j = tb.accepted(0) + 1 + XF_LATENCY;
        let mut prev = tb.out(j).dac_x as i64;
        for e in j + 1..=j + n as u64 {
            let v = tb.out(e).dac_x as i64;
            prop_assert!((v - prev) * dx.signum() >= 0, "x moved against the increment at edge {}: {} -> {}", e, prev, v);
            prev = v;
        }
        let o = *tb.out(tb.edge() - 1);
        prop_assert_eq!(o.err & ERR_SAT != 0, leaves);
        if leaves {
            prop_assert_eq!(o.dac_x, if dx > 0 { 16383 } else { 0 });
            prop_assert!(o.cnt_sat > 0);
            let g = tb.c.ls.reference.outputs();
            prop_assert_eq!((g.err & ERR_SAT, g.cnt_sat), (o.err & ERR_SAT, o.cnt_sat));
        }
        tb.assert_lockstep();
    }

    /// Sums never overflow: any N up to 16384 with full-scale-ish pixels matches the closed form.
    #[test]
    fn sums_match_closed_form_at_the_extremes(n in prop_oneof![Just(16384u32), 1u32..=16384], p in 15000u16..=16383, t in 0u16..200) {
        let mut tb = Tb::new("prop_sums_extremes", SequenceSource::new(vec![p]));
        let task = ScanTask::line((100.0, 100.0), (100.0, 16000.0), n, 1, 0, t as u32, 9, MODE_TRACK).unwrap();
        tb.task(BeamPlanner::new().plan(&task).unwrap());
        tb.run(n as u64 + 30);
        tb.assert_lockstep(); // a divergence is reported as such before the closed-form checks
        let r = tb.c.drv.log.results.first().map(|r| r.1);
        prop_assert!(r.is_some());
        let r = r.unwrap();
        let (n64, tv) = (n as u64, (p - t) as u64);
        prop_assert_eq!(r.sv as u64, n64 * tv);
        prop_assert_eq!(r.sw, tv * n64 * (n64 - 1) / 2);
        prop_assert_eq!(r.nabove as u64, if p > t { n64 } else { 0 });
        tb.assert_lockstep();
    }
}
