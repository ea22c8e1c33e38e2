//! Closed-loop tests of rotation tracking (`scan_experiments::rotate`) on fixed seeds. The bounds are derived,
//! not tuned:
//!
//! * **Angle noise from position noise.** Each pose comes from four edge CoGs with independent along-edge errors
//!   of equal variance sigma_c^2 (different pixels, the cross is symmetric under the square's 90 degree turns).
//!   The centre coordinates are means of two of them: sigma_xy = sigma_c / sqrt 2; the angle is the mean of two
//!   differences over 2a: sigma_phi = sigma_c / (2a) = sigma_xy / (sqrt 2 a). The test measures sigma_xy (pooled
//!   sample standard deviation of the x and y errors of the same run) and checks the RMS angle error against
//!   sigma_xy / (sqrt 2 a), both ways, within 4 combined standard errors: the RMS of n values has a relative
//!   standard error 1/sqrt(2n), the pooled sigma_xy over 2n values 1/sqrt(4n).
//! * **Systematic angle error** allowed on top: 0.1 mrad, from the sources the firmware's model leaves: the
//!   beam-delay residual (the SEM's lag is 9.05 samples, D = 9: 0.05 samples x 0.29 nm per sample / 600 nm =
//!   25 urad, same sign on all four edges of the counter-clockwise square), the 2^-16 coefficient rounding (15 urad),
//!   the pose set in the SEM every 8 cycles (< 1 urad at these rates), the second-order effect of the mean-floor
//!   model across the edges (< 0.5 LSB x tan(relative angle) / 2a, < 10 urad).
//! * **Largest angle error**: 4.5 sigma (for n <= 1500 Gaussian values the chance that any exceeds 4.5 sigma is
//!   below 1 %), with sigma the upper end of the RMS bound.
//! * **Rate limit.** The square follows the last measured angle, so the square of update k is rotated by
//!   rate x (t_k - t_{k-1}) from the pattern, at most rate x (the first tracking square's mid-time - the
//!   initial pose's time) = rate x d1 (the priming square in between makes d1 = 1.33 ms > the 1 ms period). Lost
//!   above rate_lim = rotation range / d1 (less the angle noise): tracked at 0.75 rate_lim (7.5 degrees + 4.5 sigma
//!   = 9 degrees < 10), lost at 1.25 rate_lim (12.5 degrees - 4.5 sigma > 10).

use scan_experiments::rotate::{self, RotateConfig, RotateResult};
use scan_experiments::Preset;
use scan_firmware::rotation::XF_WRITES;
use scan_iface::XF_LATENCY;

const SYSTEMATIC_MRAD: f64 = 0.1;

fn config(rate_dps: f64, turns: f64, seed: u64, golden_only: bool) -> RotateConfig {
    let mut c = RotateConfig::new(Preset::Tungsten, seed);
    c.rate_dps = rate_dps;
    c.turns = turns;
    c.golden_only = golden_only;
    c.sweep_dps = Vec::new();
    c
}

/// Four combined standard errors of RMS angle / predicted sigma over n poses.
fn four_se(n: usize) -> f64 {
    let n = n as f64;
    4.0 * (1.0 / (2.0 * n) + 1.0 / (4.0 * n)).sqrt()
}

/// The checks every tracked run must pass (bounds derived in the module documentation).
fn check_tracked(r: &RotateResult, cfg: &RotateConfig, min_turn_deg: f64) {
    let s = &r.summary;
    assert!(r.lost.is_empty(), "lost: {:?}", r.lost);
    assert_eq!(r.stats.mismatching_cycles, 0, "{:?}", r.stats.first_mismatch);
    assert_eq!((r.core_err, r.core_xfsat), (0, 0), "no saturation, no refused write, no bad task in the core");
    let expected_poses = (cfg.duration_s() * 1000.0).floor() as usize - 2; // the priming square, the last partial
    assert!(s.updates >= expected_poses, "{} poses, expected >= {expected_poses}", s.updates);
    assert!(
        (r.achieved_rate_hz - 1000.0).abs() < 1.0 && r.overruns == 0,
        "{} Hz, {} overruns",
        r.achieved_rate_hz,
        r.overruns
    );
    // More than a full turn, followed continuously (a missed or extra quarter turn would be an error of 1571 mrad).
    assert!(s.true_turn_deg.abs() > min_turn_deg, "truth turned {}", s.true_turn_deg);
    // Angle noise from the position noise and the square's size.
    let a = cfg.tracker.half_side_nm;
    let sxy = ((s.pos_noise_nm.0.powi(2) + s.pos_noise_nm.1.powi(2)) / 2.0).sqrt();
    let pred = sxy / (std::f64::consts::SQRT_2 * a) * 1e3;
    assert!((pred - s.predicted_angle_noise_mrad).abs() < 1e-9);
    let k = four_se(s.updates);
    let hi = pred * (1.0 + k) + SYSTEMATIC_MRAD;
    let lo = pred * (1.0 - k) - SYSTEMATIC_MRAD;
    eprintln!(
        "rate {} deg/s, {} poses: position sigma {sxy:.2} nm -> predicted angle sigma {pred:.2} mrad; RMS angle error {:.2} mrad \
         (bounds {lo:.2} ..= {hi:.2}), max {:.2} mrad (bound {:.2}), bias {:+.2} mrad",
        cfg.rate_dps,
        s.updates,
        s.angle_rms_mrad,
        s.angle_max_abs_mrad,
        4.5 * hi,
        s.angle_bias_mrad
    );
    assert!(
        s.angle_rms_mrad <= hi && s.angle_rms_mrad >= lo,
        "RMS angle error {} mrad outside {lo} ..= {hi}",
        s.angle_rms_mrad
    );
    assert!(s.angle_max_abs_mrad <= 4.5 * hi, "max angle error {} mrad > {}", s.angle_max_abs_mrad, 4.5 * hi);
    assert!(
        (s.tracked_turn_deg - s.true_turn_deg).abs() <= (2.0 * 4.5 * hi * 1e-3).to_degrees(),
        "{} vs {}",
        s.tracked_turn_deg,
        s.true_turn_deg
    );
    // The centre is measured as well: bias within 4 standard errors of the mean plus the 0.6 nm mean-floor
    // model margin (1/2 LSB across an edge, 1.22 nm per LSB, halved by the mean of two edges).
    for (b, sd) in [(s.pos_bias_nm.0, s.pos_noise_nm.0), (s.pos_bias_nm.1, s.pos_noise_nm.1)] {
        assert!(b.abs() <= 4.0 * sd / (s.updates as f64).sqrt() + 0.6, "position bias {b} nm (sigma {sd})");
    }
}

