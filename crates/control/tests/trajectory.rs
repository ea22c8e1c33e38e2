//! Linear trajectories (9), paths, the square; direction (11)-(13), step frequency (14); controller basics.

use scan_control::{
    direction_from_control, step_frequency_hz, ControlError, ControllerConfig, LinearTrajectory, Path,
    TrajectoryController,
};

fn close2(a: (f64, f64), b: (f64, f64), tol: f64) -> bool {
    (a.0 - b.0).abs() <= tol && (a.1 - b.1).abs() <= tol
}

/// (9) p(t) = s + (d - s) t/T at t = 0, T/2, T, beyond T (clamped), before 0 (clamped).
#[test]
fn linear_trajectory_set_points() {
    let tr = LinearTrajectory::new((100.0, -200.0), (1100.0, 300.0), 0.02).unwrap();
    assert_eq!(tr.set_point(0.0), (100.0, -200.0));
    assert!(close2(tr.set_point(0.01), (600.0, 50.0), 1e-9));
    assert!(close2(tr.set_point(0.005), (350.0, -75.0), 1e-9));
    assert_eq!(tr.set_point(0.02), (1100.0, 300.0));
    assert_eq!(tr.set_point(0.5), (1100.0, 300.0));
    assert_eq!(tr.set_point(-1.0), (100.0, -200.0));
    assert!(close2(tr.velocity_nm_per_s(), (50_000.0, 25_000.0), 1e-6));
    assert!((tr.length_nm() - 1000.0f64.hypot(500.0)).abs() < 1e-9);
    // Invalid segments.
    assert!(matches!(
        LinearTrajectory::new((0.0, 0.0), (1.0, 0.0), 0.0),
        Err(ControlError::OutOfRange { field: "duration_s", .. })
    ));
    assert!(matches!(
        LinearTrajectory::new((0.0, f64::NAN), (1.0, 0.0), 1.0),
        Err(ControlError::OutOfRange { field: "start_nm.1", .. })
    ));
}

/// The paper's square: 16 um edges of 50 ms from (1000, 2000): corners, mid-edges, segment indices, the end.
#[test]
fn square_path_edges() {
    let o = (1000.0, 2000.0);
    let sq = Path::square(o, 16_000.0, 0.050).unwrap();
    assert_eq!(sq.segments().len(), 4);
    assert!((sq.duration_s() - 0.2).abs() < 1e-15);
    for i in 1..4 {
        assert!((sq.segment_start_s(i) - 0.05 * i as f64).abs() < 1e-15);
    }
    // (time, position, segment, finished): each edge at its start (the segment's start time: the sum of the
    // f64 durations, which need not equal a decimal literal such as 0.15) and middle.
    let st = |i| sq.segment_start_s(i);
    let cases = [
        (0.0, (1000.0, 2000.0), 0, false),
        (0.025, (9000.0, 2000.0), 0, false),
        (st(1), (17000.0, 2000.0), 1, false),
        (0.075, (17000.0, 10000.0), 1, false),
        (st(2), (17000.0, 18000.0), 2, false),
        (0.125, (9000.0, 18000.0), 2, false),
        (st(3), (1000.0, 18000.0), 3, false),
        (0.175, (1000.0, 10000.0), 3, false),
        (sq.duration_s(), (1000.0, 2000.0), 3, true),
        (0.300, (1000.0, 2000.0), 3, true),
        (-0.01, (1000.0, 2000.0), 0, false),
    ];
    for (t, p, seg, fin) in cases {
        let sp = sq.set_point(t);
        assert!(close2(sp.position_nm, p, 1e-6), "t = {t}: {:?} vs {p:?}", sp.position_nm);
        assert_eq!(sp.segment, seg, "segment at t = {t}");
        assert_eq!(sp.finished, fin, "finished at t = {t}");
    }
    // Just before a corner: still the earlier edge.
    assert_eq!(sq.set_point(0.05 - 1e-9).segment, 0);
    // Every edge at 320 um/s.
    for s in sq.segments() {
        let v = s.velocity_nm_per_s();
        assert!((v.0.hypot(v.1) - 320_000.0).abs() < 1e-6);
    }
    assert!((sq.segment_start_s(2) - 0.1).abs() < 1e-15);
    // Geometric deviation from the polyline.
    assert!(sq.distance_to_polyline_nm((9000.0, 2100.0)) - 100.0 < 1e-9);
    assert!((sq.distance_to_polyline_nm((9000.0, 10000.0)) - 8000.0).abs() < 1e-9);
    assert!((sq.distance_to_polyline_nm((900.0, 1900.0)) - 100.0 * 2f64.sqrt()).abs() < 1e-9);
    // Mean velocity across a corner: the chord.
    let v = sq.mean_velocity_nm_per_s(0.0495, 0.0505);
    assert!(close2(v, (160_000.0, 160_000.0), 1e-3), "{v:?}");
}

