//! Tracking at 1 kHz: a stationary ring and a constant-velocity ring tracked alternately (round robin), and a
//! velocity sweep that finds the highest velocity a single ring is still tracked at.
//!
//! **Main run.** Two default rings ([`sem_sim::RingPattern`]): one stationary, one moving at constant velocity
//! (default 25 um/s at 30 degrees) for `duration_ms` (default 400 ms). The firmware starts with both true
//! positions, tracks them alternately at the default 1 kHz pair rate (500 Hz per pattern) with the paper's
//! 100 us compute time, and every update is compared with the truth: for the moving ring, the true position at
//! the time its line crossed the centre (x from the x line, y from the y line; [`scan_firmware::PlannedLine::mid_cycle`]).
//! Reported: achieved update rate, noise (sample standard deviation, 1 sigma) and bias (mean minus truth) of
//! the stationary ring per axis, RMS and maximum error of the moving one.
//!
//! **Velocity sweep.** One ring alone (so 1 kHz per pattern), crossing `sweep_travel_nm` (default 12 um) of the
//! field through its centre at each velocity of the grid, or for at most `sweep_max_ms`. A velocity is
//! *tracked* if the pattern is never lost (see [`scan_firmware::cog`]: the +-0.6 um jump check is the limit
//! at 1 kHz: the pattern moves v * 1 ms between updates), at least 3 updates arrive, and every error stays
//! below the tracking range. The highest grid velocity below which everything is tracked is refined by
//! bisection towards the first failing one.

use nalgebra::{Point2, Vector2};
use scan_firmware::{Event, PositionUpdate, Tracker, TrackerConfig, CLOCK_HZ};
use scan_testbench::RunInfo;
use sem_sim::{PatternSpec, PlacedPattern, Pose, RingPattern, Sem, SemConfig};

use crate::rig::{calibration_of, mean_std, setting, with_core, ExpError, Flow, Loop, Preset, RunStats};

/// Settings of the tracking experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackConfig {
    /// SEM parameters; its patterns are replaced by the rings.
    pub sem: SemConfig,
    pub seed: u64,
    pub golden_only: bool,
    pub tracker: TrackerConfig,
    pub ring: RingPattern,
    /// Position of the stationary ring (nm). Default (0, -5000).
    pub stationary_nm: (f64, f64),
    /// Start of the moving ring (nm). Default (-5000, 0).
    pub moving_start_nm: (f64, f64),
    /// Speed of the moving ring (um/s). Default 25 (10 um in the default 400 ms).
    pub velocity_um_s: f64,
    /// Direction of motion (degrees from +x), main run and sweep. Default 30.
    pub direction_deg: f64,
    /// Length of the main run (ms). Default 400.
    pub duration_ms: f64,
    /// Velocities of the sweep (um/s), ascending; empty: no sweep.
    pub sweep_um_s: Vec<f64>,
    /// Bisection steps after the grid. Default 3.
    pub sweep_refine_steps: u32,
    /// Distance each sweep run covers (nm), centred on the field centre. Default 12000.
    pub sweep_travel_nm: f64,
    /// Longest sweep run (ms). Default 100.
    pub sweep_max_ms: f64,
    /// Move the patterns every this many cycles (default 4: 0.16 us, 0.2 nm at 1.2 mm/s).
    pub motion_every_cycles: u64,
    /// Position estimator (default: the refined one, SPEC section 14; `Cog` for the paper's CoG alone).
    pub estimator: crate::refine::Estimator,
}

impl TrackConfig {
    pub fn new(preset: Preset, seed: u64) -> TrackConfig {
        TrackConfig {
            sem: preset.config(),
            seed,
            golden_only: false,
            tracker: TrackerConfig::default(),
            ring: RingPattern::default(),
            stationary_nm: (0.0, -5000.0),
            moving_start_nm: (-5000.0, 0.0),
            velocity_um_s: 25.0,
            direction_deg: 30.0,
            duration_ms: 400.0,
            sweep_um_s: vec![100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0, 1000.0, 1200.0],
            sweep_refine_steps: 3,
            sweep_travel_nm: 12000.0,
            sweep_max_ms: 100.0,
            motion_every_cycles: 4,
            estimator: crate::refine::Estimator::default(),
        }
    }

