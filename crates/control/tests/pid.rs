//! PID (10): hand-derived first iterations, a first-order plant, anti-windup.

use scan_control::{ControlError, Pid, PidConfig, PidGains};

const T: f64 = 1e-3;

fn cfg(kp: f64, ki: f64, kd: f64) -> PidConfig {
    PidConfig {
        gains: PidGains { kp, ki, kd },
        output_limit: f64::INFINITY,
        conditional_integration: false,
        integral_limit: f64::INFINITY,
        nominal_period_s: T,
        max_period_s: 10.0 * T,
    }
}

/// With kp only the first output is kp e exactly.
#[test]
fn p_only_first_output_is_kp_e() {
    let mut pid = Pid::new(cfg(2.5, 0.0, 0.0)).unwrap();
    let out = pid.update(0.0, [3.0, -4.0], [0.0; 2]).unwrap();
    assert_eq!(out.output, [7.5, -10.0]);
    assert!(!out.saturated);
    // Feedforward is added as is.
    let out = pid.update(T, [3.0, -4.0], [100.0, 1.0]).unwrap();
    assert_eq!(out.output, [107.5, -9.0]);
}

/// With ki only the output after n iterations is ki sum(e dt): constant e, the first dt is the nominal
/// period, then the actual intervals.
#[test]
fn i_only_integral_after_n_steps() {
    let ki = 40.0;
    let mut pid = Pid::new(cfg(0.0, ki, 0.0)).unwrap();
    let e = [10.0, -2.0];
    for n in 1..=25 {
        let out = pid.update((n - 1) as f64 * T, e, [0.0; 2]).unwrap();
        // Integral n e T, output ki n e T.
        let want = [ki * n as f64 * e[0] * T, ki * n as f64 * e[1] * T];
        assert!((out.output[0] - want[0]).abs() < 1e-12 && (out.output[1] - want[1]).abs() < 1e-12);
    }
    // Irregular intervals: 0.5 ms then 1.5 ms weigh the error by those intervals.
    let mut pid = Pid::new(cfg(0.0, ki, 0.0)).unwrap();
    pid.update(0.0, e, [0.0; 2]).unwrap(); // weight T (nominal)
    pid.update(0.5e-3, e, [0.0; 2]).unwrap(); // weight 0.5 ms
    let out = pid.update(2.0e-3, e, [0.0; 2]).unwrap(); // weight 1.5 ms
    assert!((pid.integral()[0] - e[0] * 3e-3).abs() < 1e-15);
    assert!((out.output[0] - ki * e[0] * 3e-3).abs() < 1e-12);
    // dt is capped at max_period_s (10 T) after a gap.
    pid.update(1.0, e, [0.0; 2]).unwrap();
    assert!((pid.integral()[0] - e[0] * 13e-3).abs() < 1e-12);
}

/// With kd the first iteration has no kick (e_prev := e); a step of the error from 0 to 100 between two
/// updates 1 ms apart gives kd * 100 / 1 ms.
#[test]
fn d_derivative_kick() {
    let kd = 0.02;
    let mut pid = Pid::new(cfg(0.0, 0.0, kd)).unwrap();
    let out = pid.update(0.0, [50.0, 0.0], [0.0; 2]).unwrap();
    assert_eq!(out.output, [0.0, 0.0], "no kick on the first iteration");
    let out = pid.update(T, [0.0, 0.0], [0.0; 2]).unwrap();
    assert!((out.output[0] - kd * -50.0 / T).abs() < 1e-9);
    let out = pid.update(2.0 * T, [100.0, 0.0], [0.0; 2]).unwrap();
    assert!((out.output[0] - kd * 100.0 / T).abs() < 1e-9, "{:?}", out.output);
    assert_eq!(out.terms.d[0], out.output[0]);
    // Unchanged error: no derivative.
    let out = pid.update(3.0 * T, [100.0, 0.0], [0.0; 2]).unwrap();
    assert!(out.output[0].abs() < 1e-9);
}

