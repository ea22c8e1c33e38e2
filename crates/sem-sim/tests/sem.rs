//! Behavioural tests of the simulated SEM through its public API.

use scan_iface::AdcSource;
use sem_sim::law4;
use sem_sim::{
    CrossPattern, ParticlePattern, PatternId, PatternSpec, PlacedPattern, Pose, RingPattern, Sem, SemConfig,
    SAMPLE_PERIOD_NS,
};

fn quiet(cfg: SemConfig) -> SemConfig {
    SemConfig { shot_noise: false, amplifier_noise_lsb: 0.0, ..cfg }
}

fn with_pattern(cfg: SemConfig, spec: PatternSpec, pose: Pose) -> SemConfig {
    SemConfig { patterns: vec![PlacedPattern { spec, pose }], ..cfg }
}

/// Thresholded centre of gravity (paper eq. 3) of `values` at positions `pos`.
fn cog(pos: &[f64], values: &[f64], threshold: f64) -> f64 {
    let mut sw = 0.0;
    let mut sv = 0.0;
    for (&x, &p) in pos.iter().zip(values) {
        let t = (p - threshold).max(0.0);
        sw += x * t;
        sv += t;
    }
    sw / sv
}

#[test]
fn shot_noise_variance_equals_mean_end_to_end() {
    // No detector filter and no amplifier noise: each code is round(offset + G N) with G = 473 LSB per electron,
    // so N is recovered exactly and must be Poisson: variance = mean = lambda, within 5 standard errors of the
    // estimators (se of the sample variance of a Poisson variable: sqrt((lambda + 2 lambda^2) / n)).
    let cfg = SemConfig { detector_time_constant_ns: 0.0, amplifier_noise_lsb: 0.0, ..SemConfig::ideal() };
    let mut sem = Sem::new(cfg, 11).unwrap();
    let c = sem.nm_to_dac(0.0) as u16;
    sem.settle_beam(c, c);
    let lambda = sem.expected_electrons_at(sem.dac_to_nm(c as f64), sem.dac_to_nm(c as f64));
    let g = sem.lsb_per_electron();
    let offset = law4::brightness_offset(sem.brightness());
    let n = 400_000;
    let (mut s1, mut s2) = (0.0, 0.0);
    for _ in 0..n {
        let code = sem.sample(c, c) as f64;
        let k = ((code - offset) / g).round();
        assert!(((code - offset) - k * g).abs() <= 0.5 + 1e-9, "code {code} is not offset + G * integer");
        s1 += k;
        s2 += k * k;
    }
    let nf = n as f64;
    let mean = s1 / nf;
    let var = (s2 - s1 * s1 / nf) / (nf - 1.0);
    let se_mean = (lambda / nf).sqrt();
    let se_var = ((lambda + 2.0 * lambda * lambda) / nf).sqrt();
    assert!((mean - lambda).abs() < 5.0 * se_mean, "mean {mean} vs lambda {lambda}");
    assert!((var - mean).abs() < 5.0 * se_var, "variance {var} vs mean {mean} (5 se = {})", 5.0 * se_var);
    assert_eq!(sem.clipped_samples(), 0);
}

#[test]
fn cascade_detector_signal_has_the_compound_moments_end_to_end() {
    // No detector filter, no amplifier noise: code = round(offset + G S), S the summed pulse heights of the
    // compound count; S must have mean lambda = n_p m and variance lambda (F + m) (1.3 to 2.2 times the ideal
    // Poisson variance with the default detector), on the column and on the bright wall; 5 standard errors
    // (sample variance: sqrt((mu4 - v^2)/n), bounded by sqrt(6 v^2 / n) for these near-Gaussian sums).
    // Contrast 0.22 (473 LSB per electron) so that the unfiltered wall samples do not clip.
    let cfg =
        SemConfig { detector_time_constant_ns: 0.0, amplifier_noise_lsb: 0.0, contrast: 0.22, ..SemConfig::tungsten() };
    let f = cfg.detector.excess_noise_factor();
    assert!(f > 1.0);
    for (x, seed) in [(0.0, 12u64), (500.0, 13)] {
        let mut sem = Sem::new(cfg.clone(), seed).unwrap();
        let c = sem.nm_to_dac(0.0);
        let cx = sem.nm_to_dac(x);
        sem.settle_beam(cx as u16, c as u16);
        let (bx, by) = (sem.dac_to_nm(cx.floor()), sem.dac_to_nm(c.floor()));
        let lambda = sem.expected_electrons_at(bx, by);
        let m = lambda / sem.primaries_per_sample();
        let g = sem.lsb_per_electron();
        let offset = law4::brightness_offset(sem.brightness());
        let n = 400_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let v = (sem.sample(cx as u16, c as u16) as f64 - offset) / g;
            s1 += v;
            s2 += v * v;
        }
        let nf = n as f64;
        let mean = s1 / nf;
        let var = s2 / nf - mean * mean - 1.0 / (12.0 * g * g);
        let want = lambda * (f + m);
        assert!((mean - lambda).abs() < 5.0 * (want / nf).sqrt(), "x {x}: mean {mean} vs {lambda}");
        assert!((var - want).abs() < 5.0 * want * (6.0 / nf).sqrt(), "x {x}: variance {var} vs {want} (m {m})");
        // Not the Poisson variance: the difference is many standard errors.
        assert!(var > lambda * 1.3, "x {x}: variance {var} vs Poisson {lambda}");
        // ... and the model the CRLB uses says the same (detector filter off: a = 1).
        let model = sem.noise_variance(offset + g * lambda) - 1.0 / 12.0;
        assert!((model / (g * g) / want - 1.0).abs() < 1e-9, "noise_variance {model}");
        assert_eq!(sem.clipped_samples(), 0);
    }
}

