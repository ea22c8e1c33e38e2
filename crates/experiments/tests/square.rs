//! The square experiment (paper Section IV, Fig. 9) in closed loop: a deviation bound derived from the robot's
//! step length, the update period, the latencies and the measured tracking noise; RTL lockstep against the
//! golden model; brightness/contrast recovery after a step of the SEM's b and c within a derived number of
//! updates; a lost pattern; scenario-file errors.
//!
//! # The linear loop behind the deviation bound
//! With the controller at full amplitude and f = Kf |d|, Kf = 1/L, the robot moves with velocity d (crate
//! `nanorobot`), so per axis a the loop is an integrator with delay. Axis a is measured at its line's centre
//! time t_a (the control error is aligned to it, see `square`'s docs); the command computed from it acts from
//! t_a + tau_a on, tau_a = (time stamp - t_a) + compute time + robot latency (0.68 ms for x, 0.34 ms for y at
//! the defaults), until the next one. Sampled at the measurements (period T = 1 ms):
//!
//! ```text
//! knot_k = y_k + tau d_{k-1},   y_{k+1} = knot_k + (T - tau) d_k + w_k,
//! e_k = -(y_k + o_k + n_k),     I_k = I_{k-1} + T e_k,   d_k = kp e_k + ki I_k   (feedforward cancels the path)
//! ```
//!
//! y: deviation from the reference the feedforward realises (the chord between the set points at the command
//! boundaries), knot: the position when the command switches (the motion is linear in between), w: disturbance
//! displacement per period, o: what the controller sees besides the deviation (reference mismatch at corners,
//! sawtooth ripple, tracking bias), n: tracking noise. [`Lin`] gives the responses h_o, h_w at the samples and
//! knots; the bound adds the terms (control crate's `closed_loop.rs` for terms 1-6, here with the tracking
//! delays and the measured tracking noise):
//! 1. corner geometry: the chord of one period cuts a corner by at most v T / 4;
//! 2. reference mismatch: at the one sample per axis whose command interval spans a corner, the chord and the
//!    path differ along that axis by at most v tau (T - tau) / T: an o-impulse per corner and axis, times the
//!    peak max |h_o| of its response (plus the l1 norm of h_o beyond one edge, for the previous corner's);
//! 3. sawtooth ripple r L (stick phase leads the uniform motion) directly and through o: r L (1 + ||h_o||_1);
//! 4. cabling bias |b| per step, f per second: |b| T (P_w f_nom + (1 + ||h_w||_1)(f_max - f_nom)), P_w the peak
//!    of the step response to a constant w, f_nom = v / L;
//! 5. noise: tracking noise sigma_n (measured in the same run, tracked - true at the line centres) and step
//!    noise (per step covariance (2/3 L sigma_s)^2 sum u_i^2 e_i e_i^T, lateral factor 0.375 for an
//!    axis-aligned edge, at most f_max T steps per period): 5 sqrt(sigma_n^2 ||h_o||_2^2 + sigma_w^2
//!    (||h_w||_2^2 + 1));
//! 6. slips: each at most s_max, times max(1, max |h_w|);
//! 7. tracking bias beta (mean of tracked - true): a constant o, times the peak P_o of its step response;
//! 8. after the path's end the dead band (5 nm) may hold the robot off the end point.
//!
//! Mid-edge (the paper's magnification), at least `corner_window_ms` after a corner: terms 3-7 on the lateral
//! axis, and of term 2 only what is left of h_o after the window. Whole path: all terms, 2D.

use scan_experiments::square::{self, Drift, DriftStep, PathSpec, ScenarioError, SquareConfig, SquareResult};
use scan_experiments::Preset;

/// The sampled loop of the module docs for one axis.
struct Lin {
    kp: f64,
    ki: f64,
    tau: f64,
    t: f64,
}

/// Responses at the samples and at the knots.
struct Resp {
    samp: Vec<f64>,
    knot: Vec<f64>,
}

impl Resp {
    fn l1(&self) -> f64 {
        let f = |v: &[f64]| v.iter().map(|x| x.abs()).sum::<f64>();
        f(&self.samp).max(f(&self.knot))
    }
    fn l2(&self) -> f64 {
        let f = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        f(&self.samp).max(f(&self.knot))
    }
    fn linf_from(&self, k0: usize) -> f64 {
        self.samp.iter().skip(k0).chain(self.knot.iter().skip(k0)).fold(0.0, |m, x| m.max(x.abs()))
    }
}

