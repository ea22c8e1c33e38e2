//! Rotation tracking (paper Section II-B, Fig. 6b): the rotation-detecting cross turning through more than a full
//! turn at a constant rate, tracked by [`scan_firmware::RotationTracker`] (four connected line scans on a square
//! that the core's beam transform rotates to follow), and a rate sweep for the highest rate still tracked.
//!
//! **Main run.** One default cross ([`sem_sim::CrossPattern`], 2 um arms, 400 nm wide) at `centre_nm` (default
//! (1500, -1000) nm), starting at `start_angle_deg` (default 20) and turning at `rate_dps` (default 360 deg/s)
//! through `turns` full turns (default 1.25: 450 degrees in 1.25 s), optionally drifting at `velocity_um_s`. The
//! firmware starts from the true pose (initialisation is not part of this experiment), primes its thresholds
//! with one square and then tracks at the default 1 kHz with the 100 us compute time. The pattern's pose is set
//! in the SEM every `pose_every_cycles` cycles (default 8 = 0.32 us), for the middle of that interval (so the
//! staleness is +-0.16 us: 1 urad at 360 deg/s, 0.02 nm on the square's edges at 10000 deg/s).
//!
//! Every pose is compared with the truth at the square's mid-time ([`scan_firmware::rotation::PlannedSquare::mid_cycle`],
//! the time the measured angle refers to, see the firmware's module documentation): the angle error (tracked,
//! continuous angle minus the true, continuous angle; rad, reported in mrad and degrees) and the position error
//! (nm). The tracked angle is never wrapped, so a turn that the firmware missed or added would show as a 2 pi
//! (or, for the 4-fold symmetric cross, pi/2) error. Reported: RMS, maximum, mean and standard deviation of both,
//! the achieved update rate, the lost events, and the angle noise predicted from the measured position noise,
//! sigma_phi = sigma_xy / (sqrt 2 a) (the firmware's noise formula).
//!
//! **Rate sweep.** The same cross at each rate of the grid for `sweep_ms` (default 40 ms, 40 squares) with its
//! own seed (seed + 1000 + k on the grid, seed + 2000 + k in the bisection). A rate is *tracked* if the pattern is
//! never lost, at least 3 poses arrive, and every angle error stays below the firmware's rotation range and every
//! position error below its tracking range. The limit is the rotation range: the square follows the last
//! measured angle, so it lags the pattern by rate x (time since that angle's mid-time): 1 ms between squares, but
//! 1.33 ms for the first tracking square after the initial pose (the priming square comes in between), so the
//! run is lost above about range / 1.33 ms = 7500 deg/s with the defaults (in steady state it would be
//! range / 1 ms, less the noise). The highest tracked grid rate is refined by bisection towards the first failing
//! one.

use nalgebra::{Point2, Vector2};
use scan_firmware::rotation::{CoreAction, PoseUpdate, RotPose, RotationConfig, RotationEvent, RotationTracker};
use scan_firmware::CLOCK_HZ;
use scan_testbench::driver::RegWrite;
use scan_testbench::RunInfo;
use sem_sim::{CrossPattern, PatternSpec, PlacedPattern, Pose, Sem, SemConfig};

use crate::rig::{calibration_of, mean_std, setting, with_core, ExpError, Flow, Preset, RunStats};

