//! The simulated SEM: state, per-sample signal chain and the noise-free model.

use rand_distr::{Distribution, StandardNormal};
use scan_iface::AdcSource;

use crate::config::{
    alpha_of, check_detector_gain, check_pose, check_unit, pose_ok, ConfigError, SemConfig, CODES, CODE_MAX,
    QUANTISATION_VARIANCE_LSB2, SAMPLE_PERIOD_NS,
};
use crate::detector::{CompoundTable, Detector, PulseSum};
use crate::error::check_range;
use crate::law4;
use crate::poisson::PoissonSampler;
use crate::rng::{SeedableRng, Xoshiro256pp};
use crate::scene::{check_in_range, SceneRt, TemplateKind};
use crate::specimen::{PatternRt, PatternSpec, Pose, SpotKernel};

/// Smallest field of view [`Sem::set_field_of_view_um`] accepts (um): 0.061 nm per DAC LSB.
pub const FOV_MIN_UM: f64 = 1.0;
/// Largest field of view [`Sem::set_field_of_view_um`] accepts (um): 2 mm, 122 nm per DAC LSB (a low
/// magnification of about 50x on a 10 cm display).
pub const FOV_MAX_UM: f64 = 2000.0;
/// The view centre ([`Sem::set_view_centre_nm`]) may be anywhere within +-1 mm of the stage origin (nm).
pub const VIEW_CENTRE_MAX_NM: f64 = 1_000_000.0;

/// A 16-bit greyscale image (pixel values are 14-bit ADC codes, 0 ..= 16383, unless said otherwise).
pub type Gray16 = image::ImageBuffer<image::Luma<u16>, Vec<u16>>;

/// A magnification or view-centre change in progress: the actual values approach the targets exponentially and
/// snap to them at `deadline`.
#[derive(Clone, Debug)]
struct Settle {
    deadline: u64,
    /// Per-sample decay factor of the remaining error.
    k: f64,
}

/// The cascade detector's samplers: the compound count's tables (per-primary means up to
/// [`crate::detector::COMPOUND_MAX_M`]), else primaries then detected counts (two Poisson draws; the primaries' sampler keeps its
/// own fractional-part process), and the pulse-height sum.
#[derive(Clone, Debug)]
struct Cascade {
    table: Option<std::sync::Arc<CompoundTable>>,
    primaries: PoissonSampler,
    pulses: PulseSum,
    inv_primaries: f64,
}

/// Handle of a pattern on the specimen (its index in order of addition, config patterns first).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PatternId(pub usize);