    /// The tracker settings with the estimator's template for lines through `centre_nm` of `sem`.
    fn tracker_for(&self, sem: &Sem, centre_nm: Point2<f64>) -> Result<TrackerConfig, ExpError> {
        let mut t = self.tracker.clone();
        t.refine = match self.estimator {
            crate::refine::Estimator::Cog => None,
            crate::refine::Estimator::Refined => {
                Some(crate::refine::template_for(sem, &t, centre_nm, crate::refine::DEFAULT_CANDIDATES)?)
            }
        };
        Ok(t)
    }

    fn validate(&self) -> Result<(), ExpError> {
        if !(self.duration_ms.is_finite() && self.duration_ms > 0.0 && self.duration_ms <= 100_000.0) {
            return Err(setting("duration_ms", self.duration_ms, "> 0 ..= 100000 ms"));
        }
        if !(self.velocity_um_s.is_finite() && self.velocity_um_s.abs() <= 1e5) {
            return Err(setting("velocity_um_s", self.velocity_um_s, "-1e5 ..= 1e5 um/s"));
        }
        if !self.direction_deg.is_finite() {
            return Err(setting("direction_deg", self.direction_deg, "a finite angle in degrees"));
        }
        if self.sweep_um_s.iter().any(|v| !(v.is_finite() && *v > 0.0 && *v <= 1e5))
            || self.sweep_um_s.windows(2).any(|w| w[1] <= w[0])
        {
            return Err(setting(
                "sweep_um_s",
                format!("{:?}", self.sweep_um_s),
                "ascending velocities in (0, 1e5] um/s",
            ));
        }
        if self.sweep_refine_steps > 20 {
            return Err(setting("sweep_refine_steps", self.sweep_refine_steps, "0 ..= 20"));
        }
        if !(self.sweep_travel_nm.is_finite() && self.sweep_travel_nm > 0.0) {
            return Err(setting("sweep_travel_nm", self.sweep_travel_nm, "> 0 nm"));
        }
        if !(self.sweep_max_ms.is_finite() && self.sweep_max_ms > 0.0 && self.sweep_max_ms <= 100_000.0) {
            return Err(setting("sweep_max_ms", self.sweep_max_ms, "> 0 ..= 100000 ms"));
        }
        if !(1..=1000).contains(&self.motion_every_cycles) {
            return Err(setting("motion_every_cycles", self.motion_every_cycles, "1 ..= 1000"));
        }
        Ok(())
    }

    fn direction(&self) -> Vector2<f64> {
        let a = self.direction_deg.to_radians();
        Vector2::new(a.cos(), a.sin())
    }
}

/// One position update compared with the truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TracePoint {
    /// 0: stationary, 1: moving (main run); 0 in a sweep run.
    pub pattern: usize,
    /// Time the position became available (s from the run's start).
    pub t_s: f64,
    pub measured_nm: (f64, f64),
    /// True x at the x line's centre time, true y at the y line's.
    pub truth_nm: (f64, f64),
    /// measured - truth (nm).
    pub err_nm: (f64, f64),
    /// measured - true position at the time it became available (includes the lag behind a moving pattern).
    pub latency_err_nm: (f64, f64),
}

/// Statistics of one pattern's trace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceStats {
    pub updates: usize,
    /// Sample standard deviation of the error per axis (nm, 1 sigma).
    pub noise_nm: (f64, f64),
    /// Mean error per axis (nm).
    pub bias_nm: (f64, f64),
    /// RMS error per axis (nm).
    pub rms_nm: (f64, f64),
    /// Largest |error| over both axes (nm).
    pub max_abs_nm: f64,
    /// Rate of this pattern's updates (Hz).
    pub rate_hz: f64,
}

