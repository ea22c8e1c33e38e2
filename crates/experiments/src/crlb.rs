//! The estimator against the physical limit: for a sweep of probe currents, the Cramer-Rao lower bound of one
//! line scan's position estimate (from the SEM's own noise-free model, [`scan_firmware::crlb`]) next to the
//! measured noise of the thresholded CoG over many tracked updates of a stationary ring through the
//! co-simulation, and the efficiency CRLB / measured variance.
//!
//! Per current I the SEM is the chosen preset with `probe_current_pa = I` and, if `keep_levels` (default), the
//! contrast raised by ln(I0 / I) / 28 (I0 the preset's current), so the mean pixel levels stay where the preset
//! puts them (as an operator would readjust; the presets themselves are related this way) and only the shot
//! noise changes. The measured noise is the sample standard deviation of the x and y positions (each from one
//! line) over `updates` pairs at the default 1 kHz, first with every pair centred on the true position (repeated
//! scans of the stationary pattern: the estimator's noise, compared with the bound), then tracking in closed
//! loop (each pair centred on the previous measurement: the tracking noise, larger because the line jitter moves
//! the pixel grid over the pattern and the thresholded CoG has a pixel-phase error; for the default ring with
//! 14 nm pixels it swings by about +-12 nm over one pixel, since the threshold cuts the two wall peaks at
//! different phases and any weight imbalance is multiplied by the lever arm of half the column). Beside the bound, the
//! linearised (delta-method) standard deviation of the thresholded CoG under the same model, with the mean
//! threshold the run used, says how much of the gap is the estimator's (intensity weights with a lever arm of
//! half the pattern) rather than the simulation's.
//!
//! Two more columns check the two halves of that comparison independently:
//! * **oracle** (checks the bound): the same lines, run with the pixel stream on (`MODE_TRACK | MODE_IMAGE`,
//!   open loop, centred on the truth), each line's pixels fed to the one-step linearised maximum-likelihood
//!   estimate `theta = J^T Sigma^-1 (p - mu + 1/2) / I` (mu, J, Sigma from the model at the true position, +1/2
//!   for the hardware's floor of the pixel mean). Under the model its variance is exactly 1/I, so
//!   oracle / CRLB ~ 1 says the bound describes the co-simulated data (lag, coils, detector, 14.14 geometry).
//!   It is an oracle: it is linearised at the truth, which a real estimator does not know. The variance alone
//!   does not test the scale of J (scaling J scales the estimate and the bound alike), so the same number of
//!   pairs is run again with the ring moved by `oracle_shift_nm` (default 2 nm) in x and y: the mean estimate
//!   must move by that much (`oracle_gain` ~ 1).
//! * **CoG Monte Carlo** (checks the estimator's model): pixel vectors drawn from N(mu, Sigma) (Cholesky of the
//!   model covariance), floored like the hardware, thresholded with the rule from the previous draw's
//!   pmin/pmax and reduced by the same CoG as the firmware, for lines fixed at the truth: the noise the
//!   thresholded CoG has under the model, threshold noise and threshold crossings included.

use nalgebra::{DVector, Point2};
use rand_distr::{Distribution, StandardNormal};
use scan_firmware::{
    checked_cog, cog_sigma_linearised, line_crlb, next_threshold, record_of_pixels, Axis, Calibration, CrlbOptions,
    Event, LineCrlb, LineGeometry, RecordLimits, Tracker, TrackerConfig,
};
use scan_iface::{BeamPlanner, ScanTask, TaskSpec, MODE_IMAGE, MODE_TRACK};
use scan_testbench::RunInfo;
use sem_sim::rng::{SeedableRng, Xoshiro256pp};
use sem_sim::{law4, Detector, PatternSpec, PlacedPattern, Pose, RingPattern, Sem, SemConfig};

use crate::rig::{calibration_of, mean_std, setting, with_core, ExpError, Flow, Loop, Preset, RunStats, SemModel};

