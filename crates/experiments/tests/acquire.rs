//! Image-based initialisation and recovery in closed loop (golden model alone, for speed; the lockstep of
//! imaging is covered by the imaging tests and the CLI's default single run):
//! * acquisition from random starts locks on the ring, each phase's simulated time as the models give it;
//! * a lock on the wrong object is detected and counted as a false lock, never as a success;
//! * a target outside the coarse view is "not found", an outcome;
//! * a fixed-seed square with a forced slip recovers within the target time and finishes.

use scan_experiments::acquire::{self, AcquireSettings, LockedOn};
use scan_experiments::square::{self, Init, PathSpec, Slip, SquareConfig};
use scan_experiments::Preset;
use scan_firmware::acquire::{Mode, Outcome, Stage, View, R0_COARSE, R0_FINE};
use scan_firmware::imaging::{DacRect, ImagePlan};
use scan_firmware::CLOCK_HZ;

fn settings(seed: u64) -> AcquireSettings {
    AcquireSettings { golden_only: true, ..AcquireSettings::new(Preset::Tungsten, seed) }
}

/// Simulated ms of the raster of a square image as the imaging module plans it (rows of settle + (P + W) A
/// cycles) plus the match budget the firmware charges for it.
fn image_and_match_ms(s: &AcquireSettings, roi: DacRect, n: u32, avg: u32) -> (f64, f64) {
    let planned = ImagePlan::new(roi, n, n, avg).plan().unwrap();
    let raster = planned.raster_cycles() as f64 / CLOCK_HZ * 1e3;
    let b = s.acq.budget;
    (raster, b.fixed_ms + b.per_mpixel_ms * (n as f64 * n as f64) * 1e-6)
}

#[test]
fn acquisition_from_random_starts_locks_on_the_ring_in_the_modelled_time() {
    // Every detector model (the default et first); the thresholds are derived from each image's noise, nothing
    // is set per detector.
    for (det, seed) in [("et", 3u64), ("et", 17), ("et", 42), ("et-poor", 3), ("et-poor", 42), ("ideal", 17)] {
        let s = settings(seed).with_detector(sem_sim::Detector::by_name(det).unwrap());
        let seed = format!("{det} seed {seed}");
        let r = acquire::run(&s).unwrap();
        assert!(r.success, "{seed}: {:?}", r.failure);
        assert!(!r.false_lock);
        assert_eq!(r.locked_on, Some(LockedOn::Target));
        // The start really is random over the working range (not near the origin for all three).
        assert!(r.start_nm.0.abs() <= 500_000.0 && r.start_nm.1.abs() <= 500_000.0);
        let b = &r.driven.breakdown;
        // One coarse image and one window when the first attempts succeed; the phases are then exactly what the
        // models say: two view changes of the stated 20 ms settle, the two rasters (within the pipeline's few
        // cycles), the two match budgets, and priming = the tracker's priming pair plus one measuring pair
        // (2 update periods, the second ending with its two lines and the compute time).
        if b.images == 2 {
            let (ci, cm) = image_and_match_ms(&s, DacRect::full(), s.acq.coarse_pixels, s.acq.coarse_avg);
            let n = (s.acq.window_nm / s.acq.window_pixel_nm).round() as u32;
            let side = n as f64 * s.acq.window_pixel_nm / (s.acq.track_fov_um * 1000.0 / 16384.0);
            let (wi, wm) = image_and_match_ms(&s, DacRect::centred(8192.0, 8192.0, side, side), n, s.acq.window_avg);
            assert!((r.times.zoom_ms - 2.0 * s.acq.settle_ms).abs() < 1e-9, "{:?}", r.times);
            assert!((r.times.matching_ms - (cm + wm)).abs() < 1e-3, "{:?}", r.times);
            assert!(
                r.times.imaging_ms >= ci + wi && r.times.imaging_ms <= ci + wi + 0.05,
                "{:?} vs {}",
                r.times,
                ci + wi
            );
            let period_ms = s.tracker.update_period_cycles as f64 / CLOCK_HZ * 1e3;
            let pair_ms = (2 * s.tracker.samples_per_line() + s.tracker.compute_cycles) as f64 / CLOCK_HZ * 1e3;
            assert!(r.times.priming_ms >= period_ms + pair_ms && r.times.priming_ms <= 2.0 * period_ms + pair_ms);
            let lock = r.lock_time_ms.unwrap();
            let sum =
                r.times.imaging_ms + r.times.matching_ms + r.times.zoom_ms + r.times.priming_ms + r.times.other_ms;
            assert!((lock - sum).abs() < 1e-6 && r.times.other_ms >= 0.0 && r.times.other_ms < 0.1, "{:?}", r.times);
        }
        // At most every coarse attempt (8, 16, 32 samples per pixel: 7 x 84 ms) and window retakes: the
        // longest path the firmware can take to a lock, with its budgets, is under 1 s.
        assert!(r.lock_time_ms.unwrap() <= 1000.0, "{seed}: {:?}", r.times);
        // Error at lock: the first tracked position against the truth. The hand-over from a 62.5 nm-pixel match
        // is within a quarter pixel on every detector; the tracker's noise on the tool's top is about 20 nm
        // (1 sigma, per axis) on the ideal detector, so 5 sigma in 2-D bounds it there; on et it is several
        // times that (the tracker's business, not the acquisition's), bounded by the 600 nm capture range that
        // `success` checks.
        assert!(r.handover_error_nm.unwrap() < 62.5 / 4.0 * std::f64::consts::SQRT_2, "{seed}: {r:?}");
        if det == "ideal" {
            assert!(r.lock_error_nm.unwrap() < 5.0 * 20.0 * std::f64::consts::SQRT_2, "{seed}");
        }
        // Every match had a derived threshold at or above its noise floor.
        assert!(r.driven.matches.iter().all(|m| m.threshold.is_some_and(|t| t.min_score >= t.floor)), "{seed}");
        assert_eq!(r.driven.pixdrop, 0);
    }
}