/// One velocity of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepPoint {
    pub velocity_um_s: f64,
    pub updates: usize,
    pub lost: Option<String>,
    /// Largest |error| per axis over the run (nm).
    pub max_err_nm: f64,
    pub rms_err_nm: (f64, f64),
    pub tracked: bool,
}

/// Results of the tracking experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackResult {
    pub trace: Vec<TracePoint>,
    pub stationary: TraceStats,
    pub moving: TraceStats,
    /// Lost events of the main run (pattern, time s, reason).
    pub lost: Vec<(usize, f64, String)>,
    /// Achieved pair (update) rate of the main run, all patterns (Hz), and the target.
    pub achieved_rate_hz: f64,
    pub target_rate_hz: f64,
    /// Pairs issued late (target period not kept) in the main run.
    pub overruns: u64,
    pub sweep: Vec<SweepPoint>,
    /// Highest velocity tracked in the sweep (um/s), None if none was (or no sweep).
    pub max_tracked_um_s: Option<f64>,
    /// Lowest velocity that failed (um/s), None if all tracked.
    pub min_failed_um_s: Option<f64>,
    pub stats: RunStats,
}

struct Mover {
    id: sem_sim::PatternId,
    start: Point2<f64>,
    vel_nm_per_cycle: Vector2<f64>,
    t0: u64,
}

impl Mover {
    fn at(&self, cycle: u64) -> Point2<f64> {
        self.start + self.vel_nm_per_cycle * (cycle.saturating_sub(self.t0)) as f64
    }
}

fn trace_point(u: &PositionUpdate, pattern: usize, truth: &dyn Fn(u64) -> Point2<f64>, t0: u64) -> TracePoint {
    let tx = truth(u.lines[0].line.mid_cycle).x;
    let ty = truth(u.lines[1].line.mid_cycle).y;
    let now = truth(u.available_cycle);
    let m = u.position_nm;
    TracePoint {
        pattern,
        t_s: (u.available_cycle - t0) as f64 / CLOCK_HZ,
        measured_nm: (m.x, m.y),
        truth_nm: (tx, ty),
        err_nm: (m.x - tx, m.y - ty),
        latency_err_nm: (m.x - now.x, m.y - now.y),
    }
}

fn stats_of(points: &[&TracePoint]) -> TraceStats {
    let ex: Vec<f64> = points.iter().map(|p| p.err_nm.0).collect();
    let ey: Vec<f64> = points.iter().map(|p| p.err_nm.1).collect();
    let (bx, sx) = mean_std(&ex);
    let (by, sy) = mean_std(&ey);
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
    let max_abs = ex.iter().chain(&ey).fold(0.0f64, |a, b| a.max(b.abs()));
    let rate = if points.len() >= 2 {
        (points.len() - 1) as f64 / (points[points.len() - 1].t_s - points[0].t_s)
    } else {
        f64::NAN
    };
    TraceStats {
        updates: points.len(),
        noise_nm: (sx, sy),
        bias_nm: (bx, by),
        rms_nm: (rms(&ex), rms(&ey)),
        max_abs_nm: max_abs,
        rate_hz: rate,
    }
}

fn sem_with(cfg: &TrackConfig, at: &[(f64, f64)], seed: u64) -> Result<Sem, ExpError> {
    let mut sc = cfg.sem.clone();
    sc.patterns = at
        .iter()
        .map(|&(x, y)| PlacedPattern { spec: PatternSpec::Ring(cfg.ring), pose: Pose::new(x, y, 0.0) })
        .collect();
    Ok(Sem::new(sc, seed)?)
}

/// Run the main tracking run and the sweep.
/// Clock cycles per simulated millisecond (progress is reported in ms).
const CYCLES_PER_MS: u64 = (CLOCK_HZ / 1000.0) as u64;