/// Settings of the CRLB experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct CrlbConfig {
    /// SEM parameters (base for every current); patterns are replaced by the ring.
    pub sem: SemConfig,
    pub seed: u64,
    pub golden_only: bool,
    pub tracker: TrackerConfig,
    pub ring: RingPattern,
    pub position_nm: (f64, f64),
    /// Probe currents (pA). Default 5, 10, 20, 50, 100, 200, 500.
    pub currents_pa: Vec<f64>,
    /// Position updates per current (2 ..= 100000). Default 200.
    pub updates: usize,
    /// Readjust the contrast to keep the mean levels (default true).
    pub keep_levels: bool,
    pub options: CrlbOptions,
    /// Line pairs with the pixel stream for the oracle estimate per current (0 ..= 100000; 0: skip). Default 100.
    pub oracle_pairs: usize,
    /// Draws of the CoG Monte Carlo per current and axis (0 ..= 1000000; 0: skip). Default 4000.
    pub mc_draws: usize,
    /// Displacement of the ring for the oracle's gain check (nm, > 0). Default 2.
    pub oracle_shift_nm: f64,
    /// Also measure the refined estimator (SPEC section 14, [`crate::refine`]): the same open- and closed-loop
    /// scans with the refinement unit on and the template fit giving the position. Default true.
    pub refined: bool,
    /// Detector models to sweep (each with every current; [`SemConfig::with_detector`] keeps the background
    /// level). Default: the SEM's own detector, then [`Detector::Ideal`] if that is not it.
    pub detectors: Vec<Detector>,
}

impl CrlbConfig {
    pub fn new(preset: Preset, seed: u64) -> CrlbConfig {
        CrlbConfig {
            sem: preset.config(),
            seed,
            golden_only: false,
            tracker: TrackerConfig::default(),
            ring: RingPattern::default(),
            position_nm: (0.0, 0.0),
            currents_pa: vec![5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0],
            updates: 200,
            keep_levels: true,
            options: CrlbOptions::default(),
            oracle_pairs: 100,
            mc_draws: 4000,
            oracle_shift_nm: 2.0,
            refined: true,
            detectors: {
                let d = preset.config().detector;
                if d == Detector::Ideal {
                    vec![d]
                } else {
                    vec![d, Detector::Ideal]
                }
            },
        }
    }

    fn validate(&self) -> Result<(), ExpError> {
        if self.currents_pa.is_empty() || self.currents_pa.iter().any(|i| !(i.is_finite() && *i > 0.0 && *i <= 1e5)) {
            return Err(setting(
                "currents_pa",
                format!("{:?}", self.currents_pa),
                "one or more currents in (0, 1e5] pA",
            ));
        }
        if !(2..=100_000).contains(&self.updates) {
            return Err(setting("updates", self.updates, "2 ..= 100000"));
        }
        if self.oracle_pairs > 100_000 {
            return Err(setting("oracle_pairs", self.oracle_pairs, "0 ..= 100000"));
        }
        if !(self.oracle_shift_nm.is_finite() && self.oracle_shift_nm > 0.0 && self.oracle_shift_nm <= 100.0) {
            return Err(setting("oracle_shift_nm", self.oracle_shift_nm, "> 0 ..= 100 nm"));
        }
        if self.mc_draws > 1_000_000 {
            return Err(setting("mc_draws", self.mc_draws, "0 ..= 1000000"));
        }
        if self.detectors.is_empty() || self.detectors.len() > 8 {
            return Err(setting("detectors", self.detectors.len(), "1 ..= 8 detector models"));
        }
        Ok(())
    }

    /// The SEM configuration for current `i_pa` with the SEM's own detector.
    pub fn sem_for(&self, i_pa: f64) -> Result<SemConfig, ExpError> {
        self.sem_for_detector(i_pa, self.sem.detector)
    }

    /// The SEM configuration for current `i_pa` and `detector` (background level kept).
    pub fn sem_for_detector(&self, i_pa: f64, detector: Detector) -> Result<SemConfig, ExpError> {
        let mut sc = self.sem.clone().with_detector(detector);
        if self.keep_levels && sc.probe_current_pa > 0.0 {
            sc.contrast += (sc.probe_current_pa / i_pa).ln() / law4::K1;
            if !(0.0..=1.0).contains(&sc.contrast) {
                return Err(setting(
                    "currents_pa",
                    i_pa,
                    format!("a current whose level-keeping contrast stays in 0..1 (got {:.3})", sc.contrast),
                ));
            }
        }
        sc.probe_current_pa = i_pa;
        sc.patterns = vec![PlacedPattern {
            spec: PatternSpec::Ring(self.ring),
            pose: Pose::new(self.position_nm.0, self.position_nm.1, 0.0),
        }];
        Ok(sc)
    }
}

/// One estimator's figures at one point, from the oracle run's co-simulated lines at the truth.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimatorPoint {
    /// [`LineEstimator::name`].
    pub name: String,
    /// Standard deviation of its estimates (nm; x line, y line).
    pub sigma_nm: [f64; 2],
    /// Mean estimate minus the truth (nm).
    pub bias_nm: [f64; 2],
    /// CRLB / variance.
    pub efficiency: [f64; 2],
    /// Lines it returned no estimate for (flagged, not counted in sigma).
    pub failed: [usize; 2],
    /// Lines it was given per axis.
    pub lines: usize,
}