#[test]
fn a_lock_on_the_wrong_ring_is_a_false_lock_not_a_success() {
    // The firmware told the wrong offset (the tool's second ring, 18 um from the first): it locks, and the
    // experiment's truth check must see the other ring.
    let mut s = settings(5);
    s.acq.mode = Mode::Indirect { offset_nm: (35_000.0, -9_000.0) };
    let r = acquire::run(&s).unwrap();
    assert!(matches!(r.driven.outcome, Outcome::Locked(_)), "{:?}", r.failure);
    assert!(r.false_lock);
    assert!(!r.success);
    assert_eq!(r.locked_on, Some(LockedOn::OtherRing));
    assert!((r.handover_error_nm.unwrap() - 18_000.0).abs() < 200.0, "{:?}", r.handover_error_nm);
    assert!(r.failure.as_deref().unwrap().contains("false lock on other ring"));
}

#[test]
fn a_look_alike_ring_found_directly_is_a_false_lock() {
    // Direct mode pointed at the look-alike ring on the substrate (-250, 250) um with the tool ring's template:
    // whatever it finds there is not the target.
    let mut s = settings(6);
    s.acq.mode = Mode::Direct;
    s.acq.coarse_view = View { fov_um: 40.0, centre_nm: (-250_000.0, 250_000.0) };
    s.acq.coarse_match.min_score = 0.3;
    s.acq.fine_match.min_score = 0.3;
    let (_, fine) = acquire::templates_for(&s.sem, &s.acq).unwrap();
    let ring_coarse = sem_sim::render_template_with(
        &s.sem,
        sem_sim::TemplateKind::ToolRing,
        s.acq.coarse_pixel_nm(),
        (3000.0 / s.acq.coarse_pixel_nm()).ceil() as u32,
        (3000.0 / s.acq.coarse_pixel_nm()).ceil() as u32,
    )
    .unwrap();
    let ring_fine = sem_sim::render_template_with(&s.sem, sem_sim::TemplateKind::ToolRing, 62.5, 48, 48).unwrap();
    let _ = fine;
    s.templates = Some((ring_coarse, ring_fine));
    s.start_nm = Some((100_000.0, -100_000.0));
    let r = acquire::run(&s).unwrap();
    assert!(!r.success);
    match &r.driven.outcome {
        Outcome::Locked(_) => {
            assert!(r.false_lock);
            assert_eq!(r.locked_on, Some(LockedOn::Distractor), "{r:?}");
        }
        Outcome::NotFound { .. } => assert!(!r.false_lock),
    }
}

