//! Brightness/contrast tracking (5)-(7) in closed loop against law (4), with a derived convergence window.

use scan_control::law4::{pixel, K1, K2, K3};
use scan_control::{BcConfig, BcError, BrightnessContrastTracker, ControlError};

/// Convergence of the filtered (5)-(7) against law (4), p = s g + (b - k2) k3 with g = e^(c k1), for two
/// fixed signal levels s_b > s_d and no clamping. Let c* be the contrast at which the span is right,
/// (s_b - s_d) e^(c* k1) = d_b - d_d =: D, G = e^(c* k1), S = (s_b + s_d)/2, M = (d_b + d_d)/2.
///
/// * Contrast: ln f = ln(D / ((s_b - s_d) g)) = -eps with eps = k1 (c - c*), so eps_{n+1} = (1 - alpha) eps_n
///   exactly: eps_n = (1 - alpha)^n eps_0, and the span error is D (e^eps_n - 1).
/// * Mid level: m = S g + (b - k2) k3 - M obeys m_{n+1} = (1 - alpha) m_n + S (g_{n+1} - g_n), and
///   |g_{n+1} - g_n| <= G e^|eps_0| alpha (1 - alpha)^n |eps_0|, so
///   |m_n| <= (1 - alpha)^n |m_0| + n (1 - alpha)^(n-1) alpha S G e^|eps_0| |eps_0|.
/// * p_b - d_b = m_n + D (e^eps_n - 1)/2 and p_d - d_d = m_n - D (e^eps_n - 1)/2.
///
/// Upper bound: from the first n at which |m_n|bound + D |e^eps_n - 1|/2 <= 1 % of d_d (the smaller target)
/// onwards, both pixels must be within 1 % (`n_upper`). Lower bound: both within 1 % implies a span error
/// <= 1 % (d_b + d_d), so while D |e^eps_n - 1| exceeds that they cannot be (`n_lower`).
struct Window {
    n_lower: usize,
    n_upper: usize,
}

/// Signal levels, targets, start settings and filter of one closed-loop case.
#[derive(Clone, Copy)]
struct Case {
    s_b: f64,
    s_d: f64,
    d_b: f64,
    d_d: f64,
    b0: f64,
    c0: f64,
    alpha: f64,
}

fn derive_window(case: Case) -> Window {
    let Case { s_b, s_d, d_b, d_d, b0, c0, alpha } = case;
    let d = d_b - d_d;
    let g_star = d / (s_b - s_d);
    let c_star = g_star.ln() / K1;
    let s = (s_b + s_d) / 2.0;
    let m = (d_b + d_d) / 2.0;
    let b_star = (m - s * g_star) / K3 + K2;
    assert!((0.0..=1.0).contains(&c_star) && (0.0..=1.0).contains(&b_star), "targets must not clamp");
    let eps0 = K1 * (c0 - c_star);
    let m0 = s * (c0 * K1).exp() + (b0 - K2) * K3 - m;
    let q = 1.0 - alpha;
    let bound = |n: usize| {
        let n_f = n as f64;
        let m_b = q.powf(n_f) * m0.abs() + n_f * q.powf(n_f - 1.0) * alpha * s * g_star * eps0.abs().exp() * eps0.abs();
        let eps = q.powf(n_f) * eps0;
        (m_b + d * (eps.exp() - 1.0).abs() / 2.0, d * (eps.exp() - 1.0).abs())
    };
    let horizon = 5000;
    let n_upper = (0..horizon).rev().find(|&n| bound(n).0 > 0.01 * d_d).map_or(0, |n| n + 1);
    let n_lower = (0..horizon).find(|&n| bound(n).1 <= 0.01 * (d_b + d_d)).unwrap();
    Window { n_lower, n_upper }
}

