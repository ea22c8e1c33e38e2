//! Controller + robot model in closed loop with a perfect position sensor at 1 kHz.
//!
//! # Why the loop is linear, and the model used for the bounds
//! The controller asks for full amplitude (K = 1), unit direction p along d and f = Kf |d| with Kf = 1/L, and
//! the robot moves L f p = d (crate `nanorobot`: the three channels realise the direction exactly, speed =
//! step length x frequency). As long as |d| stays below the top speed (checked: no saturation) the loop is
//! linear and isotropic, one scalar loop per axis. Sampled at the tracking updates t_k = k T with the command
//! acting from t_k + tau (tau = 80 us latency):
//!
//! ```text
//! y_{k+1} = y_k + (T - tau) d_k + tau d_{k-1} + w_k,   e_k = -(y_k + o_k),
//! I_k = I_{k-1} + T e_k,   d_k = kp e_k + ki I_k   (feedforward cancels the reference)
//! ```
//!
//! with y the deviation from the reference the feedforward realises, w_k the disturbance displacement of
//! period k (cabling bias, step noise, slips) and o_k an error in what the controller sees (the sawtooth's
//! ripple, the feedforward/feedback reference mismatch at corners). [`Loop`] evaluates its responses; the
//! bounds combine them by superposition (all responses are per unit input, so vector inputs keep norms).
//!
//! # Terms of the deviation bound (v = 320 um/s, T = 1 ms, tau = 80 us, L = 100 nm, r = 0.05)
//! 1. **Corner geometry.** With feedforward the robot runs along the chord from p(t_k + tau) to
//!    p(t_k + tau + T). A chord across a corner with legs u + w = v T is at most u w / (u + w) <= v T / 4 from
//!    the polyline (80 nm) and at most sqrt 2 u w / (v T) <= v T / (2 sqrt 2) from the moving set point
//!    (113 nm); the worst case is u = w, which the test enforces by starting the path at tau + T/2.
//! 2. **Reference mismatch.** At the one sample per corner whose chord spans the corner, the controller
//!    compares with p(t_k) rather than the chord; the two differ by at most |chord velocity - path velocity|
//!    tau <= sqrt 2 v tau (36 nm), an o-impulse: deviation <= G_o sqrt 2 v tau, G_o = sum |h_o|.
//! 3. **Sawtooth ripple.** The body moves during the stick phase only, so it leads the uniform motion by up to
//!    r L (5 nm): directly, and through the controller seeing it: r L (1 + G_o).
//! 4. **Cabling bias** b (|b| = 5 nm per step) gives w_k = b f_k T. Split into the constant b f_nom T
//!    (f_nom = v/L, step response peak P_w) plus a variation of at most f_max - f_nom per period (l1 norm of
//!    h_w, plus one period in flight): |b| T (P_w f_nom + (1 + ||h_w||_1) (f_max - f_nom)).
//! 5. **Step noise** (sigma = 0.1 per channel per step) gives per period a Gaussian displacement with
//!    covariance (2/3 L sigma)^2 sum u_i^2 e_i e_i^T times the number of steps (<= f_max T); its trace is
//!    1.5 (2/3 L sigma)^2 per step, the part across an axis-aligned edge 0.375. Stationary deviation sd =
//!    sigma_w sqrt(||h_w||_2^2 + 1); bound 5 sd.
//! 6. **Slips**: each at most s_max = 40 nm, an impulse in w: n_slips s_max max(1, max |h_w|).

use nanorobot::{ActuationCommand, Robot, RobotConfig};
use scan_control::{ControllerConfig, Path, TrajectoryController};

const T: f64 = 1e-3;
const SIDE: f64 = 16_000.0;
const EDGE: f64 = 0.050;

/// The linearised sampled loop of the module docs.
struct Loop {
    kp: f64,
    ki: f64,
    tau: f64,
}