#[test]
fn path_rejections() {
    assert!(matches!(Path::new(vec![]), Err(ControlError::EmptyPath)));
    let a = LinearTrajectory::new((0.0, 0.0), (1.0, 0.0), 1.0).unwrap();
    let b = LinearTrajectory::new((1.5, 0.0), (2.0, 0.0), 1.0).unwrap();
    assert!(matches!(Path::new(vec![a, b]), Err(ControlError::Discontinuous { index: 1, .. })));
    assert!(matches!(Path::square((0.0, 0.0), -5.0, 0.05), Err(ControlError::OutOfRange { field: "side_nm", .. })));
    assert!(matches!(
        Path::square((0.0, 0.0), 5.0, f64::NAN),
        Err(ControlError::OutOfRange { field: "duration_s", .. })
    ));
    // A pause is a segment with s = d.
    let p = Path::from_waypoints((5.0, 5.0), &[((5.0, 5.0), 0.1), ((6.0, 5.0), 0.1)]).unwrap();
    assert_eq!(p.set_point(0.05).position_nm, (5.0, 5.0));
    assert_eq!(p.set_point(0.05).segment, 0);
    assert!(close2(p.set_point(0.15).position_nm, (5.5, 5.0), 1e-12));
}

/// (11)-(13) with atan2: (px, py) is the unit vector along d in every quadrant and on every axis, for tiny
/// and huge |d|; alpha is the bearing atan2(dx, dy).
#[test]
fn direction_all_quadrants() {
    for deg in (0..360).step_by(15).map(|d| d as f64).chain([1.0, 89.0, 91.0, 179.0, 181.0, 269.0, 271.0, 359.0]) {
        let th = deg.to_radians();
        for m in [1e-6, 1.0, 3.2e5, 1e12] {
            let (px, py) = direction_from_control(m * th.cos(), m * th.sin());
            assert!((px - th.cos()).abs() < 1e-12 && (py - th.sin()).abs() < 1e-12, "{deg} deg: ({px}, {py})");
            assert!(((px * px + py * py) - 1.0).abs() < 1e-12);
        }
    }
    // Hand-worked quadrant representatives: the signs follow d.
    let q = |dx: f64, dy: f64| direction_from_control(dx, dy);
    let s = std::f64::consts::FRAC_1_SQRT_2;
    assert!(close2(q(1.0, 1.0), (s, s), 1e-15));
    assert!(close2(q(-1.0, 1.0), (-s, s), 1e-15));
    assert!(close2(q(-1.0, -1.0), (-s, -s), 1e-15));
    assert!(close2(q(1.0, -1.0), (s, -s), 1e-15));
    assert!(close2(q(3.0, 4.0), (0.6, 0.8), 1e-15));
    assert!(close2(q(0.0, -2.0), (0.0, -1.0), 1e-15));
    assert!(close2(q(-2.0, 0.0), (-1.0, 0.0), 1e-15));
    // d = 0: atan2(0, 0) = 0, p = (0, 1) (the frequency is 0 then).
    assert_eq!(q(0.0, 0.0), (0.0, 1.0));
}

/// (14) f = Kf |d| with limits: Kf = 1/100 nm, f_max = 5 kHz.
#[test]
fn step_frequency_and_limits() {
    let (kf, fmax) = (0.01, 5000.0);
    assert_eq!(step_frequency_hz(320_000.0, kf, fmax), (3200.0, false));
    assert_eq!(step_frequency_hz(500_000.0, kf, fmax), (5000.0, false));
    assert_eq!(step_frequency_hz(500_001.0, kf, fmax), (5000.0, true));
    assert_eq!(step_frequency_hz(1e9, kf, fmax), (5000.0, true));
    assert_eq!(step_frequency_hz(f64::INFINITY, kf, fmax), (5000.0, true));
    assert_eq!(step_frequency_hz(0.0, kf, fmax), (0.0, false));
    assert_eq!(step_frequency_hz(-5.0, kf, fmax), (0.0, false));
    assert_eq!(step_frequency_hz(f64::NAN, kf, fmax), (0.0, false));
    assert!((step_frequency_hz(1234.5, kf, fmax).0 - 12.345).abs() < 1e-12);
}