#[test]
fn rotation_through_more_than_a_full_turn_golden_only() {
    // 1000 deg/s for 1.1 turns: 396 degrees in 0.396 s, ~394 poses, across +-180 and 360 degrees.
    let cfg = config(1000.0, 1.1, 11, true);
    let r = rotate::run(&cfg).unwrap();
    check_tracked(&r, &cfg, 360.0);
    assert!(
        r.trace.first().unwrap().angle_deg < 180.0 && r.trace.last().unwrap().angle_deg > 380.0,
        "continuous angle, not wrapped"
    );
    assert!(!r.stats.lockstep);
}

#[test]
fn rotation_backwards_through_the_rtl_in_lockstep() {
    // The RTL (beam transform, shadow/active registers, continue tasks) in lockstep with the golden model every
    // cycle: -3600 deg/s for 1.1 turns (0.11 s, ~108 poses, more than a full turn clockwise).
    let cfg = config(-3600.0, 1.1, 12, false);
    let r = rotate::run(&cfg).unwrap();
    assert!(r.stats.lockstep);
    check_tracked(&r, &cfg, 360.0);
    assert!(r.commits as usize > r.summary.updates, "one commit per square, the priming one included");
    assert!(r.stats.cycles_per_s > 0.0);
}

#[test]
fn too_fast_a_rotation_is_lost_never_a_made_up_pose() {
    let base = config(1000.0, 1.0, 13, true);
    let t = &base.tracker;
    // The first tracking square's mid-time after the initial pose: the priming square's period, its writes, the
    // pop, the settle, edges 0..1.5 of 4 (the mean of the edges' centres) and the pipeline to the ADC pairing.
    let m = t.samples_per_edge();
    let lag_samples = 9; // Sem::total_lag_samples of the tungsten preset (the DELAY register)
    let d1 = t.update_period_cycles
        + XF_WRITES
        + 1
        + t.settle_cycles as u64
        + 3 * m / 2
        + (m - 1) / 2
        + XF_LATENCY
        + lag_samples;
    let rate_lim = t.rotation_range_deg / (d1 as f64 / 25e6);
    eprintln!("first tracking square {d1} cycles after the initial pose: rate limit {rate_lim:.0} deg/s");
    let mut ok = base.clone();
    ok.rate_dps = 0.75 * rate_lim;
    ok.turns = 0.75 * rate_lim * 0.05 / 360.0; // 50 ms
    let r = rotate::run(&ok).unwrap();
    assert!(r.lost.is_empty(), "{} deg/s: {:?}", ok.rate_dps, r.lost);
    assert!(r.summary.updates >= 45);
    assert!(r.summary.max_square_lag_deg < t.rotation_range_deg);
    for sign in [1.0, -1.0] {
        let mut fast = base.clone();
        fast.rate_dps = sign * 1.25 * rate_lim;
        fast.turns = 1.25 * rate_lim * 0.05 / 360.0;
        let r = rotate::run(&fast).unwrap();
        assert_eq!(r.lost.len(), 1, "{:?}", r.lost);
        assert!(r.lost[0].1.contains("beyond the range"), "{}", r.lost[0].1);
        assert!(r.trace.is_empty(), "no pose after (or instead of) the loss: {:?}", r.trace.first());
    }
    // Bad settings name the field.
    let e = rotate::run(&RotateConfig { rate_dps: 0.0, ..base.clone() }).unwrap_err().to_string();
    assert!(e.contains("`rate_dps`") && e.contains("allowed"), "{e}");
    let e = rotate::run(&RotateConfig { turns: 500.0, rate_dps: 360.0, ..base.clone() }).unwrap_err().to_string();
    assert!(e.contains("`turns`") && e.contains("100 s"), "{e}");
    let e = rotate::run(&RotateConfig { sweep_dps: vec![200.0, 100.0], ..base.clone() }).unwrap_err().to_string();
    assert!(e.contains("`sweep_dps`"), "{e}");
    let mut bad = base.clone();
    bad.tracker.rotation_range_deg = 50.0;
    let e = rotate::run(&bad).unwrap_err().to_string();
    assert!(e.contains("`rotation_range_deg`") && e.contains("45"), "{e}");
}