/// Settings of the rotation experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct RotateConfig {
    /// SEM parameters; its patterns are replaced by the cross.
    pub sem: SemConfig,
    pub seed: u64,
    pub golden_only: bool,
    pub tracker: RotationConfig,
    pub cross: CrossPattern,
    /// Centre of the cross at t = 0 (nm). Default (1500, -1000).
    pub centre_nm: (f64, f64),
    /// Angle at t = 0 (degrees). Default 20.
    pub start_angle_deg: f64,
    /// Rotation rate (degrees per second, either sign). Default 360.
    pub rate_dps: f64,
    /// Full turns of the main run (its length is turns x 360 / |rate|). Default 1.25.
    pub turns: f64,
    /// Drift of the centre (um/s). Default 0. The horizontal edges measure x at the mean time of edges 0 and 2,
    /// the vertical ones y at that of edges 1 and 3, T_e/2 before and after the square's mid-time the truth is
    /// taken at: a drifting centre shows an extra error of v T_e/2 per axis (0.4 nm at 5 um/s).
    pub velocity_um_s: f64,
    /// Direction of the drift (degrees from +x). Default 0.
    pub direction_deg: f64,
    /// Set the pattern's pose in the SEM every this many cycles. Default 8 (0.32 us).
    pub pose_every_cycles: u64,
    /// Rates of the sweep (deg/s), ascending; empty: no sweep.
    pub sweep_dps: Vec<f64>,
    /// Bisection steps after the grid. Default 3.
    pub sweep_refine_steps: u32,
    /// Length of each sweep run (ms). Default 40.
    pub sweep_ms: f64,
}

impl RotateConfig {
    pub fn new(preset: Preset, seed: u64) -> RotateConfig {
        RotateConfig {
            sem: preset.config(),
            seed,
            golden_only: false,
            tracker: RotationConfig::default(),
            cross: CrossPattern::default(),
            centre_nm: (1500.0, -1000.0),
            start_angle_deg: 20.0,
            rate_dps: 360.0,
            turns: 1.25,
            velocity_um_s: 0.0,
            direction_deg: 0.0,
            pose_every_cycles: 8,
            sweep_dps: vec![1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 6000.0, 7000.0, 8000.0, 10000.0, 12000.0],
            sweep_refine_steps: 3,
            sweep_ms: 40.0,
        }
    }

    /// Length of the main run (s).
    pub fn duration_s(&self) -> f64 {
        self.turns * 360.0 / self.rate_dps.abs()
    }

    fn validate(&self) -> Result<(), ExpError> {
        if !(self.rate_dps.is_finite() && self.rate_dps != 0.0 && self.rate_dps.abs() <= 1e6) {
            return Err(setting("rate_dps", self.rate_dps, "-1e6 ..= 1e6 deg/s, not 0"));
        }
        if !(self.turns.is_finite() && self.turns > 0.0 && self.turns <= 1000.0) {
            return Err(setting("turns", self.turns, "> 0 ..= 1000 turns"));
        }
        let d = self.duration_s();
        if d > 100.0 {
            return Err(setting(
                "turns",
                self.turns,
                format!(
                    "a main run of at most 100 s: turns <= {:.3} at {} deg/s",
                    100.0 * self.rate_dps.abs() / 360.0,
                    self.rate_dps
                ),
            ));
        }
        if !self.start_angle_deg.is_finite() {
            return Err(setting("start_angle_deg", self.start_angle_deg, "a finite angle in degrees"));
        }
        for (f, v) in [("centre_nm.x", self.centre_nm.0), ("centre_nm.y", self.centre_nm.1)] {
            if !(v.is_finite() && v.abs() <= 1e5) {
                return Err(setting(f, v, "-1e5 ..= 1e5 nm"));
            }
        }
        if !(self.velocity_um_s.is_finite() && self.velocity_um_s.abs() <= 1e5) {
            return Err(setting("velocity_um_s", self.velocity_um_s, "-1e5 ..= 1e5 um/s"));
        }
        if !self.direction_deg.is_finite() {
            return Err(setting("direction_deg", self.direction_deg, "a finite angle in degrees"));
        }
        if !(1..=1000).contains(&self.pose_every_cycles) {
            return Err(setting("pose_every_cycles", self.pose_every_cycles, "1 ..= 1000"));
        }
        if self.sweep_dps.iter().any(|v| !(v.is_finite() && *v > 0.0 && *v <= 1e6))
            || self.sweep_dps.windows(2).any(|w| w[1] <= w[0])
        {
            return Err(setting("sweep_dps", format!("{:?}", self.sweep_dps), "ascending rates in (0, 1e6] deg/s"));
        }
        if self.sweep_refine_steps > 20 {
            return Err(setting("sweep_refine_steps", self.sweep_refine_steps, "0 ..= 20"));
        }
        if !(self.sweep_ms.is_finite() && self.sweep_ms > 0.0 && self.sweep_ms <= 10_000.0) {
            return Err(setting("sweep_ms", self.sweep_ms, "> 0 ..= 10000 ms"));
        }
        Ok(())
    }
}

