//! The paper's Fig. 4: measurement error of a line-scan pair over scan offsets from an irregular particle's
//! centre.
//!
//! The specimen holds only the particle of Fig. 3 ([`sem_sim::ParticlePattern`], ~2 um, with its shape
//! deviation towards -y). For every offset `(ox, oy)` of a square grid (default 21 x 21, 100 nm apart, i.e.
//! +-1 um) the firmware is told the pattern is at `centre + offset` and runs its usual sequence there: a priming
//! pair (thresholds from its pmin/pmax) and the measured pair, both centred on `centre + offset`, through the
//! core and the SEM. The error is the measured position minus the particle's true centre (its pose). The
//! tracker's jump check is widened to half the line length for this map (so every offset is measured: in
//! tracking, measurements beyond +-0.6 um would be rejected), the other lost checks stay on.
//!
//! Each offset is measured at least `repeats` times (default 4; the lines are put back on the offset before each
//! pair with [`Tracker::place`], the thresholds carried over from the previous pair at the same offset) and the
//! errors are averaged, so that the map shows the systematic error rather than the noise of one pair. The
//! paper's map is of the CoG's systematic error, so by default the pairs go on until the standard error of
//! the mean (sample standard deviation / sqrt(n)) is at most `target_stderr_nm` on both axes, or
//! `max_repeats` pairs were measured (the point is then flagged: its standard error is reported as measured).
//! Each point reports its mean, its one-pair noise, its standard error and its pair count.
//!
//! # Parallel and reproducible
//! Every offset is its own co-simulation run: a fresh SEM seeded from (`seed`, offset index) by
//! [`offset_seed`], a fresh core (RTL in lockstep, or the golden model) and a fresh tracker. So a point depends
//! only on the seed and its offset, never on which worker ran it or in which order: the offsets are shared
//! out to `threads` workers (`std::thread::scope`, each with its own core pair in the single-thread lockstep),
//! and the map is identical for any thread count (tested).
//!
//! The summary is the largest error inside the +-`box_nm` square (default 600 nm, the paper: < 50 nm), against
//! two references: the particle's pose (the centre of its nominal circle, the simulation's ground truth), and
//! its area centroid (the centre an image-based measurement of the irregular outline would give; with the
//! default 200 nm bulge towards -y it lies 47 nm below the pose).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use nalgebra::Point2;
use scan_firmware::{Event, Tracker, TrackerConfig};
use scan_testbench::{Mode, RunInfo};
use sem_sim::{ParticlePattern, PatternSpec, PlacedPattern, Pose, Sem, SemConfig};

use crate::refine::Estimator;
use crate::rig::{
    calibration_of, lockstep_mode, mean_std, setting, with_core_in, ExpError, Flow, Loop, Preset, RunStats,
};

/// Default bound on the standard error of each point's mean, per axis (nm): see [`ErrmapConfig::new`].
pub const DEFAULT_TARGET_STDERR_NM: f64 = 8.0;
/// The map's CoG threshold fraction, T = pmin + alpha (pmax - pmin) (the tracker's default is 0.25).
///
/// On the realistic detector (`et`) the darkest pixel of a line lies far below the background (the noise is
/// 2.6 x the ideal detector's) and the edge contrast is lower, so at alpha = 0.25 the threshold sits on the
/// background: background pixels enter the CoG and pull it towards the line's centre. Measured (`scangen
/// errmap --golden-only --grid 3 --step-nm 600 --repeats 400 --target-stderr-nm 0 --alpha A`, seed 1, standard
/// errors 1.2-2.7 nm): the x error at offset (+-600, 0), where the particle is symmetric, is +36.1 / -38.9 nm at
/// alpha 0.25, +12.5 / -14.1 at 0.3 and +2.4 / -2.5 at 0.35; the largest error at the nine points 67.1, 50.5 and
/// 49.3 nm (at (-600, -600) nm, towards the bulge), the one-pair noise 24-40, 27-45, 33-55 nm. 0.35 is the
/// smallest of these fractions at which the centre pull is gone, as the paper's threshold intends.
pub const ERRMAP_ALPHA: f64 = 0.35;

/// Default largest number of measured pairs per offset with the adaptive count.
pub const DEFAULT_MAX_REPEATS: usize = 100;

