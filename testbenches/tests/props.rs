//! Property tests (proptest) on RTL and golden model in lockstep.

mod common;

use common::Tb;
use proptest::prelude::*;
use scan_iface::*;
use scan_testbench::source::SequenceSource;

/// One axis of a path: a start biased to the rails (within 64 LSB of 0 or of the top) or anywhere.
fn start_raw() -> impl Strategy<Value = u32> {
    prop_oneof![0u32..64 << 14, (POS_MAX_RAW - (64 << 14))..=POS_MAX_RAW, 0u32..=POS_MAX_RAW]
}

/// log2 A over every averaging setting (0 ..= 14) and N such that M = N A stays at most 2048 (or A itself).
fn n_and_avg() -> impl Strategy<Value = (u16, u8)> {
    (0u8..=14, 1u16..=64).prop_map(|(a, n)| (n.min((2048u32 >> a).max(1) as u16).max(1), a))
}

/// A legal task over the full range: start and end anywhere in 0 ..= 16383.99993896 (biased to the rails), any
/// averaging; the increment is the exact (end - start) / M rounded toward zero (so the end point stays between
/// start and end), limited to the increment range.
fn full_range_task() -> impl Strategy<Value = HwTask> {
    (start_raw(), start_raw(), start_raw(), start_raw(), n_and_avg(), 0u16..=4).prop_map(
        |(x0, y0, x1, y1, (n, a), settle)| {
            let m = (n as i64) << a;
            let d = |s: u32, e: u32| ((e as i64 - s as i64) / m).clamp(-(1 << 27), (1 << 27) - 1);
            HwTask {
                x: x0,
                y: y0,
                dx: enc28(d(x0, x1)),
                dy: enc28(d(y0, y1)),
                n,
                avg: a,
                settle,
                thresh: 100,
                id: 1,
                mode: MODE_TRACK,
                cont: false,
            }
        },
    )
}

/// An increment of any size and sign: sub-LSB, a few LSB, or up to the increment range.
fn incr_raw() -> impl Strategy<Value = i64> {
    (prop_oneof![1i64..1 << 14, 1i64 << 14..1 << 20, 1i64 << 20..1 << 27], any::<bool>()).prop_map(|(m, neg)| {
        if neg {
            -m
        } else {
            m
        }
    })
}

