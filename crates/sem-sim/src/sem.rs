//! The simulated SEM: state, per-sample signal chain and the noise-free model.

use rand_distr::{Distribution, StandardNormal};
use scan_iface::AdcSource;

use crate::config::{
    alpha_of, check_detector_gain, check_pose, check_unit, ConfigError, SemConfig, CODES, CODE_MAX,
    QUANTISATION_VARIANCE_LSB2, SAMPLE_PERIOD_NS,
};
use crate::law4;
use crate::poisson::PoissonSampler;
use crate::rng::Xoshiro256pp;
use crate::specimen::{PatternRt, PatternSpec, Pose, SpotKernel};

/// Handle of a pattern on the specimen (its index in order of addition, config patterns first).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PatternId(pub usize);

/// The simulated SEM; implements [`AdcSource`]. See the crate documentation for the model.
#[derive(Clone, Debug)]
pub struct Sem {
    cfg: SemConfig,
    seed: u64,
    // derived constants
    nm_per_lsb: f64,
    x0_nm: f64,
    a_coil: f64,
    a_det: f64,
    primaries: f64,
    drift_x_per_sample: f64,
    drift_y_per_sample: f64,
    gain_total: f64,
    offset: f64,
    kernel: SpotKernel,
    poisson: PoissonSampler,
    // state
    rng: Xoshiro256pp,
    beam_x: f64,
    beam_y: f64,
    det: f64,
    samples: u64,
    patterns: Vec<PatternRt>,
    clipped_low: u64,
    clipped_high: u64,
    clip_flag: bool,
}

