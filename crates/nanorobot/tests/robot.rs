//! Behavioural tests of the robot model against hand-worked values and derived tolerances.

use nanorobot::{ActuationCommand, CommandError, ConfigError, Robot, RobotConfig, CHANNEL_AXES};

const LAT: f64 = 80e-6;

fn ideal() -> RobotConfig {
    RobotConfig::ideal()
}

fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tol {tol})");
}

fn assert_amplitudes(got: [f64; 3], want: [f64; 3], what: &str) {
    for (g, w) in got.iter().zip(want) {
        assert_close(*g, w, 1e-15, what);
    }
}

/// Equation (8) against values worked by hand (sin 60 = 0.8660254037844386, cos 60 = 0.5).
#[test]
fn amplitudes_from_eq8_hand_worked() {
    let s60 = 0.866_025_403_784_438_6;
    // 0 deg, p = (1, 0): u1 = 1, u2 = -cos60 = -0.5, u3 = -cos60 = -0.5.
    let c = ActuationCommand::from_direction(1.0, 0.0, 100.0, 1.0).unwrap();
    let want = [1.0, -0.5, -0.5];
    assert_amplitudes(c.amplitudes, want, "0 deg");
    assert_eq!(c.frequency_hz, 100.0);
    // 90 deg, p = (0, 1): u1 = 0, u2 = sin60, u3 = -sin60.
    let c = ActuationCommand::from_direction(0.0, 1.0, 100.0, 1.0).unwrap();
    let want = [0.0, s60, -s60];
    assert_amplitudes(c.amplitudes, want, "90 deg");
    // 210 deg, p = (-sin60, -0.5): u1 = -sin60;
    // u2 = -0.5 * (-sin60) + sin60 * (-0.5) = 0 (channel 2 at 120 deg is perpendicular to 210 deg);
    // u3 = -0.5 * (-sin60) - sin60 * (-0.5) = sin60 (channel 3 at 240 deg is 30 deg off).
    let c = ActuationCommand::from_direction(-s60, -0.5, 100.0, 1.0).unwrap();
    let want = [-s60, 0.0, s60];
    assert_amplitudes(c.amplitudes, want, "210 deg");
    // K scales all three: 0 deg at K = 0.5 gives 0.5, -0.25, -0.25.
    let c = ActuationCommand::from_direction(1.0, 0.0, 0.0, 0.5).unwrap();
    let want = [0.5, -0.25, -0.25];
    assert_amplitudes(c.amplitudes, want, "0 deg, K = 0.5");
    // The activity of a command from (8) is K.
    assert_close(c.activity(), 0.5, 1e-15, "activity");
    // Channel axes at 0, 120, 240 deg.
    for (i, e) in CHANNEL_AXES.iter().enumerate() {
        let a = (i as f64 * 120.0_f64).to_radians();
        assert_close(e[0], a.cos(), 1e-15, "axis x");
        assert_close(e[1], a.sin(), 1e-15, "axis y");
    }
}

/// Noise off: the three channels' sum realises direction and magnitude L K p exactly (sum e e^T = 3/2 I), so
/// the only error is floating-point rounding: relative 1e-12 is already orders above it.
#[test]
fn kinematics_realise_commanded_direction() {
    let l = ideal().step_length_nm;
    let f = 2000.0;
    let periods = 10.0;
    for k in [1.0, 0.4] {
        for deg in (0..48).map(|i| i as f64 * 7.5) {
            let (px, py) = (deg.to_radians().cos(), deg.to_radians().sin());
            let cmd = ActuationCommand::from_direction(px, py, f, k).unwrap();
            let s = cmd.ideal_step_nm(l);
            assert_close(s[0], l * k * px, 1e-12 * l, "ideal step x");
            assert_close(s[1], l * k * py, 1e-12 * l, "ideal step y");
            let mut r = Robot::new(ideal(), 7).unwrap();
            r.command(0.0, cmd).unwrap();
            r.advance_to(LAT + periods / f).unwrap();
            let (x, y) = r.position_nm();
            let want = periods * l * k;
            assert_close(x, want * px, 1e-12 * want, "travel x");
            assert_close(y, want * py, 1e-12 * want, "travel y");
        }
    }
}

