//! X and reset checking (needs the `variants` feature: `cargo test --release -p scan-testbench --features
//! variants --test xprop`).
//!
//! * The X-unique model (`--x-assign unique --x-initial unique`) with seeded random reset values runs random
//!   streams with frequent resets in the middle of activity, in lockstep with the golden model, on several
//!   seeds: a register that matters but is not reset, or an explicit X that reaches an output, shows as a
//!   mismatch for some seed (the default model starts every such register at 0 and cannot see it).
//! * The RTL's invariant checks (`SCAN_ASSERT` + `$stop`) fail a test: the `fault_credit` model, one result
//!   credit too many, must stop a lockstep run with the credit message, where the sound model passes the same
//!   stream.

use rtl_sim::{Options, RandReset, RtlCore, Variant};
use scan_golden::Golden;
use scan_iface::ScanCoreModel;
use scan_testbench::driver::ReadyPolicy;
use scan_testbench::source::SyntheticSource;
use scan_testbench::stimulus::StreamConfig;
use scan_testbench::{cycles_scale, drive_random, Cosim, RunInfo};

/// The seeds of the random reset values: `SCAN_X_SEEDS` (comma-separated) or 1, 2, 3, 4.
fn x_seeds() -> Vec<u32> {
    std::env::var("SCAN_X_SEEDS")
        .ok()
        .map(|s| s.split(',').map(|x| x.trim().parse().expect("SCAN_X_SEEDS: comma-separated integers")).collect())
        .unwrap_or_else(|| vec![1, 2, 3, 4])
}

fn core(variant: Variant, rand_reset: RandReset) -> RtlCore {
    RtlCore::with_options(Options { variant, rand_reset, panic_on_violation: true }).unwrap()
}

/// A stream with resets in the middle of activity (about one every 5000 cycles) and every kind of task.
fn reset_heavy() -> StreamConfig {
    StreamConfig {
        resets_per_million: 200,
        invalid_per_mille: 50,
        overflow_per_mille: 50,
        regwrite_per_mille: 10,
        policy: ReadyPolicy { res_ready_per_mille: 400, pix_ready_per_mille: 600 },
        ..StreamConfig::default()
    }
}

fn lockstep(rtl: RtlCore, name: &str, seed: u64, cfg: StreamConfig, cycles: u64) -> scan_testbench::RandomRunStats {
    let info = RunInfo {
        name: name.into(),
        seed,
        replay: format!("SCAN_X_SEEDS={seed} cargo test --release -p scan-testbench --features variants --test xprop"),
    };
    let (t, r, p) = rtl.options().variant.depths();
    let mut c = Cosim::new(rtl, Golden::with_depths(t, r, p), SyntheticSource::new(seed, (seed % 8) as usize), info);
    let stats = drive_random(&mut c, cfg, seed, cycles);
    c.finish().assert_clean();
    stats
}

#[test]
fn random_reset_values_differ_by_seed_and_repeat_for_a_seed() {
    // Power-up outputs (before any reset) come from registers: with random reset they must depend on the seed
    // and be the same for the same seed; with zeros they are the default model's.
    let power_up = |v: Variant, r: RandReset| core(v, r).outputs();
    let zeros = power_up(Variant::XUnique, RandReset::Zeros);
    assert_eq!(zeros, power_up(Variant::Default, RandReset::Zeros), "X-unique with zeros = the default model");
    let seeds = x_seeds();
    let random: Vec<_> = seeds.iter().map(|&s| power_up(Variant::XUnique, RandReset::Random(s))).collect();
    for (s, o) in seeds.iter().zip(&random) {
        assert_eq!(*o, power_up(Variant::XUnique, RandReset::Random(*s)), "seed {s}: power-up state not repeatable");
        assert_ne!(*o, zeros, "seed {s}: random reset left every output register at 0");
    }
    if seeds.len() > 1 {
        assert!(random.windows(2).any(|w| w[0] != w[1]), "all seeds gave the same power-up state");
    }
    // And the reset cycle itself brings every seed to the same, specified, state.
    for &s in &seeds {
        let mut c = core(Variant::XUnique, RandReset::Random(s));
        let o = c.step(&scan_iface::Inputs { rst: 1, ..Default::default() });
        assert_eq!(o, scan_iface::Outputs { task_ready: 1, ..Default::default() }, "seed {s}: state after reset");
    }
}

#[test]
fn x_unique_random_reset_lockstep_on_several_seeds() {
    let cycles = 200_000 * cycles_scale();
    for seed in x_seeds() {
        let rtl = core(Variant::XUnique, RandReset::Random(seed));
        let st = lockstep(rtl, "x_unique_reset_heavy", seed as u64, reset_heavy(), cycles);
        assert!(st.resets >= 3, "seed {seed}: only {} resets in {cycles} cycles", st.resets);
        assert!(st.results > 0 && st.pixels > 0, "seed {seed}: no results or pixels");
        eprintln!(
            "x_unique seed {seed}: {} cycles, {} tasks, {} results, {} pixels, {} resets",
            st.cycles, st.tasks, st.results, st.pixels, st.resets
        );
    }
}