impl Lin {
    fn run(&self, n: usize, w: impl Fn(usize) -> f64, o: impl Fn(usize) -> f64) -> Resp {
        let (mut y, mut i, mut d_prev) = (0.0, 0.0, 0.0);
        let (mut samp, mut knot) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for k in 0..n {
            samp.push(y);
            let e = -(y + o(k));
            i += self.t * e;
            let d = self.kp * e + self.ki * i;
            let kn = y + self.tau * d_prev;
            knot.push(kn);
            y = kn + (self.t - self.tau) * d + w(k);
            d_prev = d;
        }
        Resp { samp, knot }
    }
    fn h_w(&self) -> Resp {
        self.run(400, |k| (k == 0) as u8 as f64, |_| 0.0)
    }
    fn h_o(&self) -> Resp {
        self.run(400, |_| 0.0, |k| (k == 0) as u8 as f64)
    }
    fn step_w_peak(&self) -> f64 {
        self.run(400, |_| 1.0, |_| 0.0).linf_from(0)
    }
    fn step_o_peak(&self) -> f64 {
        self.run(400, |_| 0.0, |_| 1.0).linf_from(0)
    }
}

/// The bound's terms for one run (module docs).
#[derive(Debug)]
struct Bound {
    corner: f64,
    mismatch: f64,
    mismatch_tail: f64,
    ripple: f64,
    cable: f64,
    noise_lat: f64,
    noise_2d: f64,
    slips: f64,
    tracking_bias: f64,
    dead_band: f64,
}

impl Bound {
    fn mid_edge(&self) -> f64 {
        self.mismatch_tail + self.ripple + self.cable + self.noise_lat + self.slips + self.tracking_bias
    }
    fn path(&self) -> f64 {
        self.corner
            + self.mismatch
            + self.ripple
            + self.cable
            + self.noise_2d
            + self.slips
            + self.tracking_bias
            + self.dead_band
    }
}

fn derive_bound(cfg: &SquareConfig, r: &SquareResult) -> Bound {
    let ctl = cfg.controller_config();
    let t = cfg.tracker.update_period_cycles as f64 / 25e6;
    let compute = cfg.tracker.compute_cycles as f64 / 25e6;
    let rb = &cfg.robot;
    let (side, edge) = match cfg.path {
        PathSpec::Square { side_nm, edge_s, .. } => (side_nm, edge_s),
        _ => panic!("a square"),
    };
    let v = side / edge;
    // tau per axis from the run's own time stamps and line centres (the schedule is fixed).
    let p = &r.series[r.series.len() / 2];
    let taus = [p.t_s + compute + rb.latency_s - p.line_t_s.0, p.t_s + compute + rb.latency_s - p.line_t_s.1];
    for q in &r.series {
        let tx = q.t_s + compute + rb.latency_s - q.line_t_s.0;
        assert!((tx - taus[0]).abs() < 1e-6, "tau_x not constant: {tx} vs {}", taus[0]);
    }
    let sigma_n = r.tracking_noise_nm.0.max(r.tracking_noise_nm.1);
    let beta = r.tracking_bias_nm.0.abs().max(r.tracking_bias_nm.1.abs());
    let (l, f_max) = (rb.step_length_nm, rb.max_frequency_hz);
    let f_nom = v / l;
    let b = rb.cable_bias_nm_per_step[0].hypot(rb.cable_bias_nm_per_step[1]);
    let sigma_step = 2.0 / 3.0 * l * rb.step_noise_rel;
    let steps = f_max * t;
    let sw_lat = sigma_step * (0.375 * steps).sqrt();
    let sw_axis = sigma_step * (1.5 * steps).sqrt();
    let k_w = ((cfg.corner_window_ms * 1e-3 / t).floor() as usize).saturating_sub(1);
    let mut out = Bound {
        corner: v * t / 4.0,
        mismatch: 0.0,
        mismatch_tail: 0.0,
        ripple: 0.0,
        cable: 0.0,
        noise_lat: 0.0,
        noise_2d: 0.0,
        slips: 0.0,
        tracking_bias: 0.0,
        dead_band: ctl.dead_band_nm,
    };
    let mut var_2d = 0.0;
    for tau in taus {
        let lin = Lin { kp: ctl.pid.gains.kp, ki: ctl.pid.gains.ki, tau, t };
        let (h_w, h_o) = (lin.h_w(), lin.h_o());
        let g_o = h_o.l1();
        let o_corner = v * tau * (t - tau) / t;
        // One impulse per corner and axis: its peak response, plus what is left of the previous corner's.
        let edge_samples = (edge / t).floor() as usize;
        let leftover: f64 = h_o
            .samp
            .iter()
            .skip(edge_samples)
            .map(|x| x.abs())
            .sum::<f64>()
            .max(h_o.knot.iter().skip(edge_samples).map(|x| x.abs()).sum());
        out.mismatch += (h_o.linf_from(0) + leftover) * o_corner;
        out.mismatch_tail = out.mismatch_tail.max(h_o.linf_from(k_w) * o_corner);
        out.ripple = out.ripple.max(rb.flyback_fraction * l * (1.0 + g_o));
        out.cable = out.cable.max(b * t * (lin.step_w_peak() * f_nom + (1.0 + h_w.l1()) * (f_max - f_nom)));
        let nl = (sigma_n.powi(2) * h_o.l2().powi(2) + sw_lat.powi(2) * (h_w.l2().powi(2) + 1.0)).sqrt();
        out.noise_lat = out.noise_lat.max(5.0 * nl);
        var_2d += sigma_n.powi(2) * h_o.l2().powi(2) + sw_axis.powi(2) * (h_w.l2().powi(2) + 1.0);
        out.slips = out.slips.max(r.robot_slips as f64 * rb.slip_max_nm * h_w.linf_from(0).max(1.0));
        out.tracking_bias = out.tracking_bias.max(lin.step_o_peak() * beta);
        println!(
            "tau {:.3} ms: ||h_o||_1 {g_o:.3}, ||h_o||_2 {:.3}, ||h_w||_1 {:.3}, ||h_w||_2 {:.3}, P_w {:.3}, P_o {:.3}, tail(k >= {k_w}) {:.3}",
            tau * 1e3,
            h_o.l2(),
            h_w.l1(),
            h_w.l2(),
            lin.step_w_peak(),
            lin.step_o_peak(),
            h_o.linf_from(k_w)
        );
    }
    out.noise_2d = 5.0 * var_2d.sqrt();
    println!("sigma_n {sigma_n:.1} nm (tracking noise in motion), beta {beta:.1} nm, {} slips", r.robot_slips);
    out
}