/// Noise on (sigma = 0.1 per channel, nothing else): the displacement noise per step has covariance
/// (2/3 L sigma)^2 sum_i u_i^2 e_i e_i^T. Over M independent runs of N steps the sample variance across and
/// along the commanded direction must match N times the projected per-step variance; the sample variance of M
/// Gaussian values has relative sd sqrt(2/(M-1)), tolerance 5 of those. The mean direction is unbiased:
/// the mean lateral offset must be within 5 sd/sqrt(M) of 0.
#[test]
fn kinematics_with_step_noise_match_derived_covariance() {
    let cfg = RobotConfig { step_noise_rel: 0.1, ..ideal() };
    let (l, sigma) = (cfg.step_length_nm, cfg.step_noise_rel);
    let (m, n) = (400usize, 100usize);
    let f = 5000.0;
    for deg in [0.0_f64, 30.0, 100.0, 255.0] {
        let p = [deg.to_radians().cos(), deg.to_radians().sin()];
        let q = [-p[1], p[0]];
        let cmd = ActuationCommand::from_direction(p[0], p[1], f, 1.0).unwrap();
        let proj = |v: [f64; 2]| -> f64 {
            let c = 2.0 / 3.0 * l * sigma;
            (0..3)
                .map(|i| {
                    let d = CHANNEL_AXES[i][0] * v[0] + CHANNEL_AXES[i][1] * v[1];
                    c * c * cmd.amplitudes[i].powi(2) * d * d
                })
                .sum()
        };
        let (var_lat_step, var_along_step) = (proj(q), proj(p));
        let mut lat = Vec::with_capacity(m);
        let mut along = Vec::with_capacity(m);
        for seed in 0..m as u64 {
            let mut r = Robot::new(cfg.clone(), 1000 + seed).unwrap();
            r.command(0.0, cmd).unwrap();
            r.advance_to(LAT + n as f64 / f).unwrap();
            assert_eq!(r.stats().steps, n as u64);
            let (x, y) = r.position_nm();
            lat.push(x * q[0] + y * q[1]);
            along.push(x * p[0] + y * p[1] - n as f64 * l);
        }
        let stats = |v: &[f64]| {
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
            (mean, var)
        };
        let rel_tol = 5.0 * (2.0 / (m as f64 - 1.0)).sqrt();
        for (name, v, var_step) in [("lateral", &lat, var_lat_step), ("along", &along, var_along_step)] {
            let (mean, var) = stats(v);
            let want = n as f64 * var_step;
            assert!(
                (var / want - 1.0).abs() < rel_tol,
                "{deg} deg {name}: sample variance {var:.3} nm^2 vs derived {want:.3} (rel tol {rel_tol:.3})"
            );
            assert!(mean.abs() < 5.0 * (want / m as f64).sqrt(), "{deg} deg {name}: mean {mean} nm");
        }
    }
}

/// Noise off: speed = step length x step frequency x K; within a period the body moves during the stick
/// phase only (1 - r of the period) and stands still during the flyback.
#[test]
fn speed_is_step_length_times_frequency() {
    let cfg = ideal();
    let (l, r) = (cfg.step_length_nm, cfg.flyback_fraction);
    for f in [100.0, 1000.0, 3200.0, 5000.0] {
        for k in [1.0, 0.5] {
            let mut rb = Robot::new(cfg.clone(), 3).unwrap();
            rb.command(0.0, ActuationCommand::from_direction(0.0, -1.0, f, k).unwrap()).unwrap();
            let periods = 37.0;
            rb.advance_to(LAT + periods / f).unwrap();
            let y = rb.position_nm().1;
            assert_close(-y, periods * l * k, 1e-9, "whole periods");
            // Mean speed over whole periods is L K f.
            assert_close(-y / (periods / f), l * k * f, 1e-6, "speed");
            // Half-way through the next stick phase: half a step more.
            rb.advance_to(LAT + (periods + (1.0 - r) / 2.0) / f).unwrap();
            assert_close(-rb.position_nm().1, (periods + 0.5) * l * k, 1e-9, "mid stick");
            // During the flyback the body stands still.
            rb.advance_to(LAT + (periods + 1.0 - r / 2.0) / f).unwrap();
            assert_close(-rb.position_nm().1, (periods + 1.0) * l * k, 1e-9, "flyback");
        }
    }
}

