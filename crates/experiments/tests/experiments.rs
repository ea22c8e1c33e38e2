//! Closed-loop tests of the tracking experiments on fixed seeds. Tolerances are derived, not tuned:
//! * statistical ones from the sample size (the sample standard deviation of n Gaussian values has a relative
//!   standard error of 1/sqrt(2(n-1)); we allow 4 of those);
//! * model ones from the same detector model the firmware's CRLB uses (the bound itself, a Monte Carlo of the
//!   thresholded CoG under the model, and the CoG's noise-free pixel-phase error).
//!
//! All runs use the golden model alone for speed except `tracking_through_the_rtl_in_lockstep`, which checks
//! that RTL and golden model agree on every output every cycle of a closed tracking loop.

use nalgebra::Point2;
use scan_experiments::crlb::{cog_monte_carlo, CrlbConfig};
use scan_experiments::errmap::ErrmapConfig;
use scan_experiments::rig::{with_core, Flow, Loop};
use scan_experiments::track::TrackConfig;
use scan_experiments::{calibration_of, crlb, errmap, track, ExpError, Preset, SemModel};
use scan_firmware::{
    line_crlb, next_threshold, record_of_pixels, Axis, CrlbOptions, Event, LineGeometry, LostReason, Tracker,
    TrackerConfig,
};
use scan_testbench::RunInfo;
use sem_sim::{PatternSpec, PlacedPattern, Pose, RingPattern, Sem, SemConfig};

/// Four standard errors of a sample standard deviation over n values.
fn four_se(n: usize) -> f64 {
    4.0 / (2.0 * (n as f64 - 1.0)).sqrt()
}

fn ring_sem(cfg: SemConfig, at: (f64, f64), seed: u64) -> Sem {
    let mut sc = cfg;
    sc.patterns =
        vec![PlacedPattern { spec: PatternSpec::Ring(RingPattern::default()), pose: Pose::new(at.0, at.1, 0.0) }];
    Sem::new(sc, seed).unwrap()
}

/// The model's noise of the thresholded CoG for lines centred on `at` (Monte Carlo, 4000 draws), per axis.
fn model_cog_sigma(sem: &Sem, tcfg: &TrackerConfig, at: Point2<f64>) -> [f64; 2] {
    let cal = calibration_of(sem);
    let fw = Tracker::new(tcfg.clone(), cal.clone(), 9).unwrap();
    Axis::BOTH.map(|axis| {
        let t = fw.line_task(at, axis, 0, 0).unwrap();
        let g = LineGeometry::of_task(&t, (0, 0));
        let b = line_crlb(&SemModel(sem), &g, &cal, axis.unit(), &CrlbOptions::default()).unwrap();
        cog_monte_carlo(&b, &g, &cal, tcfg, axis, 4000, 77 + axis.index() as u64)
    })
}

/// Largest noise-free error of the thresholded CoG (x line) over line placements within one pixel of the
/// pattern: the pixel-phase error that closed-loop tracking (lines following the noisy measurement) samples.
fn pixel_phase_error_max(sem: &Sem, tcfg: &TrackerConfig) -> f64 {
    let cal = calibration_of(sem);
    let fw = Tracker::new(tcfg.clone(), cal.clone(), 9).unwrap();
    let pixel = tcfg.line_length_nm / tcfg.pixels as f64;
    let mut worst = 0.0f64;
    for k in 0..=40 {
        let d = pixel * k as f64 / 40.0;
        let t = fw.line_task(Point2::new(d, 0.0), Axis::X, 0, 0).unwrap();
        let g = LineGeometry::of_task(&t, (0, 0));
        let b = line_crlb(&SemModel(sem), &g, &cal, Axis::X.unit(), &CrlbOptions::default()).unwrap();
        let px: Vec<u16> = b.mu.iter().map(|m| m.floor() as u16).collect();
        let r0 = record_of_pixels(&px, 0, 0);
        let r = record_of_pixels(&px, next_threshold(r0.pmin, r0.pmax, tcfg.alpha), 0);
        let x = g.pixel_to_nm(r.sw as f64 / r.sv as f64, &cal).x;
        worst = worst.max(x.abs());
    }
    worst
}