/// The simulated SEM; implements [`AdcSource`]. See the crate documentation for the model.
#[derive(Clone, Debug)]
pub struct Sem {
    cfg: SemConfig,
    seed: u64,
    // derived constants
    /// Nominal nm per LSB (at the set field of view).
    nm_per_lsb: f64,
    /// Field-frame position of code 0 (nominal): -8192 nm_per_lsb.
    x0_nm: f64,
    /// Nominal view centre (stage nm).
    view: (f64, f64),
    /// Stage position of code 0 per axis, nominal: view + x0_nm.
    nx0: (f64, f64),
    /// What the beam actually sees (differs from the nominal values while a change settles).
    lsb_act: f64,
    x0x: f64,
    x0y: f64,
    settle: Option<Settle>,
    settle_samples: u64,
    scene: Option<SceneRt>,
    a_coil: f64,
    a_det: f64,
    primaries: f64,
    drift_x_per_sample: f64,
    drift_y_per_sample: f64,
    gain_total: f64,
    offset: f64,
    kernel: SpotKernel,
    poisson: PoissonSampler,
    /// Detected electrons per primary = yield_scale * yield + yield_offset (ideal detector: 1, 0).
    yield_scale: f64,
    yield_offset: f64,
    /// The cascade detector's draws (None: the ideal detector).
    cascade: Option<Box<Cascade>>,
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
        let x0_nm = -0.5 * CODES * nm_per_lsb;
        let scene = cfg.scene.as_ref().map(|sc| SceneRt::new(sc, &kernel, cfg.background_yield));
        let (yield_scale, yield_offset) = cfg.detector.yield_map(cfg.background_yield);
        let poisson = PoissonSampler::new(&mut rng);
        let cascade = match cfg.detector {
            Detector::Ideal => None,
            Detector::Cascade(c) => {
                let np = cfg.primaries_per_sample();
                Some(Box::new(Cascade {
                    table: CompoundTable::new(np).map(std::sync::Arc::new),
                    primaries: PoissonSampler::new(&mut rng),
                    pulses: PulseSum::new(c.excess_noise_factor),
                    inv_primaries: if np > 0.0 { 1.0 / np } else { 0.0 },
                }))
            }
        };
        let mut sem = Self {
            seed,
            nm_per_lsb,
            x0_nm,
            view: (0.0, 0.0),
            nx0: (0.0 + x0_nm, 0.0 + x0_nm),
            lsb_act: nm_per_lsb,
            x0x: 0.0 + x0_nm,
            x0y: 0.0 + x0_nm,
            settle: None,
            settle_samples: (cfg.fov_settle_ms * 1e6 / SAMPLE_PERIOD_NS).round() as u64,
            scene,
            a_coil: alpha_of(cfg.coil_time_constant_ns),
            a_det: alpha_of(cfg.detector_time_constant_ns),
            primaries: cfg.primaries_per_sample(),
            drift_x_per_sample: cfg.drift_x_nm_per_s * dt,
            drift_y_per_sample: cfg.drift_y_nm_per_s * dt,
            gain_total: 0.0,
            offset: 0.0,
            kernel,
            poisson,
            yield_scale,
            yield_offset,
            cascade,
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
        if !pose_ok(pose) {
            check_pose(&format!("patterns[{}].pose", id.0), pose)?;
        }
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

    /// nm per DAC LSB at the nominal field of view (what the firmware calibrates with; the beam reaches it once
    /// a change has settled, see [`Sem::actual_nm_per_lsb`]).
    pub fn nm_per_lsb(&self) -> f64 {
        self.nm_per_lsb
    }

    /// Field-frame position (nm, relative to the view centre) of DAC code `code` (may be fractional):
    /// (code - 8192) * nm_per_lsb at the nominal field of view. With the view centre at the stage origin (the
    /// default, and all experiments before the work-cell scene) this is also the stage coordinate.
    pub fn dac_to_nm(&self, code: f64) -> f64 {
        self.x0_nm + code * self.nm_per_lsb
    }

    /// DAC code (fractional) of field-frame position `nm`; inverse of [`Sem::dac_to_nm`].
    pub fn nm_to_dac(&self, nm: f64) -> f64 {
        (nm - self.x0_nm) / self.nm_per_lsb
    }

    /// Stage position (nm) of DAC codes (`dac_x`, `dac_y`) (may be fractional) at the nominal field of view and
    /// view centre: `view + (code - 8192) * fov / 16384` per axis.
    pub fn dac_to_stage_nm(&self, dac_x: f64, dac_y: f64) -> (f64, f64) {
        (self.nx0.0 + dac_x * self.nm_per_lsb, self.nx0.1 + dac_y * self.nm_per_lsb)
    }

    /// Fractional DAC codes of stage position (`x_nm`, `y_nm`); inverse of [`Sem::dac_to_stage_nm`] (not
    /// limited to the DAC range).
    pub fn stage_nm_to_dac(&self, x_nm: f64, y_nm: f64) -> (f64, f64) {
        ((x_nm - self.nx0.0) / self.nm_per_lsb, (y_nm - self.nx0.1) / self.nm_per_lsb)
    }

    // ----- magnification and view centre -------------------------------------------------------------------

    /// Sets the field of view (um, the width and height the 14-bit DAC range spans; range
    /// [`FOV_MIN_UM`] ..= [`FOV_MAX_UM`]) through the microscope's remote interface. The nominal value (used by
    /// [`Sem::nm_per_lsb`], [`Sem::dac_to_stage_nm`], ...) changes at once; what the beam actually does
    /// approaches it exponentially and is exact after [`SemConfig::fov_settle_ms`] (see [`Sem::fov_settled`]):
    /// an image taken earlier is scaled wrongly. Setting the current value again changes nothing (no settle).
    /// The state is unchanged on error.
    pub fn set_field_of_view_um(&mut self, fov_um: f64) -> Result<(), ConfigError> {
        check_range("field_of_view_um", fov_um, FOV_MIN_UM, FOV_MAX_UM, "um")?;
        if fov_um * 1000.0 == self.cfg.field_of_view_nm {
            return Ok(()); // no change, nothing to settle
        }
        self.cfg.field_of_view_nm = fov_um * 1000.0;
        self.nm_per_lsb = self.cfg.nm_per_lsb();
        self.x0_nm = -0.5 * CODES * self.nm_per_lsb;
        self.retarget();
        Ok(())
    }

    /// The nominal field of view (um).
    pub fn field_of_view_um(&self) -> f64 {
        self.cfg.field_of_view_nm * 1e-3
    }

    /// Moves the centre of the field of view (DAC code 8192) to stage position (`x_nm`, `y_nm`), each within
    /// +-[`VIEW_CENTRE_MAX_NM`]. Modelled as the SEM's stage/image shift through the remote interface: the
    /// specimen, the tool and everything on the stage stay where they are in stage coordinates, the beam's
    /// field moves. It settles like a magnification change ([`SemConfig::fov_settle_ms`]). (On a real SEM a
    /// beam shift reaches tens of um and a stage move takes longer; the model does not distinguish the two.)
    pub fn set_view_centre_nm(&mut self, x_nm: f64, y_nm: f64) -> Result<(), ConfigError> {
        let m = VIEW_CENTRE_MAX_NM;
        check_range("view_centre.x_nm", x_nm, -m, m, "nm")?;
        check_range("view_centre.y_nm", y_nm, -m, m, "nm")?;
        if (x_nm, y_nm) == self.view {
            return Ok(()); // no change, nothing to settle
        }
        self.view = (x_nm, y_nm);
        self.retarget();
        Ok(())
    }

    /// The nominal view centre (stage nm).
    pub fn view_centre_nm(&self) -> (f64, f64) {
        self.view
    }

    /// Whether the last magnification/view-centre change has settled (true if there was none).
    pub fn fov_settled(&self) -> bool {
        self.settle.is_none()
    }

    /// Samples until the last change has settled (0 if settled).
    pub fn fov_settle_remaining_samples(&self) -> u64 {
        self.settle.as_ref().map_or(0, |s| s.deadline.saturating_sub(self.samples))
    }

    /// The nm per LSB the beam actually has now (equal to [`Sem::nm_per_lsb`] once settled).
    pub fn actual_nm_per_lsb(&self) -> f64 {
        self.lsb_act
    }

    fn retarget(&mut self) {
        self.nx0 = (self.view.0 + self.x0_nm, self.view.1 + self.x0_nm);
        if self.settle_samples == 0 {
            self.snap();
            return;
        }
        // The remaining error decays by 1000 over the settle time (0.1 %), then snaps to zero.
        let k = (-(1000f64.ln()) / self.settle_samples as f64).exp();
        self.settle = Some(Settle { deadline: self.samples + self.settle_samples, k });
    }

    fn snap(&mut self) {
        self.lsb_act = self.nm_per_lsb;
        self.x0x = self.nx0.0;
        self.x0y = self.nx0.1;
        self.settle = None;
    }

    #[cold]
    fn advance_settle(&mut self) {
        let Some(s) = &self.settle else { return };
        // Called before the sample is counted: the sample that brings the count to the deadline is exact.
        if self.samples + 1 >= s.deadline {
            self.snap();
        } else {
            let k = s.k;
            self.lsb_act = self.nm_per_lsb + (self.lsb_act - self.nm_per_lsb) * k;
            self.x0x = self.nx0.0 + (self.x0x - self.nx0.0) * k;
            self.x0y = self.nx0.1 + (self.x0y - self.nx0.1) * k;
        }
    }

    // ----- the work-cell scene -----------------------------------------------------------------------------

    /// The scene configuration, if the SEM was built with one ([`SemConfig::scene`]); the tool pose in it is
    /// the current one.
    pub fn scene(&self) -> Option<&crate::scene::SceneConfig> {
        self.scene.as_ref().map(|s| &s.cfg)
    }

    /// Moves the tool (its reference point, stage nm, and angle, rad); takes effect from the next sample. The
    /// reference point must lie inside the working range (|x|, |y| <= working_range_nm / 2); errors if the SEM
    /// has no scene or the pose is out of range (state unchanged).
    pub fn set_tool_pose(&mut self, x_nm: f64, y_nm: f64, angle_rad: f64) -> Result<(), ConfigError> {
        let Some(sc) = &mut self.scene else {
            return Err(ConfigError::new(
                "scene".into(),
                f64::NAN,
                "a SemConfig with a scene (SemConfig::workcell)".into(),
            ));
        };
        let pose = Pose::new(x_nm, y_nm, angle_rad);
        check_in_range("tool_pose", pose, sc.cfg.half_range_nm())?;
        sc.set_tool_pose(pose);
        Ok(())
    }

    /// The tool's pose (stage nm, rad; specimen drift comes on top), or None without a scene.
    pub fn tool_pose(&self) -> Option<Pose> {
        self.scene.as_ref().map(|s| s.tool_pose())
    }

    /// Stage positions (nm) of the rings on the tool, in the order of [`crate::ToolSpec::rings_nm`]
    /// (empty without a scene; specimen drift comes on top).
    pub fn pattern_positions_nm(&self) -> Vec<(f64, f64)> {
        self.scene.as_ref().map_or_else(Vec::new, |s| s.ring_positions())
    }

    /// The 2 um particle's pose (stage nm, rad), or None without a scene.
    pub fn particle_pose(&self) -> Option<Pose> {
        self.scene.as_ref().map(|s| s.cfg.particle_pose)
    }

    /// Stage positions (nm) of the look-alike distractors ([`crate::SceneConfig::distractors`], in order).
    pub fn distractor_positions_nm(&self) -> Vec<(f64, f64)> {
        self.scene
            .as_ref()
            .map_or_else(Vec::new, |s| s.cfg.distractors.iter().map(|d| (d.pose().x_nm, d.pose().y_nm)).collect())
    }

    /// Stage positions (nm) of the clutter particles (as generated from the scene's seed).
    pub fn clutter_positions_nm(&self) -> Vec<(f64, f64)> {
        self.scene.as_ref().map_or_else(Vec::new, |s| s.cfg.clutter().iter().map(|(_, p)| (p.x_nm, p.y_nm)).collect())
    }

    /// Noise-free template of `kind` with this SEM's spot, background, brightness and contrast: see
    /// [`crate::render_template_with`].
    pub fn render_template(
        &self,
        kind: TemplateKind,
        pixel_nm: f64,
        width: u32,
        height: u32,
    ) -> Result<Gray16, ConfigError> {
        crate::render_template_with(&self.cfg, kind, pixel_nm, width, height)
    }

    /// Current beam position (nm, stage frame), after the scan-coil low-pass.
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
        self.beam_x = self.x0x + (dac_x & CODE_MAX) as f64 * self.lsb_act;
        self.beam_y = self.x0y + (dac_y & CODE_MAX) as f64 * self.lsb_act;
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
        if let Some(sc) = &self.scene {
            yld += sc.contrast_at(x, y);
        }
        (self.yield_scale * yld.max(0.0) + self.yield_offset) * self.primaries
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
        if let Some(sc) = &self.scene {
            yld += sc.contrast_at(x_nm - dx, y_nm - dy);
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

    /// [`Sem::expected_signal_at`] at a (fractional) DAC position (nominal field of view and view centre).
    pub fn expected_signal_at_dac(&self, dac_x: f64, dac_y: f64) -> f64 {
        let (x, y) = self.dac_to_stage_nm(dac_x, dac_y);
        self.expected_signal_at(x, y)
    }

    /// Per-sample variance (LSB^2) of the ADC value whose mean is `mean` (LSB, as from
    /// [`Sem::expected_signal_at`]), beam at rest, no clipping:
    ///
    /// var = G^2 * a/(2 - a) * V(lambda) + sigma_amp^2 + 1/12,
    ///
    /// with G = detector gain * e^(28 c) (LSB per electron), lambda = (mean - (b - k2) k3) / G the mean
    /// detected electrons (0 if the mean is below the offset), V(lambda) the variance of the per-sample signal
    /// ([`Detector::signal_variance`]: lambda for the ideal Poisson detector, lambda (F + lambda / n_p) for the
    /// cascade, n_p the mean primaries per sample and F the excess noise factor; 0 if shot noise is off),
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
        self.gain_total * self.gain_total * a / (2.0 - a) * self.cfg.detector.signal_variance(lambda, self.primaries)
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
        if self.settle.is_some() {
            self.advance_settle();
        }
        let tx = self.x0x + (dac_x & CODE_MAX) as f64 * self.lsb_act;
        let ty = self.x0y + (dac_y & CODE_MAX) as f64 * self.lsb_act;
        self.beam_x = low_pass(self.beam_x, tx, self.a_coil);
        self.beam_y = low_pass(self.beam_y, ty, self.a_coil);
        self.samples += 1;
        let t = self.samples as i64 as f64;
        let sx = self.beam_x - self.drift_x_per_sample * t;
        let sy = self.beam_y - self.drift_y_per_sample * t;
        let lambda = self.electrons_at_specimen(sx, sy);
        let electrons = if !self.cfg.shot_noise {
            lambda
        } else if let Some(c) = &mut self.cascade {
            // The compound count of detected electrons (table, or primaries then detected electrons given the
            // primaries), then their summed pulse heights.
            let m = lambda * c.inv_primaries;
            let d = match c.table.as_ref().and_then(|t| t.sample(&mut self.rng, m)) {
                Some(d) => d,
                None => {
                    let np = c.primaries.sample(&mut self.rng, self.primaries);
                    if np == 0 {
                        0
                    } else {
                        self.poisson.sample(&mut self.rng, np as f64 * m)
                    }
                }
            };
            c.pulses.sample(&mut self.rng, d)
        } else {
            self.poisson.sample(&mut self.rng, lambda) as f64
        };
        self.det = low_pass(self.det, electrons, self.a_det);
        let mut p = self.det * self.gain_total + self.offset;
        if self.cfg.amplifier_noise_lsb > 0.0 {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            p += self.cfg.amplifier_noise_lsb * n;
        }
        // Round to nearest (halves up) and clip; truncating p + 0.5 is floor for p >= -0.5.
        if p >= -0.5 && p < CODE_MAX as f64 + 0.5 {
            // SAFETY: 0 <= p + 0.5 < 16384 (NaN fails the test), in u16's range.
            unsafe { (p + 0.5).to_int_unchecked::<u16>() }
        } else if p >= CODE_MAX as f64 + 0.5 {
            self.clipped_high += 1;
            self.clip_flag = true;
            CODE_MAX
        } else {
            // below -0.5 (or NaN, which no finite configuration produces)
            self.clipped_low += 1;
            self.clip_flag = true;
            0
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