/// One current and detector model.
#[derive(Clone, Debug, PartialEq)]
pub struct CrlbPoint {
    /// The detector model ([`Detector::name`]).
    pub detector: String,
    pub current_pa: f64,
    pub primaries_per_sample: f64,
    pub contrast: f64,
    /// Bound on the standard deviation of one line's position (x line, y line; nm).
    pub crlb_nm: [f64; 2],
    /// The same with the pixel covariance reduced to its diagonal (nm).
    pub crlb_diag_nm: [f64; 2],
    /// Linearised standard deviation of the thresholded CoG (nm), at the mean threshold used.
    pub cog_linearised_nm: [f64; 2],
    /// Monte Carlo standard deviation of the thresholded CoG under the model (nm; NaN if skipped).
    pub cog_mc_nm: [f64; 2],
    /// Standard deviation of the oracle one-step ML estimate from the co-simulated pixel stream (nm; NaN if
    /// skipped).
    pub oracle_nm: [f64; 2],
    /// (mean oracle estimate with the ring moved by `oracle_shift_nm`) - (mean at the truth), over the shift:
    /// 1 if the model's derivative J has the co-simulation's scale (NaN if skipped).
    pub oracle_gain: [f64; 2],
    /// Measured standard deviation (nm, 1 sigma) of repeated scans of the stationary pattern: every pair
    /// centred on the true position ([`Tracker::place`]), thresholds from the previous pair, through the
    /// co-simulation.
    pub measured_nm: [f64; 2],
    /// Mean measured minus true (nm), same scans.
    pub bias_nm: [f64; 2],
    /// CRLB / measured variance (bound over `measured_nm` squared).
    pub efficiency: [f64; 2],
    /// Standard deviation when tracking in closed loop (each pair centred on the previous measurement): the
    /// line jitter moves the pixel grid over the pattern and adds the CoG's pixel-phase error.
    pub closed_loop_nm: [f64; 2],
    pub efficiency_closed_loop: [f64; 2],
    /// The refined estimator, same scans as `measured_nm` but with the refinement unit on (NaN if skipped):
    /// standard deviation (nm), bias (nm), CRLB / variance, and the closed-loop standard deviation.
    pub refined_nm: [f64; 2],
    pub refined_bias_nm: [f64; 2],
    pub efficiency_refined: [f64; 2],
    pub refined_closed_loop_nm: [f64; 2],
    pub efficiency_refined_closed_loop: [f64; 2],
    /// Lines of the refined runs whose position fell back to the CoG.
    pub refined_fallbacks: u64,
    /// Mean threshold T of the measured scans (LSB).
    pub mean_threshold: [f64; 2],
    /// Position updates measured (open loop; as many in closed loop).
    pub updates: usize,
    /// Times the pattern was lost (and reacquired at the truth).
    pub lost: usize,
    /// The line estimators' figures on the oracle run's lines ([`run_with`]; empty if `oracle_pairs` = 0).
    pub estimators: Vec<EstimatorPoint>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct CrlbResult {
    pub points: Vec<CrlbPoint>,
    pub pixel_nm: f64,
    pub samples_per_pixel: u32,
    pub stats: RunStats,
}

#[derive(Default)]
struct Series {
    xs: Vec<f64>,
    ys: Vec<f64>,
    thr: [f64; 2],
    lost: usize,
}

/// Run the sweep with the built-in estimators ([`default_estimators`]: the thresholded CoG and the ML fit).
pub fn run(cfg: &CrlbConfig) -> Result<CrlbResult, ExpError> {
    let est = default_estimators();
    let refs: Vec<&dyn LineEstimator> = est.iter().map(|e| e.as_ref()).collect();
    run_with(cfg, &refs)
}

/// Run the sweep; every estimator in `estimators` is applied to each co-simulated line of the oracle run (at
/// the truth) and reported per point ([`CrlbPoint::estimators`]).
pub fn run_with(cfg: &CrlbConfig, estimators: &[&dyn LineEstimator]) -> Result<CrlbResult, ExpError> {
    cfg.validate()?;
    let mut stats = RunStats::default();
    let mut points = Vec::new();
    let truth = Point2::new(cfg.position_nm.0, cfg.position_nm.1);
    let mut pixel_nm = f64::NAN;
    crate::progress::begin("probe currents", (cfg.detectors.len() * cfg.currents_pa.len()) as u64);
    for (dk, &detector) in cfg.detectors.iter().enumerate() {
        for (k, &i_pa) in cfg.currents_pa.iter().enumerate() {
            let seed = cfg.seed.wrapping_add(k as u64).wrapping_add((dk as u64) << 32);
            let sem = Sem::new(cfg.sem_for_detector(i_pa, detector)?, seed)?;
            let cal = calibration_of(&sem);
            let fw = Tracker::new(cfg.tracker.clone(), cal.clone(), sem.total_lag_samples())?;
            // The bound for lines centred on the truth, as the tracker plans them.
            let mut crlb = [0.0; 2];
            let mut crlb_diag = [0.0; 2];
            let mut bounds = Vec::new();
            let mut bounds_geom = Vec::new();
            for axis in Axis::BOTH {
                let task = fw
                    .line_task(truth, axis, 0, 0)
                    .map_err(|r| setting("position_nm", format!("{truth}"), r.to_string()))?;
                let g = LineGeometry::of_task(&task, (0, 0));
                let b = line_crlb(&SemModel(&sem), &g, &cal, axis.unit(), &cfg.options)?;
                pixel_nm = b.pixel_nm;
                crlb[axis.index()] = b.crlb_nm;
                crlb_diag[axis.index()] = b.crlb_diag_nm;
                bounds.push(b);
                bounds_geom.push(g);
            }
            let (pps, contrast) = (sem.primaries_per_sample(), sem.contrast());
            let info = RunInfo {
                name: format!("crlb-{i_pa}pA"),
                seed,
                replay: format!(
                    "cargo run --release -p scangen -- crlb --seed {} (same options; current {i_pa} pA)",
                    cfg.seed
                ),
            };
            let mc = [0, 1].map(|a| {
                cog_monte_carlo(
                    &bounds[a],
                    &bounds_geom[a],
                    &cal,
                    &cfg.tracker,
                    Axis::BOTH[a],
                    cfg.mc_draws,
                    seed ^ (0x5eed + a as u64),
                )
            });
            let oracle_info = RunInfo { name: format!("crlb-oracle-{i_pa}pA"), ..info.clone() };
            let (oracle, oracle_gain, est_points) = if cfg.oracle_pairs > 0 {
                let sem2 = Sem::new(cfg.sem_for_detector(i_pa, detector)?, seed ^ 0x0AC1E)?;
                let (sd, gain, lines) = oracle_run(sem2, cfg, &bounds, &bounds_geom, truth, oracle_info, &mut stats)?;
                let models: Vec<LineModel> = (0..2)
                    .map(|a| LineModel {
                        sem: &sem,
                        bound: &bounds[a],
                        geometry: &bounds_geom[a],
                        calibration: &cal,
                        axis: Axis::BOTH[a],
                        truth,
                    })
                    .collect();
                let ep = estimators.iter().map(|e| evaluate(*e, &models, &lines, &cfg.tracker, truth)).collect();
                (sd, gain, ep)
            } else {
                ([f64::NAN; 2], [f64::NAN; 2], Vec::new())
            };
            let refined = if cfg.refined {
                let sem_r = Sem::new(cfg.sem_for_detector(i_pa, detector)?, seed ^ 0x2EF1)?;
                let t = crate::refine::template_for(&sem_r, &cfg.tracker, truth, crate::refine::DEFAULT_CANDIDATES)?;
                let tcfg = TrackerConfig { refine: Some(t), ..cfg.tracker.clone() };
                let fw_r = Tracker::new(tcfg.clone(), cal.clone(), sem_r.total_lag_samples())?;
                let info_r = RunInfo { name: format!("crlb-refined-{i_pa}pA"), ..info.clone() };
                let r = with_core(sem_r, cfg.golden_only, info_r, |c| {
                    if let Some(t) = &tcfg.refine {
                        crate::refine::program(c, &t.config)?;
                    }
                    scan_phases(c, fw_r, cfg, truth, &mut stats)
                })?;
                Some(r)
            } else {
                None
            };
            let (open, closed, _) =
                with_core(sem, cfg.golden_only, info, |c| scan_phases(c, fw, cfg, truth, &mut stats))?;
            let (xs, ys, thr, lost) = (&open.xs, &open.ys, open.thr, open.lost + closed.lost);
            let closed_sd = [mean_std(&closed.xs).1, mean_std(&closed.ys).1];
            let (mx, sx) = mean_std(xs);
            let (my, sy) = mean_std(ys);
            let measured = [sx, sy];
            let lin = [
                cog_sigma_linearised(&bounds[0], thr[0]).unwrap_or(f64::NAN),
                cog_sigma_linearised(&bounds[1], thr[1]).unwrap_or(f64::NAN),
            ];
            let nan2 = [f64::NAN; 2];
            let (r_sd, r_bias, r_closed, r_fb) = match &refined {
                Some((o, cl, fb)) => {
                    let (rmx, rsx) = mean_std(&o.xs);
                    let (rmy, rsy) = mean_std(&o.ys);
                    ([rsx, rsy], [rmx - truth.x, rmy - truth.y], [mean_std(&cl.xs).1, mean_std(&cl.ys).1], *fb)
                }
                None => (nan2, nan2, nan2, 0),
            };
            let eff = |sd: [f64; 2]| [(crlb[0] / sd[0]).powi(2), (crlb[1] / sd[1]).powi(2)];
            points.push(CrlbPoint {
                detector: detector.name().to_string(),
                current_pa: i_pa,
                primaries_per_sample: pps,
                contrast,
                crlb_nm: crlb,
                crlb_diag_nm: crlb_diag,
                cog_linearised_nm: lin,
                cog_mc_nm: mc,
                oracle_nm: oracle,
                oracle_gain,
                measured_nm: measured,
                bias_nm: [mx - truth.x, my - truth.y],
                efficiency: [(crlb[0] / sx).powi(2), (crlb[1] / sy).powi(2)],
                closed_loop_nm: closed_sd,
                efficiency_closed_loop: [(crlb[0] / closed_sd[0]).powi(2), (crlb[1] / closed_sd[1]).powi(2)],
                refined_nm: r_sd,
                refined_bias_nm: r_bias,
                efficiency_refined: eff(r_sd),
                refined_closed_loop_nm: r_closed,
                efficiency_refined_closed_loop: eff(r_closed),
                refined_fallbacks: r_fb,
                mean_threshold: thr,
                updates: xs.len().min(closed.xs.len()),
                lost,
                estimators: est_points,
            });
            crate::progress::advance((dk * cfg.currents_pa.len() + k) as u64 + 1);
        }
    }
    Ok(CrlbResult { points, pixel_nm, samples_per_pixel: cfg.tracker.avg, stats })
}

/// The open-loop (every pair placed on the truth) and closed-loop series of one core, and the tracker's fallback
/// count.
fn scan_phases(
    c: &mut dyn crate::rig::CoreLoop,
    fw: Tracker,
    cfg: &CrlbConfig,
    truth: Point2<f64>,
    stats: &mut RunStats,
) -> Result<(Series, Series, u64), ExpError> {
    {
        {
            let mut lp = Loop::new(fw, c);
            let p = lp.fw.add_pattern(truth)?;
            let guard =
                (cfg.updates as u64 + 10) * cfg.tracker.update_period_cycles.max(cfg.tracker.min_update_cycles()) * 4;
            let mut phases = Vec::new();
            for open_loop in [true, false] {
                let mut s = Series::default();
                let until = c.cycle() + guard;
                let mut reacquire = false;
                lp.fw.place(p, truth)?;
                while s.xs.len() < cfg.updates && c.cycle() < until {
                    if reacquire {
                        lp.fw.reacquire(p, truth)?;
                        reacquire = false;
                    }
                    if open_loop {
                        lp.fw.place(p, truth)?;
                    }
                    lp.run(c, until, &mut |_, _| {}, &mut |_, ev, _| match ev {
                        Event::Position(u) => {
                            s.xs.push(u.position_nm.x);
                            s.ys.push(u.position_nm.y);
                            s.thr[0] += u.lines[0].line.threshold as f64;
                            s.thr[1] += u.lines[1].line.threshold as f64;
                            if s.xs.len() >= cfg.updates || open_loop {
                                Flow::Stop
                            } else {
                                Flow::Continue
                            }
                        }
                        Event::Lost { .. } => {
                            s.lost += 1;
                            reacquire = true;
                            Flow::Stop
                        }
                        Event::Primed { .. } => Flow::Continue,
                    })?;
                }
                let n = s.xs.len().max(1) as f64;
                s.thr = [s.thr[0] / n, s.thr[1] / n];
                phases.push(s);
            }
            let wall = lp.wall_s();
            let report = c.finish();
            stats.add(c, wall, &report);
            let closed = phases.pop().unwrap();
            let fallbacks = lp.fw.stats().fallbacks;
            Ok((phases.pop().unwrap(), closed, fallbacks))
        }
    }
}

/// The thresholded CoG under the model: `draws` pixel vectors from N(mu, Sigma) (Sigma without the 1/12 of the
/// pixel floor, which the floor itself adds), floored and clamped like the hardware, each thresholded with the
/// rule applied to the previous draw's pmin/pmax (the first draw primes), reduced with the firmware's record
/// arithmetic and CoG, mapped to nm through the line's geometry. Returns the standard deviation (nm), NaN if
/// skipped or if more than half the draws were lost.
pub fn cog_monte_carlo(
    b: &LineCrlb,
    g: &LineGeometry,
    cal: &scan_firmware::Calibration,
    tracker: &TrackerConfig,
    axis: Axis,
    draws: usize,
    seed: u64,
) -> f64 {
    if draws == 0 {
        return f64::NAN;
    }
    let n = b.mu.len();
    let mut cov = b.cov.clone();
    if b.pixel_quantisation {
        for i in 0..n {
            cov[(i, i)] -= 1.0 / 12.0;
        }
    }
    let Some(ch) = cov.cholesky() else { return f64::NAN };
    let l = ch.l();
    // Lower bandwidth of L (= that of Sigma).
    let mut band = 0;
    for i in 0..n {
        for j in 0..i {
            if l[(i, j)] != 0.0 {
                band = band.max(i - j);
                break;
            }
        }
    }
    let mut rng = Xoshiro256pp::seed_from_u64(seed);
    let lim = RecordLimits { min_contrast: tracker.min_contrast_lsb, min_above: tracker.min_above };
    let mut z = vec![0.0; n];
    let mut px = vec![0u16; n];
    let mut thr: Option<u16> = None;
    let mut out = Vec::with_capacity(draws);
    let mut lost = 0usize;
    for _ in 0..=draws {
        for v in z.iter_mut() {
            *v = StandardNormal.sample(&mut rng);
        }
        for i in 0..n {
            let mut e = 0.0;
            for j in i.saturating_sub(band)..=i {
                e += l[(i, j)] * z[j];
            }
            px[i] = (b.mu[i] + e).floor().clamp(0.0, 16383.0) as u16;
        }
        let t = thr.unwrap_or(0);
        let rec = record_of_pixels(&px, t, 0);
        if thr.is_some() {
            match checked_cog(&rec, t, axis, lim) {
                Ok(c) => out.push(g.pixel_to_nm(c, cal)[axis.index()]),
                Err(_) => lost += 1,
            }
        }
        thr = Some(next_threshold(rec.pmin, rec.pmax, tracker.alpha));
    }
    if lost * 2 > draws {
        return f64::NAN;
    }
    mean_std(&out).1
}

#[allow(clippy::too_many_arguments)]
/// Open-loop pairs at the truth with the pixel stream, the oracle one-step ML estimate per line; then as many
/// with the ring moved by the shift. Returns the estimate's standard deviation at the truth, the gain, and the
/// complete lines at the truth per axis (in scan order) for the line estimators.
#[allow(clippy::type_complexity)]
fn oracle_run(
    sem: Sem,
    cfg: &CrlbConfig,
    bounds: &[LineCrlb],
    geoms: &[LineGeometry],
    truth: Point2<f64>,
    info: RunInfo,
    stats: &mut RunStats,
) -> Result<([f64; 2], [f64; 2], [Vec<Vec<u16>>; 2]), ExpError> {
    let cal = calibration_of(&sem);
    let fw = Tracker::new(cfg.tracker.clone(), cal, sem.total_lag_samples())?;
    // w = Sigma^-1 J / I per axis.
    let mut weights = Vec::new();
    for b in bounds {
        let ch = b.cov.clone().cholesky().ok_or(scan_firmware::CrlbError::NotPositiveDefinite)?;
        let j = DVector::from_vec(b.dmu.clone());
        let w = ch.solve(&j) / b.fisher;
        weights.push(w);
    }
    let mut tasks = Vec::new();
    for axis in Axis::BOTH {
        let t = fw
            .line_task(truth, axis, 0, axis.index() as u8)
            .map_err(|r| setting("position_nm", format!("{truth}"), r.to_string()))?;
        let spec = TaskSpec { mode: MODE_TRACK | MODE_IMAGE, ..*t.spec() };
        let t = ScanTask::new(spec).map_err(|e| setting("oracle task", "", e.to_string()))?;
        debug_assert_eq!(LineGeometry::of_task(&t, (0, 0)), geoms[axis.index()]);
        tasks.push(t);
    }
    let per_pair = 2 * (cfg.tracker.samples_per_line() + cfg.tracker.settle_cycles as u64) + 200;
    with_core(sem, cfg.golden_only, info, |c| {
        let t0 = std::time::Instant::now();
        let mut planner = BeamPlanner::new();
        let mut est: [[Vec<f64>; 2]; 2] = Default::default();
        let mut seen = c.pixels().len();
        let mut line: [Vec<u16>; 2] = [Vec::new(), Vec::new()];
        let mut kept: [Vec<Vec<u16>>; 2] = [Vec::new(), Vec::new()];
        for (phase, shift) in [0.0, cfg.oracle_shift_nm].into_iter().enumerate() {
            let at = truth + nalgebra::Vector2::new(shift, shift);
            c.sem().set_pattern_position(sem_sim::PatternId(0), at.x, at.y)?;
            for _ in 0..cfg.oracle_pairs {
                for t in &tasks {
                    let hw = planner.plan(t).map_err(|e| setting("oracle task", "", e.to_string()))?;
                    c.push_task(hw);
                }
                for _ in 0..per_pair {
                    c.step();
                }
                let px = c.pixels();
                while seen < px.len() {
                    let p = px[seen].1;
                    seen += 1;
                    let a = p.id as usize;
                    line[a].push(p.value);
                    if p.last {
                        let b = &bounds[a];
                        if line[a].len() == b.mu.len() {
                            let r: f64 =
                                (0..b.mu.len()).map(|i| weights[a][i] * (line[a][i] as f64 - b.mu[i] + 0.5)).sum();
                            est[phase][a].push(r);
                            if phase == 0 {
                                kept[a].push(line[a].clone());
                            }
                        }
                        line[a].clear();
                    }
                }
            }
        }
        let wall = t0.elapsed().as_secs_f64();
        let report = c.finish();
        stats.add(c, wall, &report);
        let sd = [mean_std(&est[0][0]).1, mean_std(&est[0][1]).1];
        let gain = [0, 1].map(|a| (mean_std(&est[1][a]).0 - mean_std(&est[0][a]).0) / cfg.oracle_shift_nm);
        Ok((sd, gain, kept))
    })
}

// ----- pluggable line estimators ---------------------------------------------------------------------------

/// The noise-free model of one line, as a template: the mean pixel vector for the pattern's centre at any
/// position along the line's axis, and the pixel noise covariance ([`LineCrlb::cov`], from the model at the
/// nominal position; it changes little over the few nm an estimator searches). An estimator that uses it knows
/// the pattern's profile (as a matched filter or an ML fit would), not where the pattern is.
pub struct LineModel<'a> {
    sem: &'a Sem,
    /// The bound at the truth: `cov`, `mu`, `dmu`, `crlb_nm`.
    pub bound: &'a LineCrlb,
    /// The line's exact geometry.
    pub geometry: &'a LineGeometry,
    pub calibration: &'a Calibration,
    pub axis: Axis,
    truth: Point2<f64>,
}

