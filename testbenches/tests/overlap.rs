//! The overlapped locksteps, both directions (reference and compare on a second thread, [`OverlapLockstep`];
//! device and compare on a second thread, [`LeadLockstep`]), must find exactly what the single-thread lockstep
//! finds: the same first cycle, the same listed mismatches, the same windows and the same waveform, also when
//! the divergence falls in the middle of a batch; a panic on the second thread must fail the run; the queue
//! must bound how far the calling thread runs ahead.

use scan_golden::Golden;
use scan_iface::{Inputs, Outputs, ScanCoreModel};
use scan_testbench::driver::Driver;
use scan_testbench::lockstep::overlap::{BATCH, QUEUE_BATCHES};
use scan_testbench::source::SyntheticSource;
use scan_testbench::stimulus::{RandomStream, StreamConfig};
use scan_testbench::{LeadLockstep, Lockstep, OverlapLockstep, Piped, Report, RunInfo};

/// Inputs of a seeded random run driven against the golden model.
fn trace(len: usize, seed: u64) -> Vec<Inputs> {
    let mut g = Golden::new();
    let mut drv = Driver::new(SyntheticSource::new(seed, 2), seed);
    drv.keep_log = false;
    let mut stream = RandomStream::new(StreamConfig::default(), seed);
    drv.push_reset(0);
    let mut prev = Outputs::default();
    (0..len)
        .map(|_| {
            stream.feed_after(&mut drv, Some(&prev));
            let i = drv.inputs(&prev);
            prev = g.step(&i);
            i
        })
        .collect()
}

/// The golden model, wrong in `res_sv` on valid results from cycle `at` on, and in `dac_x` at cycle `at2`.
struct Broken {
    g: Golden,
    cycle: u64,
    at: u64,
    at2: u64,
}

impl ScanCoreModel for Broken {
    fn step(&mut self, i: &Inputs) -> Outputs {
        let mut o = self.g.step(i);
        if self.cycle >= self.at && o.res_valid != 0 {
            o.res_sv ^= 1;
        }
        if self.cycle == self.at2 {
            o.dac_x ^= 4;
        }
        self.cycle += 1;
        o
    }
    fn outputs(&self) -> Outputs {
        self.g.outputs()
    }
}

#[test]
fn overlap_reports_exactly_what_the_single_thread_lockstep_reports() {
    same_report_as_single(BATCH);
}

/// Another batch size (7: not a divisor of anything in the run) finds the same, cycle for cycle.
#[test]
fn other_batch_sizes_report_the_same() {
    same_report_as_single(7);
}

#[test]
fn a_batch_size_out_of_range_is_refused_by_name() {
    for b in [0, (1 << 16) + 1] {
        let e = OverlapLockstep::with_batch(Golden::new(), Golden::new(), RunInfo::default(), b).err().unwrap();
        assert_eq!(e, format!("overlap batch = {b}: allowed 1..=65536"));
    }
}

/// The same reports with the golden model leading on the calling thread and the broken device on the second.
#[test]
fn the_lead_direction_reports_exactly_what_the_single_thread_lockstep_reports() {
    lead_same_report_as_single(BATCH);
    lead_same_report_as_single(7);
}

#[test]
fn the_lead_direction_refuses_a_batch_size_out_of_range_by_name() {
    let e = LeadLockstep::with_batch(Golden::new(), Golden::new(), RunInfo::default(), 0).err().unwrap();
    assert_eq!(e, "overlap batch = 0: allowed 1..=65536");
}