#[test]
fn spot_kernel_integrates_to_one() {
    for cfg in [SemConfig::tungsten(), SemConfig::noisy(), SemConfig::clean()] {
        let sem = Sem::new(cfg, 0).unwrap();
        let k = sem.spot_kernel();
        let sum: f64 = k.weights().iter().sum();
        assert!((sum - 1.0).abs() < 1e-12, "sum {sum}");
        assert!((k.raw_integral() - 1.0).abs() < 1e-8, "integral {}", k.raw_integral());
        assert!((k.variance_nm2().sqrt() / k.sigma_nm() - 1.0).abs() < 1e-6);
    }
}

#[test]
fn blurred_profile_far_from_edges_is_unblurred_yield() {
    // The kernel's unit sum means flat regions keep their yield exactly.
    let sem = Sem::new(SemConfig::tungsten(), 0).unwrap();
    let ring = RingPattern::default();
    assert!((sem.yield_at(0.0, 0.0) - ring.profile.column_yield).abs() < 1e-6);
    assert!((sem.yield_at(750.0, 0.0) - ring.profile.trench_yield).abs() < 1e-6);
    assert!((sem.yield_at(0.0, -1500.0) - sem.config().background_yield).abs() < 1e-12);
}

#[test]
fn law4_inverts() {
    let mut sem = Sem::new(SemConfig::tungsten(), 0).unwrap();
    for &(b, c) in &[(0.55, 0.22), (0.0, 0.0), (1.0, 1.0), (0.3, 0.7)] {
        sem.set_brightness(b).unwrap();
        sem.set_contrast(c).unwrap();
        for &s in &[0.0, 0.01, 1.0, 7.5, 30.0] {
            let p = sem.pixel_from_signal(s);
            assert!((p - law4::pixel_from_signal(s, b, c)).abs() < 1e-12);
            let s2 = sem.signal_from_pixel(p);
            assert!((s2 - s).abs() <= 1e-9 * s.max(1.0), "b {b} c {c} s {s} -> {p} -> {s2}");
        }
    }
    // The expected signal is law (4) of the expected electrons.
    sem.set_brightness(0.55).unwrap();
    sem.set_contrast(0.22).unwrap();
    let s = sem.signal_from_pixel(sem.expected_signal_at(0.0, 0.0));
    assert!((s - sem.expected_electrons_at(0.0, 0.0)).abs() < 1e-9);
}

/// The detector gain scales the signal before law (4): the expected code's part above the brightness offset
/// scales with g, the offset does not; bad gains are rejected and leave the SEM unchanged.
#[test]
fn detector_gain_scales_the_signal_above_the_offset() {
    let mut sem = Sem::new(SemConfig::tungsten(), 0).unwrap();
    let offset = law4::brightness_offset(sem.brightness());
    let p1 = sem.expected_signal_at(0.0, 0.0);
    assert_eq!(sem.detector_gain(), 1.0);
    sem.set_detector_gain(0.8).unwrap();
    assert_eq!(sem.detector_gain(), 0.8);
    assert_eq!(sem.config().detector_gain_lsb_per_electron, 0.8);
    let p2 = sem.expected_signal_at(0.0, 0.0);
    assert!(((p2 - offset) - 0.8 * (p1 - offset)).abs() < 1e-9, "{p1} {p2} {offset}");
    assert!((sem.lsb_per_electron() - 0.8 * law4::contrast_gain(sem.contrast())).abs() < 1e-12);
    // The samples follow: mean code on the column at g = 0.8 vs the model.
    let c = sem.nm_to_dac(0.0) as u16;
    sem.settle_beam(c, c);
    let n = 20_000;
    let mean = (0..n).map(|_| sem.sample(c, c) as f64).sum::<f64>() / n as f64;
    // (The samples are correlated through the detector low-pass; 1 % of the signal is many standard errors.)
    assert!((mean - p2).abs() < 0.01 * (p2 - offset), "mean {mean} vs {p2}");
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 2e9] {
        let e = sem.set_detector_gain(bad).unwrap_err();
        assert_eq!(e.field, "detector_gain_lsb_per_electron");
        assert!(e.to_string().contains("allowed 0 <..= 1e9"), "{e}");
        assert_eq!(sem.detector_gain(), 0.8);
    }
}