#[test]
fn crlb_is_attained_by_the_oracle_and_the_cog_noise_lies_between_the_bound_and_its_model() {
    let mut cfg = CrlbConfig::new(Preset::Tungsten, 11);
    cfg.golden_only = true;
    cfg.currents_pa = vec![50.0];
    let r = crlb::run(&cfg).unwrap();
    assert_eq!(r.stats.mismatching_cycles, 0);
    // Both detector models: the default cascade (compound statistics) and the ideal Poisson detector.
    let names: Vec<&str> = r.points.iter().map(|p| p.detector.as_str()).collect();
    assert_eq!(names, ["et", "ideal"]);
    for p in &r.points {
        assert_eq!(p.lost, 0);
        for a in 0..2 {
            let crlb = p.crlb_nm[a];
            // The ML fit of the known profile (not told the position) on the co-simulated lines reaches the bound
            // computed from the model's mean and (compound) variance: its sd over the lines within 4 standard errors.
            let ml = p.estimators.iter().find(|e| e.name == "ml").expect("the ML estimator ran");
            assert_eq!(ml.failed[a], 0, "{}: ML fit failed on some lines", p.detector);
            let tol = four_se(ml.lines);
            let q = ml.sigma_nm[a] / crlb;
            assert!(
                (1.0 - tol..=1.0 + tol).contains(&q),
                "{} axis {a}: ML fit {} vs CRLB {crlb} (ratio {q}, tol {tol})",
                p.detector,
                ml.sigma_nm[a]
            );
            assert!(ml.bias_nm[a].abs() < 4.0 * ml.sigma_nm[a] / (ml.lines as f64).sqrt(), "ML bias {}", ml.bias_nm[a]);
            // The oracle's variance under the model is exactly the bound: its sample sd over the pairs must match.
            let tol = four_se(cfg.oracle_pairs);
            let q = p.oracle_nm[a] / crlb;
            assert!(
                (1.0 - tol..=1.0 + tol).contains(&q),
                "axis {a}: oracle {} vs CRLB {crlb} (ratio {q}, tol {tol})",
                p.oracle_nm[a]
            );
            // ... and its response to a known displacement has the model's scale: the gain's standard error is
            // sqrt(2 / pairs) sigma / shift.
            let se = (2.0 / cfg.oracle_pairs as f64).sqrt() * p.oracle_nm[a] / cfg.oracle_shift_nm;
            assert!((p.oracle_gain[a] - 1.0).abs() < 4.0 * se, "axis {a}: oracle gain {} (se {se})", p.oracle_gain[a]);
            // Measured noise within [1, k] x CRLB, k = (CoG Monte Carlo / CRLB) widened by the statistics of both
            // estimates; and close to the Monte Carlo itself.
            let tol = (four_se(cfg.updates).powi(2) + four_se(cfg.mc_draws).powi(2)).sqrt();
            let k = p.cog_mc_nm[a] / crlb * (1.0 + tol);
            let m = p.measured_nm[a];
            assert!(m >= crlb, "axis {a}: measured {m} below the bound {crlb}");
            assert!(m <= k * crlb, "axis {a}: measured {m} above k = {k} x CRLB {crlb}");
            let q = m / p.cog_mc_nm[a];
            assert!(
                (1.0 - tol..=1.0 + tol).contains(&q),
                "axis {a}: measured {m} vs CoG MC {} (tol {tol})",
                p.cog_mc_nm[a]
            );
            // Unbiased up to the noise of the mean.
            assert!(p.bias_nm[a].abs() < 4.0 * m / (cfg.updates as f64).sqrt(), "axis {a}: bias {}", p.bias_nm[a]);
            // Efficiency is the bound over the measured variance (the thresholded CoG is far from efficient).
            assert!((p.efficiency[a] - (crlb / m).powi(2)).abs() < 1e-12 && p.efficiency[a] < 1.0);
        }
    }
}