#[test]
fn x_unique_all_ones_reset_lockstep() {
    let rtl = core(Variant::XUnique, RandReset::Ones);
    lockstep(rtl, "x_unique_ones", 9, reset_heavy(), 30_000 * cycles_scale());
}

/// A stream whose consumer almost never takes results, so that the result credits run out.
fn result_stall() -> StreamConfig {
    StreamConfig {
        image_per_mille: 0,
        max_n: 4,
        max_avg_log2: 0,
        max_settle: 1,
        policy: ReadyPolicy { res_ready_per_mille: 0, pix_ready_per_mille: 1000 },
        ..StreamConfig::default()
    }
}

#[test]
fn sound_model_passes_the_result_stall_stream() {
    // The control for the fault test below: same stream, same checks, no violation.
    let st = lockstep(core(Variant::XUnique, RandReset::Random(5)), "result_stall", 5, result_stall(), 5_000);
    assert!(st.tasks >= 5, "the stall stream must start more track lines than there are credits");
}

#[test]
#[should_panic(expected = "SCAN_ASSERT credit")]
fn credit_fault_fails_the_lockstep_with_the_rtl_message() {
    lockstep(core(Variant::FaultCredit, RandReset::Random(5)), "credit_fault", 5, result_stall(), 5_000);
}

#[test]
fn credit_fault_is_reported_when_not_panicking() {
    let rtl = RtlCore::with_options(Options {
        variant: Variant::FaultCredit,
        rand_reset: RandReset::Zeros,
        panic_on_violation: false,
    })
    .unwrap();
    assert!(rtl.violation().is_none());
    let info = RunInfo { name: "credit_fault_flag".into(), seed: 5, replay: String::new() };
    let mut c = Cosim::new(rtl, Golden::new(), SyntheticSource::new(5, 5), info);
    drive_random(&mut c, result_stall(), 5, 5_000);
    let v = c.ls.dut.violation().expect("the planted credit fault must trip the RTL credit check");
    assert!(v.message.starts_with("SCAN_ASSERT credit scan_core"), "message: {}", v.message);
    assert!(v.message.contains("scan_core.v:"), "message names the source line: {}", v.message);
    assert!(v.cycle > 1 && v.cycle < 5_000 && v.count >= 1, "{v}");
}

/// The RTL's messages read the simulation time through Verilator's per-thread context: when the RTL runs on the
/// overlap's second thread (`LeadLockstep`), the credit fault must stop the run with the same message, time
/// included, as on the calling thread. (A model built after it makes another context the process's last one,
/// which a thread that never set its own would use.)
#[test]
fn credit_fault_message_is_the_same_when_the_rtl_runs_on_the_second_thread() {
    use scan_iface::Outputs;
    use scan_testbench::driver::Driver;
    use scan_testbench::stimulus::RandomStream;
    use scan_testbench::{LeadLockstep, Lockstep};
    use std::panic::{catch_unwind, AssertUnwindSafe};

    // The result-stall stream's inputs, recorded against the golden model.
    let cfg = result_stall();
    let mut g = Golden::new();
    let mut drv = Driver::new(SyntheticSource::new(5, 5), 5);
    drv.keep_log = false;
    drv.policy = cfg.policy;
    let mut stream = RandomStream::new(cfg, 5);
    drv.push_reset(0);
    let mut prev = Outputs::default();
    let tr: Vec<_> = (0..5_000)
        .map(|_| {
            stream.feed_after(&mut drv, Some(&prev));
            let i = drv.inputs(&prev);
            prev = g.step(&i);
            i
        })
        .collect();
    let info = || RunInfo { name: "credit_fault_threads".into(), seed: 5, replay: String::new() };
    let message = |lead: bool| -> String {
        let rtl = core(Variant::FaultCredit, RandReset::Zeros);
        let _later = core(Variant::Default, RandReset::Zeros);
        let r = catch_unwind(AssertUnwindSafe(|| {
            if lead {
                let mut ls = LeadLockstep::new(rtl, Golden::new(), info());
                ls.set_vcd_dir(None);
                tr.iter().for_each(|i| {
                    ls.step(i);
                });
                ls.finish();
            } else {
                let mut ls = Lockstep::new(rtl, Golden::new(), info());
                ls.set_vcd_dir(None);
                tr.iter().for_each(|i| {
                    ls.step(i);
                });
                ls.finish();
            }
        }));
        let p = r.expect_err("the planted credit fault must stop the run");
        p.downcast_ref::<String>().cloned().unwrap_or_else(|| format!("{:?}", p.downcast_ref::<&str>()))
    };
    let (a, b) = (message(false), message(true));
    assert!(a.contains("SCAN_ASSERT credit"), "{a}");
    // The check fires at the rising edge of edge k, half a 40 ns period into it; %0t prints ps.
    let k: u64 = a.split("at edge ").nth(1).and_then(|t| t.split(':').next()).and_then(|t| t.parse().ok()).expect(&a);
    assert!(a.contains(&format!(" at {} [", (k * 40 + 20) * 1000)), "the message's time is not edge {k}'s: {a}");
    assert_eq!(a, b, "the same violation, at the same time, on either thread");
}