/// One pose compared with the truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotTracePoint {
    /// The square's mid-time, the time the pose refers to (s from the run's start).
    pub t_s: f64,
    /// Time the pose became available (s).
    pub available_s: f64,
    /// True and tracked angle (degrees, continuous).
    pub true_angle_deg: f64,
    pub angle_deg: f64,
    /// Tracked minus true angle (mrad).
    pub angle_err_mrad: f64,
    /// Error of the two halves of the estimate: from the horizontal (bottom, top) and the vertical (right, left)
    /// edges (mrad).
    pub angle_err_h_mrad: f64,
    pub angle_err_v_mrad: f64,
    pub measured_nm: (f64, f64),
    pub truth_nm: (f64, f64),
    /// measured - truth (nm).
    pub err_nm: (f64, f64),
    /// Angle of the square this pose was measured with, minus the truth (degrees): the lag the square follows with.
    pub square_lag_deg: f64,
    /// The firmware's rotation-rate estimate that corrected this centre (deg/s; 0 until two poses exist).
    pub rate_est_dps: f64,
}

/// Statistics of a trace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotStats {
    pub updates: usize,
    /// Pose rate (Hz).
    pub rate_hz: f64,
    /// Angle turned by the truth and by the tracked angle between the first and the last pose (degrees).
    pub true_turn_deg: f64,
    pub tracked_turn_deg: f64,
    pub angle_rms_mrad: f64,
    pub angle_max_abs_mrad: f64,
    pub angle_bias_mrad: f64,
    /// Sample standard deviation of the angle error (mrad, 1 sigma).
    pub angle_noise_mrad: f64,
    /// RMS position error per axis (nm).
    pub pos_rms_nm: (f64, f64),
    /// Largest distance between measured and true centre (nm).
    pub pos_max_nm: f64,
    pub pos_bias_nm: (f64, f64),
    /// Sample standard deviation per axis (nm, 1 sigma).
    pub pos_noise_nm: (f64, f64),
    /// Angle noise predicted from the position noise: sqrt((sx^2 + sy^2)/2) / (sqrt 2 a) (mrad).
    pub predicted_angle_noise_mrad: f64,
    /// Largest |square angle - true angle| (degrees).
    pub max_square_lag_deg: f64,
}

/// One rate of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct RateSweepPoint {
    pub rate_dps: f64,
    pub updates: usize,
    pub lost: Option<String>,
    pub angle_max_abs_mrad: f64,
    pub angle_rms_mrad: f64,
    pub pos_max_nm: f64,
    pub max_square_lag_deg: f64,
    pub tracked: bool,
}

/// Results of the rotation experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct RotateResult {
    pub trace: Vec<RotTracePoint>,
    pub summary: RotStats,
    /// Lost events of the main run (time s, reason).
    pub lost: Vec<(f64, String)>,
    /// Achieved square rate (Hz) and the target.
    pub achieved_rate_hz: f64,
    pub target_rate_hz: f64,
    pub overruns: u64,
    /// Transform commits written in the main run.
    pub commits: u64,
    /// The core's sticky error flags and XFSAT counter at the end of the main run (0: no saturation, no refused
    /// write, no bad task).
    pub core_err: u8,
    pub core_xfsat: u16,
    pub sweep: Vec<RateSweepPoint>,
    pub max_tracked_dps: Option<f64>,
    pub min_failed_dps: Option<f64>,
    pub stats: RunStats,
}

/// The true pose over time.
#[derive(Clone, Copy, Debug)]
struct Truth {
    t0: u64,
    centre: Point2<f64>,
    vel_nm_per_cycle: Vector2<f64>,
    angle0: f64,
    rate_rad_per_cycle: f64,
}