/// A command given at t acts from t + 80 us: no motion before, motion right after; the previous command stays
/// in effect until then.
#[test]
fn latency_no_motion_before_effect_time() {
    let cfg = ideal();
    assert_eq!(cfg.latency_s, 80e-6);
    let mut r = Robot::new(cfg.clone(), 5).unwrap();
    let t0 = 1e-3;
    r.advance_to(t0).unwrap();
    let f = 4000.0;
    r.command(t0, ActuationCommand::from_direction(1.0, 0.0, f, 1.0).unwrap()).unwrap();
    assert_eq!(r.pending_commands(), 1);
    r.advance_to(t0 + LAT - 1e-9).unwrap();
    assert_eq!(r.position_nm(), (0.0, 0.0), "moved before t + latency");
    assert_eq!(r.active_command(), ActuationCommand::STOP);
    r.advance_to(t0 + LAT).unwrap();
    assert_eq!(r.pending_commands(), 0);
    assert_eq!(r.position_nm(), (0.0, 0.0), "no motion at the effect instant itself");
    // 0.1 ms later: 0.4 periods, all in the stick phase (0.95): 0.4 / 0.95 of a step.
    r.advance_to(t0 + LAT + 1e-4).unwrap();
    let want = 0.4 / (1.0 - cfg.flyback_fraction) * cfg.step_length_nm;
    assert_close(r.position_nm().0, want, 1e-9, "motion after the latency");
    // A stop given at t1 only acts at t1 + 80 us: the robot keeps moving meanwhile.
    let t1 = t0 + LAT + 5.0 / f; // 5 whole periods after the start
    r.advance_to(t1).unwrap();
    r.command(t1, ActuationCommand::STOP).unwrap();
    r.advance_to(t1 + 10e-3).unwrap();
    // 5 periods + 80 us (0.32 periods, stick) = 5 + 0.32/0.95 steps.
    let want = (5.0 + LAT * f / (1.0 - cfg.flyback_fraction)) * cfg.step_length_nm;
    assert_close(r.position_nm().0, want, 1e-9, "stop acts after the latency");
}

/// Cabling bias: each step gains b K; at rest nothing moves.
#[test]
fn cabling_bias_adds_per_step_and_not_at_rest() {
    let cfg = RobotConfig { cable_bias_nm_per_step: [3.0, -4.0], ..ideal() };
    let mut r = Robot::new(cfg.clone(), 9).unwrap();
    r.advance_to(1.0).unwrap();
    assert_eq!(r.position_nm(), (0.0, 0.0), "drift at rest");
    let (f, k, n) = (2500.0, 0.8, 50.0);
    r.command(1.0, ActuationCommand::from_direction(0.0, 1.0, f, k).unwrap()).unwrap();
    r.advance_to(1.0 + LAT + n / f).unwrap();
    let (x, y) = r.position_nm();
    assert_close(x, n * 3.0 * k, 1e-9, "bias x");
    assert_close(y, n * (cfg.step_length_nm * k - 4.0 * k), 1e-9, "bias y");
}

/// The same seed and call sequence give the same positions bit for bit; another seed does not.
#[test]
fn seeded_reproducibility() {
    let run = |seed: u64| -> Vec<(f64, f64)> {
        let mut r = Robot::new(RobotConfig::default(), seed).unwrap();
        let mut out = Vec::new();
        for k in 0..400 {
            let t = k as f64 * 1e-3;
            r.advance_to(t).unwrap();
            out.push(r.position_nm());
            let a = k as f64 * 0.05;
            let f = 1000.0 + 3000.0 * ((k % 7) as f64 / 6.0);
            r.command(t, ActuationCommand::from_direction(a.cos(), a.sin(), f, 1.0).unwrap()).unwrap();
        }
        out
    };
    let a = run(42);
    assert_eq!(a, run(42));
    assert_ne!(a, run(43));
}