#[test]
fn clipping_is_counted_and_flagged() {
    let mut sem = Sem::new(SemConfig::tungsten(), 3).unwrap();
    let c = sem.nm_to_dac(0.0) as u16;
    sem.settle_beam(c, c);
    for _ in 0..1000 {
        sem.sample(c, c);
    }
    assert_eq!(sem.clipped_samples(), 0);
    assert!(!sem.clip_flag());
    // High brightness: offset 13104 LSB plus a strong signal drives the ADC into the top rail.
    sem.set_brightness(1.0).unwrap();
    sem.set_contrast(0.5).unwrap();
    for _ in 0..1000 {
        assert_eq!(sem.sample(c, c), 16383);
    }
    assert_eq!(sem.clipped_high(), 1000);
    assert!(sem.clip_flag());
    // Zero brightness: offset -12896 LSB, the bottom rail.
    sem.set_brightness(0.0).unwrap();
    sem.set_contrast(0.0).unwrap();
    for _ in 0..500 {
        assert_eq!(sem.sample(c, c), 0);
    }
    assert_eq!(sem.clipped_low(), 500);
    assert_eq!(sem.clipped_samples(), 1500);
    sem.clear_clipping();
    assert_eq!(sem.clipped_samples(), 0);
    assert!(!sem.clip_flag());
}

#[test]
fn same_seed_same_sequence_different_seed_different() {
    let run = |seed: u64| {
        let mut sem = Sem::new(SemConfig::tungsten(), seed).unwrap();
        (0..100_000u32).map(|i| sem.sample((7000 + (i % 2500) as u16) & 0x3fff, 8192)).collect::<Vec<u16>>()
    };
    let a = run(1);
    assert_eq!(a, run(1));
    let b = run(2);
    assert_ne!(a, b);
    let differing = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    assert!(differing > 50_000, "only {differing} of 100000 samples differ");
    // Noise-free runs do not depend on the seed at all.
    let q = |seed| {
        let mut sem = Sem::new(quiet(SemConfig::tungsten()), seed).unwrap();
        (0..10_000u32).map(|i| sem.sample(7000 + (i % 2500) as u16, 8192)).collect::<Vec<u16>>()
    };
    assert_eq!(q(1), q(2));
}

#[test]
fn scan_coils_settle_with_their_time_constant() {
    // tau = 320 ns = 8 samples: after a full-field jump the remaining error is e^(-k/8) of the jump.
    let mut sem = Sem::new(quiet(SemConfig::tungsten()), 0).unwrap();
    assert_eq!(sem.config().coil_time_constant_ns / SAMPLE_PERIOD_NS, 8.0);
    sem.settle_beam(0, 0);
    let target = sem.dac_to_nm(16383.0);
    let start = sem.dac_to_nm(0.0);
    let jump = target - start;
    let mut errs = Vec::new();
    for _ in 0..60 {
        sem.sample(16383, 0);
        errs.push((target - sem.beam_position_nm().0) / jump);
    }
    for (k, e) in errs.iter().enumerate() {
        let expect = (-((k + 1) as f64) / 8.0).exp();
        assert!((e - expect).abs() < 1e-9, "sample {k}: {e} vs {expect}");
    }
    assert!(errs[39] < 0.01, "not within 1 % after 5 tau: {}", errs[39]);
    assert!(errs[34] > 0.01, "faster than tau: {}", errs[34]);
    assert_eq!(sem.beam_position_nm().1, start, "y must not move");
}