fn lead_same_report_as_single(batch: usize) {
    let (at2, at) = (2000 + BATCH as u64 / 2, 30_000);
    let tr = trace(60_000, 9);
    let dir = std::env::temp_dir().join(format!("scan-lead-test-{}-{batch}", std::process::id()));
    let info = |name: &str| RunInfo { name: name.into(), seed: 9, replay: "replay".into() };
    let broken = || Broken { g: Golden::new(), cycle: 0, at, at2 };

    // The broken model is the device in both; the lead direction runs it on the second thread.
    let mut single = Lockstep::new(broken(), Golden::new(), info("single"));
    single.set_vcd_dir(Some(dir.join("single")));
    let mut lead = LeadLockstep::with_batch(broken(), Golden::new(), info("single"), batch).unwrap();
    lead.set_vcd_dir(Some(dir.join("lead")));
    let mut golden = Golden::new();
    for i in &tr {
        single.step(i);
        assert_eq!(lead.step(i), golden.step(i), "the caller gets the reference's outputs");
    }
    lead.sync();
    assert_eq!(lead.checked_cycles(), tr.len() as u64);
    assert_eq!(lead.mismatching_cycles(), single.mismatching_cycles());
    let (a, b) = (single.finish(), lead.finish());
    assert_same_reports(&a, &b, at2);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `b` (an overlapped run) says what `a` (the single-thread run) says, first divergence at `at2` on dac_x_o.
fn assert_same_reports(a: &Report, b: &Report, at2: u64) {
    assert!(!a.passed() && a.mismatching_cycles > 1, "the planted bugs must show: {a}");
    let first = a.first().unwrap();
    assert_eq!((first.cycle, first.port), (at2, "dac_x_o"));
    assert_eq!(b.cycles, a.cycles);
    assert_eq!(b.mismatching_cycles, a.mismatching_cycles);
    assert_eq!(b.mismatching_ports, a.mismatching_ports);
    assert_eq!(b.listed, a.listed);
    assert_eq!(b.windows, a.windows);
    assert!(a.windows >= 2, "the later res_sv mismatches open more windows");
    assert_eq!(b.uncaptured_mismatches, a.uncaptured_mismatches);
    let (va, vb) = (a.vcd.clone().unwrap().unwrap(), b.vcd.clone().unwrap().unwrap());
    assert_eq!(va.file_name(), vb.file_name());
    assert_eq!(std::fs::read(&va).unwrap(), std::fs::read(&vb).unwrap(), "the same waveform");
    let text = b.to_string();
    assert!(text.contains(&format!("first divergence: cycle {at2} port dac_x_o")), "{text}");
}

fn same_report_as_single(batch: usize) {
    // 2000 + BATCH / 2: the first divergence is not at a batch boundary of the default size.
    let (at2, at) = (2000 + BATCH as u64 / 2, 30_000);
    let tr = trace(60_000, 9);
    let dir = std::env::temp_dir().join(format!("scan-overlap-test-{}-{batch}", std::process::id()));
    let info = |name: &str| RunInfo { name: name.into(), seed: 9, replay: "replay".into() };
    let broken = || Broken { g: Golden::new(), cycle: 0, at, at2 };

    let mut single = Lockstep::new(Golden::new(), broken(), info("single"));
    single.set_vcd_dir(Some(dir.join("single")));
    let mut over = OverlapLockstep::with_batch(Golden::new(), broken(), info("single"), batch).unwrap();
    over.set_vcd_dir(Some(dir.join("overlap")));
    for i in &tr {
        assert_eq!(single.step(i), over.step(i), "the device outputs are the caller's in both modes");
    }
    assert_eq!(over.cycles(), tr.len() as u64);
    over.sync();
    assert_eq!(over.checked_cycles(), tr.len() as u64);
    assert_eq!(over.mismatching_cycles(), single.mismatching_cycles());
    let (a, b) = (single.finish(), over.finish());
    assert_same_reports(&a, &b, at2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn identical_models_pass_overlapped() {
    let tr = trace(20_000, 4);
    let mut over = OverlapLockstep::new(Golden::new(), Golden::new(), RunInfo::default());
    over.set_vcd_dir(None);
    for i in &tr {
        over.step(i);
    }
    let r = over.finish();
    assert!(r.passed(), "{r}");
    assert_eq!(r.cycles, 20_000);
}

/// A reference that panics at one cycle.
struct Panics(u64);

impl ScanCoreModel for Panics {
    fn step(&mut self, _: &Inputs) -> Outputs {
        self.0 -= 1;
        if self.0 == 0 {
            panic!("reference model failed on purpose");
        }
        Outputs::default()
    }
    fn outputs(&self) -> Outputs {
        Outputs::default()
    }
}

#[test]
#[should_panic(expected = "reference model failed on purpose")]
fn a_panic_of_the_reference_fails_the_run() {
    step_past_the_panic(&mut OverlapLockstep::new(Golden::new(), Panics(3 * BATCH as u64 + 7), RunInfo::default()));
}

#[test]
#[should_panic(expected = "reference model failed on purpose")]
fn a_panic_of_the_device_on_the_second_thread_fails_the_lead_run() {
    // `Panics` as the device this time (its message says reference: it is the same model).
    step_past_the_panic(&mut LeadLockstep::new(Panics(3 * BATCH as u64 + 7), Golden::new(), RunInfo::default()));
}

/// Steps well past the cycle at which the model on the second thread panics, then finishes.
fn step_past_the_panic(p: &mut impl Piped) {
    p.set_vcd_dir(None);
    let i = Inputs { rst: 1, ..Inputs::default() };
    for _ in 0..(QUEUE_BATCHES as u64 + 8) * BATCH as u64 {
        p.step(&i);
    }
    p.finish();
}

/// A reference much slower than the device.
struct Slow(Golden);

impl ScanCoreModel for Slow {
    fn step(&mut self, i: &Inputs) -> Outputs {
        let mut x = 0u64;
        for k in 0..200u64 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(k));
        }
        std::hint::black_box(x);
        self.0.step(i)
    }
    fn outputs(&self) -> Outputs {
        self.0.outputs()
    }
}

#[test]
fn the_queue_bounds_how_far_the_reference_leads() {
    let mut lead = LeadLockstep::new(Slow(Golden::new()), Golden::new(), RunInfo::default());
    assert_the_queue_bounds_the_lead(&mut lead);
}

#[test]
fn the_queue_bounds_how_far_the_device_runs_ahead() {
    let mut over = OverlapLockstep::new(Golden::new(), Slow(Golden::new()), RunInfo::default());
    assert_the_queue_bounds_the_lead(&mut over);
}

/// With the model on the second thread slowed down, the calling thread runs ahead by more than a batch but by no
/// more than the queued batches, the one being checked and the one being filled.
fn assert_the_queue_bounds_the_lead(p: &mut impl Piped) {
    let tr = trace(40 * BATCH, 5);
    p.set_vcd_dir(None);
    let bound = ((QUEUE_BATCHES + 2) * BATCH) as u64;
    let mut max_ahead = 0;
    for i in &tr {
        p.step(i);
        max_ahead = max_ahead.max(p.cycles() - p.checked_cycles());
    }
    assert!(max_ahead <= bound, "the calling thread ran {max_ahead} cycles ahead of the checker (bound {bound})");
    assert!(max_ahead > BATCH as u64, "the slow checker must fall behind by more than a batch: {max_ahead}");
    assert!(p.finish().passed());
}