/// Runs the loop; returns the first iteration from which both pixels stay within 1 % (checked up to 3 n_upper).
fn run(case: Case, n_max: usize) -> usize {
    let Case { s_b, s_d, d_b, d_d, b0, c0, alpha } = case;
    let cfg = BcConfig { filter: alpha, ..BcConfig::new(d_b, d_d) };
    let mut tr = BrightnessContrastTracker::new(cfg, b0, c0).unwrap();
    let within = |b: f64, c: f64| {
        let (p_b, p_d) = (pixel(s_b, b, c), pixel(s_d, b, c));
        (p_b - d_b).abs() <= 0.01 * d_b && (p_d - d_d).abs() <= 0.01 * d_d
    };
    let mut first_ok = None;
    for n in 0..n_max {
        let (b, c) = (tr.brightness(), tr.contrast());
        match (within(b, c), first_ok) {
            (true, None) => first_ok = Some(n),
            (false, Some(_)) => first_ok = None,
            _ => {}
        }
        let up = tr.update(pixel(s_b, b, c), pixel(s_d, b, c)).unwrap();
        assert!(!up.brightness_clamped && !up.contrast_clamped);
    }
    first_ok.expect("never converged")
}

/// A step change of b and c away from the settings that give the desired extremes (the paper's situation:
/// someone or something moved the settings), and a signal change at fixed settings (emission dropped by 40 %).
#[test]
fn closed_loop_recovers_desired_extremes_within_derived_window() {
    // Signal levels of sem-sim's default ring (1.0 and 5.6 electrons per sample); targets at b = 0.55,
    // c = 0.22, the simulator's defaults.
    let (s_b, s_d) = (5.6, 1.0);
    let (d_b, d_d) = (pixel(s_b, 0.55, 0.22), pixel(s_d, 0.55, 0.22));
    let alpha = BcConfig::new(d_b, d_d).filter;
    assert_eq!(alpha, 0.05);
    let cases = [
        ("b, c step", s_b, s_d, 0.60, 0.20),
        ("b, c step other way", s_b, s_d, 0.50, 0.25),
        ("signal -40 %", 0.6 * s_b, 0.6 * s_d, 0.55, 0.22),
    ];
    for (name, s_b, s_d, b0, c0) in cases {
        let case = Case { s_b, s_d, d_b, d_d, b0, c0, alpha };
        let w = derive_window(case);
        let n = run(case, 3 * w.n_upper.max(10));
        println!("{name}: converged to 1 % after {n} lines; derived window {} ..= {}", w.n_lower, w.n_upper);
        assert!(n <= w.n_upper, "{name}: {n} > derived {}", w.n_upper);
        assert!(n >= w.n_lower, "{name}: {n} < derived lower bound {}", w.n_lower);
    }
    // Unfiltered (alpha = 1), the contrast is exact after one line; the brightness after two.
    let n = run(Case { s_b, s_d, d_b, d_d, b0: 0.60, c0: 0.20, alpha: 1.0 }, 10);
    assert!(n <= 2, "unfiltered took {n}");
}

/// Hand-worked single updates of (5)-(7).
#[test]
fn single_update_hand_worked() {
    // d_b = 3000, d_d = 1000; p_b = 2500, p_d = 1500: f = 2000/1000 = 2,
    // c' = 0.3 + ln 2 / 28 = 0.3 + 0.024755, b' = 0.5 + (2000 - 2000)/26000 = 0.5 (alpha = 1).
    let cfg = BcConfig { filter: 1.0, ..BcConfig::new(3000.0, 1000.0) };
    let mut tr = BrightnessContrastTracker::new(cfg, 0.5, 0.3).unwrap();
    let up = tr.update(2500.0, 1500.0).unwrap();
    assert_eq!(up.factor, 2.0);
    assert!((up.contrast - (0.3 + 2f64.ln() / 28.0)).abs() < 1e-15);
    assert_eq!(up.brightness, 0.5);
    // Mid 2600 vs desired 2000: b' = 0.5 - 600/26000; span 1000 vs 2000 again: f = 2.
    let mut tr = BrightnessContrastTracker::new(cfg, 0.5, 0.3).unwrap();
    let up = tr.update(3100.0, 2100.0).unwrap();
    assert!((up.brightness - (0.5 - 600.0 / 26000.0)).abs() < 1e-15);
    // With alpha = 0.05 the changes are 5 % of that.
    let cfg = BcConfig::new(3000.0, 1000.0);
    let mut tr = BrightnessContrastTracker::new(cfg, 0.5, 0.3).unwrap();
    let up = tr.update(3100.0, 2100.0).unwrap();
    assert!((up.brightness - (0.5 - 0.05 * 600.0 / 26000.0)).abs() < 1e-15);
    assert!((up.contrast - (0.3 + 0.05 * 2f64.ln() / 28.0)).abs() < 1e-15);
}