impl LineModel<'_> {
    /// Mean pixel values (LSB) of this line with the pattern's centre at `centre_nm` along the axis (SEM frame nm;
    /// the other coordinate as in the run).
    pub fn profile(&self, centre_nm: f64) -> Vec<f64> {
        let e = self.axis.unit();
        let shift = centre_nm - self.truth[self.axis.index()];
        let g = self.geometry;
        let a = g.avg as u64;
        (0..g.n as u64)
            .map(|i| {
                let mut s = 0.0;
                for k in i * a..(i + 1) * a {
                    let (cx, cy) = g.sample_code(k);
                    let x = self.calibration.dac_to_nm(Point2::new(cx as f64, cy as f64));
                    s += self.sem.expected_signal_at(x.x - e.x * shift, x.y - e.y * shift);
                }
                s / a as f64
            })
            .collect()
    }
}

/// One line as an estimator sees it.
pub struct LineInput<'a> {
    /// The line's pixels as the core delivers them (`floor` of the pixel mean).
    pub pixels: &'a [u16],
    /// The CoG threshold for this line (from the previous line of the same axis, as the firmware computes it).
    pub threshold: u16,
    /// The line's model (template, geometry, calibration, axis).
    pub model: &'a LineModel<'a>,
    /// The tracker's record limits.
    pub limits: RecordLimits,
}

