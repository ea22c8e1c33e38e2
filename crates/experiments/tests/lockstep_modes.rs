//! The three ways of running the RTL-golden lockstep in the experiments (one thread; the RTL with the SEM and
//! the golden model on a second thread; the golden model with the SEM and the RTL on a second thread) must give
//! the same run, number for number: only the speed may differ. Its own test binary, because the mode override
//! is process-wide.

use scan_experiments::rig::set_lockstep_mode;
use scan_experiments::track::{self, TrackConfig};
use scan_experiments::Preset;
use scan_testbench::Mode;

#[test]
fn every_lockstep_mode_gives_the_same_tracking_run() {
    let mut cfg = TrackConfig::new(Preset::Tungsten, 7);
    cfg.duration_ms = 20.0;
    cfg.sweep_um_s.clear();
    let runs: Vec<_> = [Mode::Single, Mode::Overlap, Mode::Lead]
        .into_iter()
        .map(|m| {
            set_lockstep_mode(Some(m));
            let r = track::run(&cfg).unwrap();
            set_lockstep_mode(None);
            (m, r)
        })
        .collect();
    let (_, a) = &runs[0];
    assert!(a.stats.lockstep && a.stats.cycles >= 500_000, "{:?}", a.stats);
    assert!(a.trace.len() >= 16, "positions of both patterns: {}", a.trace.len());
    for (m, b) in &runs {
        assert_eq!(b.stats.mismatching_cycles, 0, "{m:?}: {}", b.stats.first_mismatch.clone().unwrap_or_default());
        assert_eq!(b.stats.cycles, a.stats.cycles, "{m:?}");
        assert_eq!(b.trace, a.trace, "{m:?}: the positions differ");
        assert_eq!(b.stationary, a.stationary, "{m:?}");
        assert_eq!(b.moving, a.moving, "{m:?}");
        assert_eq!(b.lost, a.lost, "{m:?}");
        assert_eq!(b.overruns, a.overruns, "{m:?}");
        assert_eq!(b.stats.clipped_samples, a.stats.clipped_samples, "{m:?}");
    }
}