pub fn run(cfg: &TrackConfig) -> Result<TrackResult, ExpError> {
    cfg.validate()?;
    let mut stats = RunStats::default();
    let sem = sem_with(cfg, &[cfg.stationary_nm, cfg.moving_start_nm], cfg.seed)?;
    let cal = calibration_of(&sem);
    let tcfg = cfg.tracker_for(&sem, Point2::new(cfg.stationary_nm.0, cfg.stationary_nm.1))?;
    let fw = Tracker::new(tcfg.clone(), cal, sem.total_lag_samples())?;
    let v_nm_per_cycle = cfg.direction() * (cfg.velocity_um_s * 1e3 / CLOCK_HZ);
    let info = RunInfo {
        name: "track".into(),
        seed: cfg.seed,
        replay: format!("cargo run --release -p scangen -- track --seed {} (same options)", cfg.seed),
    };
    let stationary = Point2::new(cfg.stationary_nm.0, cfg.stationary_nm.1);
    let every = cfg.motion_every_cycles;
    let (trace, lost, rate, overruns) = with_core(sem, cfg.golden_only, info, |c| {
        if let Some(t) = &tcfg.refine {
            crate::refine::program(c, &t.config)?;
        }
        let t0 = c.cycle();
        let mover = Mover {
            id: sem_sim::PatternId(1),
            start: Point2::new(cfg.moving_start_nm.0, cfg.moving_start_nm.1),
            vel_nm_per_cycle: v_nm_per_cycle,
            t0,
        };
        let mut lp = Loop::new(fw, c);
        let ps = lp.fw.add_pattern(stationary)?;
        let pm = lp.fw.add_pattern(mover.start)?;
        let until = t0 + (cfg.duration_ms * 1e-3 * CLOCK_HZ) as u64;
        crate::progress::begin("main run (simulated ms)", (until - t0) / CYCLES_PER_MS);
        let mut trace = Vec::new();
        let mut lost = Vec::new();
        let mut set_err: Option<sem_sim::ConfigError> = None;
        lp.run(
            c,
            until,
            &mut |sem, now| {
                if (now - t0) % CYCLES_PER_MS == 0 {
                    crate::progress::advance((now - t0) / CYCLES_PER_MS);
                }
                if now % every == 0 {
                    let p = mover.at(now);
                    if let Err(e) = sem.set_pattern_position(mover.id, p.x, p.y) {
                        set_err.get_or_insert(e);
                    }
                }
            },
            &mut |_, ev, _| {
                match ev {
                    Event::Position(u) => {
                        let (k, truth): (usize, Box<dyn Fn(u64) -> Point2<f64>>) = if u.pattern == ps {
                            (0, Box::new(|_| stationary))
                        } else {
                            (1, Box::new(|t| mover.at(t)))
                        };
                        trace.push(trace_point(&u, k, &*truth, t0));
                    }
                    Event::Lost { pattern, cycle, reason } => {
                        lost.push(((pattern == pm) as usize, (cycle - t0) as f64 / CLOCK_HZ, reason.to_string()));
                    }
                    Event::Primed { .. } => {}
                }
                Flow::Continue
            },
        )?;
        if let Some(e) = set_err {
            return Err(e.into());
        }
        let s = *lp.fw.stats();
        let wall = lp.wall_s();
        let report = c.finish();
        stats.add(c, wall, &report);
        Ok((trace, lost, s.achieved_rate_hz().unwrap_or(f64::NAN), s.overruns))
    })?;
    let st: Vec<&TracePoint> = trace.iter().filter(|p| p.pattern == 0).collect();
    let mv: Vec<&TracePoint> = trace.iter().filter(|p| p.pattern == 1).collect();
    let (stationary_stats, moving_stats) = (stats_of(&st), stats_of(&mv));

    // Velocity sweep.
    let mut sweep: Vec<SweepPoint> = Vec::new();
    let mut best: Option<f64> = None;
    let mut failed: Option<f64> = None;
    for (k, &v) in cfg.sweep_um_s.iter().enumerate() {
        let sp = sweep_run(cfg, v, cfg.seed.wrapping_add(1000 + k as u64), &mut stats)?;
        let ok = sp.tracked;
        sweep.push(sp);
        if ok {
            best = Some(v);
        } else {
            failed = Some(v);
            break;
        }
    }
    if let (Some(mut lo), Some(mut hi)) = (best, failed) {
        for k in 0..cfg.sweep_refine_steps {
            let v = 0.5 * (lo + hi);
            let sp = sweep_run(cfg, v, cfg.seed.wrapping_add(2000 + k as u64), &mut stats)?;
            if sp.tracked {
                lo = v;
            } else {
                hi = v;
            }
            sweep.push(sp);
        }
        best = Some(lo);
        failed = Some(hi);
    }
    sweep.sort_by(|a, b| a.velocity_um_s.total_cmp(&b.velocity_um_s));
    Ok(TrackResult {
        trace,
        stationary: stationary_stats,
        moving: moving_stats,
        lost,
        achieved_rate_hz: rate,
        target_rate_hz: cfg.tracker.target_rate_hz(),
        overruns,
        sweep,
        max_tracked_um_s: best,
        min_failed_um_s: failed,
        stats,
    })
}