/// A position estimator for one line: the pattern's centre along the line's axis (SEM frame nm) from its
/// pixels, or `None` when it cannot give one (counted as failed, never a made-up number). `scangen crlb`
/// reports sigma, bias and efficiency per estimator and point; an estimator is added by passing it to
/// [`run_with`].
pub trait LineEstimator: Sync {
    /// Short name for reports and JSON keys (`cog`, `ml`, ...).
    fn name(&self) -> &str;
    fn estimate(&self, line: &LineInput) -> Option<f64>;
}

/// The thresholded CoG of the firmware ([`record_of_pixels`], [`checked_cog`]) mapped through the geometry.
pub struct CogEstimator;

impl LineEstimator for CogEstimator {
    fn name(&self) -> &str {
        "cog"
    }
    fn estimate(&self, l: &LineInput) -> Option<f64> {
        let m = l.model;
        let rec = record_of_pixels(l.pixels, l.threshold, 0);
        let c = checked_cog(&rec, l.threshold, m.axis, l.limits).ok()?;
        Some(m.geometry.pixel_to_nm(c, m.calibration)[m.axis.index()])
    }
}

/// Maximum-likelihood fit of the known line profile under the Gaussian pixel model N(mu(c), Sigma): a coarse
/// search of `r^T Sigma^-1 r` (r = p + 1/2 - mu(c)) over centres within +-`search_nm` of the thresholded CoG in
/// half-pixel steps (the CoG can be tens of nm off on a noisy line, farther than the bright walls' width, where
/// Gauss-Newton alone would settle on a side minimum), then Gauss-Newton steps
/// `c += J^T Sigma^-1 r / (J^T Sigma^-1 J)`, `J = d mu / d c` by central differences (0.5 nm), at most
/// `iterations` steps, stopping when a step is below 1e-3 nm.
/// The +1/2 undoes the mean of the hardware's floor. Under the model this is the efficient estimator whose
/// variance reaches the CRLB at high SNR; `scangen crlb` uses it to check the bound on the co-simulated data
/// (it knows the profile, not the position). `None` if the CoG fails or a step leaves +-`max_step_nm`.
pub struct MlFitEstimator {
    pub iterations: usize,
    pub max_step_nm: f64,
    pub search_nm: f64,
}