/// Settings of the error map.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrmapConfig {
    /// SEM parameters; its patterns are replaced by the particle.
    pub sem: SemConfig,
    pub seed: u64,
    /// Golden model alone instead of the RTL in lockstep.
    pub golden_only: bool,
    pub tracker: TrackerConfig,
    pub particle: ParticlePattern,
    /// True centre of the particle (nm).
    pub centre_nm: (f64, f64),
    /// Grid points per axis (odd, 1 ..= 101). Default 21.
    pub grid: usize,
    /// Grid step (nm). Default 100.
    pub step_nm: f64,
    /// Half-width of the square the summary's maximum is taken over (nm). Default 600.
    pub box_nm: f64,
    /// Measured pairs per offset, averaged: exactly this many without `target_stderr_nm`, at least this many
    /// with it (1 ..= 1000). Default 4.
    pub repeats: usize,
    /// Adaptive count: go on measuring an offset until the standard error of its mean is <= this on both axes
    /// (nm, > 0), or `max_repeats` pairs. None: exactly `repeats` pairs. Default
    /// Some([`DEFAULT_TARGET_STDERR_NM`]).
    pub target_stderr_nm: Option<f64>,
    /// Largest pair count per offset with the adaptive count (`repeats` ..= 10000). Default
    /// [`DEFAULT_MAX_REPEATS`].
    pub max_repeats: usize,
    /// The position estimator: the paper's thresholded CoG (default: the map is of its systematic error) or
    /// the refinement stage with the particle's template (the CoG for capture and fallback).
    pub estimator: Estimator,
    /// Worker threads, each running whole offsets on its own core (0: one per hardware thread). The map does
    /// not depend on it.
    pub threads: usize,
}

impl ErrmapConfig {
    /// Defaults for `preset` and `seed`: default particle at the field centre, 21 x 21 grid of 100 nm, default
    /// tracker with the jump check widened to half the line length, the CoG, adaptive pair counts.
    ///
    /// The standard-error bound: on the default `et` detector one CoG pair's noise at the offsets inside
    /// +-0.6 um is 33-55 nm per axis at the map's alpha ([`ERRMAP_ALPHA`]), so 4 pairs leave 16-27 nm of noise
    /// on each mean, which alone lifts the map's maximum by some 2-3 standard errors over the 169 points inside.
    /// The bound trades that lift against the run time: 5 nm took 49 711 pairs (113 per offset, 79 of the 441
    /// capped at 200; max inside 55.3 nm) and 247 s on two cores golden-only (`scangen errmap --golden-only
    /// --target-stderr-nm 5 --max-repeats 200`, seed 1, shared machine); the default 8 nm takes about 40 %
    /// of that. The systematic part alone, at the worst point (-600, -600) nm: 49.3 +- 1.7 nm (400 pairs).
    pub fn new(preset: Preset, seed: u64) -> ErrmapConfig {
        let t = TrackerConfig::default();
        ErrmapConfig {
            sem: preset.config(),
            seed,
            golden_only: false,
            tracker: ErrmapConfig::map_tracker(t),
            particle: ParticlePattern::default(),
            centre_nm: (0.0, 0.0),
            grid: 21,
            step_nm: 100.0,
            box_nm: 600.0,
            repeats: 4,
            target_stderr_nm: Some(DEFAULT_TARGET_STDERR_NM),
            max_repeats: DEFAULT_MAX_REPEATS,
            estimator: Estimator::Cog,
            threads: 0,
        }
    }

    /// The tracker settings of the map from `t`: the jump check widened to half the line length, the
    /// threshold fraction [`ERRMAP_ALPHA`], and the pairs back to back (period = the shortest the lines and the
    /// compute time allow; the period only adds idle time between pairs, the map's pairs are independent).
    pub fn map_tracker(t: TrackerConfig) -> TrackerConfig {
        let mut t = TrackerConfig { tracking_range_nm: t.line_length_nm / 2.0, alpha: ERRMAP_ALPHA, ..t };
        t.update_period_cycles = t.min_update_cycles();
        t
    }