/// The bound of the module docs is derived for the paper's loop (`--control paper`); the compensated default
/// is checked against it and against the issue-11 target in `compensated_control_*` below.
fn small_square(seed: u64) -> SquareConfig {
    let mut cfg = SquareConfig::new(Preset::Tungsten, seed);
    cfg.sem = cfg.sem.clone().with_detector(sem_sim::Detector::Ideal);
    cfg.golden_only = true;
    cfg.control = square::ControlLaw::Paper;
    // 4 um at the paper's 320 um/s: 12.5 ms per edge.
    cfg.path = PathSpec::Square { origin_nm: None, side_nm: 4000.0, edge_s: 0.0125 };
    cfg
}

fn check_within_bound(cfg: &SquareConfig, r: &SquareResult) {
    assert!(r.lost.is_empty(), "{:?}", r.lost);
    assert_eq!(r.saturated_updates, 0, "the controller saturated: the linear bound does not apply");
    assert!((r.achieved_rate_hz - 1000.0).abs() < 0.5, "{}", r.achieved_rate_hz);
    assert_eq!(r.overruns, 0);
    let b = derive_bound(cfg, r);
    println!("terms: {b:?}");
    println!(
        "whole path: measured {:.1} nm <= bound {:.1} nm; mid-edge: measured {:.1} nm <= bound {:.1} nm",
        r.deviation_true.max_nm,
        b.path(),
        r.deviation_mid_edge.max_nm,
        b.mid_edge()
    );
    assert!(r.deviation_true.max_nm <= b.path(), "path deviation {} > {}", r.deviation_true.max_nm, b.path());
    assert!(r.deviation_mid_edge.max_nm <= b.mid_edge(), "mid-edge {} > {}", r.deviation_mid_edge.max_nm, b.mid_edge());
    // The noise model is not optimistic: the integral part cancels the constant cabling force, so the mid-edge
    // RMS is the 1-sigma noise (term 5) with ripple, slips and tracking bias, up to the sampling error of an
    // RMS over some 50 independent updates (+30 %, over 3 standard errors).
    let rms_model = ((b.noise_lat / 5.0).powi(2) + (b.ripple + b.slips + b.tracking_bias).powi(2)).sqrt();
    println!("mid-edge RMS: measured {:.1} nm <= 1.3 x model {rms_model:.1} nm", r.deviation_mid_edge.rms_nm);
    assert!(
        r.deviation_mid_edge.rms_nm <= 1.3 * rms_model,
        "mid-edge RMS {} > 1.3 x {rms_model}",
        r.deviation_mid_edge.rms_nm
    );
    // Every edge arrives, in about its planned time (the robot follows the set point: the 150 nm tolerance is
    // reached 150 nm / v early, the deviation adds at most the bound / v either way).
    for e in &r.edges {
        let d = e.duration_s.unwrap_or_else(|| panic!("edge {} never arrived: {e:?}", e.index));
        let slack = (cfg.corner_tolerance_nm + b.path()) / (4000.0 / 0.0125);
        assert!((d - e.planned_s).abs() <= slack, "edge {}: {d} s vs {} +- {slack}", e.index, e.planned_s);
    }
    let total = r.total_time_s.expect("reached the end point");
    assert!(
        total >= r.path.duration_s() - (cfg.final_tolerance_nm + b.path()) / 320_000.0
            && total < r.path.duration_s() + 0.02
    );
}