impl Default for MlFitEstimator {
    fn default() -> Self {
        MlFitEstimator { iterations: 6, max_step_nm: 200.0, search_nm: 160.0 }
    }
}

impl LineEstimator for MlFitEstimator {
    fn name(&self) -> &str {
        "ml"
    }
    fn estimate(&self, l: &LineInput) -> Option<f64> {
        let m = l.model;
        let mut c = CogEstimator.estimate(l)?;
        let ch = m.bound.cov.clone().cholesky()?;
        let p = DVector::from_iterator(l.pixels.len(), l.pixels.iter().map(|&v| v as f64 + 0.5));
        let step = 0.5 * m.bound.pixel_nm;
        let k = (self.search_nm / step).ceil() as i64;
        let chi2 = |c: f64| {
            let r = &p - DVector::from_vec(m.profile(c));
            r.dot(&ch.solve(&r))
        };
        let c0 = c;
        let mut best = (chi2(c0), c0);
        for i in -k..=k {
            let ci = c0 + i as f64 * step;
            let v = chi2(ci);
            if v < best.0 {
                best = (v, ci);
            }
        }
        c = best.1;
        let h = 0.5;
        for _ in 0..self.iterations {
            let mu = DVector::from_vec(m.profile(c));
            let j = (DVector::from_vec(m.profile(c + h)) - DVector::from_vec(m.profile(c - h))) / (2.0 * h);
            let w = ch.solve(&j);
            let info = j.dot(&w);
            if !(info.is_finite() && info > 0.0) {
                return None;
            }
            let step = w.dot(&(&p - mu)) / info;
            if !(step.is_finite() && step.abs() <= self.max_step_nm) {
                return None;
            }
            c += step;
            if step.abs() < 1e-3 {
                break;
            }
        }
        Some(c)
    }
}