#[test]
fn detector_low_pass_settles_with_its_time_constant() {
    // Ideal coils, so the beam jumps at once; the signal follows with tau_det = 80 ns = 2 samples.
    let cfg = SemConfig { coil_time_constant_ns: 0.0, ..quiet(SemConfig::tungsten()) };
    let mut sem = Sem::new(cfg, 0).unwrap();
    let bg = sem.nm_to_dac(-1500.0) as u16;
    let c = sem.nm_to_dac(0.0) as u16;
    sem.settle_beam(bg, c);
    let p0 = sem.expected_signal_at_dac(bg as f64, c as f64);
    let p1 = sem.expected_signal_at_dac(c as f64, c as f64);
    let mut codes = Vec::new();
    for _ in 0..20 {
        codes.push(sem.sample(c, c) as f64);
    }
    for (k, &code) in codes.iter().enumerate() {
        let frac = (-((k + 1) as f64) / 2.0).exp();
        let expect = p1 + (p0 - p1) * frac;
        assert!((code - expect).abs() <= 0.5 + 1e-9, "sample {k}: {code} vs {expect}");
    }
    assert!(((codes[9] - p1) / (p0 - p1)).abs() < 0.01 + 0.5 / (p1 - p0).abs());
}

#[test]
fn reported_lag_aligns_forward_and_backward_scans() {
    // Noise-free sweeps across the ring at 0.25 LSB per sample in both directions. Pairing DAC sample e with the
    // ADC code returned D samples later (what the core's beam-delay register does) must put the ring's CoG at the
    // same place in both directions iff D is the lag.
    let mut sem = Sem::new(quiet(SemConfig::tungsten()), 0).unwrap();
    let d = sem.total_lag_samples() as usize;
    assert_eq!(d, 9);
    assert_eq!(sem.detector_lag_samples(), 2);
    let c = sem.nm_to_dac(0.0);
    let half = 1300.0 / sem.nm_per_lsb();
    let v = 0.25;
    let n = (2.0 * half / v) as usize;
    let mut sweep = |dir: f64| {
        let x0 = c - dir * half;
        let cy = c as u16;
        sem.settle_beam(x0 as u16, cy);
        let dac: Vec<f64> = (0..n + 40).map(|i| (x0 + dir * v * i.min(n) as f64).floor()).collect();
        let adc: Vec<f64> = dac.iter().map(|&x| sem.sample(x as u16, cy) as f64).collect();
        (dac, adc)
    };
    let (df, af) = sweep(1.0);
    let (db, ab) = sweep(-1.0);
    let threshold = 3500.0; // between background (3177) and column (4063)
    let cog_with = |dac: &[f64], adc: &[f64], delay: usize| cog(&dac[..n], &adc[delay..n + delay], threshold);
    let f = cog_with(&df, &af, d);
    let b = cog_with(&db, &ab, d);
    assert!((f - b).abs() < v, "D = {d}: forward {f} backward {b}");
    assert!((f - c).abs() < 2.0 * v, "forward CoG {f} vs centre {c}");
    for wrong in [d - 1, d + 1] {
        let f = cog_with(&df, &af, wrong);
        let b = cog_with(&db, &ab, wrong);
        assert!((f - b).abs() > v, "D = {wrong} should misalign: forward {f} backward {b}");
    }
    // The exact lag is the sum of the coil and detector lags.
    let exact = sem.coil_lag_samples_exact() + sem.detector_lag_samples_exact();
    assert!((exact - 9.05).abs() < 0.01, "{exact}");
}

#[test]
fn ring_centre_is_bright_and_trench_dark() {
    let sem = Sem::new(SemConfig::tungsten(), 0).unwrap();
    let centre = sem.expected_signal_at(0.0, 0.0);
    let trench = sem.expected_signal_at(750.0, 0.0);
    let background = sem.expected_signal_at(0.0, 2000.0);
    let wall = sem.expected_signal_at(0.0, 500.0);
    // The cascade's flat SE2/SE3 lower the edge contrast (the ideal detector: +500, -800, +2000, below).
    assert!(centre > background + 400.0, "centre {centre} background {background}");
    assert!(trench < background - 600.0, "trench {trench} background {background}");
    assert!(wall > centre + 1000.0, "wall {wall} centre {centre}");
    let ideal = Sem::new(SemConfig::ideal(), 0).unwrap();
    let (ic, ib) = (ideal.expected_signal_at(0.0, 0.0), ideal.expected_signal_at(0.0, 2000.0));
    assert!(ic > ib + 500.0 && ideal.expected_signal_at(750.0, 0.0) < ib - 800.0);
    assert!(ideal.expected_signal_at(0.0, 500.0) > ic + 2000.0);
    assert!((ib - background).abs() < 1e-6, "the detector switch keeps the background level");
    // Rotational symmetry of the ring.
    for k in 0..16 {
        let a = k as f64 * std::f64::consts::PI / 8.0;
        for r in [0.0, 300.0, 499.0, 520.0, 750.0, 990.0, 1010.0, 1200.0] {
            let p = sem.expected_signal_at(r * a.cos(), r * a.sin());
            assert!((p - sem.expected_signal_at(r, 0.0)).abs() < 1e-3, "r {r} angle {a}");
        }
    }
    // Good use of the 14-bit range with the default b, c, and no clipping of the mean.
    assert!(trench > 1000.0 && wall < 12000.0);
}