/// Controller: the default configuration's derived numbers; feedforward; dead band; rejections.
#[test]
fn controller_basics() {
    let cfg = ControllerConfig::uncompensated(100.0, 5000.0, 80e-6, 1e-3);
    assert!((cfg.pid.gains.kp - 510.0).abs() < 1e-9 && (cfg.pid.gains.ki - 90_000.0).abs() < 1e-6);
    assert_eq!(cfg.kf_hz_per_nm_s, 0.01);
    assert_eq!(cfg.pid.output_limit, 500_000.0);
    let hold = Path::from_waypoints((0.0, 0.0), &[((0.0, 0.0), 1.0)]).unwrap();
    let mut c = TrajectoryController::new(cfg, hold.clone(), 0.0).unwrap();
    // Inside the dead band: no motion.
    let out = c.update(0.0, (3.0, -4.0)).unwrap();
    assert!(out.in_dead_band && out.request.frequency_hz == 0.0);
    // Outside: the first iteration is (kp + ki T) e (integral weighted by the nominal T), no feedforward.
    let out = c.update(1e-3, (300.0, -400.0)).unwrap();
    assert!(!out.in_dead_band);
    let e = (-300.0, 400.0);
    let want = (cfg.pid.gains.kp + cfg.pid.gains.ki * 1e-3) * 500.0; // |d|
    assert!((out.request.frequency_hz - 0.01 * want).abs() < 1e-9, "{}", out.request.frequency_hz);
    assert!(close2((out.request.px, out.request.py), (e.0 / 500.0, e.1 / 500.0), 1e-12));
    assert_eq!(out.feedforward_nm_per_s, (0.0, 0.0));
    // Saturation: a huge deviation asks for more than the top speed.
    let out = c.update(2e-3, (1e6, 0.0)).unwrap();
    assert!(out.saturated && out.request.frequency_hz == 5000.0);
    // Rejections leave the state alone.
    let i = c.pid().integral();
    assert!(matches!(c.update(2e-3, (0.0, 0.0)), Err(ControlError::TimeNotIncreasing { .. })));
    assert!(matches!(c.update(3e-3, (f64::NAN, 0.0)), Err(ControlError::OutOfRange { field: "measured_nm.0", .. })));
    assert_eq!(c.pid().integral(), i);
    // Feedforward off: the paper's plain (10); on the square at t = 0 with zero error nothing moves.
    let sq = Path::square((0.0, 0.0), 16_000.0, 0.05).unwrap();
    let mut plain =
        TrajectoryController::new(ControllerConfig { velocity_feedforward: false, ..cfg }, sq.clone(), 0.0).unwrap();
    let out = plain.update(0.0, (0.0, 0.0)).unwrap();
    assert_eq!(out.request.frequency_hz, 0.0);
    assert!(!out.in_dead_band, "moving set point: no dead band");
    // With feedforward: 320 um/s along +x right away; the look-ahead sees the corner coming.
    let mut ff = TrajectoryController::new(cfg, sq, 0.0).unwrap();
    assert!((ff.update(0.0, (0.0, 0.0)).unwrap().request.frequency_hz - 3200.0).abs() < 1e-6);
    let out = ff.update(0.0495, (15_840.0, 0.0)).unwrap();
    // Window [49.58, 50.58] ms: 0.42 ms along +x, 0.58 ms along +y.
    assert!(
        close2(out.feedforward_nm_per_s, (0.42 * 320_000.0, 0.58 * 320_000.0), 1e-3),
        "{:?}",
        out.feedforward_nm_per_s
    );
    // Bad configurations.
    let bad = ControllerConfig { kf_hz_per_nm_s: 0.0, ..cfg };
    assert!(matches!(
        TrajectoryController::new(bad, hold.clone(), 0.0),
        Err(ControlError::OutOfRange { field: "kf_hz_per_nm_s", .. })
    ));
    let bad = ControllerConfig { dead_band_nm: -1.0, ..cfg };
    assert!(matches!(
        TrajectoryController::new(bad, hold, 0.0),
        Err(ControlError::OutOfRange { field: "dead_band_nm", .. })
    ));
}