/// One sweep velocity: a single ring crossing the field.
fn sweep_run(cfg: &TrackConfig, v_um_s: f64, seed: u64, stats: &mut RunStats) -> Result<SweepPoint, ExpError> {
    let dir = cfg.direction();
    let start = Point2::origin() - dir * (cfg.sweep_travel_nm / 2.0);
    let sem = sem_with(cfg, &[(start.x, start.y)], seed)?;
    let cal = calibration_of(&sem);
    let tcfg = cfg.tracker_for(&sem, start)?;
    let fw = Tracker::new(tcfg.clone(), cal, sem.total_lag_samples())?;
    let ms = (cfg.sweep_travel_nm / (v_um_s * 1e3) * 1e3).min(cfg.sweep_max_ms);
    let info = RunInfo {
        name: format!("track-sweep-{v_um_s}"),
        seed,
        replay: format!(
            "cargo run --release -p scangen -- track --seed {} (same options; sweep at {v_um_s} um/s)",
            cfg.seed
        ),
    };
    let every = cfg.motion_every_cycles;
    let range = cfg.tracker.tracking_range_nm;
    with_core(sem, cfg.golden_only, info, |c| {
        if let Some(t) = &tcfg.refine {
            crate::refine::program(c, &t.config)?;
        }
        let t0 = c.cycle();
        let mover = Mover { id: sem_sim::PatternId(0), start, vel_nm_per_cycle: dir * (v_um_s * 1e3 / CLOCK_HZ), t0 };
        let mut lp = Loop::new(fw, c);
        lp.fw.add_pattern(start)?;
        let until = t0 + (ms * 1e-3 * CLOCK_HZ) as u64;
        crate::progress::begin(&format!("sweep {v_um_s:.0} um/s (simulated ms)"), (until - t0) / CYCLES_PER_MS);
        let mut pts: Vec<TracePoint> = Vec::new();
        let mut lost: Option<String> = None;
        lp.run(
            c,
            until,
            &mut |sem, now| {
                if (now - t0) % CYCLES_PER_MS == 0 {
                    crate::progress::advance((now - t0) / CYCLES_PER_MS);
                }
                if now % every == 0 {
                    let p = mover.at(now);
                    let _ = sem.set_pattern_position(mover.id, p.x, p.y);
                }
            },
            &mut |_, ev, _| match ev {
                Event::Position(u) => {
                    pts.push(trace_point(&u, 0, &|t| mover.at(t), t0));
                    Flow::Continue
                }
                Event::Lost { reason, .. } => {
                    lost = Some(reason.to_string());
                    Flow::Stop
                }
                Event::Primed { .. } => Flow::Continue,
            },
        )?;
        let wall = lp.wall_s();
        let report = c.finish();
        stats.add(c, wall, &report);
        let refs: Vec<&TracePoint> = pts.iter().collect();
        let s = stats_of(&refs);
        let max_err = if pts.is_empty() { f64::NAN } else { s.max_abs_nm };
        let tracked = lost.is_none() && pts.len() >= 3 && max_err < range;
        Ok(SweepPoint {
            velocity_um_s: v_um_s,
            updates: pts.len(),
            lost,
            max_err_nm: max_err,
            rms_err_nm: s.rms_nm,
            tracked,
        })
    })
}