/// The built-in estimators: [`CogEstimator`], [`MlFitEstimator`].
pub fn default_estimators() -> Vec<Box<dyn LineEstimator>> {
    vec![Box::new(CogEstimator), Box::new(MlFitEstimator::default())]
}

/// Applies `e` to every kept line (thresholds from the previous line of the same axis; the first line primes).
fn evaluate(
    e: &dyn LineEstimator,
    models: &[LineModel],
    lines: &[Vec<Vec<u16>>; 2],
    tracker: &TrackerConfig,
    truth: Point2<f64>,
) -> EstimatorPoint {
    let lim = RecordLimits { min_contrast: tracker.min_contrast_lsb, min_above: tracker.min_above };
    let mut sigma = [f64::NAN; 2];
    let mut bias = [f64::NAN; 2];
    let mut eff = [f64::NAN; 2];
    let mut failed = [0usize; 2];
    for a in 0..2 {
        let mut out = Vec::new();
        let mut thr: Option<u16> = None;
        for px in &lines[a] {
            let rec = record_of_pixels(px, thr.unwrap_or(0), 0);
            if let Some(t) = thr {
                match e.estimate(&LineInput { pixels: px, threshold: t, model: &models[a], limits: lim }) {
                    Some(v) => out.push(v),
                    None => failed[a] += 1,
                }
            }
            thr = Some(next_threshold(rec.pmin, rec.pmax, tracker.alpha));
        }
        if out.len() >= 2 {
            let (m, s) = mean_std(&out);
            sigma[a] = s;
            bias[a] = m - truth[a];
            eff[a] = (models[a].bound.crlb_nm / s).powi(2);
        }
    }
    EstimatorPoint {
        name: e.name().to_string(),
        sigma_nm: sigma,
        bias_nm: bias,
        efficiency: eff,
        failed,
        lines: lines[0].len().saturating_sub(1),
    }
}