#[test]
fn moving_a_pattern_moves_the_signal() {
    let mut sem = Sem::new(quiet(SemConfig::tungsten()), 0).unwrap();
    let xs: Vec<f64> = (-150..=150).map(|i| i as f64 * 10.0).collect();
    let before: Vec<f64> = xs.iter().map(|&x| sem.expected_signal_at(x, 37.0)).collect();
    sem.set_pattern_position(PatternId(0), 123.4, -56.7).unwrap();
    assert_eq!(sem.pattern_pose(PatternId(0)), Pose::new(123.4, -56.7, 0.0));
    for (i, &x) in xs.iter().enumerate() {
        let after = sem.expected_signal_at(x + 123.4, 37.0 - 56.7);
        assert!((after - before[i]).abs() < 1e-6, "x {x}: {after} vs {}", before[i]);
    }
    // In the sampled signal: the CoG of a noise-free horizontal line follows the pattern.
    let line_cog = |sem: &mut Sem| {
        let c = sem.nm_to_dac(-56.7).round() as u16;
        let x0 = sem.nm_to_dac(-1300.0);
        let n = 2600.0 / sem.nm_per_lsb() / 0.25;
        let d = sem.total_lag_samples() as usize;
        sem.settle_beam(x0 as u16, c);
        let dac: Vec<f64> = (0..n as usize + d).map(|i| (x0 + 0.25 * (i as f64).min(n)).floor()).collect();
        let adc: Vec<f64> = dac.iter().map(|&x| sem.sample(x as u16, c) as f64).collect();
        let pos: Vec<f64> = dac[..n as usize].iter().map(|&k| sem.dac_to_nm(k)).collect();
        cog(&pos, &adc[d..], 3500.0)
    };
    sem.set_pattern_position(PatternId(0), 0.0, -56.7).unwrap();
    let c0 = line_cog(&mut sem);
    sem.set_pattern_position(PatternId(0), 200.0, -56.7).unwrap();
    let c1 = line_cog(&mut sem);
    assert!((c1 - c0 - 200.0).abs() < 1.0, "CoG moved by {} nm instead of 200", c1 - c0);
}

#[test]
fn drift_moves_the_specimen() {
    let cfg = SemConfig { drift_x_nm_per_s: 1e6, drift_y_nm_per_s: -5e5, ..quiet(SemConfig::tungsten()) };
    let mut sem = Sem::new(cfg, 0).unwrap();
    let before = sem.expected_signal_at(500.0, 0.0);
    for _ in 0..1000 {
        sem.sample(0, 0);
    }
    // 1000 samples = 40 us: 40 nm in x, -20 nm in y.
    let (dx, dy) = sem.drift_offset_nm();
    assert!((dx - 40.0).abs() < 1e-9 && (dy + 20.0).abs() < 1e-9, "{dx} {dy}");
    assert!((sem.time_s() - 40e-6).abs() < 1e-15);
    assert!((sem.expected_signal_at(540.0, -20.0) - before).abs() < 1e-6);
    assert_eq!(sem.pattern_pose(PatternId(0)), Pose::default(), "the set pose does not include drift");
}

#[test]
fn noise_model_matches_the_samples() {
    // Beam at rest on the column: the codes' mean and variance are expected_signal_at and noise_variance, and
    // their lag-1 covariance is noise_covariance(., 1). The detector low-pass correlates successive samples
    // (rho ~ 0.6), which widens the estimators' spread; tolerances of 1 % (mean) and 4 % (variance) are about
    // 5 standard errors for 400 k samples.
    for cfg in [SemConfig::tungsten(), SemConfig::noisy(), SemConfig::clean()] {
        let mut sem = Sem::new(cfg, 21).unwrap();
        let c = sem.nm_to_dac(0.0) as u16;
        sem.settle_beam(c, c);
        let mean = sem.expected_signal_at_dac(c as f64, c as f64);
        let n = 400_000;
        let xs: Vec<f64> = (0..n).map(|_| sem.sample(c, c) as f64).collect();
        let m = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
        let cov1 = xs.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>() / (n - 2) as f64;
        let model = sem.noise_variance(mean);
        let model1 = sem.noise_covariance(mean, 1);
        let sd = model.sqrt();
        assert!((m - mean).abs() < 0.02 * sd + 1.0, "mean {m} vs {mean}");
        assert!((var / model - 1.0).abs() < 0.04, "variance {var} vs model {model}");
        assert!((cov1 / model1 - 1.0).abs() < 0.06, "lag-1 covariance {cov1} vs model {model1}");
        if sem.config().probe_current_pa == 10.0 {
            // The noisy preset (2.5 primaries per sample, contrast raised to keep the levels: about 7.7 k LSB per
            // detected electron) clips bursts of 3 electrons on the column now and then.
            assert!(sem.clipped_samples() < n as u64 / 200, "noisy: {} clipped", sem.clipped_samples());
        } else {
            assert_eq!(sem.clipped_samples(), 0);
        }
    }
    // Shot noise dominates in the tungsten preset, and the variance grows with the signal.
    let sem = Sem::new(SemConfig::tungsten(), 0).unwrap();
    let dark = sem.expected_signal_at(750.0, 0.0);
    let bright = sem.expected_signal_at(0.0, 0.0);
    assert!(sem.noise_variance(bright) > 2.0 * sem.noise_variance(dark));
    assert!(sem.noise_variance(bright) > 100.0 * 16.0 * 16.0);
}