#[test]
fn closed_loop_tracking_noise_is_the_model_noise_plus_at_most_the_pixel_phase_error() {
    let mut cfg = TrackConfig::new(Preset::Tungsten, 5);
    cfg.sem = cfg.sem.clone().with_detector(sem_sim::Detector::Ideal);
    cfg.golden_only = true;
    // The CoG's own model is checked here (the refined estimator has its test below).
    cfg.estimator = scan_experiments::refine::Estimator::Cog;
    cfg.velocity_um_s = 0.0;
    cfg.sweep_um_s = vec![];
    cfg.duration_ms = 400.0;
    let r = track::run(&cfg).unwrap();
    assert!(r.lost.is_empty(), "{:?}", r.lost);
    assert!((r.achieved_rate_hz - 1000.0).abs() < 1.0, "{}", r.achieved_rate_hz);
    assert_eq!(r.overruns, 0);
    let sem = ring_sem(cfg.sem.clone(), (0.0, 0.0), 1);
    let sigma = model_cog_sigma(&sem, &cfg.tracker, Point2::origin());
    let e_max = pixel_phase_error_max(&sem, &cfg.tracker);
    for st in [&r.stationary, &r.moving] {
        assert!(st.updates >= 190, "{}", st.updates);
        let tol = four_se(st.updates);
        for (a, n) in [st.noise_nm.0, st.noise_nm.1].into_iter().enumerate() {
            let (lo, hi) = (sigma[a] * (1.0 - tol), (sigma[a] + e_max) * (1.0 + tol));
            assert!(
                n >= lo && n <= hi,
                "axis {a}: tracking noise {n} outside [{lo}, {hi}] (model {}, pixel phase {e_max})",
                sigma[a]
            );
        }
    }
}

#[test]
fn tracking_through_the_rtl_in_lockstep() {
    let mut cfg = TrackConfig::new(Preset::Tungsten, 3);
    cfg.sem = cfg.sem.clone().with_detector(sem_sim::Detector::Ideal);
    cfg.duration_ms = 40.0;
    cfg.sweep_um_s = vec![300.0];
    cfg.sweep_refine_steps = 0;
    let r = track::run(&cfg).unwrap();
    assert!(r.stats.lockstep);
    assert_eq!(r.stats.mismatching_cycles, 0, "{}", r.stats.first_mismatch.clone().unwrap_or_default());
    assert_eq!(r.stats.runs, 2);
    assert!(r.stats.cycles > 1_000_000, "{}", r.stats.cycles);
    assert!(r.lost.is_empty(), "{:?}", r.lost);
    assert!((r.achieved_rate_hz - 1000.0).abs() < 1.0);
    assert!(r.stationary.updates >= 18 && r.moving.updates >= 18);
    assert!(r.sweep[0].tracked, "{:?}", r.sweep[0]);
    assert!(r.stationary.max_abs_nm < cfg.tracker.tracking_range_nm / 2.0, "{}", r.stationary.max_abs_nm);
}

#[test]
fn velocity_sweep_limit_lies_below_the_jump_limit() {
    // At 1 kHz a pattern moving at v jumps v * 1 ms per update along each axis; beyond range / cos(30 deg)
    // the jump check must fire, so the highest tracked velocity lies below 600 / 0.866 = 693 um/s.
    let mut cfg = TrackConfig::new(Preset::Tungsten, 9);
    cfg.sem = cfg.sem.clone().with_detector(sem_sim::Detector::Ideal);
    cfg.golden_only = true;
    cfg.duration_ms = 5.0;
    cfg.sweep_um_s = vec![100.0, 750.0];
    cfg.sweep_refine_steps = 0;
    let r = track::run(&cfg).unwrap();
    assert_eq!(r.max_tracked_um_s, Some(100.0), "{:?}", r.sweep);
    assert_eq!(r.min_failed_um_s, Some(750.0));
    assert!(r.sweep[1].lost.is_some() && !r.sweep[1].tracked);
}