/// Slips: Bernoulli per step, so over N steps the count is binomial(N, p): mean N p, sd sqrt(N p (1 - p));
/// tolerance 5 sd. With everything else off, the residual displacement is the sum of the slips, each with
/// E[r^2] = s_max^2 / 3 in a uniform direction, so per axis variance n s_max^2 / 6 and every slip <= s_max.
#[test]
fn slip_statistics_match_configured_rate() {
    let p = 0.01;
    let cfg = RobotConfig { slip_probability_per_step: p, slip_max_nm: 40.0, ..ideal() };
    let f = 5000.0;
    let n = 100_000u64;
    let mut r = Robot::new(cfg.clone(), 2024).unwrap();
    r.command(0.0, ActuationCommand::from_direction(1.0, 0.0, f, 1.0).unwrap()).unwrap();
    r.advance_to(LAT + n as f64 / f).unwrap();
    let st = r.stats();
    assert_eq!(st.steps, n);
    let mean = n as f64 * p;
    let sd = (n as f64 * p * (1.0 - p)).sqrt();
    assert!(
        (st.slips as f64 - mean).abs() < 5.0 * sd,
        "{} slips over {n} steps, expected {mean} +- {:.1} (5 sd)",
        st.slips,
        5.0 * sd
    );
    let (x, y) = r.position_nm();
    let rx = x - n as f64 * cfg.step_length_nm;
    let axis_sd = (st.slips as f64 * cfg.slip_max_nm.powi(2) / 6.0).sqrt();
    assert!(rx.abs() < 5.0 * axis_sd && y.abs() < 5.0 * axis_sd, "slip sum ({rx}, {y}) vs sd {axis_sd}");

    // Each single slip is bounded: step by step, the deviation from the ideal path jumps by <= s_max.
    let mut r = Robot::new(cfg.clone(), 77).unwrap();
    r.command(0.0, ActuationCommand::from_direction(1.0, 0.0, f, 1.0).unwrap()).unwrap();
    let mut prev = (0.0, 0.0);
    let mut prev_slips = 0;
    let mut seen = 0;
    for k in 1..=20_000u64 {
        r.advance_to(LAT + k as f64 / f).unwrap();
        let (x, y) = r.position_nm();
        let d = ((x - k as f64 * 100.0 - prev.0).powi(2) + (y - prev.1).powi(2)).sqrt();
        let s = r.stats().slips;
        if s == prev_slips {
            assert!(d < 1e-6, "deviation changed without a slip");
        } else {
            seen += 1;
            assert!(d <= cfg.slip_max_nm + 1e-6, "slip of {d} nm > max");
        }
        prev = (x - k as f64 * 100.0, y);
        prev_slips = s;
    }
    assert!(seen > 100, "too few slips seen: {seen}");
}