impl Sem {
    /// A validated SEM with random stream `seed`. The beam starts settled at DAC (0, 0) (the scan core's reset
    /// position), the detector filter settled on the signal there, time zero.
    pub fn new(cfg: SemConfig, seed: u64) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let nm_per_lsb = cfg.nm_per_lsb();
        let kernel = SpotKernel::new(cfg.spot_sigma_nm, SpotKernel::default_step(cfg.spot_sigma_nm));
        let patterns =
            cfg.patterns.iter().map(|p| PatternRt::new(p.spec, p.pose, &kernel, cfg.background_yield)).collect();
        let dt = SAMPLE_PERIOD_NS * 1e-9;
        let mut rng = Xoshiro256pp::seed_from_u64(seed);
        let mut sem = Self {
            seed,
            nm_per_lsb,
            x0_nm: -0.5 * CODES * nm_per_lsb,
            a_coil: alpha_of(cfg.coil_time_constant_ns),
            a_det: alpha_of(cfg.detector_time_constant_ns),
            primaries: cfg.primaries_per_sample(),
            drift_x_per_sample: cfg.drift_x_nm_per_s * dt,
            drift_y_per_sample: cfg.drift_y_nm_per_s * dt,
            gain_total: 0.0,
            offset: 0.0,
            kernel,
            poisson: PoissonSampler::new(&mut rng),
            rng,
            beam_x: 0.0,
            beam_y: 0.0,
            det: 0.0,
            samples: 0,
            patterns,
            clipped_low: 0,
            clipped_high: 0,
            clip_flag: false,
            cfg,
        };
        sem.update_law4();
        sem.settle_beam(0, 0);
        Ok(sem)
    }

    /// The configuration (brightness, contrast and pattern poses as set at construction or by the setters).
    pub fn config(&self) -> &SemConfig {
        &self.cfg
    }

    /// The seed this SEM was built with.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    fn update_law4(&mut self) {
        self.gain_total = self.cfg.detector_gain_lsb_per_electron * law4::contrast_gain(self.cfg.contrast);
        self.offset = law4::brightness_offset(self.cfg.brightness);
    }

    // ----- brightness / contrast ---------------------------------------------------------------------------

    /// Sets brightness b (0..=1); takes effect from the next sample.
    pub fn set_brightness(&mut self, b: f64) -> Result<(), ConfigError> {
        check_unit("brightness", b)?;
        self.cfg.brightness = b;
        self.update_law4();
        Ok(())
    }

    /// Sets contrast c (0..=1); takes effect from the next sample.
    pub fn set_contrast(&mut self, c: f64) -> Result<(), ConfigError> {
        check_unit("contrast", c)?;
        self.cfg.contrast = c;
        self.update_law4();
        Ok(())
    }

    /// Sets the detector gain g (LSB at c = 0 per detected electron, [`SemConfig::detector_gain_lsb_per_electron`],
    /// range 0 <..= 1e9, finite); takes effect from the next sample. For experiments in which the detector chain
    /// or the emission drifts (the signal is scaled by g before law (4)); the state is unchanged on error.
    pub fn set_detector_gain(&mut self, g: f64) -> Result<(), ConfigError> {
        check_detector_gain(g)?;
        self.cfg.detector_gain_lsb_per_electron = g;
        self.update_law4();
        Ok(())
    }

    /// Detector gain g (LSB at c = 0 per electron).
    pub fn detector_gain(&self) -> f64 {
        self.cfg.detector_gain_lsb_per_electron
    }

    /// Brightness b.
    pub fn brightness(&self) -> f64 {
        self.cfg.brightness
    }

    /// Contrast c.
    pub fn contrast(&self) -> f64 {
        self.cfg.contrast
    }

    /// Law (4) with the current b, c: pixel value (LSB) for detector signal `s`.
    pub fn pixel_from_signal(&self, s: f64) -> f64 {
        law4::pixel_from_signal(s, self.cfg.brightness, self.cfg.contrast)
    }

    /// Inverse of law (4) with the current b, c: detector signal s for pixel value `p` (LSB).
    pub fn signal_from_pixel(&self, p: f64) -> f64 {
        law4::signal_from_pixel(p, self.cfg.brightness, self.cfg.contrast)
    }

    // ----- patterns ----------------------------------------------------------------------------------------

    /// Adds a pattern; its blurred profile is tabulated now (well under a millisecond for the defaults).
    pub fn add_pattern(&mut self, spec: PatternSpec, pose: Pose) -> Result<PatternId, ConfigError> {
        let i = self.patterns.len();
        spec.validate(&format!("patterns[{i}]"))?;
        check_pose(&format!("patterns[{i}].pose"), pose)?;
        self.patterns.push(PatternRt::new(spec, pose, &self.kernel, self.cfg.background_yield));
        self.cfg.patterns.push(crate::specimen::PlacedPattern { spec, pose });
        Ok(PatternId(i))
    }

    /// Number of patterns.
    pub fn pattern_count(&self) -> usize {
        self.patterns.len()
    }

    /// The pattern's geometry. Panics if `id` is not a pattern of this SEM.
    pub fn pattern_spec(&self, id: PatternId) -> PatternSpec {
        self.patterns[id.0].spec
    }

    /// The pattern's current pose (as set; the drift offset, [`Sem::drift_offset_nm`], comes on top).
    /// Panics if `id` is not a pattern of this SEM.
    pub fn pattern_pose(&self, id: PatternId) -> Pose {
        self.patterns[id.0].pose
    }

    /// Moves and rotates a pattern (nm, rad); takes effect from the next sample. Panics on an unknown `id`.
    pub fn set_pattern_pose(&mut self, id: PatternId, pose: Pose) -> Result<(), ConfigError> {
        check_pose(&format!("patterns[{}].pose", id.0), pose)?;
        self.patterns[id.0].set_pose(pose);
        self.cfg.patterns[id.0].pose = pose;
        Ok(())
    }

    /// Moves a pattern, keeping its angle.
    pub fn set_pattern_position(&mut self, id: PatternId, x_nm: f64, y_nm: f64) -> Result<(), ConfigError> {
        let a = self.pattern_pose(id).angle_rad;
        self.set_pattern_pose(id, Pose::new(x_nm, y_nm, a))
    }

    /// Rotates a pattern, keeping its position.
    pub fn set_pattern_angle(&mut self, id: PatternId, angle_rad: f64) -> Result<(), ConfigError> {
        let p = self.pattern_pose(id);
        self.set_pattern_pose(id, Pose::new(p.x_nm, p.y_nm, angle_rad))
    }

    // ----- geometry and time -------------------------------------------------------------------------------

    /// nm per DAC LSB.
    pub fn nm_per_lsb(&self) -> f64 {
        self.nm_per_lsb
    }

    /// Field-frame position (nm) of DAC code `code` (may be fractional): (code - 8192) * nm_per_lsb.
    pub fn dac_to_nm(&self, code: f64) -> f64 {
        self.x0_nm + code * self.nm_per_lsb
    }

    /// DAC code (fractional) of field-frame position `nm`; inverse of [`Sem::dac_to_nm`].
    pub fn nm_to_dac(&self, nm: f64) -> f64 {
        (nm - self.x0_nm) / self.nm_per_lsb
    }

    /// Current beam position (nm, field frame), after the scan-coil low-pass.
    pub fn beam_position_nm(&self) -> (f64, f64) {
        (self.beam_x, self.beam_y)
    }

    /// Samples taken so far (simulated time = samples * 40 ns).
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.samples as f64 * SAMPLE_PERIOD_NS * 1e-9
    }

    /// Current specimen drift offset (nm): drift velocity * time, added to every pattern's pose.
    pub fn drift_offset_nm(&self) -> (f64, f64) {
        let t = self.samples as f64;
        (self.drift_x_per_sample * t, self.drift_y_per_sample * t)
    }

    /// Puts the beam at rest on DAC (`dac_x`, `dac_y`) and the detector filter on its steady-state value there,
    /// as after a long settle. Time, noise stream and counters are unchanged.
    pub fn settle_beam(&mut self, dac_x: u16, dac_y: u16) {
        self.beam_x = self.dac_to_nm((dac_x & CODE_MAX) as f64);
        self.beam_y = self.dac_to_nm((dac_y & CODE_MAX) as f64);
        let (dx, dy) = self.drift_offset_nm();
        self.det = self.electrons_at_specimen(self.beam_x - dx, self.beam_y - dy);
    }

    // ----- lags --------------------------------------------------------------------------------------------

    /// Detector lag behind the beam, whole samples (rounded centroid of the detector low-pass; 2 for tungsten).
    pub fn detector_lag_samples(&self) -> u32 {
        self.cfg.detector_lag_samples()
    }

    /// Detector lag behind the beam (samples, fractional).
    pub fn detector_lag_samples_exact(&self) -> f64 {
        self.cfg.detector_lag_samples_exact()
    }

    /// Scan-coil lag of the beam behind a DAC ramp (samples, fractional).
    pub fn coil_lag_samples_exact(&self) -> f64 {
        self.cfg.coil_lag_samples_exact()
    }

    /// ADC-behind-DAC lag of a constant-speed line scan, whole samples: set the beam-delay register D to this.
    pub fn total_lag_samples(&self) -> u32 {
        self.cfg.total_lag_samples()
    }

    // ----- clipping ----------------------------------------------------------------------------------------

    /// Samples clipped at either end of the ADC range since construction or [`Sem::clear_clipping`].
    pub fn clipped_samples(&self) -> u64 {
        self.clipped_low + self.clipped_high
    }

    /// Samples clipped to code 0.
    pub fn clipped_low(&self) -> u64 {
        self.clipped_low
    }

    /// Samples clipped to code 16383.
    pub fn clipped_high(&self) -> u64 {
        self.clipped_high
    }

    /// Sticky flag: some sample was clipped since construction or [`Sem::clear_clipping`].
    pub fn clip_flag(&self) -> bool {
        self.clip_flag
    }

    /// Clears the clipping counters and flag.
    pub fn clear_clipping(&mut self) {
        self.clipped_low = 0;
        self.clipped_high = 0;
        self.clip_flag = false;
    }

    // ----- noise-free model (for the Cramer-Rao bound) -----------------------------------------------------

    #[inline(always)]
    fn electrons_at_specimen(&self, x: f64, y: f64) -> f64 {
        let mut yld = self.cfg.background_yield;
        for p in &self.patterns {
            yld += p.contrast_at(x, y);
        }
        yld.max(0.0) * self.primaries
    }

    /// Mean detected electrons per sample with the beam at rest at (`x_nm`, `y_nm`) (field frame, current
    /// pattern poses and drift offset).
    pub fn expected_electrons_at(&self, x_nm: f64, y_nm: f64) -> f64 {
        let (dx, dy) = self.drift_offset_nm();
        self.electrons_at_specimen(x_nm - dx, y_nm - dy)
    }

    /// Blurred yield (detected SE per primary) at (`x_nm`, `y_nm`), field frame, current poses and drift.
    pub fn yield_at(&self, x_nm: f64, y_nm: f64) -> f64 {
        let (dx, dy) = self.drift_offset_nm();
        let mut yld = self.cfg.background_yield;
        for p in &self.patterns {
            yld += p.contrast_at(x_nm - dx, y_nm - dy);
        }
        yld.max(0.0)
    }

    /// The expected ADC value (LSB, real-valued, before amplifier noise, quantisation and clipping) with the beam
    /// at rest at (`x_nm`, `y_nm`) nm (field frame), with the current b, c, poses and drift offset:
    /// law (4) applied to s = gain * lambda, lambda = n_primaries * yield(x, y). Both low-passes have unit DC
    /// gain, so this is also the mean of the code a moving beam gives [`Sem::total_lag_samples`] samples later
    /// (to first order in the speed).
    pub fn expected_signal_at(&self, x_nm: f64, y_nm: f64) -> f64 {
        self.expected_electrons_at(x_nm, y_nm) * self.gain_total + self.offset
    }

    /// [`Sem::expected_signal_at`] at a (fractional) DAC position.
    pub fn expected_signal_at_dac(&self, dac_x: f64, dac_y: f64) -> f64 {
        self.expected_signal_at(self.dac_to_nm(dac_x), self.dac_to_nm(dac_y))
    }

    /// Per-sample variance (LSB^2) of the ADC value whose mean is `mean` (LSB, as from
    /// [`Sem::expected_signal_at`]), beam at rest, no clipping:
    ///
    /// var = G^2 * a/(2 - a) * lambda + sigma_amp^2 + 1/12,
    ///
    /// with G = detector gain * e^(28 c) (LSB per electron), lambda = (mean - (b - k2) k3) / G the mean
    /// detected electrons (Poisson, variance = lambda; 0 if shot noise is off or mean is below the offset),
    /// a = 1 - e^(-40 ns / tau_detector) (the first-order detector low-pass passes a fraction a/(2 - a) of
    /// white-noise variance), sigma_amp the amplifier noise and 1/12 the rounding to integer codes.
    /// Successive samples are correlated through the detector low-pass: see [`Sem::noise_covariance`].
    pub fn noise_variance(&self, mean: f64) -> f64 {
        self.shot_variance(mean) + self.cfg.amplifier_noise_lsb.powi(2) + QUANTISATION_VARIANCE_LSB2
    }

    fn shot_variance(&self, mean: f64) -> f64 {
        if !self.cfg.shot_noise {
            return 0.0;
        }
        let lambda = ((mean - self.offset) / self.gain_total).max(0.0);
        let a = self.a_det;
        self.gain_total * self.gain_total * a / (2.0 - a) * lambda
    }

    /// Covariance (LSB^2) of two ADC values `lag` samples apart with the beam at rest where the mean is `mean`:
    /// [`Sem::noise_variance`] for lag 0, else the shot-noise part times (1 - a)^lag (amplifier and quantisation
    /// noise are white).
    pub fn noise_covariance(&self, mean: f64, lag: u32) -> f64 {
        if lag == 0 {
            self.noise_variance(mean)
        } else {
            self.shot_variance(mean) * (1.0 - self.a_det).powi(lag as i32)
        }
    }

    /// Mean primary electrons per sample (`6.24 * I[pA] * 0.04`).
    pub fn primaries_per_sample(&self) -> f64 {
        self.primaries
    }

    /// Total gain G from detected electrons to ADC LSB (detector gain * e^(28 c)).
    pub fn lsb_per_electron(&self) -> f64 {
        self.gain_total
    }

    /// The spot kernel used to blur the patterns.
    pub fn spot_kernel(&self) -> &SpotKernel {
        &self.kernel
    }

    // ----- the per-sample chain ----------------------------------------------------------------------------

    /// One sample: beam from DAC codes (the upper two bits of each `u16` are ignored, as on a 14-bit bus), then
    /// specimen, shot noise, detector low-pass, law (4), amplifier noise, 14-bit ADC with clipping.
    #[inline]
    pub fn step(&mut self, dac_x: u16, dac_y: u16) -> u16 {
        let tx = self.x0_nm + (dac_x & CODE_MAX) as f64 * self.nm_per_lsb;
        let ty = self.x0_nm + (dac_y & CODE_MAX) as f64 * self.nm_per_lsb;
        self.beam_x = low_pass(self.beam_x, tx, self.a_coil);
        self.beam_y = low_pass(self.beam_y, ty, self.a_coil);
        self.samples += 1;
        let t = self.samples as i64 as f64;
        let sx = self.beam_x - self.drift_x_per_sample * t;
        let sy = self.beam_y - self.drift_y_per_sample * t;
        let lambda = self.electrons_at_specimen(sx, sy);
        let electrons = if self.cfg.shot_noise { self.poisson.sample(&mut self.rng, lambda) as f64 } else { lambda };
        self.det = low_pass(self.det, electrons, self.a_det);
        let mut p = self.det * self.gain_total + self.offset;
        if self.cfg.amplifier_noise_lsb > 0.0 {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            p += self.cfg.amplifier_noise_lsb * n;
        }
        // Round to nearest (halves up) and clip; (p + 0.5) as u16 truncates, which is floor for p >= -0.5.
        if p < -0.5 {
            self.clipped_low += 1;
            self.clip_flag = true;
            0
        } else if p >= CODE_MAX as f64 + 0.5 {
            self.clipped_high += 1;
            self.clip_flag = true;
            CODE_MAX
        } else {
            (p + 0.5) as i32 as u16 // -0.5 <= p < 16383.5: truncation is floor
        }
    }
}

/// One step of a first-order low-pass, y + a (x - y), snapped to x once within 1e-9 (nm or electrons): the
/// snap keeps an exponential approach to 0 out of the subnormal range, where each floating-point operation costs
/// a microcode assist (it made settling on DAC code 8192, position 0 nm, cost a third of the run time).
#[inline(always)]
fn low_pass(y: f64, x: f64, a: f64) -> f64 {
    let d = x - y;
    if d.abs() < 1e-9 {
        x
    } else {
        y + a * d
    }
}

impl AdcSource for Sem {
    #[inline]
    fn sample(&mut self, dac_x: u16, dac_y: u16) -> u16 {
        self.step(dac_x, dac_y)
    }
}
