//! The FIFO depth parameters at their minimum (2) and maximum (64), each in lockstep against the golden model
//! built with the same depths (SPEC section 3), on random streams that fill the FIFOs. Needs the `variants`
//! feature: `cargo test --release -p scan-testbench --features variants --test depths`.

use rtl_sim::{Options, RandReset, RtlCore, Variant};
use scan_golden::Golden;
use scan_iface::{Inputs, Outputs, ScanCoreModel};
use scan_testbench::driver::ReadyPolicy;
use scan_testbench::source::SyntheticSource;
use scan_testbench::stimulus::StreamConfig;
use scan_testbench::{cycles_scale, drive_random, seed_or, Cosim, Report, RunInfo};

/// The RTL with an account of what its ports showed: cycles with the task FIFO full (task_ready low) and with
/// a result waiting (res_valid high) but not taken.
struct Watched {
    rtl: RtlCore,
    task_full_cycles: u64,
    res_waiting_cycles: u64,
}

impl ScanCoreModel for Watched {
    fn step(&mut self, i: &Inputs) -> Outputs {
        let before = self.rtl.outputs();
        if before.res_valid == 1 && i.res_ready == 0 && i.rst == 0 {
            self.res_waiting_cycles += 1;
        }
        let o = self.rtl.step(i);
        if o.task_ready == 0 {
            self.task_full_cycles += 1;
        }
        o
    }
    fn outputs(&self) -> Outputs {
        self.rtl.outputs()
    }
}

fn streams() -> Vec<(&'static str, StreamConfig)> {
    vec![
        ("mixed", StreamConfig::default()),
        (
            "backpressure",
            StreamConfig {
                image_per_mille: 600,
                max_n: 40,
                policy: ReadyPolicy { res_ready_per_mille: 100, pix_ready_per_mille: 150 },
                ..StreamConfig::default()
            },
        ),
        (
            "short_lines",
            StreamConfig {
                max_n: 6,
                max_avg_log2: 0,
                max_settle: 1,
                continue_per_mille: 600,
                ..StreamConfig::default()
            },
        ),
    ]
}

fn run(variant: Variant, golden: Golden, name: &str, cfg: StreamConfig, seed: u64, cycles: u64) -> (Report, Watched) {
    let rtl = RtlCore::with_options(Options {
        variant,
        rand_reset: RandReset::Random(seed as u32 + 100),
        panic_on_violation: true,
    })
    .unwrap();
    let info = RunInfo {
        name: format!("{}_{name}", variant.name()),
        seed,
        replay: format!("SCAN_SEED={seed} cargo test --release -p scan-testbench --features variants --test depths"),
    };
    let w = Watched { rtl, task_full_cycles: 0, res_waiting_cycles: 0 };
    let mut c = Cosim::new(w, golden, SyntheticSource::new(seed, (seed % 8) as usize), info);
    let st = drive_random(&mut c, cfg, seed, cycles);
    assert!(st.results > 0, "{name}: no results");
    let report = c.finish();
    (report, c.ls.dut)
}

fn depth_run(variant: Variant) -> Vec<Watched> {
    let (t, r, p) = variant.depths();
    let seed = seed_or(21);
    let mut out = Vec::new();
    for (k, (name, cfg)) in streams().into_iter().enumerate() {
        let (report, w) =
            run(variant, Golden::with_depths(t, r, p), name, cfg, seed + k as u64, 80_000 * cycles_scale());
        report.assert_clean();
        eprintln!(
            "{} {name}: task FIFO full on {} cycles, result waiting on {}",
            variant.name(),
            w.task_full_cycles,
            w.res_waiting_cycles
        );
        out.push(w);
    }
    out
}

#[test]
fn depth_min_lockstep_with_golden_of_the_same_depths() {
    let w = depth_run(Variant::DepthMin);
    assert!(w.iter().all(|w| w.task_full_cycles > 0), "a 2-deep task FIFO must fill on every stream");
    let last = &w[1];
    assert!(last.res_waiting_cycles > 1000, "backpressure stream must hold results back");
}

#[test]
fn depth_max_lockstep_with_golden_of_the_same_depths() {
    let w = depth_run(Variant::DepthMax);
    assert!(w.iter().any(|w| w.res_waiting_cycles > 1000), "some stream must hold results back");
}

#[test]
fn depths_matter_under_this_stimulus() {
    // The same stimulus against a golden model of the default depths must diverge for both variants:
    // otherwise the lockstep above would not tell the depth parameters from the defaults.
    for v in [Variant::DepthMin, Variant::DepthMax] {
        let (_, cfg) = streams().remove(1);
        let (report, _) = run(v, Golden::new(), "vs_default_depths", cfg, seed_or(21) + 1, 40_000);
        assert!(!report.passed(), "{}: indistinguishable from the default depths", v.name());
    }
}