/// A 4 um square at 320 um/s (golden model alone), seed 11: deviation within the derived bound.
#[test]
fn small_square_stays_within_the_derived_deviation_bound() {
    let cfg = small_square(11);
    let r = square::run(&cfg).unwrap();
    check_within_bound(&cfg, &r);
}

/// The same square through the RTL in lockstep: no mismatching cycle, and exactly the golden-only result
/// (the core is bit-exact, so the closed loop must be too).
#[test]
fn small_square_through_the_rtl_in_lockstep_equals_the_golden_run() {
    let mut cfg = small_square(11);
    let golden = square::run(&cfg).unwrap();
    cfg.golden_only = false;
    let r = square::run(&cfg).unwrap();
    assert!(r.stats.lockstep);
    assert_eq!(r.stats.mismatching_cycles, 0, "{}", r.stats.first_mismatch.clone().unwrap_or_default());
    assert!(r.stats.cycles > 1_500_000, "{}", r.stats.cycles);
    assert_eq!(r.series, golden.series);
    assert_eq!(r.trace, golden.trace);
    assert_eq!(r.deviation_true, golden.deviation_true);
    check_within_bound(&cfg, &r);
}

/// Issue 11 on the realistic detector (`et`, the default), the paper's 16 um square at 320 um/s, golden model:
/// the compensated controller (latency compensation, knot commands, amplitude step law) keeps the maximum
/// deviation below the paper's loop on every seed, and below the issue's 40 nm in the mean over the seeds;
/// on the small square through the RTL in lockstep it equals the golden run bit for bit.
#[test]
fn compensated_control_beats_the_paper_loop_and_meets_40_nm_in_the_mean() {
    let seeds = 1..=4u64;
    let mut sum = 0.0;
    for seed in seeds.clone() {
        let mut cfg = SquareConfig::new(Preset::Tungsten, seed);
        cfg.golden_only = true;
        assert_eq!(cfg.control, square::ControlLaw::Compensated);
        let new = square::run(&cfg).unwrap();
        cfg.control = square::ControlLaw::Paper;
        let old = square::run(&cfg).unwrap();
        println!(
            "seed {seed}: compensated {:.1} nm (mid-edge {:.1}), paper loop {:.1} nm (mid-edge {:.1})",
            new.deviation_true.max_nm,
            new.deviation_mid_edge.max_nm,
            old.deviation_true.max_nm,
            old.deviation_mid_edge.max_nm
        );
        assert!(new.lost.is_empty() && old.lost.is_empty());
        assert_eq!(new.overruns, 0);
        assert!(new.deviation_true.max_nm < old.deviation_true.max_nm, "seed {seed}");
        sum += new.deviation_true.max_nm;
    }
    let mean = sum / seeds.count() as f64;
    println!("mean of the maxima: {mean:.1} nm");
    assert!(mean < 40.0, "mean max deviation {mean:.1} nm");
    let mut cfg = SquareConfig::new(Preset::Tungsten, 11);
    cfg.path = PathSpec::Square { origin_nm: None, side_nm: 4000.0, edge_s: 0.0125 };
    cfg.golden_only = true;
    let golden = square::run(&cfg).unwrap();
    cfg.golden_only = false;
    let rtl = square::run(&cfg).unwrap();
    assert_eq!(rtl.stats.mismatching_cycles, 0);
    assert_eq!(rtl.trace, golden.trace);
    assert_eq!(rtl.deviation_true, golden.deviation_true);
}

