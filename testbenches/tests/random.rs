//! Seeded random task streams in lockstep (the streams of `scan_testbench::regression`): about 2.9 M cycles in
//! the default run, more with `SCAN_CYCLES_SCALE=k`; replay one with `SCAN_SEED=s`. Each stream must not only
//! pass the lockstep but reach the cover points it exists for (its `must_hit` list, plus the engine paths).

use scan_testbench::regression::{run_stream, streams};
use scan_testbench::{cycles_scale, seed_or};

fn run(name: &str) {
    let s = streams().into_iter().find(|s| s.name == name).expect("stream of the regression");
    let seed = seed_or(s.seed);
    let (report, stats, cov) = run_stream(&s, seed, cycles_scale());
    report.assert_clean();
    // The stream must actually have exercised the core, or the lockstep pass means nothing.
    assert!(
        stats.tasks >= s.min_tasks * cycles_scale(),
        "{name}: only {} tasks in {} cycles",
        stats.tasks,
        stats.cycles
    );
    assert!(stats.results > 0, "{name}: no results");
    // The monitor's own inferences (SAT/BADTASK events, refined or not per record) agreed with the ports.
    assert_eq!(cov.monitor_disagreements(), 0, "{name}: coverage monitor disagreed with the ports");
    let missed: Vec<_> = s.must_hit.iter().filter(|p| cov.count(p).expect("known cover point") == 0).collect();
    let summary = cov.summary();
    eprintln!(
        "{name}: seed {seed}, {} cycles, {} tasks, {} results, {} pixels, {} invalid, {} overflow, {} resets, {} idle gaps \
         ({} DELAY writes); {} of {} cover points",
        stats.cycles,
        stats.tasks,
        stats.results,
        stats.pixels,
        stats.invalid_tasks,
        stats.overflow_tasks,
        stats.resets,
        stats.gaps,
        stats.gap_delays,
        summary.hit,
        summary.cover_points
    );
    assert!(
        missed.is_empty(),
        "{name} (seed {seed}) missed the cover points it exists for: {missed:?}\n{}",
        cov.report()
    );
}

#[test]
fn random_mixed_stream() {
    run("random_mixed_stream");
}

#[test]
fn random_long_lines_heavy_averaging() {
    run("random_long_lines_heavy_averaging");
}

#[test]
fn random_connected_paths_and_short_lines() {
    run("random_connected_paths_and_short_lines");
}

#[test]
fn random_heavy_backpressure_and_errors() {
    run("random_heavy_backpressure_and_errors");
}

#[test]
fn random_transform_updates_and_positions() {
    run("random_transform_updates_and_positions");
}

#[test]
fn random_idle_gaps_and_delay_changes() {
    run("random_idle_gaps_and_delay_changes");
}

#[test]
fn random_refinement_programs() {
    run("random_refinement_programs");
}

#[test]
fn every_stream_has_a_test() {
    let src = include_str!("random.rs");
    for s in streams() {
        assert!(src.contains(&format!("fn {}()", s.name)), "stream {} has no #[test] here", s.name);
    }
}

/// The one-eval edge of the untraced model (vl_bind::edge) against the two-eval edge of the traced one, every
/// port at every edge, on the first 200 k cycles of each stream (DELAY writes, rails, refinement, resets, ...):
/// the RTL itself, not only its agreement with the golden model, must not change with the edge.
#[test]
fn one_eval_edge_equals_the_two_eval_edge_on_every_stream() {
    use rtl_sim::{Options, RtlCore};
    use scan_testbench::{drive_random, random_source, Cosim, RunInfo};
    if RtlCore::coverage_built() {
        return; // the coverage build has one (traced) model only
    }
    for s in streams() {
        let fast = RtlCore::new().unwrap();
        let traced = RtlCore::with_options_traced(Options::default()).unwrap();
        assert_eq!(fast.edge_evals().0, 1, "untraced scan_core: {}", fast.edge_evals().1);
        assert_eq!(traced.edge_evals().0, 2, "traced scan_core: {}", traced.edge_evals().1);
        let seed = seed_or(s.seed);
        let info = RunInfo { name: format!("edges_{}", s.name), seed, replay: String::new() };
        let mut c = Cosim::new(fast, traced, random_source(&s.cfg, seed), info);
        let stats = drive_random(&mut c, s.cfg.clone(), seed, 200_000);
        assert!(stats.tasks > 0 && stats.results > 0, "{}: the stream did nothing", s.name);
        c.finish().assert_clean();
    }
}