impl Loop {
    /// Deviation y_k, k = 0 .. n, from initial deviation y0 and inputs w, o.
    fn run(&self, n: usize, y0: f64, w: impl Fn(usize) -> f64, o: impl Fn(usize) -> f64) -> Vec<f64> {
        let (mut y, mut i, mut d_prev) = (y0, 0.0, 0.0);
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            out.push(y);
            let e = -(y + o(k));
            i += T * e;
            let d = self.kp * e + self.ki * i;
            y += (T - self.tau) * d + self.tau * d_prev + w(k);
            d_prev = d;
        }
        out
    }
    fn h_w(&self) -> Vec<f64> {
        self.run(400, 0.0, |k| if k == 0 { 1.0 } else { 0.0 }, |_| 0.0)
    }
    fn h_o(&self) -> Vec<f64> {
        self.run(400, 0.0, |_| 0.0, |k| if k == 0 { 1.0 } else { 0.0 })
    }
    fn step_w_peak(&self) -> f64 {
        self.run(400, 0.0, |_| 1.0, |_| 0.0).iter().fold(0.0, |m, y| m.max(y.abs()))
    }
}

fn l1(h: &[f64]) -> f64 {
    h.iter().map(|x| x.abs()).sum()
}
fn l2(h: &[f64]) -> f64 {
    h.iter().map(|x| x * x).sum::<f64>().sqrt()
}
fn linf(h: &[f64]) -> f64 {
    h.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// The loop these bounds are derived for: no prediction, mean-velocity feedforward, full amplitude
/// ([`ControllerConfig::uncompensated`]); the compensated default is tested at the end of this file.
fn controller_for(robot: &RobotConfig) -> ControllerConfig {
    ControllerConfig::uncompensated(robot.step_length_nm, robot.max_frequency_hz, robot.latency_s, T)
}

#[derive(Debug, Default)]
struct Measured {
    /// max distance to the square's polyline, whole run
    path_dev: f64,
    /// max |p(t) - x(t)|, whole run
    track_err: f64,
    /// max distance to the polyline from 5 ms after each corner to 2 ms before the next (the paper's Fig. 9
    /// right; the chord across a corner starts T/2 before it)
    edge_dev: f64,
    /// |p - x| 30 ms after the end
    final_err: f64,
    slips: u64,
    saturated: bool,
}

impl Measured {
    /// Scores the robot's position `x` at path time `tau`: deviation from the polyline, tracking error, and the
    /// deviation within an edge (5 ms after its corner to 2 ms before the next).
    fn score(&mut self, path: &Path, x: (f64, f64), tau: f64) {
        let sp = path.set_point(tau).position_nm;
        let dev = path.distance_to_polyline_nm(x);
        self.path_dev = self.path_dev.max(dev);
        self.track_err = self.track_err.max((sp.0 - x.0).hypot(sp.1 - x.1));
        let into_edge = tau.rem_euclid(EDGE);
        if tau > 0.0 && tau < path.duration_s() && (0.005..=EDGE - 0.002).contains(&into_edge) {
            self.edge_dev = self.edge_dev.max(dev);
        }
    }
}

/// The square from the origin with its robot and controller (path time 0 at `t0`), the tracking updates to run
/// (30 ms past the path's end) and the robot sub-steps per update.
struct Square {
    path: Path,
    robot: Robot,
    ctl: TrajectoryController,
    n_updates: usize,
    sub: usize,
}

impl Square {
    fn new(robot_cfg: RobotConfig, ctl_cfg: ControllerConfig, seed: u64, t0: f64) -> Square {
        let path = Path::square((0.0, 0.0), SIDE, EDGE).unwrap();
        let robot = Robot::new(robot_cfg, seed).unwrap();
        let ctl = TrajectoryController::new(ctl_cfg, path.clone(), t0).unwrap();
        let n_updates = ((t0 + path.duration_s() + 0.030) / T).round() as usize;
        Square { path, robot, ctl, n_updates, sub: 100 }
    }
}

/// Drives the square from the origin, path time 0 at `t0`; tracking updates at k T with the robot's exact
/// position; the deviation is evaluated every 10 us.
fn drive_square(robot_cfg: RobotConfig, ctl_cfg: ControllerConfig, seed: u64, t0: f64) -> Measured {
    let Square { path, mut robot, mut ctl, n_updates, sub } = Square::new(robot_cfg, ctl_cfg, seed, t0);
    let mut m = Measured::default();
    for k in 0..=n_updates {
        let tk = k as f64 * T;
        if k > 0 {
            for j in 1..=sub {
                let t = (k - 1) as f64 * T + j as f64 * T / sub as f64;
                robot.advance_to(t).unwrap();
                m.score(&path, robot.position_nm(), t - t0);
            }
        }
        let out = ctl.update(tk, robot.position_nm()).unwrap();
        m.saturated |= out.saturated;
        let r = out.request;
        let cmd = ActuationCommand::from_direction(r.px, r.py, r.frequency_hz, r.amplitude).unwrap();
        robot.command(tk, cmd).unwrap();
    }
    let x = robot.position_nm();
    m.final_err = x.0.hypot(x.1);
    m.slips = robot.stats().slips;
    m
}

/// Bound terms for a robot configuration (module docs).
struct Bounds {
    geom_path: f64,
    geom_track: f64,
    mismatch: f64,
    ripple: f64,
    bias: f64,
    noise_2d: f64,
    noise_lat: f64,
    per_slip: f64,
}

fn bounds(robot: &RobotConfig, ctl: &ControllerConfig) -> Bounds {
    let lp = Loop { kp: ctl.pid.gains.kp, ki: ctl.pid.gains.ki, tau: robot.latency_s };
    let (h_w, h_o) = (lp.h_w(), lp.h_o());
    let (g_o, p_w) = (l1(&h_o), lp.step_w_peak());
    let v = SIDE / EDGE;
    let l = robot.step_length_nm;
    let f_nom = v / l;
    let f_max = robot.max_frequency_hz;
    let b = robot.cable_bias_nm_per_step[0].hypot(robot.cable_bias_nm_per_step[1]);
    let sigma_step = 2.0 / 3.0 * l * robot.step_noise_rel;
    let steps = f_max * T;
    let noise_gain = (l2(&h_w).powi(2) + 1.0).sqrt();
    println!(
        "linear loop: ||h_w||_1 = {:.3}, ||h_w||_2 = {:.3}, max|h_w| = {:.3}, P_w = {p_w:.3}, G_o = {g_o:.3}",
        l1(&h_w),
        l2(&h_w),
        linf(&h_w)
    );
    Bounds {
        geom_path: v * T / 4.0,
        geom_track: v * T / (2.0 * 2f64.sqrt()),
        mismatch: g_o * 2f64.sqrt() * v * robot.latency_s,
        ripple: robot.flyback_fraction * l * (1.0 + g_o),
        bias: b * T * (p_w * f_nom + (1.0 + l1(&h_w)) * (f_max - f_nom)),
        noise_2d: 5.0 * sigma_step * (1.5 * steps).sqrt() * noise_gain,
        noise_lat: 5.0 * sigma_step * (0.375 * steps).sqrt() * noise_gain,
        per_slip: robot.slip_max_nm * linf(&h_w).max(1.0),
    }
}

/// Start of the path such that every corner falls in the middle of a command interval [t_k + tau,
/// t_k + tau + T]: the worst chord (term 1).
fn worst_phase_t0(robot: &RobotConfig) -> f64 {
    robot.latency_s + T / 2.0
}

/// Ideal robot (no disturbances): only terms 1-3. The worst-phase corner cut is really reached (>= 95 % of
/// v T / 4), so the test exercises the bound.
#[test]
fn square_ideal_robot_within_derived_bound() {
    let robot = RobotConfig::ideal();
    let ctl = controller_for(&robot);
    let b = bounds(&robot, &ctl);
    let m = drive_square(robot.clone(), ctl, 1, worst_phase_t0(&robot));
    let b_path = b.geom_path + b.mismatch + b.ripple;
    let b_track = b.geom_track + b.mismatch + b.ripple;
    let b_edge = b.mismatch + b.ripple;
    println!("ideal robot: {m:?}");
    println!(
        "  path deviation {:.1} nm <= {b_path:.1} (corner {:.1} + mismatch {:.1} + ripple {:.1})",
        m.path_dev, b.geom_path, b.mismatch, b.ripple
    );
    println!("  tracking error {:.1} nm <= {b_track:.1}; mid-edge {:.1} <= {b_edge:.1}", m.track_err, m.edge_dev);
    assert!(!m.saturated);
    assert!(m.path_dev <= b_path, "path deviation {} > {b_path}", m.path_dev);
    assert!(m.track_err <= b_track, "tracking error {} > {b_track}", m.track_err);
    assert!(m.edge_dev <= b_edge, "mid-edge deviation {} > {b_edge}", m.edge_dev);
    assert!(m.path_dev >= 0.95 * b.geom_path, "worst corner not exercised: {}", m.path_dev);
    assert!(m.final_err <= ctl.dead_band_nm, "final error {}", m.final_err);
}

/// The default robot (bias, noise, slips) over several seeds: terms 1-6, with the slip count of each run.
/// Also reported: the paper's figure, deviation from the edge below 120 nm (Fig. 9 right, mid-edge).
#[test]
fn square_default_robot_within_derived_bound() {
    let robot = RobotConfig::default();
    let ctl = controller_for(&robot);
    assert_eq!(ctl, ControllerConfig::uncompensated(100.0, 5000.0, 80e-6, 1e-3));
    let b = bounds(&robot, &ctl);
    println!(
        "terms: corner {:.1}/{:.1}, mismatch {:.1}, ripple {:.1}, bias {:.1}, noise 2D {:.1} / across {:.1}, per slip {:.1}",
        b.geom_path, b.geom_track, b.mismatch, b.ripple, b.bias, b.noise_2d, b.noise_lat, b.per_slip
    );
    let mut worst_edge: f64 = 0.0;
    for seed in 0..8 {
        let m = drive_square(robot.clone(), ctl, seed, worst_phase_t0(&robot));
        let slips = m.slips as f64 * b.per_slip;
        let b_path = b.geom_path + b.mismatch + b.ripple + b.bias + b.noise_2d + slips;
        let b_track = b.geom_track + b.mismatch + b.ripple + b.bias + b.noise_2d + slips;
        let b_edge = b.mismatch + b.ripple + b.bias + b.noise_lat + slips;
        println!(
            "seed {seed}: {} slips; path {:.1} <= {b_path:.1}, tracking {:.1} <= {b_track:.1}, mid-edge {:.1} <= {b_edge:.1}, final {:.1}",
            m.slips, m.path_dev, m.track_err, m.edge_dev, m.final_err
        );
        assert!(!m.saturated, "seed {seed}: saturated, the linear bound does not apply");
        assert!(m.path_dev <= b_path, "seed {seed}: path deviation {} > {b_path}", m.path_dev);
        assert!(m.track_err <= b_track, "seed {seed}: tracking error {} > {b_track}", m.track_err);
        assert!(m.edge_dev <= b_edge, "seed {seed}: mid-edge deviation {} > {b_edge}", m.edge_dev);
        // After the end the set point stands still: no bias, no slips at rest, the loop's responses have decayed
        // (30 updates: k 0.7^k < 1e-3), so the dead band holds the robot.
        assert!(m.final_err <= ctl.dead_band_nm, "seed {seed}: final error {}", m.final_err);
        worst_edge = worst_edge.max(m.edge_dev);
    }
    println!("worst mid-edge deviation over the seeds: {worst_edge:.1} nm (paper: < 120 nm)");
}

/// The paper's plain (10) without feedforward: at each corner the robot keeps the old velocity until the
/// loop sees the error, so the corner error is of the order of v (T + tau) (346 nm): far above the
/// feedforward design's bound. This is why feedforward is on by default.
#[test]
fn square_without_feedforward_is_worse() {
    let robot = RobotConfig::ideal();
    let ctl = ControllerConfig { velocity_feedforward: false, ..controller_for(&robot) };
    let b = bounds(&robot, &ctl);
    let m = drive_square(robot.clone(), ctl, 1, worst_phase_t0(&robot));
    let b_ff = b.geom_path + b.mismatch + b.ripple;
    println!("plain PID (10): {m:?}; feedforward bound {b_ff:.1}");
    assert!(m.path_dev > 2.0 * b_ff);
}

/// The robot moves towards the set point from all four quadrants. With a pause as the path (no
/// feedforward), flyback 0 (no ripple) and no disturbances the chain controller -> (8) -> robot is exactly
/// the linear loop: the first update asks for (kp + ki T) e = 600 e /s, which acts for T - tau, so the
/// distance shrinks by 0.6 x 0.92 = 55.2 % at once; every later sample matches the linear model until the
/// dead band holds the robot.
#[test]
fn moves_towards_set_point_in_all_quadrants() {
    let robot_cfg = RobotConfig { flyback_fraction: 0.0, ..RobotConfig::ideal() };
    let ctl_cfg = controller_for(&robot_cfg);
    let lp = Loop { kp: ctl_cfg.pid.gains.kp, ki: ctl_cfg.pid.gains.ki, tau: robot_cfg.latency_s };
    let s = (1000.0, -2000.0);
    for (ox, oy) in [(300.0, 400.0), (-300.0, 400.0), (-300.0, -400.0), (300.0, -400.0), (0.0, 500.0), (-500.0, 0.0)] {
        let start = (s.0 + ox, s.1 + oy);
        let hold = Path::from_waypoints(s, &[(s, 1.0)]).unwrap();
        let mut robot = Robot::new(RobotConfig { initial_position_nm: start, ..robot_cfg.clone() }, 3).unwrap();
        let mut ctl = TrajectoryController::new(ctl_cfg, hold, 0.0).unwrap();
        let model = lp.run(60, 1.0, |_| 0.0, |_| 0.0);
        let r0 = 500.0;
        for (k, y_model) in model.iter().enumerate() {
            let t = k as f64 * T;
            robot.advance_to(t).unwrap();
            let x = robot.position_nm();
            let (dx, dy) = (x.0 - s.0, x.1 - s.1);
            if k == 1 {
                let want = r0 * (1.0 - 0.6 * 0.92);
                assert!((dx.hypot(dy) - want).abs() < 1e-6, "({ox}, {oy}): {} vs {want}", dx.hypot(dy));
            }
            let out = ctl.update(t, x).unwrap();
            if out.in_dead_band {
                assert!(dx.hypot(dy) <= ctl_cfg.dead_band_nm);
                break;
            }
            // Same deviation vector as the model: along the initial offset, scaled by y_k.
            assert!(
                (dx - ox * y_model).abs() < 1e-6 && (dy - oy * y_model).abs() < 1e-6,
                "({ox}, {oy}) k = {k}: ({dx}, {dy}) vs model {}",
                y_model
            );
            assert!(k < 59, "did not reach the dead band");
            let r = out.request;
            robot
                .command(t, ActuationCommand::from_direction(r.px, r.py, r.frequency_hz, r.amplitude).unwrap())
                .unwrap();
        }
    }
}

/// As [`drive_square`] for the compensated controller: the knot requests ([`TrajectoryController::scheduled`])
/// are given one latency before their effect time, between the updates. Also returns the largest |x - p| of
/// the predicted error seen by the controller (for diagnostics).
fn drive_square_compensated(robot_cfg: RobotConfig, ctl_cfg: ControllerConfig, seed: u64, t0: f64) -> Measured {
    let lat = robot_cfg.latency_s;
    let Square { path, mut robot, mut ctl, n_updates, sub } = Square::new(robot_cfg, ctl_cfg, seed, t0);
    let mut m = Measured::default();
    let mut knots: Vec<(f64, ActuationCommand)> = Vec::new();
    let give = |robot: &mut Robot, knots: &mut Vec<(f64, ActuationCommand)>, until: f64| {
        while let Some(&(at, cmd)) = knots.first().filter(|k| k.0 <= until) {
            robot.advance_to(at.max(robot.time_s())).unwrap();
            robot.command(at, cmd).unwrap();
            knots.remove(0);
        }
    };
    for k in 0..=n_updates {
        let tk = k as f64 * T;
        if k > 0 {
            for j in 1..=sub {
                let t = (k - 1) as f64 * T + j as f64 * T / sub as f64;
                give(&mut robot, &mut knots, t);
                robot.advance_to(t).unwrap();
                m.score(&path, robot.position_nm(), t - t0);
            }
        }
        give(&mut robot, &mut knots, tk);
        let out = ctl.update(tk, robot.position_nm()).unwrap();
        m.saturated |= out.saturated;
        let r = out.request;
        let cmd = ActuationCommand::from_direction(r.px, r.py, r.frequency_hz, r.amplitude).unwrap();
        robot.command(tk, cmd).unwrap();
        for s in ctl.scheduled() {
            let r = s.request;
            let c = ActuationCommand::from_direction(r.px, r.py, r.frequency_hz, r.amplitude).unwrap();
            assert!(s.effect_time_s - lat > tk, "a knot request must come after the update it belongs to");
            knots.push((s.effect_time_s - lat, c));
        }
    }
    let x = robot.position_nm();
    m.final_err = x.0.hypot(x.1);
    m.slips = robot.stats().slips;
    m
}

/// l1 norm of the compensated loop's response to a unit impulse of measurement offset o: with the prediction
/// the loop sampled at the command boundaries is x_{k+1} = x_k + T d_k, e_k = -(x_k + o_k),
/// I_k = I_{k-1} + T e_k, d_k = kp e_k + ki I_k (the delay is predicted away).
fn compensated_h_o_l1(kp: f64, ki: f64) -> f64 {
    let (mut x, mut i, mut l1) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..2000 {
        let o = if k == 0 { 1.0 } else { 0.0 };
        let e = -(x + o);
        i += T * e;
        x += T * (kp * e + ki * i);
        l1 += x.abs();
    }
    l1
}

/// The compensated default on the ideal robot with a perfect sensor, the worst corner phase of the
/// uncompensated loop: the knot commands turn exactly at the corners, so the corner chord (80 nm for the
/// uncompensated loop, checked above) is gone, and the prediction of the robot's motion from the commands is
/// exact up to the sawtooth ripple r L K (K = v / (L f_max) = 0.64 with the amplitude step law): the
/// deviation is at most that ripple directly and through the loop, r L K (1 + ||h_o||_1), plus the dead band
/// after the end.
#[test]
fn compensated_square_ideal_robot_turns_at_the_corners() {
    let robot = RobotConfig::ideal();
    let ctl = ControllerConfig::for_robot(robot.step_length_nm, robot.max_frequency_hz, robot.latency_s, T);
    assert_eq!(ctl, ControllerConfig::default());
    let k_amp = SIDE / EDGE / (robot.step_length_nm * robot.max_frequency_hz);
    let ripple = robot.flyback_fraction * robot.step_length_nm * k_amp;
    let bound = ripple * (1.0 + compensated_h_o_l1(ctl.pid.gains.kp, ctl.pid.gains.ki)) + ctl.dead_band_nm;
    let t0 = worst_phase_t0(&robot);
    let m = drive_square_compensated(robot.clone(), ctl, 1, t0);
    let old = drive_square(robot.clone(), controller_for(&robot), 1, t0);
    println!("compensated: {m:?}, bound {bound:.1} nm; uncompensated: path deviation {:.1} nm", old.path_dev);
    assert!(!m.saturated);
    assert!(m.path_dev <= bound, "path deviation {} > {bound}", m.path_dev);
    assert!(old.path_dev > 4.0 * bound, "the uncompensated loop's corner chord: {}", old.path_dev);
    assert!(m.final_err <= ctl.dead_band_nm, "final error {}", m.final_err);
}

/// With the default robot's disturbances (cabling bias, step noise, slips) and a perfect sensor, the
/// compensated loop keeps the robot closer to the path than the uncompensated one on every seed (it sees the
/// same disturbance a full update period less late, with no corner chord).
#[test]
fn compensated_square_default_robot_beats_the_uncompensated_loop() {
    let robot = RobotConfig::default();
    let new = ControllerConfig::default();
    let t0 = worst_phase_t0(&robot);
    let (mut sum_new, mut sum_old) = (0.0, 0.0);
    for seed in 1..=4 {
        let m = drive_square_compensated(robot.clone(), new, seed, t0);
        let o = drive_square(robot.clone(), controller_for(&robot), seed, t0);
        println!("seed {seed}: compensated {:.1} nm, uncompensated {:.1} nm", m.path_dev, o.path_dev);
        assert!(m.path_dev < o.path_dev, "seed {seed}: {} vs {}", m.path_dev, o.path_dev);
        assert!(m.final_err <= new.dead_band_nm + 1e-9 || m.slips > 0, "seed {seed}: final {}", m.final_err);
        sum_new += m.path_dev;
        sum_old += o.path_dev;
    }
    println!("mean: compensated {:.1} nm, uncompensated {:.1} nm", sum_new / 4.0, sum_old / 4.0);
}