/// Predictive line placement is what keeps the pattern at 320 um/s: without it the y line passes
/// v x 1.33 ms = 0.43 um beside the ring's centre (module docs of `square`), and with the default robot the
/// pattern is lost on the paper's square for most seeds; with it, never on the same seeds. Run with the
/// threshold at alpha = 0.5, where only the ring's two bright walls pass it and a line beside the centre finds
/// nothing (the default alpha = 0.25 also keeps the column and is more forgiving). The estimator is the CoG
/// alone, whose threshold this is about: with the refined default the template fit still finds the two walls
/// on the misplaced y line, the tracker holds on, and the loss is a later one (a line leaving the DAC range at
/// the square's lower edge, seed 2).
#[test]
fn line_placement_keeps_the_pattern_at_320_um_s() {
    let mut lost_without = 0;
    for seed in 2..5 {
        let mut cfg = SquareConfig::new(Preset::Tungsten, seed);
        cfg.sem = cfg.sem.clone().with_detector(sem_sim::Detector::Ideal);
        cfg.estimator = scan_experiments::refine::Estimator::Cog;
        cfg.tracker.alpha = 0.5;
        cfg.golden_only = true;
        cfg.path = PathSpec::Square { origin_nm: None, side_nm: 16_000.0, edge_s: 0.05 };
        cfg.settle_ms = 0.0;
        cfg.predict_lines = false;
        let r = square::run(&cfg).unwrap();
        lost_without += !r.lost.is_empty() as u32;
        if let Some(l) = r.lost.first() {
            assert!(l.reason.contains("Y line"), "{l:?}");
        }
        cfg.predict_lines = true;
        let r = square::run(&cfg).unwrap();
        assert!(r.lost.is_empty(), "seed {seed}: {:?}", r.lost);
        assert!(r.edges.iter().all(|e| e.duration_s.is_some()));
    }
    assert!(lost_without >= 2, "without placement only {lost_without} of 3 seeds lost the pattern");
}