    fn validate(&self) -> Result<(), ExpError> {
        if !(1..=101).contains(&self.grid) || self.grid.is_multiple_of(2) {
            return Err(setting("grid", self.grid, "an odd number in 1 ..= 101"));
        }
        if !(self.step_nm.is_finite() && self.step_nm > 0.0 && self.step_nm <= 1000.0) {
            return Err(setting("step_nm", self.step_nm, "> 0 ..= 1000 nm"));
        }
        if !(1..=1000).contains(&self.repeats) {
            return Err(setting("repeats", self.repeats, "1 ..= 1000"));
        }
        if !(self.box_nm.is_finite() && self.box_nm >= 0.0) {
            return Err(setting("box_nm", self.box_nm, ">= 0 nm"));
        }
        if let Some(b) = self.target_stderr_nm {
            if !(b.is_finite() && b > 0.0) {
                return Err(setting("target_stderr_nm", b, "> 0 nm (finite), or none for a fixed count"));
            }
            if !(self.repeats..=10_000).contains(&self.max_repeats) {
                return Err(setting("max_repeats", self.max_repeats, format!("{} (repeats) ..= 10000", self.repeats)));
            }
        }
        if self.threads > 256 {
            return Err(setting("threads", self.threads, "0 (one per hardware thread) ..= 256"));
        }
        Ok(())
    }

    /// The worker count `threads` gives on this machine, at most one per offset.
    pub fn worker_count(&self) -> usize {
        let n =
            if self.threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { self.threads };
        n.clamp(1, self.grid * self.grid)
    }

    /// Offsets along one axis (nm), ascending, centred on 0.
    pub fn offsets(&self) -> Vec<f64> {
        let h = (self.grid / 2) as i64;
        (-h..=h).map(|k| k as f64 * self.step_nm).collect()
    }
}

/// One grid point.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrPoint {
    /// Offset of the line pair's centre from the true centre (nm).
    pub off_x_nm: f64,
    pub off_y_nm: f64,
    /// Mean measured position (nm), `None` if the pattern was lost at this offset (in any repeat).
    pub measured_nm: Option<(f64, f64)>,
    /// Mean measured minus true centre (pose) (nm); NaN if lost.
    pub err_x_nm: f64,
    pub err_y_nm: f64,
    /// |mean error| (nm) against the pose; NaN if lost.
    pub err_nm: f64,
    /// |mean error| (nm) against the area centroid; NaN if lost.
    pub err_centroid_nm: f64,
    /// Standard deviation of one pair's measurement over the repeats (x, y; nm; NaN for one repeat).
    pub noise_nm: (f64, f64),
    /// Standard error of the mean, noise / sqrt(pairs) (x, y; nm; NaN for one repeat or lost).
    pub stderr_nm: (f64, f64),
    /// Measured pairs averaged (those before a loss are not averaged).
    pub pairs: usize,
    /// The adaptive count stopped at `max_repeats` with the standard error still above the bound.
    pub capped: bool,
    /// Why it was lost.
    pub lost: Option<String>,
}

impl ErrPoint {
    pub fn inside(&self, box_nm: f64) -> bool {
        self.off_x_nm.abs() <= box_nm + 1e-9 && self.off_y_nm.abs() <= box_nm + 1e-9
    }
}

/// The map and its summary.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrmapResult {
    /// Row-major: y offset outer (ascending), x offset inner (ascending).
    pub points: Vec<ErrPoint>,
    pub offsets_nm: Vec<f64>,
    pub box_nm: f64,
    /// Largest |error| inside the box (against the pose), and its offset (NaN if none measured).
    pub max_err_inside_nm: f64,
    /// Largest |error| inside the box against the area centroid.
    pub max_err_centroid_inside_nm: f64,
    /// The area centroid of the particle (nm, SEM frame).
    pub centroid_nm: (f64, f64),
    /// RMS over the measured points inside the box of the single-pair noise (x, y; nm).
    pub noise_inside_nm: (f64, f64),
    /// Largest standard error of a mean inside the box (x, y; nm).
    pub max_stderr_inside_nm: (f64, f64),
    /// Measured pairs over the whole map, and the points whose adaptive count hit `max_repeats`.
    pub pairs_total: usize,
    pub capped_points: usize,
    pub repeats: usize,
    /// Worker threads used, and the run's elapsed wall time (s; the `stats` wall time is the sum over the
    /// offsets' runs).
    pub threads: usize,
    pub elapsed_s: f64,
    pub worst_inside: (f64, f64),
    pub rms_err_inside_nm: f64,
    /// Error (x, y) and |error| at zero offset (NaN if lost).
    pub err_at_centre_nm: (f64, f64, f64),
    pub lost_inside: usize,
    pub lost_total: usize,
    /// Largest |error| over the whole grid (measured points).
    pub max_err_nm: f64,
    pub line_length_nm: f64,
    pub pixel_nm: f64,
    pub stats: RunStats,
}