/// Run a single-ring closed loop; after `before` positions call `disturb`, then collect the events.
fn run_and_disturb(tcfg: TrackerConfig, before: usize, disturb: impl Fn(&mut Sem)) -> (usize, Vec<Event>) {
    let sem = ring_sem(SemConfig::ideal(), (0.0, 0.0), 21);
    let fw = Tracker::new(tcfg, calibration_of(&sem), sem.total_lag_samples()).unwrap();
    let info = RunInfo { name: "lost".into(), seed: 21, replay: String::new() };
    with_core(sem, true, info, |c| {
        let mut lp = Loop::new(fw, c);
        lp.fw.add_pattern(Point2::origin())?;
        let mut positions = 0;
        let limit = c.cycle() + 50 * 25_000;
        lp.run(c, limit, &mut |_, _| {}, &mut |_, ev, _| {
            if let Event::Position(_) = ev {
                positions += 1;
            }
            if positions >= before {
                Flow::Stop
            } else {
                Flow::Continue
            }
        })?;
        disturb(c.sem());
        let mut after = Vec::new();
        let limit = c.cycle() + 10 * 25_000;
        lp.run(c, limit, &mut |_, _| {}, &mut |_, ev, _| {
            after.push(ev);
            Flow::Continue
        })?;
        Ok::<_, ExpError>((positions, after))
    })
    .unwrap()
}

#[test]
fn a_removed_pattern_is_reported_lost_and_never_given_a_position() {
    let (n, after) = run_and_disturb(TrackerConfig::default(), 3, |sem| {
        sem.set_pattern_position(sem_sim::PatternId(0), 6000.0, 6000.0).unwrap();
    });
    assert_eq!(n, 3);
    assert!(!after.is_empty(), "the tracker must say something");
    assert!(after.iter().all(|e| !matches!(e, Event::Position(_))), "{after:?}");
    match &after[..] {
        [Event::Lost { reason, .. }] => assert!(
            matches!(
                reason,
                LostReason::LowContrast { .. }
                    | LostReason::NoPixelAboveThreshold { .. }
                    | LostReason::TooFewAbove { .. }
            ),
            "{reason}"
        ),
        e => panic!("expected exactly one Lost, got {e:?}"),
    }
}

#[test]
fn a_jump_beyond_the_tracking_range_is_lost() {
    // Range 200 nm; the ring jumps 400 nm in x: both lines still see its column (radius 500 nm), the x line
    // measures the jump, which the tracker refuses.
    let tcfg = TrackerConfig { tracking_range_nm: 200.0, ..TrackerConfig::default() };
    let (_, after) =
        run_and_disturb(tcfg, 3, |sem| sem.set_pattern_position(sem_sim::PatternId(0), 400.0, 0.0).unwrap());
    match &after[..] {
        [Event::Lost { reason: LostReason::JumpBeyondRange { axis: Axis::X, jump_nm, range_nm }, .. }] => {
            assert_eq!(*range_nm, 200.0);
            assert!((jump_nm - 400.0).abs() < 150.0, "{jump_nm}");
        }
        e => panic!("expected JumpBeyondRange, got {e:?}"),
    }
}

#[test]
fn bad_experiment_settings_name_their_field() {
    let field_of = |e: ExpError| match e {
        ExpError::Setting { field, .. } => field.to_string(),
        ExpError::Tracker(s) => s.field.to_string(),
        e => panic!("unexpected {e}"),
    };
    let mut e = ErrmapConfig::new(Preset::Tungsten, 1);
    e.grid = 4;
    assert_eq!(field_of(errmap::run(&e).unwrap_err()), "grid");
    let mut e = ErrmapConfig::new(Preset::Tungsten, 1);
    e.repeats = 0;
    assert_eq!(field_of(errmap::run(&e).unwrap_err()), "repeats");
    let mut e = ErrmapConfig::new(Preset::Tungsten, 1);
    e.target_stderr_nm = Some(0.0);
    assert_eq!(field_of(errmap::run(&e).unwrap_err()), "target_stderr_nm");
    let mut e = ErrmapConfig::new(Preset::Tungsten, 1);
    e.repeats = 10;
    e.max_repeats = 5;
    assert_eq!(field_of(errmap::run(&e).unwrap_err()), "max_repeats");
    let mut e = ErrmapConfig::new(Preset::Tungsten, 1);
    e.threads = 1000;
    assert_eq!(field_of(errmap::run(&e).unwrap_err()), "threads");
    let mut t = TrackConfig::new(Preset::Tungsten, 1);
    t.sem = t.sem.clone().with_detector(sem_sim::Detector::Ideal);
    t.sweep_um_s = vec![300.0, 200.0];
    let msg = track::run(&t).unwrap_err().to_string();
    assert!(msg.contains("`sweep_um_s`") && msg.contains("allowed"), "{msg}");
    let mut t = TrackConfig::new(Preset::Tungsten, 1);
    t.sem = t.sem.clone().with_detector(sem_sim::Detector::Ideal);
    t.tracker.alpha = 1.0;
    assert_eq!(field_of(track::run(&t).unwrap_err()), "alpha");
    let mut c = CrlbConfig::new(Preset::Tungsten, 1);
    c.currents_pa = vec![];
    assert_eq!(field_of(crlb::run(&c).unwrap_err()), "currents_pa");
    let mut c = CrlbConfig::new(Preset::Tungsten, 1);
    c.currents_pa = vec![1e-9];
    assert_eq!(field_of(crlb::run(&c).unwrap_err()), "currents_pa", "contrast would leave 0..1");
}