/// Brightness/contrast recovery after a step of the SEM's b and c, the robot holding still.
///
/// Derivation (control crate's `brightness.rs`, law (4) p = s G + (b - k2) k3, G = e^(k1 c)): with the
/// firmware at (b1, c1) holding the set points d_b, d_d, the SEM steps to b1 + db, c1 + dc. For the tracker
/// that is a start from settings off by db, dc against the same signals. Per accepted line n, with
/// alpha the filter, D = d_b - d_d, M = (d_b + d_d)/2 and S G = M - (b1 - k2) k3 (the mid level above the
/// offset): contrast eps_n = (1 - alpha)^n k1 dc exactly; mid level |m_n| <= (1 - alpha)^n |m_0| + n (1 -
/// alpha)^(n-1) alpha S G e^|eps_0| |eps_0|, m_0 = S G (e^(k1 dc) - 1) + db k3; each extreme is off by at most
/// |m_n| + D |e^eps_n - 1| / 2. Two lines per update. Criterion: the mean of p_max and of p_min over W = 10
/// updates within x = 5 % of its set point. Noise: sigma_u, the per-update standard deviation measured before
/// the step, enters the window mean as sigma_u sqrt(1/W + 2 alpha/(2 - alpha)) (the line noise averaged over
/// the window, the settings' filtered noise not); margin 4 of those. So the windows ending W updates after the
/// first line n from which the deterministic bound stays below x d - margin must all be within x. And the
/// first window after the step must not be (the step is large enough to be seen).
#[test]
fn brightness_and_contrast_recover_after_a_step_within_the_derived_number_of_updates() {
    let (db, dc) = (0.02, -0.01);
    let step_ms = 10.0;
    let mut cfg = SquareConfig::new(Preset::Tungsten, 21);
    cfg.sem = cfg.sem.clone().with_detector(sem_sim::Detector::Ideal);
    cfg.golden_only = true;
    cfg.path = PathSpec::Waypoints { start_nm: (0.0, 0.0), waypoints: vec![((0.0, 0.0), 0.110)] };
    cfg.settle_ms = 0.0;
    cfg.drift = Drift {
        step: Some(DriftStep { at_s: step_ms * 1e-3, brightness: db, contrast: dc, gain_factor: 1.0 }),
        ..Drift::none()
    };
    let r = square::run(&cfg).unwrap();
    assert!(r.lost.is_empty(), "{:?}", r.lost);
    assert_eq!(r.bc.lines_skipped, 0);
    let (d_b, d_d) = r.bc.set_points.expect("set points taken");
    let alpha = cfg.bc.filter;
    let w = 10usize;
    let x = 0.05;
    // Before the step (after the reference lines): noise and the firmware's settings.
    let first = r
        .series
        .iter()
        .position(|p| p.fw_brightness != cfg.sem.brightness || p.fw_contrast != cfg.sem.contrast)
        .unwrap();
    let before: Vec<_> = r.series[first..].iter().filter(|p| p.t_s < step_ms * 1e-3).collect();
    assert!(before.len() >= 10, "{}", before.len());
    let sd = |v: Vec<f64>| scan_experiments::mean_std(&v).1;
    let sig_b = sd(before.iter().map(|p| p.pmax).collect());
    let sig_d = sd(before.iter().map(|p| p.pmin).collect());
    let last = before.last().unwrap();
    let b1 = last.fw_brightness;
    let (k1, k2, k3) = (scan_control::law4::K1, scan_control::law4::K2, scan_control::law4::K3);
    let d = d_b - d_d;
    let m = (d_b + d_d) / 2.0;
    let sg = m - (b1 - k2) * k3;
    let eps0 = k1 * dc;
    let m0 = sg * (eps0.exp() - 1.0) + db * k3;
    let q = 1.0 - alpha;
    let det = |n: usize| {
        let nf = n as f64;
        let mb = q.powf(nf) * m0.abs() + nf * q.powf(nf - 1.0) * alpha * sg * eps0.abs().exp() * eps0.abs();
        mb + d * ((q.powf(nf) * eps0).exp() - 1.0).abs() / 2.0
    };
    let noise = |s: f64| 4.0 * s * (1.0 / w as f64 + 2.0 * alpha / (2.0 - alpha)).sqrt();
    let (mar_b, mar_d) = (noise(sig_b), noise(sig_d));
    let ok = |n: usize| det(n) <= x * d_b - mar_b && det(n) <= x * d_d - mar_d;
    let horizon = 2000;
    let n_lines = (0..horizon).rev().find(|&n| !ok(n)).map_or(0, |n| n + 1);
    assert!(n_lines < horizon, "no convergence within the horizon");
    let n_updates = n_lines.div_ceil(2) + w;
    // Updates after the step (the step acts from its path time; an update's lines lie before its stamp).
    let after: Vec<_> = r.series.iter().filter(|p| p.line_t_s.0 >= step_ms * 1e-3).collect();
    assert!(
        after.len() >= n_updates + 5,
        "run too short: {} updates after the step, need {}",
        after.len(),
        n_updates + 5
    );
    let win = |j: usize| {
        let s = &after[j + 1 - w..=j];
        (s.iter().map(|p| p.pmax).sum::<f64>() / w as f64, s.iter().map(|p| p.pmin).sum::<f64>() / w as f64)
    };
    let within = |j: usize| {
        let (b, dd) = win(j);
        ((b - d_b) / d_b).abs() <= x && ((dd - d_d) / d_d).abs() <= x
    };
    let first_ok = (w - 1..after.len()).rev().find(|&j| !within(j)).map_or(w - 1, |j| j + 1);
    println!(
        "set points {d_b:.0} / {d_d:.0} LSB, sigma_u {sig_b:.0} / {sig_d:.0}, margins {mar_b:.0} / {mar_d:.0}; step m0 {m0:.0} LSB, eps0 {eps0:.3}"
    );
    println!(
        "derived: within {x} from {n_lines} lines = {n_updates} updates after the step (window {w}); measured: from update {}",
        first_ok + 1
    );
    assert!(!within(w - 1), "the first window after the step is already within {x}: {:?}", win(w - 1));
    assert!(first_ok < n_updates, "recovered only after {} updates, derived {n_updates}", first_ok + 1);
    // Without tracking the extremes stay off.
    cfg.bc.enabled = false;
    let r0 = square::run(&cfg).unwrap();
    let tail: Vec<_> = r0.series.iter().rev().take(w).collect();
    let pmin = tail.iter().map(|p| p.pmin).sum::<f64>() / w as f64;
    assert!((pmin - d_d) / d_d > 2.0 * x, "untracked p_min {pmin} vs {d_d}");
}