/// Settings are clamped to 0 ..= 1 with a flag.
#[test]
fn clamping_is_flagged() {
    // Desired mid far below: b would go to 0.5 + (500 - 29500)/26000 < 0; span right: contrast unchanged.
    let cfg = BcConfig { filter: 1.0, ..BcConfig::new(1000.0, 0.0) };
    let mut tr = BrightnessContrastTracker::new(cfg, 0.5, 0.2).unwrap();
    let up = tr.update(30_000.0, 29_000.0).unwrap();
    assert!(up.brightness_clamped && up.brightness == 0.0);
    assert!(!up.contrast_clamped && up.contrast == 0.2);
    // A span no contrast can reach: c runs into 1 and stays there, flagged.
    let (s_b, s_d) = (1.0e-10 + 1e-9, 1e-9);
    let (d_b, d_d) = (4000.0, 1000.0);
    let mut tr = BrightnessContrastTracker::new(BcConfig::new(d_b, d_d), 0.55, 0.5).unwrap();
    let mut last = None;
    for _ in 0..2000 {
        let (b, c) = (tr.brightness(), tr.contrast());
        last = Some(tr.update(pixel(s_b, b, c), pixel(s_d, b, c)).unwrap());
    }
    let up = last.unwrap();
    assert!(up.contrast_clamped && up.contrast == 1.0, "{up:?}");
}

/// p_b <= p_d and non-finite values are rejected, counted, and change nothing.
#[test]
fn rejected_inputs() {
    let mut tr = BrightnessContrastTracker::new(BcConfig::new(3000.0, 1000.0), 0.5, 0.3).unwrap();
    let bad = [(1000.0, 1000.0), (900.0, 1000.0), (f64::NAN, 1000.0), (3000.0, f64::INFINITY)];
    for (p_b, p_d) in bad {
        let e = tr.update(p_b, p_d).unwrap_err();
        match e {
            BcError::NoSpan { .. } => assert!(p_b <= p_d),
            BcError::NonFinite { which, .. } => assert!(which == "brightest" || which == "darkest"),
        }
    }
    assert_eq!(tr.rejected(), 4);
    assert_eq!(tr.accepted(), 0);
    assert_eq!((tr.brightness(), tr.contrast()), (0.5, 0.3));
    // Bad configurations and start settings.
    assert!(matches!(
        BrightnessContrastTracker::new(BcConfig::new(1000.0, 1000.0), 0.5, 0.3),
        Err(ControlError::OutOfRange { field: "desired_dark", .. })
    ));
    assert!(matches!(
        BrightnessContrastTracker::new(BcConfig { filter: 0.0, ..BcConfig::new(2.0, 1.0) }, 0.5, 0.3),
        Err(ControlError::OutOfRange { field: "filter", .. })
    ));
    assert!(matches!(
        BrightnessContrastTracker::new(BcConfig::new(2.0, 1.0), 1.5, 0.3),
        Err(ControlError::OutOfRange { field: "brightness", .. })
    ));
    assert!(matches!(
        BrightnessContrastTracker::new(BcConfig::new(2.0, 1.0), 0.5, f64::NAN),
        Err(ControlError::OutOfRange { field: "contrast", .. })
    ));
}