#[test]
fn default_tracking_sweep_does_not_clip() {
    // 2 M samples of alternating horizontal/vertical line scans over the default ring, default preset.
    let mut sem = Sem::new(SemConfig::tungsten(), 5).unwrap();
    let c = sem.nm_to_dac(0.0);
    let half = 1500.0 / sem.nm_per_lsb();
    let per_line = 12_500usize;
    let (mut lo, mut hi) = (u16::MAX, 0u16);
    for line in 0..160 {
        for i in 0..per_line {
            let a = (c - half + 2.0 * half * i as f64 / per_line as f64) as u16;
            let b = c as u16;
            let code = if line % 2 == 0 { sem.sample(a, b) } else { sem.sample(b, a) };
            lo = lo.min(code);
            hi = hi.max(code);
        }
    }
    assert_eq!(sem.clipped_samples(), 0);
    // ... and uses a good part of the range.
    assert!(lo < 1800 && hi > 11000, "range used {lo}..{hi}");
}

#[test]
fn square_scan_measures_cross_position_and_angle() {
    // The documented square-scan recipe recovers x, y and angle of the rotation-detecting cross.
    let (x, y, phi) = (31.0, -17.0, 0.06);
    let cfg = with_pattern(SemConfig::tungsten(), PatternSpec::Cross(CrossPattern::default()), Pose::new(x, y, phi));
    let sem = Sem::new(cfg, 0).unwrap();
    let a = 600.0;
    let ts: Vec<f64> = (0..=2400).map(|i| -a + i as f64 * 0.5).collect();
    let threshold = 3500.0;
    let line = |f: &dyn Fn(f64) -> (f64, f64)| {
        let values: Vec<f64> = ts
            .iter()
            .map(|&t| {
                let (px, py) = f(t);
                sem.expected_signal_at(px, py)
            })
            .collect();
        cog(&ts, &values, threshold)
    };
    // Square centred on the origin (the previous estimate), not on the true centre.
    let x_top = line(&|t| (t, a));
    let x_bottom = line(&|t| (t, -a));
    let y_right = line(&|t| (a, t));
    let y_left = line(&|t| (-a, t));
    let x_est = 0.5 * (x_top + x_bottom);
    let y_est = 0.5 * (y_left + y_right);
    let phi_x = ((x_bottom - x_top) / (2.0 * a)).atan();
    let phi_y = ((y_right - y_left) / (2.0 * a)).atan();
    // The square's edges are offset from the arms' ends by (x, y), so the arm crossings are at
    // x_top = x - (a - y) tan(phi) etc.; the mean removes the first order, leaving y tan(phi) ~ 1 nm.
    assert!((x_est - x).abs() < 2.0, "x {x_est}");
    assert!((y_est - y).abs() < 2.0, "y {y_est}");
    assert!((phi_x - phi).abs() < 2e-3, "phi from x scans {phi_x}");
    assert!((phi_y - phi).abs() < 2e-3, "phi from y scans {phi_y}");
}