/// The compensated controller: the commanded-displacement record (computed by hand), the prediction of each
/// axis from its own measurement time, and the knot request at a corner.
#[test]
fn compensated_prediction_and_knot_commands() {
    let cfg = ControllerConfig::default();
    assert!(cfg.predict && cfg.knot_commands && cfg.integral_while_moving);
    let delay = cfg.actuation_delay_s; // 80 us
    let sq = Path::square((0.0, 0.0), 16_000.0, 0.05).unwrap();
    let mut c = TrajectoryController::new(cfg, sq, 0.0).unwrap();
    // Mid-edge 0, zero error at the effect time: the command is the feedforward, 320 um/s along +x.
    let t1 = 0.010;
    let out = c.update_measured(t1, (320_000.0 * (t1 + delay), 0.0), (t1, t1)).unwrap();
    assert!(close2(out.control_nm_per_s, (320_000.0, 0.0), 1e-6), "{:?}", out.control_nm_per_s);
    assert!(close2(out.error_nm, (0.0, 0.0), 1e-6), "{:?}", out.error_nm);
    assert!(c.scheduled().is_empty());
    // The record: nothing before t1 + delay, then 320 um/s: 0.5 ms later 160 nm, before it nothing.
    assert!(close2(c.commanded_displacement_nm(0.0, t1 + delay), (0.0, 0.0), 1e-9));
    assert!(close2(c.commanded_displacement_nm(t1 + delay, t1 + delay + 5e-4), (160.0, 0.0), 1e-6));
    assert!(close2(c.commanded_displacement_nm(t1 + delay + 5e-4, t1 + delay), (-160.0, 0.0), 1e-6));
    // Next update, 1 ms later: x was measured 0.4 ms before t2 at 100 nm behind the set point of that time.
    // The prediction moves it on by the commanded 320 um/s x (t2 + delay - t_x); the error is 100 nm along x
    // (the feedforward does not close it), and y is measured at t2 exactly.
    let t2 = 0.011;
    let tx = t2 - 4e-4;
    let mx = 320_000.0 * (tx + delay) - 100.0 - 320_000.0 * delay; // set point at tx, 100 nm behind
    let out = c.update_measured(t2, (mx, 0.0), (tx, t2)).unwrap();
    let moved = 320_000.0 * (t2 + delay - tx.max(t1 + delay)) + 0.0;
    let predicted = mx + moved;
    assert!((out.error_nm.0 - (320_000.0 * (t2 + delay) - predicted)).abs() < 1e-6, "{:?}", out.error_nm);
    assert!(out.error_nm.0 > 0.0 && out.error_nm.1.abs() < 1e-9);
    // The update just before the corner at 50 ms: its interval [t + delay, t + delay + T] holds the knot, so
    // one request acts exactly at 50 ms with the next edge's velocity (+y) plus the feedback on the error
    // predicted for the corner (zero here: the measurement is on the path and the commands follow it).
    let mut c = TrajectoryController::new(cfg, Path::square((0.0, 0.0), 16_000.0, 0.05).unwrap(), 0.0).unwrap();
    let t = 0.0495;
    let out = c.update_measured(t, (320_000.0 * (t + delay), 0.0), (t, t)).unwrap();
    assert!(close2(out.feedforward_nm_per_s, (320_000.0, 0.0), 1e-6));
    let k = c.scheduled();
    assert_eq!(k.len(), 1, "{k:?}");
    assert!((k[0].effect_time_s - 0.05).abs() < 1e-12);
    assert!(close2(k[0].control_nm_per_s, (0.0, 320_000.0), 1e-3), "{:?}", k[0].control_nm_per_s);
    assert!(close2((k[0].request.px, k[0].request.py), (0.0, 1.0), 1e-9));
    // The record turns at the corner: 0.3 ms along x then 0.2 ms along y.
    let d = c.commanded_displacement_nm(0.0497, 0.0502);
    assert!(close2(d, (96.0, 64.0), 1e-6), "{d:?}");
    // A measurement time after the update's own time is refused, the state unchanged.
    let e = c.update_measured(0.0505, (0.0, 0.0), (0.0506, 0.0505)).unwrap_err();
    assert!(matches!(e, ControlError::OutOfRange { field: "measured_at_s.0", .. }), "{e}");
}