/// The SEM seed of offset `index` (row-major grid index) for the map's `seed`: SplitMix64's finaliser of the
/// pair, so that neighbouring offsets and seeds get unrelated noise.
pub fn offset_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (index as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Run the error map.
pub fn run(cfg: &ErrmapConfig) -> Result<ErrmapResult, ExpError> {
    cfg.validate()?;
    let t_start = std::time::Instant::now();
    let mut sc = cfg.sem.clone();
    sc.patterns = vec![PlacedPattern {
        spec: PatternSpec::Particle(cfg.particle),
        pose: Pose::new(cfg.centre_nm.0, cfg.centre_nm.1, 0.0),
    }];
    // Settings the runs share: checked once here (a bad tracker setting is an error before any work).
    let sem0 = Sem::new(sc.clone(), cfg.seed)?;
    let tcfg = match cfg.estimator {
        Estimator::Cog => cfg.tracker.clone(),
        Estimator::Refined => {
            let mut t = cfg.tracker.clone();
            let centre = Point2::new(cfg.centre_nm.0, cfg.centre_nm.1);
            t.refine = Some(crate::refine::template_for(&sem0, &t, centre, crate::refine::DEFAULT_CANDIDATES)?);
            t
        }
    };
    Tracker::new(tcfg.clone(), calibration_of(&sem0), sem0.total_lag_samples())?;
    let pixel_nm = cfg.tracker.line_length_nm / cfg.tracker.pixels as f64;
    let offsets = cfg.offsets();
    let centre = Point2::new(cfg.centre_nm.0, cfg.centre_nm.1);
    let (cx, cy) = particle_area_centroid(&cfg.particle);
    let centroid = centre + nalgebra::Vector2::new(cx, cy);
    let n = offsets.len() * offsets.len();
    let workers = cfg.worker_count();
    crate::progress::begin("offsets", n as u64);
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let mut slots: Vec<Option<(ErrPoint, RunStats)>> = (0..n).map(|_| None).collect();
    let mut first_err: Option<(usize, ExpError)> = None;
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::channel();
        for _ in 0..workers {
            let tx = tx.clone();
            let (next, stop, sc, tcfg, offsets) = (&next, &stop, &sc, &tcfg, &offsets);
            scope.spawn(move || loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                if k >= n || stop.load(Ordering::Relaxed) {
                    break;
                }
                let off = (offsets[k % offsets.len()], offsets[k / offsets.len()]);
                let r = measure_offset(cfg, sc, tcfg, k, off, centroid, workers > 1);
                if r.is_err() {
                    stop.store(true, Ordering::Relaxed);
                }
                if tx.send((k, r)).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        let mut done = 0u64;
        for (k, r) in rx {
            match r {
                Ok(v) => slots[k] = Some(v),
                Err(e) => {
                    if first_err.as_ref().is_none_or(|(j, _)| k < *j) {
                        first_err = Some((k, e));
                    }
                }
            }
            done += 1;
            crate::progress::advance(done);
        }
    });
    if let Some((_, e)) = first_err {
        return Err(e);
    }
    let mut stats = RunStats::default();
    let mut points = Vec::with_capacity(n);
    for slot in slots {
        let (p, st) = slot.expect("every offset measured when no worker failed");
        merge_stats(&mut stats, &st);
        points.push(p);
    }
    let mut r = summarise(cfg, points, pixel_nm, (centroid.x, centroid.y), stats);
    r.threads = workers;
    r.elapsed_s = t_start.elapsed().as_secs_f64();
    Ok(r)
}

fn merge_stats(into: &mut RunStats, s: &RunStats) {
    into.lockstep = s.lockstep;
    into.runs += s.runs;
    into.cycles += s.cycles;
    into.wall_s += s.wall_s;
    into.cycles_per_s = if into.wall_s > 0.0 { into.cycles as f64 / into.wall_s } else { 0.0 };
    into.mismatching_cycles += s.mismatching_cycles;
    if into.first_mismatch.is_none() {
        into.first_mismatch.clone_from(&s.first_mismatch);
    }
    into.clipped_samples += s.clipped_samples;
}

/// One offset, its own SEM (seed [`offset_seed`]), core and tracker: a priming pair, then the measured pairs.
fn measure_offset(
    cfg: &ErrmapConfig,
    sc: &SemConfig,
    tcfg: &TrackerConfig,
    k: usize,
    (ox, oy): (f64, f64),
    centroid: Point2<f64>,
    single_thread: bool,
) -> Result<(ErrPoint, RunStats), ExpError> {
    let seed = offset_seed(cfg.seed, k);
    let sem = Sem::new(sc.clone(), seed)?;
    let cal = calibration_of(&sem);
    let delay = sem.total_lag_samples();
    let info = RunInfo {
        name: format!("errmap offset ({ox}, {oy}) nm"),
        seed,
        replay: format!(
            "cargo run --release -p scangen -- errmap --seed {} (same options; offset index {k}, SEM seed {seed})",
            cfg.seed
        ),
    };
    let centre = Point2::new(cfg.centre_nm.0, cfg.centre_nm.1);
    let max_pairs = if cfg.target_stderr_nm.is_some() { cfg.max_repeats } else { cfg.repeats };
    let mode = if single_thread { Mode::Single } else { lockstep_mode() };
    with_core_in(sem, cfg.golden_only, mode, info, |c| {
        if let Some(t) = &tcfg.refine {
            crate::refine::program(c, &t.config)?;
        }
        let fw = Tracker::new(tcfg.clone(), cal, delay)?;
        let mut lp = Loop::new(fw, c);
        let at = centre + nalgebra::Vector2::new(ox, oy);
        let p = lp.fw.add_pattern(at)?;
        let guard = 4 * cfg.tracker.update_period_cycles.max(cfg.tracker.min_update_cycles()) + 100_000;
        let (mut xs, mut ys): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
        let mut lost: Option<String> = None;
        let enough = |xs: &[f64], ys: &[f64]| {
            if xs.len() < cfg.repeats {
                return false;
            }
            match cfg.target_stderr_nm {
                None => true,
                Some(b) => {
                    let n = (xs.len() as f64).sqrt();
                    xs.len() >= 2 && mean_std(xs).1 / n <= b && mean_std(ys).1 / n <= b
                }
            }
        };
        while !enough(&xs, &ys) && xs.len() < max_pairs && lost.is_none() {
            lp.fw.place(p, at)?;
            let mut out: Option<Result<Point2<f64>, String>> = None;
            let until = c.cycle() + guard;
            lp.run(c, until, &mut |_, _| {}, &mut |_, ev, _| match ev {
                Event::Primed { .. } => Flow::Continue,
                Event::Position(u) => {
                    out = Some(Ok(u.position_nm));
                    Flow::Stop
                }
                Event::Lost { reason, .. } => {
                    out = Some(Err(reason.to_string()));
                    Flow::Stop
                }
            })?;
            match out {
                Some(Ok(m)) => {
                    xs.push(m.x);
                    ys.push(m.y);
                }
                Some(Err(why)) => lost = Some(why),
                None => {
                    return Err(setting("tracker", "no result", format!("an event within {guard} cycles of each pair")))
                }
            }
        }
        let pt = if lost.is_none() {
            let (mx, sx) = mean_std(&xs);
            let (my, sy) = mean_std(&ys);
            let m = Point2::new(mx, my);
            let e = m - centre;
            let rn = (xs.len() as f64).sqrt();
            ErrPoint {
                off_x_nm: ox,
                off_y_nm: oy,
                measured_nm: Some((m.x, m.y)),
                err_x_nm: e.x,
                err_y_nm: e.y,
                err_nm: e.norm(),
                err_centroid_nm: (m - centroid).norm(),
                noise_nm: (sx, sy),
                stderr_nm: (sx / rn, sy / rn),
                pairs: xs.len(),
                capped: !enough(&xs, &ys),
                lost: None,
            }
        } else {
            ErrPoint {
                off_x_nm: ox,
                off_y_nm: oy,
                measured_nm: None,
                err_x_nm: f64::NAN,
                err_y_nm: f64::NAN,
                err_nm: f64::NAN,
                err_centroid_nm: f64::NAN,
                noise_nm: (f64::NAN, f64::NAN),
                stderr_nm: (f64::NAN, f64::NAN),
                pairs: xs.len(),
                capped: false,
                lost,
            }
        };
        let wall = lp.wall_s();
        let report = c.finish();
        let mut stats = RunStats::default();
        stats.add(c, wall, &report);
        Ok((pt, stats))
    })
}

/// Area centroid of the particle's outline R(theta) = R0 + A q(theta)^2 relative to its pose (pattern at
/// angle 0): (2/3) int R^3 (cos, sin) dtheta / int R^2 dtheta, numerically over 7200 steps.
pub fn particle_area_centroid(p: &ParticlePattern) -> (f64, f64) {
    let r0 = 0.5 * p.diameter_nm;
    let cw = p.deviation_half_width_rad.cos();
    let steps = 7200;
    let (mut a2, mut mx, mut my) = (0.0, 0.0, 0.0);
    for k in 0..steps {
        let th = (k as f64 + 0.5) / steps as f64 * std::f64::consts::TAU;
        let q = (((th - p.deviation_direction_rad).cos() - cw) / (1.0 - cw)).max(0.0);
        let r = r0 + p.deviation_nm * q * q;
        a2 += r * r;
        mx += r * r * r * th.cos();
        my += r * r * r * th.sin();
    }
    (2.0 / 3.0 * mx / a2, 2.0 / 3.0 * my / a2)
}

fn summarise(
    cfg: &ErrmapConfig,
    points: Vec<ErrPoint>,
    pixel_nm: f64,
    centroid_nm: (f64, f64),
    stats: RunStats,
) -> ErrmapResult {
    let inside: Vec<&ErrPoint> = points.iter().filter(|p| p.inside(cfg.box_nm)).collect();
    let measured_inside: Vec<&&ErrPoint> = inside.iter().filter(|p| p.lost.is_none()).collect();
    let (mut max_in, mut worst) = (f64::NAN, (f64::NAN, f64::NAN));
    for p in &measured_inside {
        if max_in.is_nan() || p.err_nm > max_in {
            max_in = p.err_nm;
            worst = (p.off_x_nm, p.off_y_nm);
        }
    }
    let max_c = measured_inside.iter().map(|p| p.err_centroid_nm).fold(f64::NAN, f64::max);
    let rms_of = |f: &dyn Fn(&ErrPoint) -> f64| {
        let v: Vec<f64> = measured_inside.iter().map(|p| f(p)).filter(|v| v.is_finite()).collect();
        if v.is_empty() {
            f64::NAN
        } else {
            (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
        }
    };
    let noise_inside_nm = (rms_of(&|p| p.noise_nm.0), rms_of(&|p| p.noise_nm.1));
    let max_of = |f: &dyn Fn(&ErrPoint) -> f64| measured_inside.iter().map(|p| f(p)).fold(f64::NAN, f64::max);
    let max_stderr_inside_nm = (max_of(&|p| p.stderr_nm.0), max_of(&|p| p.stderr_nm.1));
    let rms = if measured_inside.is_empty() {
        f64::NAN
    } else {
        (measured_inside.iter().map(|p| p.err_nm * p.err_nm).sum::<f64>() / measured_inside.len() as f64).sqrt()
    };
    let centre = points.iter().find(|p| p.off_x_nm == 0.0 && p.off_y_nm == 0.0);
    let err_at_centre_nm = centre.map(|p| (p.err_x_nm, p.err_y_nm, p.err_nm)).unwrap_or((f64::NAN, f64::NAN, f64::NAN));
    let max_err_nm = points.iter().filter(|p| p.lost.is_none()).map(|p| p.err_nm).fold(f64::NAN, f64::max);
    ErrmapResult {
        lost_inside: inside.len() - measured_inside.len(),
        lost_total: points.iter().filter(|p| p.lost.is_some()).count(),
        offsets_nm: cfg.offsets(),
        box_nm: cfg.box_nm,
        max_err_inside_nm: max_in,
        max_err_centroid_inside_nm: max_c,
        centroid_nm,
        noise_inside_nm,
        max_stderr_inside_nm,
        pairs_total: points.iter().map(|p| p.pairs).sum(),
        capped_points: points.iter().filter(|p| p.capped).count(),
        repeats: cfg.repeats,
        threads: 1,
        elapsed_s: 0.0,
        worst_inside: worst,
        rms_err_inside_nm: rms,
        err_at_centre_nm,
        max_err_nm,
        line_length_nm: cfg.tracker.line_length_nm,
        pixel_nm,
        points,
        stats,
    }
}