/// Per axis, by hand from section 5: the first step k (1 ..= M) whose exact position S + k d leaves
/// 0 ..= 2^28-1, or `None`. With a constant increment the clamped path is clamp(S + k d), and once a step
/// saturates every later step does too (it starts on the rail and moves outwards).
fn first_saturating_step(s: u32, d: i64, m: u64) -> Option<u64> {
    let room = match d.signum() {
        0 => return None,
        1 => (POS_MAX_RAW - s) as i64,
        _ => s as i64,
    };
    let k = (room / d.abs()) as u64 + 1;
    (k <= m).then_some(k)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Every accepted task over the full range, from and to the rails, at every averaging setting: each sample
    /// shows floor(S + k d) exactly, the final step lands on S + M d, and nothing saturates or wraps.
    #[test]
    fn accepted_task_ends_within_one_lsb_and_never_wraps(hw in full_range_task()) {
        let m = hw.samples();
        let spec = TaskSpec {
            start: Start::Jump { x: Pos::from_bits(hw.x), y: Pos::from_bits(hw.y), settle: hw.settle as u32 },
            dx: Incr::from_bits(hw.dx_raw() as i32),
            dy: Incr::from_bits(hw.dy_raw() as i32),
            n: hw.n as u32,
            avg: 1 << hw.avg,
            thresh: 100,
            id: 1,
            mode: MODE_TRACK,
        };
        let task = ScanTask::new(spec).unwrap();
        prop_assert_eq!(BeamPlanner::new().plan(&task).unwrap(), hw, "the API accepts the path unchanged");
        let mut tb = Tb::new("prop_accepted_task", SequenceSource::new(vec![3000, 200]));
        tb.task(hw);
        tb.run(m + hw.settle as u64 + 20);
        let j = tb.accepted(0) + 1 + XF_LATENCY + hw.settle as u64;
        let (sx, sy) = (hw.x as i64, hw.y as i64);
        for k in 0..=m {
            let ex = sx + k as i64 * hw.dx_raw();
            let ey = sy + k as i64 * hw.dy_raw();
            prop_assert!((0..=POS_MAX_RAW as i64).contains(&ex) && (0..=POS_MAX_RAW as i64).contains(&ey));
            let o = tb.out(j + k);
            prop_assert_eq!(o.dac_x as i64, ex >> 14, "x at sample {}", k);
            prop_assert_eq!(o.dac_y as i64, ey >> 14, "y at sample {}", k);
        }
        let end = task.end_from((0, 0)).unwrap();
        let o = *tb.out(j + m);
        prop_assert_eq!((o.dac_x as u32, o.dac_y as u32), (end.0 >> 14, end.1 >> 14));
        prop_assert_eq!((o.err & ERR_SAT, o.cnt_sat), (0, 0));
        prop_assert_eq!(tb.c.drv.log.results.first().map(|r| r.1.flags & RFLAG_SAT), Some(0));
        tb.assert_lockstep();
    }

    /// A forced path from near a rail (or anywhere) past it, on either or both axes, in either direction, at
    /// every averaging setting: every sample and the final step show floor(clamp(S + k d)) (never a wrap), and
    /// the number of SAT events equals the number of saturating steps counted by hand from the task; the
    /// line's record has SAT iff a *sample* step saturated.
    #[test]
    fn forced_overflow_saturates_and_counts_every_step(
        x in start_raw(), y in start_raw(), dx in incr_raw(), dy in prop_oneof![Just(0i64), incr_raw()],
        (n, a) in n_and_avg(), swap in any::<bool>(),
    ) {
        let (x, y, dx, dy) = if swap { (y, x, dy, dx) } else { (x, y, dx, dy) };
        let hw = HwTask { x, y, dx: enc28(dx), dy: enc28(dy), n, avg: a, settle: 0, thresh: 0, id: 3, mode: MODE_TRACK, cont: false };
        let m = hw.samples();
        let kx = first_saturating_step(x, dx, m);
        let ky = first_saturating_step(y, dy, m);
        let first = match (kx, ky) { (Some(a), Some(b)) => Some(a.min(b)), (a, b) => a.or(b) };
        // Steps 1 ..= M-1 produce samples, step M is the final step; each saturating step is one event.
        let events = first.map_or(0, |k| m + 1 - k);
        let sample_sat = first.is_some_and(|k| k < m);
        let mut tb = Tb::new("prop_forced_overflow", SequenceSource::new(vec![1000]));
        tb.task(hw);
        tb.run(m + 20);
        let j = tb.accepted(0) + 1 + XF_LATENCY;
        let clamp = |v: i64| v.clamp(0, POS_MAX_RAW as i64) >> 14;
        for k in 0..=m {
            let o = tb.out(j + k);
            prop_assert_eq!(o.dac_x as i64, clamp(x as i64 + k as i64 * dx), "x at step {}", k);
            prop_assert_eq!(o.dac_y as i64, clamp(y as i64 + k as i64 * dy), "y at step {}", k);
        }
        let o = *tb.out(tb.edge() - 1);
        prop_assert_eq!(o.cnt_sat as u64, events.min(65535), "SAT events = saturating steps (first at {:?} of {})", first, m);
        prop_assert_eq!(o.err & ERR_SAT != 0, events > 0);
        let flags = tb.c.drv.log.results.first().map(|r| r.1.flags);
        prop_assert_eq!(flags.map(|f| f & RFLAG_SAT != 0), Some(sample_sat));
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
