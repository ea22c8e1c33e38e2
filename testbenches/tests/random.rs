//! Seeded random task streams in lockstep: at least a million cycles in the default run (four streams of
//! different character), more with `SCAN_CYCLES_SCALE=k`; replay one with `SCAN_SEED=s`.

use scan_testbench::driver::ReadyPolicy;
use scan_testbench::stimulus::StreamConfig;
use scan_testbench::{cycles_scale, run_random, seed_or, RunInfo};

fn run(name: &str, cfg: StreamConfig, default_seed: u64, cycles: u64, min_tasks: u64) {
    let seed = seed_or(default_seed);
    let cycles = cycles * cycles_scale();
    let info = RunInfo {
        name: name.into(),
        seed,
        replay: format!("SCAN_SEED={seed} SCAN_CYCLES_SCALE={} cargo test --release -p scan-testbench --test random -- {name} --exact", cycles_scale()),
    };
    let (report, stats) = run_random(cfg, seed, cycles, info);
    report.assert_clean();
    // The stream must actually have exercised the core, or the lockstep pass means nothing.
    assert!(stats.tasks >= min_tasks * cycles_scale(), "{name}: only {} tasks in {cycles} cycles", stats.tasks);
    assert!(stats.results > 0, "{name}: no results");
    eprintln!(
        "{name}: seed {seed}, {} cycles, {} tasks, {} results, {} pixels, {} invalid, {} overflow, {} resets",
        stats.cycles, stats.tasks, stats.results, stats.pixels, stats.invalid_tasks, stats.overflow_tasks, stats.resets
    );
}

#[test]
fn random_mixed_stream() {
    run("random_mixed_stream", StreamConfig::default(), 1, 400_000, 2000);
}

#[test]
fn random_long_lines_heavy_averaging() {
    let cfg = StreamConfig { max_n: 2048, max_avg_log2: 6, max_settle: 200, ..StreamConfig::default() };
    run("random_long_lines_heavy_averaging", cfg, 2, 400_000, 50);
}

#[test]
fn random_connected_paths_and_short_lines() {
    let cfg =
        StreamConfig { max_n: 8, max_avg_log2: 1, max_settle: 2, continue_per_mille: 700, ..StreamConfig::default() };
    run("random_connected_paths_and_short_lines", cfg, 3, 300_000, 5000);
}

#[test]
fn random_heavy_backpressure_and_errors() {
    let cfg = StreamConfig {
        invalid_per_mille: 100,
        overflow_per_mille: 100,
        regwrite_per_mille: 20,
        resets_per_million: 50,
        image_per_mille: 700,
        policy: ReadyPolicy { res_ready_per_mille: 150, pix_ready_per_mille: 300 },
        ..StreamConfig::default()
    };
    run("random_heavy_backpressure_and_errors", cfg, 4, 300_000, 1000);
}

#[test]
fn random_transform_updates_and_positions() {
    // Frequent transform programs (rotation, scaling) between and during tasks.
    let cfg = StreamConfig { regwrite_per_mille: 40, transform_per_mille: 800, ..StreamConfig::default() };
    run("random_transform_updates_and_positions", cfg, 5, 200_000, 1000);
}
