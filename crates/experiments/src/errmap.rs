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
//! Each offset is measured `repeats` times (default 4; the lines are put back on the offset before each pair with
//! [`Tracker::place`], the thresholds carried over from the previous pair at the same offset) and the errors are
//! averaged, so that the map shows the systematic error rather than the noise of one pair (the noise is
//! reported beside it).
//!
//! The summary is the largest error inside the +-`box_nm` square (default 600 nm, the paper: < 50 nm), against
//! two references: the particle's pose (the centre of its nominal circle, the simulation's ground truth), and
//! its area centroid (the centre an image-based measurement of the irregular outline would give; with the
//! default 200 nm bulge towards -y it lies 47 nm below the pose).

use nalgebra::Point2;
use scan_firmware::{Event, Tracker, TrackerConfig};
use scan_testbench::RunInfo;
use sem_sim::{ParticlePattern, PatternSpec, PlacedPattern, Pose, Sem, SemConfig};

use crate::rig::{calibration_of, mean_std, setting, with_core, ExpError, Flow, Loop, Preset, RunStats};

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
    /// Measured pairs per offset, averaged (1 ..= 1000). Default 4.
    pub repeats: usize,
}

impl ErrmapConfig {
    /// Defaults for `preset` and `seed`: default particle at the field centre, 21 x 21 grid of 100 nm, default
    /// tracker with the jump check widened to half the line length.
    pub fn new(preset: Preset, seed: u64) -> ErrmapConfig {
        let t = TrackerConfig::default();
        ErrmapConfig {
            sem: preset.config(),
            seed,
            golden_only: false,
            tracker: TrackerConfig { tracking_range_nm: t.line_length_nm / 2.0, ..t },
            particle: ParticlePattern::default(),
            centre_nm: (0.0, 0.0),
            grid: 21,
            step_nm: 100.0,
            box_nm: 600.0,
            repeats: 4,
        }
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
        Ok(())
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
    pub repeats: usize,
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

/// Run the error map.
pub fn run(cfg: &ErrmapConfig) -> Result<ErrmapResult, ExpError> {
    cfg.validate()?;
    let mut sc = cfg.sem.clone();
    sc.patterns = vec![PlacedPattern {
        spec: PatternSpec::Particle(cfg.particle),
        pose: Pose::new(cfg.centre_nm.0, cfg.centre_nm.1, 0.0),
    }];
    let sem = Sem::new(sc, cfg.seed)?;
    let cal = calibration_of(&sem);
    let delay = sem.total_lag_samples();
    let fw = Tracker::new(cfg.tracker.clone(), cal.clone(), delay)?;
    let pixel_nm = cfg.tracker.line_length_nm / cfg.tracker.pixels as f64;
    let info = RunInfo {
        name: "errmap".into(),
        seed: cfg.seed,
        replay: format!("cargo run --release -p scangen -- errmap --seed {} (same options)", cfg.seed),
    };
    let offsets = cfg.offsets();
    let centre = Point2::new(cfg.centre_nm.0, cfg.centre_nm.1);
    let (cx, cy) = particle_area_centroid(&cfg.particle);
    let centroid = centre + nalgebra::Vector2::new(cx, cy);
    let mut stats = RunStats::default();
    let points = with_core(sem, cfg.golden_only, info, |c| {
        let mut lp = Loop::new(fw, c);
        let p = lp.fw.add_pattern(centre)?;
        let mut points = Vec::with_capacity(offsets.len() * offsets.len());
        let guard = 4 * cfg.tracker.update_period_cycles.max(cfg.tracker.min_update_cycles()) + 100_000;
        crate::progress::begin("offsets", (offsets.len() * offsets.len()) as u64);
        for &oy in &offsets {
            for &ox in &offsets {
                let at = centre + nalgebra::Vector2::new(ox, oy);
                lp.fw.reacquire(p, at)?;
                let mut got: Vec<Point2<f64>> = Vec::with_capacity(cfg.repeats);
                let mut lost: Option<String> = None;
                while got.len() < cfg.repeats && lost.is_none() {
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
                        Some(Ok(m)) => got.push(m),
                        Some(Err(why)) => lost = Some(why),
                        None => {
                            return Err(setting(
                                "tracker",
                                "no result",
                                format!("an event within {guard} cycles of each pair"),
                            ))
                        }
                    }
                }
                let pt = if lost.is_none() {
                    let xs: Vec<f64> = got.iter().map(|m| m.x).collect();
                    let ys: Vec<f64> = got.iter().map(|m| m.y).collect();
                    let (mx, sx) = mean_std(&xs);
                    let (my, sy) = mean_std(&ys);
                    let m = Point2::new(mx, my);
                    let e = m - centre;
                    ErrPoint {
                        off_x_nm: ox,
                        off_y_nm: oy,
                        measured_nm: Some((m.x, m.y)),
                        err_x_nm: e.x,
                        err_y_nm: e.y,
                        err_nm: e.norm(),
                        err_centroid_nm: (m - centroid).norm(),
                        noise_nm: (sx, sy),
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
                        lost,
                    }
                };
                points.push(pt);
                crate::progress::advance(points.len() as u64);
            }
        }
        let wall = lp.wall_s();
        let report = c.finish();
        stats.add(c, wall, &report);
        Ok(points)
    })?;
    Ok(summarise(cfg, points, pixel_nm, (centroid.x, centroid.y), stats))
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
        repeats: cfg.repeats,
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