/// Bad commands and times are rejected with the field and its range; the state is unchanged.
#[test]
fn bad_commands_rejected() {
    let mut r = Robot::new(RobotConfig::default(), 1).unwrap();
    let field_of = |e: CommandError| match e {
        CommandError::OutOfRange { field, .. } => field,
        CommandError::TimeOrder { what, .. } => what,
    };
    let bad = [
        (ActuationCommand { amplitudes: [1.01, 0.0, 0.0], frequency_hz: 10.0 }, "amplitudes[0]"),
        (ActuationCommand { amplitudes: [0.0, -1.5, 0.0], frequency_hz: 10.0 }, "amplitudes[1]"),
        (ActuationCommand { amplitudes: [0.0, 0.0, f64::NAN], frequency_hz: 10.0 }, "amplitudes[2]"),
        (ActuationCommand { amplitudes: [0.5, 0.0, 0.0], frequency_hz: -1.0 }, "frequency_hz"),
        (ActuationCommand { amplitudes: [0.5, 0.0, 0.0], frequency_hz: 5000.1 }, "frequency_hz"),
        (ActuationCommand { amplitudes: [0.5, 0.0, 0.0], frequency_hz: f64::NAN }, "frequency_hz"),
        (ActuationCommand { amplitudes: [0.5, 0.0, 0.0], frequency_hz: f64::INFINITY }, "frequency_hz"),
    ];
    for (cmd, field) in bad {
        let e = r.command(0.0, cmd).unwrap_err();
        let msg = e.to_string();
        assert_eq!(field_of(e), field);
        assert!(msg.contains(field), "{msg}");
    }
    let e = r.command(0.0, bad[4].0).unwrap_err().to_string();
    assert!(e.contains("5000"), "range with the limit: {e}");
    assert_eq!(r.pending_commands(), 0);
    // Limits themselves are fine.
    r.command(0.0, ActuationCommand { amplitudes: [1.0, -1.0, 1.0], frequency_hz: 5000.0 }).unwrap();
    // Non-finite times, time order.
    assert_eq!(field_of(r.command(f64::NAN, ActuationCommand::STOP).unwrap_err()), "t_s");
    assert_eq!(field_of(r.advance_to(f64::INFINITY).unwrap_err()), "t_s");
    r.advance_to(1.0).unwrap();
    let pos = r.position_nm();
    assert!(matches!(r.advance_to(0.5), Err(CommandError::TimeOrder { .. })));
    assert!(matches!(r.command(0.5, ActuationCommand::STOP), Err(CommandError::TimeOrder { .. })));
    r.command(1.0, ActuationCommand::STOP).unwrap();
    assert!(matches!(r.command(0.99, ActuationCommand::STOP), Err(CommandError::TimeOrder { .. })));
    assert_eq!(r.position_nm(), pos);
    assert_eq!(r.time_s(), 1.0);
    // from_direction: non-unit direction, K out of range, negative or NaN frequency.
    let fd = |px, py, f, k| ActuationCommand::from_direction(px, py, f, k).map_err(field_of);
    assert_eq!(fd(1.0, 1.0, 10.0, 1.0), Err("|(px, py)|"));
    assert_eq!(fd(0.0, 0.0, 10.0, 1.0), Err("|(px, py)|"));
    assert_eq!(fd(f64::NAN, 1.0, 10.0, 1.0), Err("px"));
    assert_eq!(fd(1.0, 0.0, 10.0, 1.2), Err("K"));
    assert_eq!(fd(1.0, 0.0, 10.0, -0.1), Err("K"));
    assert_eq!(fd(1.0, 0.0, -10.0, 1.0), Err("frequency_hz"));
    assert_eq!(fd(1.0, 0.0, f64::NAN, 1.0), Err("frequency_hz"));
}

/// Each config field out of range is named.
#[test]
fn bad_configs_rejected() {
    let d = RobotConfig::default;
    let cases: Vec<(RobotConfig, &str)> = vec![
        (RobotConfig { step_length_nm: 0.0, ..d() }, "step_length_nm"),
        (RobotConfig { step_length_nm: f64::NAN, ..d() }, "step_length_nm"),
        (RobotConfig { max_frequency_hz: -5.0, ..d() }, "max_frequency_hz"),
        (RobotConfig { flyback_fraction: 1.0, ..d() }, "flyback_fraction"),
        (RobotConfig { latency_s: -1e-6, ..d() }, "latency_s"),
        (RobotConfig { step_noise_rel: 1.5, ..d() }, "step_noise_rel"),
        (RobotConfig { cable_bias_nm_per_step: [0.0, f64::INFINITY], ..d() }, "cable_bias_nm_per_step[1]"),
        (RobotConfig { slip_probability_per_step: 1.1, ..d() }, "slip_probability_per_step"),
        (RobotConfig { slip_max_nm: -1.0, ..d() }, "slip_max_nm"),
        (RobotConfig { initial_position_nm: (f64::NAN, 0.0), ..d() }, "initial_position_nm.0"),
    ];
    for (cfg, field) in cases {
        match Robot::new(cfg, 0) {
            Err(ConfigError::OutOfRange { field: f, .. }) => assert_eq!(f, field),
            Ok(_) => panic!("{field} accepted"),
        }
    }
    assert!(Robot::new(RobotConfig::default(), 0).is_ok());
    let r = Robot::new(RobotConfig { initial_position_nm: (5.0, -7.0), ..d() }, 0).unwrap();
    assert_eq!(r.position_nm(), (5.0, -7.0));
    assert_eq!(RobotConfig::default().max_speed_nm_per_s(), 500_000.0);
}