impl Truth {
    fn at(&self, cycle: f64) -> RotPose {
        let dt = cycle - self.t0 as f64;
        RotPose {
            centre_nm: self.centre + self.vel_nm_per_cycle * dt,
            angle_rad: self.angle0 + self.rate_rad_per_cycle * dt,
        }
    }
}

fn trace_point(u: &PoseUpdate, truth: &Truth) -> RotTracePoint {
    let tm = u.square.mid_cycle as f64;
    let tr = truth.at(tm);
    let m = u.pose;
    let e = m.centre_nm - tr.centre_nm;
    let sq = u.square.pose.angle_rad;
    RotTracePoint {
        t_s: (tm - truth.t0 as f64) / CLOCK_HZ,
        available_s: (u.available_cycle - truth.t0) as f64 / CLOCK_HZ,
        true_angle_deg: tr.angle_rad.to_degrees(),
        angle_deg: m.angle_rad.to_degrees(),
        angle_err_mrad: (m.angle_rad - tr.angle_rad) * 1e3,
        angle_err_h_mrad: (sq + u.solution.rel_from_horizontal_rad - tr.angle_rad) * 1e3,
        angle_err_v_mrad: (sq + u.solution.rel_from_vertical_rad - tr.angle_rad) * 1e3,
        measured_nm: (m.centre_nm.x, m.centre_nm.y),
        truth_nm: (tr.centre_nm.x, tr.centre_nm.y),
        err_nm: (e.x, e.y),
        square_lag_deg: (sq - tr.angle_rad).to_degrees(),
        rate_est_dps: u.rate_rad_s.to_degrees(),
    }
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// Statistics of a trace; `a_nm` is the square's half-side (for the predicted angle noise).
pub fn stats_of(points: &[RotTracePoint], a_nm: f64) -> RotStats {
    let ea: Vec<f64> = points.iter().map(|p| p.angle_err_mrad).collect();
    let ex: Vec<f64> = points.iter().map(|p| p.err_nm.0).collect();
    let ey: Vec<f64> = points.iter().map(|p| p.err_nm.1).collect();
    let (ba, sa) = mean_std(&ea);
    let (bx, sx) = mean_std(&ex);
    let (by, sy) = mean_std(&ey);
    let max_abs = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().fold(0.0f64, |a, b| a.max(b.abs())) };
    let pos_max = if points.is_empty() {
        f64::NAN
    } else {
        points.iter().fold(0.0f64, |a, p| a.max(p.err_nm.0.hypot(p.err_nm.1)))
    };
    let (first, last) = (points.first(), points.last());
    let (rate, true_turn, tracked_turn) = match (first, last) {
        (Some(f), Some(l)) if points.len() >= 2 && l.t_s > f.t_s => (
            (points.len() - 1) as f64 / (l.t_s - f.t_s),
            l.true_angle_deg - f.true_angle_deg,
            l.angle_deg - f.angle_deg,
        ),
        _ => (f64::NAN, f64::NAN, f64::NAN),
    };
    let sxy = ((sx * sx + sy * sy) / 2.0).sqrt();
    RotStats {
        updates: points.len(),
        rate_hz: rate,
        true_turn_deg: true_turn,
        tracked_turn_deg: tracked_turn,
        angle_rms_mrad: rms(&ea),
        angle_max_abs_mrad: max_abs(&ea),
        angle_bias_mrad: ba,
        angle_noise_mrad: sa,
        pos_rms_nm: (rms(&ex), rms(&ey)),
        pos_max_nm: pos_max,
        pos_bias_nm: (bx, by),
        pos_noise_nm: (sx, sy),
        predicted_angle_noise_mrad: sxy / (std::f64::consts::SQRT_2 * a_nm) * 1e3,
        max_square_lag_deg: max_abs(&points.iter().map(|p| p.square_lag_deg).collect::<Vec<_>>()),
    }
}