#[test]
fn a_tool_outside_the_coarse_view_is_not_found_and_not_a_false_lock() {
    let mut s = settings(7);
    // A 200 um coarse view in the working range's corner; the tool at the opposite corner.
    s.acq.coarse_view = View { fov_um: 200.0, centre_nm: (400_000.0, 400_000.0) };
    s.acq.coarse_pixels = 256;
    s.start_nm = Some((-400_000.0, -400_000.0));
    let r = acquire::run(&s).unwrap();
    let Outcome::NotFound { reasons } = &r.driven.outcome else { panic!("locked on nothing: {r:?}") };
    assert_eq!(reasons.len() as u32, s.acq.coarse_attempts, "{reasons:?}");
    assert!(!r.success && !r.false_lock);
    assert!(r.lock_time_ms.is_none());
}

#[test]
fn a_forced_slip_is_recovered_by_images_and_the_path_finishes() {
    // A 4 um square at 200 um/s (20 ms per edge), image initialisation, a 2 um slip across the first edge at
    // 10 ms path time (mid-edge), towards the field's centre.
    let mut cfg = SquareConfig::new(Preset::Tungsten, 3);
    cfg.golden_only = true;
    cfg.path = PathSpec::Square { origin_nm: None, side_nm: 4000.0, edge_s: 0.020 };
    cfg.init = Init::image();
    cfg.slip = Some(Slip { at_s: 0.010, dx_nm: 0.0, dy_nm: 2000.0 });
    let r = square::run(&cfg).unwrap();
    let init = r.init.as_ref().expect("image initialisation");
    assert!(init.lock_time_ms().unwrap() <= 300.0, "{init:?}");
    assert_eq!(r.lost.len(), 1, "{:?}", r.lost);
    assert_eq!(r.recoveries.len(), 1, "{:?}", r.lost);
    let v = &r.recoveries[0];
    // Lost within two update periods of the slip (the next pair misses the ring), re-locked within the target:
    // the stop's latency, one 10 um window (raster + budget), priming and one pair are about 10 ms.
    assert!(v.lost_at_s >= 0.010 && v.lost_at_s <= 0.0125, "{v:?}");
    assert!(v.recovered_after_s <= 0.050, "{v:?}");
    assert_eq!(v.images, 1, "{v:?}");
    // The re-locked position is the slipped ring's (2 um off the last known position in y).
    let last = r.lost[0].last_known_nm;
    assert!((v.relocked_at_nm.1 - last.1 - 2000.0).abs() < 300.0, "{v:?} from {last:?}");
    // The square finishes: the end point reached, and the true position after the recovery follows the path.
    assert!(r.total_time_s.is_some(), "never reached the end point");
    let after: Vec<f64> = r.series.iter().filter(|p| p.t_s > v.lost_at_s + 0.010).map(|p| p.deviation_nm).collect();
    assert!(!after.is_empty());
    assert!(after.iter().cloned().fold(0.0, f64::max) < 400.0, "{after:?}");
    assert_eq!(r.slip.map(|s| s.1), Some((0.0, 2000.0)));
}