#[test]
fn errmap_smoke_centre_error_is_noise_and_the_deviation_biases_y_towards_it() {
    // Symmetric particle (no deviation), 5 x 5 offsets over +-600 nm: every offset is measured, and at zero
    // offset (lines centred on the particle, symmetric pixel grid) the error is noise only: per axis below 4
    // sigma of the mean of `repeats` pairs (sigma from the model's CoG Monte Carlo), plus 2 LSB for the DAC floor.
    let mut cfg = ErrmapConfig::new(Preset::Tungsten, 4);
    cfg.golden_only = true;
    cfg.grid = 5;
    cfg.step_nm = 300.0;
    cfg.repeats = 2;
    cfg.target_stderr_nm = None;
    cfg.particle.deviation_nm = 0.0;
    let r = errmap::run(&cfg).unwrap();
    assert_eq!(r.points.len(), 25);
    assert_eq!(r.lost_total, 0, "{:?}", r.points.iter().filter_map(|p| p.lost.clone()).collect::<Vec<_>>());
    let mut sc = cfg.sem.clone();
    sc.patterns = vec![PlacedPattern { spec: PatternSpec::Particle(cfg.particle), pose: Pose::default() }];
    let sem = Sem::new(sc, 1).unwrap();
    let sigma = model_cog_sigma(&sem, &cfg.tracker, Point2::origin());
    let floor = 2.0 * sem.nm_per_lsb();
    let (ex, ey, _) = r.err_at_centre_nm;
    for (a, e) in [ex, ey].into_iter().enumerate() {
        let bound = 4.0 * sigma[a] / (cfg.repeats as f64).sqrt() + floor;
        assert!(e.abs() < bound, "axis {a}: centre error {e} nm, bound {bound} nm (sigma {})", sigma[a]);
    }
    // Every offset inside the box is measured within the tracking range.
    assert!(r.max_err_inside_nm < 600.0, "{}", r.max_err_inside_nm);

    // The earlier default particle's 200 nm bulge towards -y: the y line's lower rim sits 200 nm further out, so
    // the CoG at zero offset moves towards -y by about half of it, and never beyond the bulge's height.
    let mut cfg = ErrmapConfig::new(Preset::Tungsten, 4);
    cfg.particle = sem_sim::ParticlePattern::bulge_down();
    cfg.golden_only = true;
    cfg.grid = 1;
    // 64 pairs: at the map's threshold fraction (0.35) one pair's noise is some 50 nm.
    cfg.repeats = 64;
    cfg.target_stderr_nm = None;
    let a = cfg.particle.deviation_nm;
    let r = errmap::run(&cfg).unwrap();
    let (_, ey, _) = r.err_at_centre_nm;
    let tol = 4.0 * sigma[1] / (cfg.repeats as f64).sqrt() + floor;
    assert!(ey < -tol && ey > -a - tol, "y error {ey} nm at zero offset, expected in (-{a}, 0) beyond the noise {tol}");
}