fn sem_with(cfg: &RotateConfig, seed: u64) -> Result<Sem, ExpError> {
    let mut sc = cfg.sem.clone();
    let pose = Pose::new(cfg.centre_nm.0, cfg.centre_nm.1, cfg.start_angle_deg.to_radians());
    sc.patterns = vec![PlacedPattern { spec: PatternSpec::Cross(cfg.cross), pose }];
    Ok(Sem::new(sc, seed)?)
}

/// What one closed-loop run returns.
struct RunOut {
    trace: Vec<RotTracePoint>,
    lost: Vec<(f64, String)>,
    stats: scan_firmware::rotation::RotationStats,
    err: u8,
    xfsat: u16,
}

/// One closed loop: the cross turning at `rate_dps` for `ms`, tracked from its true initial pose. Stops at the
/// first loss if `stop_on_lost`.
fn closed_loop(
    cfg: &RotateConfig,
    rate_dps: f64,
    ms: f64,
    seed: u64,
    name: String,
    stop_on_lost: bool,
    stats: &mut RunStats,
) -> Result<RunOut, ExpError> {
    let sem = sem_with(cfg, seed)?;
    let cal = calibration_of(&sem);
    let mut fw = RotationTracker::new(cfg.tracker.clone(), cal, sem.total_lag_samples())?;
    let phase = format!("{name}: {rate_dps:.0} deg/s (simulated ms)");
    let info = RunInfo {
        name,
        seed,
        replay: format!("cargo run --release -p scangen -- rotate --seed {} (same options)", cfg.seed),
    };
    let every = cfg.pose_every_cycles;
    let dir = cfg.direction_deg.to_radians();
    with_core(sem, cfg.golden_only, info, |c| {
        let t0 = c.cycle();
        let truth = Truth {
            t0,
            centre: Point2::new(cfg.centre_nm.0, cfg.centre_nm.1),
            vel_nm_per_cycle: Vector2::new(dir.cos(), dir.sin()) * (cfg.velocity_um_s * 1e3 / CLOCK_HZ),
            angle0: cfg.start_angle_deg.to_radians(),
            rate_rad_per_cycle: rate_dps.to_radians() / CLOCK_HZ,
        };
        fw.start(truth.at(t0 as f64)).map_err(|e| {
            setting("centre_nm", format!("{:?}", cfg.centre_nm), format!("a pose the tracker accepts: {e}"))
        })?;
        let until = t0 + (ms * 1e-3 * CLOCK_HZ).round() as u64;
        crate::progress::begin(&phase, (until - t0) / 25_000);
        let mut trace = Vec::new();
        let mut lost = Vec::new();
        let mut set_err: Option<sem_sim::ConfigError> = None;
        let wall0 = std::time::Instant::now();
        let mut seen = c.results().len();
        let pid = sem_sim::PatternId(0);
        let half = (every - 1) as f64 / 2.0;
        'run: while c.cycle() < until {
            let now = c.cycle();
            if (now - t0) % 25_000 == 0 {
                crate::progress::advance((now - t0) / 25_000);
            }
            if now % every == 0 {
                let p = truth.at(now as f64 + half);
                if let Err(e) = c.sem().set_pattern_pose(pid, Pose::new(p.centre_nm.x, p.centre_nm.y, p.angle_rad)) {
                    set_err.get_or_insert(e);
                }
            }
            if fw.next_issue_cycle().is_some_and(|t| now >= t) {
                for a in fw.poll(now) {
                    match a {
                        CoreAction::Reg { addr, data } => c.push_reg(RegWrite { at_cycle: now, addr, data }),
                        CoreAction::Task(t) => c.push_task(t),
                    }
                }
            }
            c.step();
            while c.results().len() > seen {
                let (e, rec) = c.results()[seen];
                seen += 1;
                fw.on_result(e, rec)?;
            }
            let mut flow = Flow::Continue;
            for ev in fw.drain_events() {
                match ev {
                    RotationEvent::Pose(u) => trace.push(trace_point(&u, &truth)),
                    RotationEvent::Lost { cycle, reason } => {
                        lost.push(((cycle - t0) as f64 / CLOCK_HZ, reason.to_string()));
                        if stop_on_lost {
                            flow = Flow::Stop;
                        }
                    }
                    RotationEvent::Primed { .. } => {}
                }
            }
            if flow == Flow::Stop || fw.next_issue_cycle().is_none() && !fw.busy() {
                break 'run;
            }
        }
        if let Some(e) = set_err {
            return Err(e.into());
        }
        let wall = wall0.elapsed().as_secs_f64();
        let (err, xfsat) = (c.outputs().err, c.outputs().cnt_xfsat);
        let report = c.finish();
        stats.add(c, wall, &report);
        Ok(RunOut { trace, lost, stats: *fw.stats(), err, xfsat })
    })
}