#[test]
fn fig4_particle_biases_only_horizontal_lines_below_the_centre() {
    // The default particle's bulge sits at -155 degrees: a horizontal line at y = -400 nm crosses it (its left
    // crossing moves out, the x CoG moves left), the mirror line at y = +400 nm does not, nor does a vertical
    // line at x = 0, +500 or -600 nm (their y CoG stays at the centre).
    let cfg = with_pattern(SemConfig::tungsten(), PatternSpec::Particle(ParticlePattern::default()), Pose::default());
    let sem = Sem::new(cfg, 0).unwrap();
    let ts: Vec<f64> = (0..=6000).map(|i| -1500.0 + i as f64 * 0.5).collect();
    let mid = 0.5 * (sem.expected_signal_at(0.0, 0.0) + sem.expected_signal_at(0.0, 2000.0));
    let threshold = mid.max(sem.expected_signal_at(0.0, 2000.0) + 100.0);
    let horiz = |y: f64| cog(&ts, &ts.iter().map(|&t| sem.expected_signal_at(t, y)).collect::<Vec<_>>(), threshold);
    let vert = |x: f64| cog(&ts, &ts.iter().map(|&t| sem.expected_signal_at(x, t)).collect::<Vec<_>>(), threshold);
    assert!(horiz(400.0).abs() < 0.5, "above the centre: {}", horiz(400.0));
    assert!(horiz(-400.0) < -5.0, "below: {}", horiz(-400.0));
    for x in [0.0, 500.0] {
        assert!(vert(x).abs() < 0.5, "vertical line at x {x}: {}", vert(x));
    }
    // At x = -500 / -600 nm the vertical line meets the outline at -120 / -127 degrees, 10 / 3 degrees outside the
    // bulge: the particle's bright rim (about 70 nm wide) reaches a little of it (3 / 8 nm of y error, against
    // the paper's 50 nm; the earlier 30 degree wide bulge gave about 10 nm at -500, its bottom crossing inside it).
    for x in [-500.0, -600.0] {
        assert!(vert(x).abs() < 10.0, "vertical line at x {x}: {}", vert(x));
    }
}

#[test]
fn particle_shape_deviation_biases_towards_negative_y() {
    // The earlier default, kept by name: 200 nm straight down.
    let cfg =
        with_pattern(SemConfig::tungsten(), PatternSpec::Particle(ParticlePattern::bulge_down()), Pose::default());
    let sem = Sem::new(cfg, 0).unwrap();
    let ts: Vec<f64> = (0..=6000).map(|i| -1500.0 + i as f64 * 0.5).collect();
    let threshold = 3500.0;
    let vert: Vec<f64> = ts.iter().map(|&t| sem.expected_signal_at(0.0, t)).collect();
    let horiz: Vec<f64> = ts.iter().map(|&t| sem.expected_signal_at(t, 0.0)).collect();
    let cy = cog(&ts, &vert, threshold);
    let cx = cog(&ts, &horiz, threshold);
    assert!(cx.abs() < 0.5, "x is symmetric: {cx}");
    assert!(cy < -20.0, "the bulge at -y pulls the y CoG: {cy}");
    // The bulge is where it was put: the outline extends to about R0 + A at -y only.
    assert!(sem.yield_at(0.0, -1150.0) > 0.6, "inside the bulge");
    assert!((sem.yield_at(0.0, 1150.0) - 0.30).abs() < 1e-6, "outside at +y");
    // Rotating the particle by pi moves the bulge to +y.
    let mut sem = sem;
    sem.set_pattern_angle(PatternId(0), std::f64::consts::PI).unwrap();
    assert!(sem.yield_at(0.0, 1150.0) > 0.6);
}

#[test]
fn several_patterns_coexist_and_move_independently() {
    let mut sem = Sem::new(quiet(SemConfig::tungsten()), 0).unwrap();
    let id = sem.add_pattern(PatternSpec::Cross(CrossPattern::default()), Pose::new(5000.0, 0.0, 0.3)).unwrap();
    assert_eq!(id, PatternId(1));
    assert_eq!(sem.pattern_count(), 2);
    let ring_centre = sem.expected_signal_at(0.0, 0.0);
    let cross_centre = sem.expected_signal_at(5000.0, 0.0);
    assert!((ring_centre - cross_centre).abs() < 1e-6, "both columns have the same yield");
    sem.set_pattern_pose(id, Pose::new(-5000.0, 100.0, 0.0)).unwrap();
    assert!((sem.expected_signal_at(-5000.0, 100.0) - ring_centre).abs() < 1e-6);
    assert!((sem.expected_signal_at(5000.0, 0.0) - sem.expected_signal_at(0.0, 3000.0)).abs() < 1e-9);
    assert_eq!(sem.expected_signal_at(0.0, 0.0), ring_centre, "the ring did not move");
}