#[test]
fn truth_runs_do_not_recover() {
    // Without a scene there is nothing to image: a lost pattern ends the run as before. On the ideal detector,
    // where this seed's slip is known to lose the ring (no acquisition runs here, so the detector is the
    // tracker's matter: on et the same slip is not lost at this seed).
    let mut cfg = SquareConfig::new(Preset::Tungsten, 3);
    cfg.sem = cfg.sem.clone().with_detector(sem_sim::Detector::Ideal);
    cfg.golden_only = true;
    cfg.path = PathSpec::Square { origin_nm: None, side_nm: 4000.0, edge_s: 0.020 };
    cfg.slip = Some(Slip { at_s: 0.010, dx_nm: 0.0, dy_nm: 2000.0 });
    let r = square::run(&cfg).unwrap();
    assert_eq!(r.lost.len(), 1);
    assert!(r.recoveries.is_empty());
    assert!(r.total_time_s.is_none());
}

#[test]
fn stated_r0_is_the_noise_free_floor() {
    // The derived thresholds (scan_vision::snr) scale the noise-free NCC r0 of the target by the image's SNR.
    // Measure r0 on a noise-free SEM (no shot or amplifier noise, no texture: what remains is the sampling of
    // the images against the footprint-averaged templates) from random starts (random sampling phases), and
    // check that the firmware's constants are the lowest seen, rounded down by at most 0.1.
    let (mut coarse, mut fine) = (f64::INFINITY, f64::INFINITY);
    for seed in 0..40u64 {
        let mut s = settings(seed).with_detector(sem_sim::Detector::Ideal);
        s.sem.shot_noise = false;
        s.sem.amplifier_noise_lsb = 0.0;
        if let Some(sc) = s.sem.scene.as_mut() {
            sc.texture_amplitude = 0.0;
        }
        // Fixed, permissive thresholds: the measurement must not depend on the constants it checks.
        s.acq.coarse_rule = None;
        s.acq.fine_rule = None;
        s.acq.coarse_match.min_score = 0.2;
        s.acq.fine_match.min_score = 0.3;
        let r = acquire::run(&s).unwrap();
        assert!(r.success, "seed {seed}: {:?}", r.failure);
        let first = |st| r.driven.matches.iter().find(|m| m.stage == st).map(|m| m.result.best.score as f64).unwrap();
        let (c, f) = (first(Stage::Coarse), first(Stage::Fine));
        println!("seed {seed}: noise-free coarse NCC {c:.3}, fine NCC {f:.3}");
        coarse = coarse.min(c);
        fine = fine.min(f);
    }
    println!("lowest: coarse {coarse:.3}, fine {fine:.3}");
    assert!(R0_COARSE <= coarse && R0_COARSE >= coarse - 0.1, "R0_COARSE {R0_COARSE} vs lowest {coarse:.3}");
    assert!(R0_FINE <= fine && R0_FINE >= fine - 0.1, "R0_FINE {R0_FINE} vs lowest {fine:.3}");
}

/// The main job's set-up (`make run`: `square --init image`, seed 1, `et`, the refined estimator), golden model:
/// after the acquisition's view shift the refinement template must come from where the ring is in the field
/// (`rig::SemModel` maps the firmware's field frame to the SEM's stage frame). With the template taken beside the
/// ring every line fell back to the CoG: 84 / 67 nm noise at rest, 482 nm max deviation.
#[test]
fn image_runs_track_with_the_refinement_on_the_realistic_detector() {
    let mut cfg = SquareConfig::new(Preset::Tungsten, 1);
    cfg.golden_only = true;
    cfg.init = Init::image();
    let r = square::run(&cfg).unwrap();
    assert!(r.lost.is_empty(), "{:?}", r.lost);
    let (nx, ny) = r.rest_noise_nm;
    assert!(nx < 3.0 && ny < 3.0, "noise at rest {nx:.1} / {ny:.1} nm: the CoG's, not the fit's");
    assert!(r.deviation_true.max_nm < 60.0, "max deviation {:.1} nm", r.deviation_true.max_nm);
}