/// A slip far beyond the tracking range loses the pattern: the loss is recorded, no position is reported after
/// it, and the robot stops (after its latency it no longer moves).
#[test]
fn a_lost_pattern_is_reported_and_the_robot_stopped() {
    let mut cfg = small_square(5);
    cfg.robot.slip_probability_per_step = 0.05;
    cfg.robot.slip_max_nm = 3000.0;
    let r = square::run(&cfg).unwrap();
    let l = r.lost.first().expect("a 3 um slip loses the pattern");
    assert_eq!(r.lost.len(), 1);
    assert!(r.robot_slips >= 1);
    let last = r.series.last().unwrap();
    assert!(last.t_s < l.t_s, "position {} after the loss at {}", last.t_s, l.t_s);
    assert_eq!(l.last_known_nm, last.tracked_nm, "the last known position is the last measured one");
    let still: Vec<_> = r.trace.iter().filter(|p| p.t_s > l.t_s + cfg.robot.latency_s + 1e-6).collect();
    assert!(still.len() > 100, "the run goes on {} ms after the loss", square::LOST_GRACE_MS);
    assert!(still.iter().all(|p| p.x_nm == still[0].x_nm && p.y_nm == still[0].y_nm), "the robot kept moving");
    assert!(r.total_time_s.is_none());
}

fn scenario_err(text: &str) -> String {
    match SquareConfig::from_scenario(text, "test.toml") {
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted:\n{text}"),
    }
}

#[test]
fn scenario_files_give_clear_errors() {
    // Syntax error: the TOML parser's message with the line.
    let e = scenario_err("seed = 1\n[square\nside_um = 4\n");
    assert!(e.starts_with("scenario test.toml: TOML parse error at line 2"), "{e}");
    // Unknown key (a typo), at top level and in a table.
    let e = scenario_err("sed = 4\n");
    assert!(e.contains("unknown field `sed`") && e.contains("expected one of"), "{e}");
    let e = scenario_err("[square]\nsidee_um = 4\n");
    assert!(e.contains("unknown field `sidee_um`") && e.contains("`side_um`"), "{e}");
    // Wrong type.
    let e = scenario_err("seed = \"one\"\n");
    assert!(e.contains("invalid type") && e.contains("seed"), "{e}");
    let e = scenario_err("seed = -1\n");
    assert!(e.contains("seed"), "{e}");
    // Out-of-range values name the key and the range.
    let e = scenario_err("[square]\nside_um = 30\n");
    assert_eq!(e, "scenario test.toml: `square.side_um` = 30: allowed 0 < v ..= 16.2");
    let e = scenario_err("[square]\nedge_ms = 0\n");
    assert_eq!(e, "scenario test.toml: `square.edge_ms` = 0: allowed 0 < v ..= 100000");
    let e = scenario_err("[path]\nstart_um = [0, 0]\nwaypoints = [{ to_um = [9, 0], ms = 10 }]\n");
    assert!(e.contains("`path.waypoints[0].to_um` = [9, 0]: allowed each coordinate within +-8.1 um"), "{e}");
    let e = scenario_err("[path]\nstart_um = [0, 0]\nwaypoints = [{ to_um = [1, 0], ms = -5 }]\n");
    assert!(e.contains("`path.waypoints[0].ms` = -5: allowed 0 < v"), "{e}");
    let e = scenario_err("[path]\nstart_um = [0, 0]\nwaypoints = []\n");
    assert!(e.contains("`path.waypoints` = 0 waypoints: allowed 1 ..= 10000"), "{e}");
    let e = scenario_err("preset = \"tungstn\"\n");
    assert!(e.contains("`preset` = \"tungstn\": allowed \"tungsten\", \"noisy\" or \"clean\""), "{e}");
    let e = scenario_err("[drift]\ngain_sine_amplitude = 0.9\n");
    assert!(e.contains("`drift.gain_sine_amplitude` = 0.9: allowed 0 <= v ..= 0.5"), "{e}");
    let e = scenario_err("[drift]\nstep_contrast = 0.1\n");
    assert!(e.contains("`drift.step_at_ms` = missing"), "{e}");
    let e = scenario_err("[square]\nedge_ms = 1000\n[drift]\ngain_per_s = -0.99\n");
    assert!(e.contains("`drift.gain_per_s`") && e.contains("gain factor >= 0.1"), "{e}");
    let e = scenario_err("[robot]\nstep_noise_rel = 2\n");
    assert!(e.contains("`robot.step_noise_rel` = 2: allowed 0 <= v ..= 1"), "{e}");
    let e = scenario_err("[brightness_contrast]\nreference_lines = 0\n");
    assert!(e.contains("`brightness_contrast.reference_lines` = 0: allowed 1 ..= 1000 lines"), "{e}");
    let e = scenario_err("lead_in_ms = 1\n");
    assert!(e.contains("`lead_in_ms` = 1: allowed 3 <= v ..= 10000"), "{e}");
    let e = scenario_err("[square]\n[path]\nstart_um = [0, 0]\nwaypoints = [{ to_um = [1, 0], ms = 5 }]\n");
    assert!(e.contains("either [square] or [path], not both"), "{e}");
    assert!(matches!(SquareConfig::from_scenario("[square\n", "x"), Err(ScenarioError::Parse { .. })));
    // An empty scenario is the default experiment.
    let (cfg, info) = SquareConfig::from_scenario("", "empty.toml").unwrap();
    assert_eq!(cfg, SquareConfig::new(Preset::Tungsten, 1));
    assert_eq!(info.name, None);
}