#[test]
fn config_errors_name_the_field_and_range() {
    let bad = |f: &dyn Fn(&mut SemConfig)| {
        let mut c = SemConfig::tungsten();
        f(&mut c);
        Sem::new(c, 0).unwrap_err()
    };
    let e = bad(&|c| c.probe_current_pa = -1.0);
    assert_eq!(e.field, "probe_current_pa");
    assert!(e.to_string().contains("probe_current_pa") && e.to_string().contains("pA"), "{e}");
    assert_eq!(bad(&|c| c.spot_sigma_nm = f64::NAN).field, "spot_sigma_nm");
    let e = bad(&|c| c.field_of_view_nm = 0.0);
    assert_eq!(e.field, "field_of_view_nm");
    assert!(e.to_string().contains("nm"), "{e}");
    let e = bad(&|c| c.brightness = 1.5);
    assert_eq!(e.field, "brightness");
    assert!(e.to_string().contains("0 ..= 1"), "{e}");
    assert_eq!(bad(&|c| c.contrast = -0.1).field, "contrast");
    assert_eq!(bad(&|c| c.coil_time_constant_ns = -5.0).field, "coil_time_constant_ns");
    assert_eq!(bad(&|c| c.detector_time_constant_ns = f64::INFINITY).field, "detector_time_constant_ns");
    assert_eq!(bad(&|c| c.amplifier_noise_lsb = -1.0).field, "amplifier_noise_lsb");
    assert_eq!(bad(&|c| c.detector_gain_lsb_per_electron = 0.0).field, "detector_gain_lsb_per_electron");
    assert_eq!(bad(&|c| c.background_yield = -0.1).field, "background_yield");
    assert_eq!(bad(&|c| c.drift_x_nm_per_s = f64::NAN).field, "drift_x_nm_per_s");
    let e = bad(&|c| {
        c.patterns[0].spec = PatternSpec::Ring(RingPattern { column_diameter_nm: 2500.0, ..RingPattern::default() })
    });
    assert_eq!(e.field, "patterns[0].ring.column_diameter_nm");
    assert!(e.to_string().contains("outer_diameter_nm"), "{e}");
    let e = bad(&|c| c.patterns[0].pose.x_nm = f64::NAN);
    assert_eq!(e.field, "patterns[0].pose.x_nm");
    // Run-time setters validate too and leave the state unchanged on error.
    let mut sem = Sem::new(SemConfig::tungsten(), 0).unwrap();
    assert_eq!(sem.set_brightness(2.0).unwrap_err().field, "brightness");
    assert_eq!(sem.set_contrast(f64::NAN).unwrap_err().field, "contrast");
    assert_eq!(sem.brightness(), 0.55);
    assert_eq!(sem.set_pattern_angle(PatternId(0), f64::NAN).unwrap_err().field, "patterns[0].pose.angle_rad");
    let e = sem
        .add_pattern(
            PatternSpec::Particle(ParticlePattern { diameter_nm: -1.0, ..Default::default() }),
            Pose::default(),
        )
        .unwrap_err();
    assert_eq!(e.field, "patterns[1].particle.diameter_nm");
    assert_eq!(sem.pattern_count(), 1);
    // All presets are valid.
    for c in [SemConfig::tungsten(), SemConfig::noisy(), SemConfig::clean(), SemConfig::default()] {
        c.validate().unwrap();
    }
}

#[test]
fn presets_and_lags() {
    let t = SemConfig::tungsten();
    assert_eq!(t, SemConfig::default());
    assert!((t.nm_per_lsb() - 20000.0 / 16384.0).abs() < 1e-12);
    assert!((t.primaries_per_sample() - 12.48).abs() < 0.01);
    for c in [SemConfig::tungsten(), SemConfig::noisy(), SemConfig::clean()] {
        assert_eq!(c.detector_lag_samples(), 2);
        assert_eq!(c.total_lag_samples(), 9);
    }
    // noisy and clean keep the mean levels of tungsten (contrast compensates the current).
    let levels = |c: SemConfig| {
        let s = Sem::new(c, 0).unwrap();
        [s.expected_signal_at(0.0, 0.0), s.expected_signal_at(750.0, 0.0), s.expected_signal_at(0.0, 3000.0)]
    };
    let base = levels(SemConfig::tungsten());
    for c in [SemConfig::noisy(), SemConfig::clean()] {
        for (a, b) in levels(c).iter().zip(base) {
            assert!((a - b).abs() < 1e-6 * b, "{a} vs {b}");
        }
    }
}

#[test]
fn works_as_a_boxed_adc_source() {
    let mut src: Box<dyn AdcSource> = Box::new(Sem::new(SemConfig::noisy(), 9).unwrap());
    let codes: Vec<u16> = (0..1000).map(|i| src.sample(8000 + i, 8192)).collect();
    assert!(codes.iter().all(|&c| c <= 16383));
    // Upper DAC bits are ignored like on a 14-bit bus.
    let mut a = Sem::new(quiet(SemConfig::tungsten()), 0).unwrap();
    let mut b = a.clone();
    assert_eq!(a.sample(8192 | 0xC000, 8192), b.sample(8192, 8192));
}