/// First-order plant y_{k+1} = y_k + a (u_k - y_k), a = T/tau_p = 0.1, set point 1, kp = 2, ki = 100 /s:
/// hand-derived first iterations
///   k = 0: e = 1, I = T, u = 2 + 0.1 = 2.1, y1 = 0.21;
///   k = 1: e = 0.79, I = 1.79e-3, u = 1.58 + 0.179 = 1.759, y2 = 0.21 + 0.1 (1.759 - 0.21) = 0.3649;
///   k = 2: e = 0.6351, I = 2.4251e-3, u = 1.2702 + 0.24251 = 1.51271, y3 = 0.3649 + 0.1 (1.51271 - 0.3649).
/// The integral removes the steady-state error a P controller (y = kp/(1 + kp) = 2/3) would leave.
#[test]
fn step_response_first_order_plant() {
    let (kp, ki, a) = (2.0, 100.0, 0.1);
    let mut pid = Pid::new(cfg(kp, ki, 0.0)).unwrap();
    let mut y = 0.0;
    let mut us = Vec::new();
    let mut ys = vec![y];
    for k in 0..2000 {
        let u = pid.update(k as f64 * T, [1.0 - y, 0.0], [0.0; 2]).unwrap().output[0];
        us.push(u);
        y += a * (u - y);
        ys.push(y);
    }
    let close = |x: f64, w: f64| (x - w).abs() < 1e-12;
    assert!(close(us[0], 2.1) && close(ys[1], 0.21), "{} {}", us[0], ys[1]);
    assert!(close(us[1], 1.759) && close(ys[2], 0.3649), "{} {}", us[1], ys[2]);
    assert!(close(us[2], 1.51271) && close(ys[3], 0.3649 + 0.1 * (1.51271 - 0.3649)));
    assert!((ys[2000] - 1.0).abs() < 1e-6, "steady state {}", ys[2000]);
}

/// Anti-windup: plant a = 0.01 (tau = 100 ms), output limit 1.2, set point 1, kp = 5, ki = 50 /s. With
/// conditional integration the integral stays 0 while saturated (the first iteration already is), so the
/// output is the constant 1.2, y_k = 1.2 (1 - 0.99^k), and saturation lasts while kp (1 - y_k) > 1.2, i.e.
/// 0.99^k > 0.44/1.2: k = 0 ..= 99, exactly 100 iterations. Without anti-windup the integral grows by e T
/// per iteration meanwhile, keeps the output saturated longer and overshoots afterwards. The clamp alone
/// bounds |ki integral| by its limit.
#[test]
fn anti_windup_bounds_integral_and_overshoot() {
    let (kp, ki, a, limit) = (5.0, 50.0, 0.01, 1.2);
    let run = |conditional: bool, integral_limit: f64| {
        let c =
            PidConfig { output_limit: limit, conditional_integration: conditional, integral_limit, ..cfg(kp, ki, 0.0) };
        let mut pid = Pid::new(c).unwrap();
        let mut y: f64 = 0.0;
        let (mut max_y, mut max_i, mut sat_iters) = (0.0_f64, 0.0_f64, 0);
        for k in 0..3000 {
            let e = 1.0 - y;
            let out = pid.update(k as f64 * T, [e, 0.0], [0.0; 2]).unwrap();
            assert!(out.output[0] <= limit + 1e-12);
            if out.saturated {
                sat_iters += 1;
                if conditional && out.integrated {
                    assert!(e * out.unlimited[0] <= 0.0, "integrated further into saturation");
                }
            }
            max_i = max_i.max((ki * pid.integral()[0]).abs());
            y += a * (out.output[0] - y);
            max_y = max_y.max(y);
        }
        (max_y - 1.0, max_i, sat_iters, y)
    };
    let (over_none, i_none, sat_none, y_none) = run(false, f64::INFINITY);
    let (over_cond, i_cond, sat_cond, y_cond) = run(true, f64::INFINITY);
    let (_, i_clamp, _, y_clamp) = run(false, 0.3);
    println!("no anti-windup: overshoot {over_none:.4}, max |ki I| {i_none:.3}, {sat_none} saturated iterations");
    println!("conditional:    overshoot {over_cond:.4}, max |ki I| {i_cond:.3}, {sat_cond} saturated iterations");
    println!("clamp 0.3:      max |ki I| {i_clamp:.3}");
    assert_eq!(sat_cond, 100, "derived saturation length with conditional integration");
    assert!(sat_none > sat_cond, "windup prolongs saturation: {sat_none}");
    assert!(over_none > 0.05, "windup should overshoot: {over_none}");
    assert!(over_cond < over_none / 2.0, "anti-windup overshoot {over_cond} vs {over_none}");
    // The integral must only ever hold what the steady state needs (ki I = 1 - kp * 0 = 1 at y = 1), plus
    // the transient; without anti-windup it climbs far beyond.
    assert!(i_cond <= 1.0 + 0.1, "conditional integral {i_cond}");
    assert!(i_none > 2.0 * i_cond);
    assert!(i_clamp <= 0.3 + 1e-12);
    // All converge (the clamped one to the best it can: ki I <= 0.3 leaves y = (kp e + 0.3) = y).
    assert!((y_none - 1.0).abs() < 1e-3 && (y_cond - 1.0).abs() < 1e-3);
    assert!((y_clamp - (kp + 0.3) / (kp + 1.0)).abs() < 1e-3, "clamped steady state {y_clamp}");
}