/// Run the main rotation run and the rate sweep.
pub fn run(cfg: &RotateConfig) -> Result<RotateResult, ExpError> {
    cfg.validate()?;
    let mut stats = RunStats::default();
    let a = cfg.tracker.half_side_nm;
    let main = closed_loop(cfg, cfg.rate_dps, cfg.duration_s() * 1e3, cfg.seed, "rotate".into(), false, &mut stats)?;
    let summary = stats_of(&main.trace, a);

    let mut sweep: Vec<RateSweepPoint> = Vec::new();
    let mut best: Option<f64> = None;
    let mut failed: Option<f64> = None;
    for (k, &r) in cfg.sweep_dps.iter().enumerate() {
        let sp = sweep_run(cfg, r, cfg.seed.wrapping_add(1000 + k as u64), &mut stats)?;
        let ok = sp.tracked;
        sweep.push(sp);
        if ok {
            best = Some(r);
        } else {
            failed = Some(r);
            break;
        }
    }
    if let (Some(mut lo), Some(mut hi)) = (best, failed) {
        for k in 0..cfg.sweep_refine_steps {
            let r = 0.5 * (lo + hi);
            let sp = sweep_run(cfg, r, cfg.seed.wrapping_add(2000 + k as u64), &mut stats)?;
            if sp.tracked {
                lo = r;
            } else {
                hi = r;
            }
            sweep.push(sp);
        }
        best = Some(lo);
        failed = Some(hi);
    }
    sweep.sort_by(|a, b| a.rate_dps.total_cmp(&b.rate_dps));
    Ok(RotateResult {
        trace: main.trace,
        summary,
        lost: main.lost,
        achieved_rate_hz: main.stats.achieved_rate_hz().unwrap_or(f64::NAN),
        target_rate_hz: cfg.tracker.target_rate_hz(),
        overruns: main.stats.overruns,
        commits: main.stats.commits,
        core_err: main.err,
        core_xfsat: main.xfsat,
        sweep,
        max_tracked_dps: best,
        min_failed_dps: failed,
        stats,
    })
}

/// One sweep rate.
fn sweep_run(cfg: &RotateConfig, rate_dps: f64, seed: u64, stats: &mut RunStats) -> Result<RateSweepPoint, ExpError> {
    let out = closed_loop(cfg, rate_dps, cfg.sweep_ms, seed, format!("rotate-sweep-{rate_dps}"), true, stats)?;
    let s = stats_of(&out.trace, cfg.tracker.half_side_nm);
    let lost = out.lost.first().map(|(_, why)| why.clone());
    let range_mrad = cfg.tracker.rotation_range_deg.to_radians() * 1e3;
    let tracked = lost.is_none()
        && s.updates >= 3
        && s.angle_max_abs_mrad < range_mrad
        && s.pos_max_nm < cfg.tracker.tracking_range_nm;
    Ok(RateSweepPoint {
        rate_dps,
        updates: s.updates,
        lost,
        angle_max_abs_mrad: s.angle_max_abs_mrad,
        angle_rms_mrad: s.angle_rms_mrad,
        pos_max_nm: s.pos_max_nm,
        max_square_lag_deg: s.max_square_lag_deg,
        tracked,
    })
}