/// The map is the same whatever the number of worker threads (every offset its own SEM seed, core and tracker),
/// and the adaptive count stops each point as soon as both standard errors are within the bound, never before
/// `repeats` pairs, and flags the points that reach `max_repeats` first.
#[test]
fn errmap_is_independent_of_the_thread_count_and_the_adaptive_count_meets_its_bound() {
    let mut cfg = ErrmapConfig::new(Preset::Tungsten, 3);
    cfg.golden_only = true;
    cfg.grid = 3;
    cfg.step_nm = 400.0;
    cfg.repeats = 3;
    cfg.target_stderr_nm = Some(12.0);
    cfg.max_repeats = 40;
    cfg.threads = 1;
    let one = errmap::run(&cfg).unwrap();
    cfg.threads = 2;
    let two = errmap::run(&cfg).unwrap();
    assert_eq!((one.threads, two.threads), (1, 2));
    assert_eq!(one.points, two.points, "the map depends on the thread count");
    assert_eq!(one.lost_total, 0);
    for p in &one.points {
        assert!(p.pairs >= cfg.repeats && p.pairs <= cfg.max_repeats, "{p:?}");
        let within = p.stderr_nm.0 <= 12.0 && p.stderr_nm.1 <= 12.0;
        assert_eq!(p.capped, !within, "{p:?}");
        if p.pairs < cfg.max_repeats {
            assert!(within, "stopped before the bound: {p:?}");
        }
        // The standard error is the one-pair noise over sqrt(pairs).
        let rn = (p.pairs as f64).sqrt();
        assert!((p.stderr_nm.0 - p.noise_nm.0 / rn).abs() < 1e-9 && (p.stderr_nm.1 - p.noise_nm.1 / rn).abs() < 1e-9);
    }
    // On the et detector one CoG pair's noise is some 30 nm, so a 12 nm bound needs more than 3 pairs somewhere.
    assert!(one.points.iter().any(|p| p.pairs > cfg.repeats), "the adaptive count never went on");
    assert_eq!(one.pairs_total, one.points.iter().map(|p| p.pairs).sum::<usize>());
}

#[test]
fn refined_tracking_noise_meets_the_3_nm_target_on_both_detectors() {
    // Issue 11 target: stationary tracking noise (1 sigma) <= 3 nm per axis at 50 pA, 1 kHz, on the realistic
    // detector (`et`, the default; about 1.6 nm); the CoG gives ~10 nm on the ideal detector (the test above) and
    // ~60 nm on `et`. Both detector models; the bound is 0.34 nm (ideal) and 1.29 nm (et) per line.
    for det in [sem_sim::Detector::default(), sem_sim::Detector::Ideal] {
        let mut cfg = TrackConfig::new(Preset::Tungsten, 5);
        cfg.sem = cfg.sem.clone().with_detector(det);
        cfg.golden_only = true;
        cfg.velocity_um_s = 0.0;
        cfg.sweep_um_s = vec![];
        cfg.duration_ms = 200.0;
        let r = track::run(&cfg).unwrap();
        assert!(r.lost.is_empty(), "{det:?}: {:?}", r.lost);
        for st in [&r.stationary, &r.moving] {
            assert!(st.updates >= 90, "{}", st.updates);
            for n in [st.noise_nm.0, st.noise_nm.1] {
                assert!(n > 0.1 && n <= 3.0, "{det:?}: refined tracking noise {n} nm");
            }
        }
    }
}

/// On the realistic detector the pixel noise alone spans more than the CoG's minimum contrast, so the CoG's
/// checks cannot see an empty line: the template fit's contrast must (`Fallback::NoMatch`). Beyond the highest
/// tracked velocity every run ends with a reported loss, never with positions far from the pattern (before that
/// check, the 187.5 um/s run of `scangen track` followed noise 3 um away without a word).
#[test]
fn on_the_realistic_detector_an_escaping_pattern_is_reported_lost_never_followed() {
    // `scangen track --golden-only` (seed 1): the default sweep, the main run shortened.
    let mut cfg = TrackConfig::new(Preset::Tungsten, 1);
    cfg.golden_only = true;
    cfg.duration_ms = 5.0;
    let r = track::run(&cfg).unwrap();
    assert!(r.sweep.len() >= 4 && r.sweep[0].tracked, "{:?}", r.sweep);
    for p in &r.sweep {
        assert!(p.tracked || p.lost.is_some(), "{} um/s: not tracked and not reported lost: {p:?}", p.velocity_um_s);
    }
    assert!(r.sweep.iter().any(|p| p.lost.as_deref().is_some_and(|l| l.contains("no pattern"))), "{:?}", r.sweep);
}