/// Rejections: time not increasing, non-finite inputs, bad configuration; the state is unchanged.
#[test]
fn bad_inputs_rejected() {
    let mut pid = Pid::new(cfg(1.0, 1.0, 0.0)).unwrap();
    pid.update(1.0, [1.0, 1.0], [0.0; 2]).unwrap();
    let i = pid.integral();
    assert!(matches!(pid.update(1.0, [1.0, 1.0], [0.0; 2]), Err(ControlError::TimeNotIncreasing { .. })));
    assert!(matches!(pid.update(0.5, [1.0, 1.0], [0.0; 2]), Err(ControlError::TimeNotIncreasing { .. })));
    assert!(matches!(pid.update(2.0, [f64::NAN, 1.0], [0.0; 2]), Err(ControlError::OutOfRange { field: "error", .. })));
    assert!(matches!(
        pid.update(2.0, [1.0, 1.0], [0.0, f64::INFINITY]),
        Err(ControlError::OutOfRange { field: "feedforward", .. })
    ));
    assert!(matches!(pid.update(f64::NAN, [1.0, 1.0], [0.0; 2]), Err(ControlError::OutOfRange { field: "t_s", .. })));
    assert_eq!(pid.integral(), i);
    let bad = [
        (PidConfig { gains: PidGains { kp: -1.0, ki: 0.0, kd: 0.0 }, ..cfg(0.0, 0.0, 0.0) }, "gains.kp"),
        (PidConfig { gains: PidGains { kp: 0.0, ki: f64::NAN, kd: 0.0 }, ..cfg(0.0, 0.0, 0.0) }, "gains.ki"),
        (PidConfig { output_limit: 0.0, ..cfg(1.0, 0.0, 0.0) }, "output_limit"),
        (PidConfig { integral_limit: f64::NAN, ..cfg(1.0, 0.0, 0.0) }, "integral_limit"),
        (PidConfig { nominal_period_s: 0.0, ..cfg(1.0, 0.0, 0.0) }, "nominal_period_s"),
        (PidConfig { max_period_s: 0.5e-3, ..cfg(1.0, 0.0, 0.0) }, "max_period_s"),
    ];
    for (c, field) in bad {
        match Pid::new(c) {
            Err(ControlError::OutOfRange { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}

/// The default design: both poles of the sampled PI loop on an integrator plant at 0.7.
#[test]
fn double_pole_gains() {
    let g = PidGains::double_pole(0.7, T);
    assert!((g.kp - 510.0).abs() < 1e-9 && (g.ki - 90_000.0).abs() < 1e-6 && g.kd == 0.0);
    // Characteristic polynomial z^2 + (a + b - 2) z + (1 - a) = (z - 0.7)^2.
    let (a, b) = (g.kp * T, g.ki * T * T);
    assert!((a + b - 2.0 + 1.4).abs() < 1e-12 && (1.0 - a - 0.49).abs() < 1e-12);
}