#[test]
fn scenario_keys_reach_the_config() {
    let text = r#"
        name = "z"
        preset = "clean"
        seed = 9
        golden_only = true
        settle_ms = 5
        [path]
        start_um = [-1.0, -1.0]
        waypoints = [{ to_um = [1.0, -1.0], ms = 10 }, { to_um = [1.0, -1.0], ms = 5 }]
        [drift]
        enabled = false
        step_at_ms = 3
        step_brightness = 0.01
        [robot]
        ideal = true
        latency_us = 100
        [brightness_contrast]
        filter = 0.1
    "#;
    let (cfg, info) = SquareConfig::from_scenario(text, "t").unwrap();
    assert_eq!(info.name.as_deref(), Some("z"));
    assert_eq!((cfg.preset, cfg.seed, cfg.golden_only, cfg.settle_ms), (Preset::Clean, 9, true, 5.0));
    assert_eq!(cfg.sem, Preset::Clean.config());
    assert_eq!(
        cfg.path,
        PathSpec::Waypoints {
            start_nm: (-1000.0, -1000.0),
            waypoints: vec![((1000.0, -1000.0), 0.010), ((1000.0, -1000.0), 0.005)]
        }
    );
    assert_eq!(cfg.drift.brightness_per_s, 0.0);
    assert_eq!(cfg.drift.step, Some(DriftStep { at_s: 0.003, brightness: 0.01, contrast: 0.0, gain_factor: 1.0 }));
    assert_eq!(cfg.robot.step_noise_rel, 0.0);
    assert!((cfg.robot.latency_s - 100e-6).abs() < 1e-15);
    assert!((cfg.actuation_delay_s() - 200e-6).abs() < 1e-12);
    assert_eq!(cfg.bc.filter, 0.1);
}

#[test]
fn bad_settings_name_their_field() {
    let mut cfg = SquareConfig::new(Preset::Tungsten, 1);
    cfg.sem = cfg.sem.clone().with_detector(sem_sim::Detector::Ideal);
    cfg.path = PathSpec::Square { origin_nm: None, side_nm: 17_000.0, edge_s: 0.05 };
    let e = square::run(&cfg).unwrap_err().to_string();
    assert!(e.contains("`side_nm` = 17000: allowed > 0 ..= 16200 nm"), "{e}");
    let mut cfg = SquareConfig::new(Preset::Tungsten, 1);
    cfg.sem = cfg.sem.clone().with_detector(sem_sim::Detector::Ideal);
    cfg.path = PathSpec::Waypoints { start_nm: (0.0, 0.0), waypoints: vec![((8500.0, 0.0), 0.01)] };
    let e = square::run(&cfg).unwrap_err().to_string();
    assert!(e.contains("`path` = vertex 1 at (8500.0, 0.0) nm: allowed every vertex within +-8100 nm"), "{e}");
    let mut cfg = SquareConfig::new(Preset::Tungsten, 1);
    cfg.sem = cfg.sem.clone().with_detector(sem_sim::Detector::Ideal);
    cfg.robot.step_noise_rel = -1.0;
    let e = square::run(&cfg).unwrap_err().to_string();
    assert!(e.contains("step_noise_rel"), "{e}");
}
