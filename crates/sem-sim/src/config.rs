//! SEM parameters, presets and validation.

use crate::detector::Detector;
pub use crate::error::ConfigError;
use crate::error::{check_range, check_yield};
use crate::law4;
use crate::specimen::{PatternSpec, PlacedPattern, Pose, RingPattern};

/// One ADC sample = one scan-generator clock: 40 ns (25 MHz, paper Section II-C).
pub const SAMPLE_PERIOD_NS: f64 = 40.0;
/// DAC and ADC resolution (bits), paper Fig. 7.
pub const CONVERTER_BITS: u32 = 14;
/// Largest DAC/ADC code, 2^14 - 1.
pub const CODE_MAX: u16 = (1 << CONVERTER_BITS) - 1;
/// Number of DAC codes across the field of view, 2^14.
pub const CODES: f64 = (1u32 << CONVERTER_BITS) as f64;
/// Elementary charge (C, exact SI value): 1 pA for 1 us carries 1e-18 / e = 6.2415 electrons.
pub const ELEMENTARY_CHARGE_C: f64 = 1.602_176_634e-19;
/// Variance of rounding to integer ADC codes (LSB^2), included in [`crate::Sem::noise_variance`].
pub const QUANTISATION_VARIANCE_LSB2: f64 = 1.0 / 12.0;

/// Every parameter of the simulated SEM. Construct from a preset ([`SemConfig::tungsten`], the [`Default`],
/// [`SemConfig::noisy`], [`SemConfig::clean`]) and change fields as needed; [`crate::Sem::new`] validates.
#[derive(Clone, Debug, PartialEq)]
pub struct SemConfig {
    /// Width and height of the field of view the 14-bit DAC range spans (nm); one DAC LSB is
    /// `field_of_view_nm / 16384`. Default 20000 nm (1.2207 nm/LSB): a magnification that holds the paper's 16 um
    /// square trajectory (Fig. 9) with margin and resolves well below its < 10 nm accuracy. Range (0, 1e7].
    pub field_of_view_nm: f64,
    /// Time constant of the scan coils' first-order low-pass from DAC code to beam position (ns); 0 = ideal.
    /// Default 320 ns (8 samples, -3 dB at 0.5 MHz): assumption for an external scan interface at this field
    /// size; a jump settles to 1 % in 4.6 tau = 1.5 us = 37 samples. Range [0, 1e6].
    pub coil_time_constant_ns: f64,
    /// Linear specimen drift in x (nm/s), applied to all patterns from time zero. Default 0. Range |v| <= 1e6.
    pub drift_x_nm_per_s: f64,
    /// Linear specimen drift in y (nm/s). Default 0. Range |v| <= 1e6.
    pub drift_y_nm_per_s: f64,
    /// Standard deviation of the circular Gaussian beam spot (nm). Default 5 nm (FWHM 11.8 nm): a tungsten
    /// cathode at tens of pA, coarser than the LEO 1450's 3.5 nm resolution specification (which holds at a few
    /// pA). Range [0.1, 1000].
    pub spot_sigma_nm: f64,
    /// Probe current (pA); primary electrons per sample `n = I / e * 40 ns = 6.24 * I[pA] * 0.04 us`. Default 50 pA
    /// (n = 12.5): a typical tungsten-SEM imaging current (tens of pA). Range [0, 1e6].
    pub probe_current_pa: f64,
    /// Detected SE per primary electron on the plain specimen surface. Default 0.30 (assumption: SE yield of a
    /// Si/oxide surface at 10-20 kV times ET-detector collection efficiency). Range [0, 100].
    pub background_yield: f64,
    /// Whether the detected signal is random (true: the [`SemConfig::detector`] model's draws) or equal to its
    /// mean (false). Default true.
    pub shot_noise: bool,
    /// The detector chain ([`crate::detector`]): the emission cascade and Everhart-Thornley gain noise
    /// ([`Detector::Cascade`], default [`crate::CascadeDetector::et_tungsten`]) or the earlier ideal model
    /// ([`Detector::Ideal`]: Poisson(n_p * yield), with the yields read as detected SE per primary). Change it
    /// with [`SemConfig::with_detector`], which keeps the background's mean level.
    pub detector: Detector,
    /// Detector gain: the signal s of law (4) per detected electron, in "ADC LSB at contrast c = 0". Default 1,
    /// i.e. s is the (bandwidth-filtered) detected electron count per sample; the contrast setting then supplies
    /// the gain e^(28 c). Range (0, 1e9].
    pub detector_gain_lsb_per_electron: f64,
    /// Time constant of the detector/video amplifier's first-order low-pass (ns); 0 = unlimited bandwidth.
    /// Default 80 ns (-3 dB at 2 MHz, assumption for an ET detector chain at fast scan). Range [0, 1e6].
    pub detector_time_constant_ns: f64,
    /// Standard deviation of the Gaussian amplifier noise at the ADC input (ADC LSB, independent of b and c).
    /// Default 16 LSB (assumption: a few mV on the +-10 V video signal). Range [0, 16384].
    pub amplifier_noise_lsb: f64,
    /// Brightness b of law (4), 0..1. Default 0.55: offset (b - 0.496) * 26000 = 1404 LSB, so the dark trench
    /// stays clear of code 0. Settable at run time ([`crate::Sem::set_brightness`]).
    pub brightness: f64,
    /// Contrast c of law (4), 0..1. Default 0.22: gain e^(28 c) = 473 LSB per detected electron, so the default
    /// ring spans about 1.9 k (trench) .. 8.5 k (bright wall) LSB mean with noise peaks below 16383 (see the crate
    /// documentation). Settable at run time ([`crate::Sem::set_contrast`]).
    pub contrast: f64,
    /// The patterns on the specimen with their initial poses. Default: one [`RingPattern::default`] at (0, 0).
    pub patterns: Vec<PlacedPattern>,
    /// Settle time of a magnification or view-centre change through the remote interface
    /// ([`crate::Sem::set_field_of_view_um`], [`crate::Sem::set_view_centre_nm`]) (ms): the actual field
    /// approaches the new one exponentially (the error falls by 1000 over this time) and is exact after it.
    /// Default 20 ms (assumption: a real SEM's scan-coil amplifier range switch and the eddy currents in the
    /// coils' yokes settle in tens of ms; remote-control round trips of brightness/contrast/magnification are
    /// of the same order). Range 0 ..= 10 000 ms.
    pub fov_settle_ms: f64,
    /// The work-cell scene (tool, particle, clutter, texture) on top of `patterns`, or None (the default, and
    /// every existing experiment: exactly the specimen of `patterns`). See [`crate::scene`].
    pub scene: Option<crate::scene::SceneConfig>,
}

impl Default for SemConfig {
    fn default() -> Self {
        Self::tungsten()
    }
}

impl SemConfig {
    /// A tungsten-cathode SEM like the paper's Zeiss LEO 1450 (the default): 50 pA, sigma 5 nm, 20 um field,
    /// coil tau 320 ns, detector tau 80 ns, amplifier noise 16 LSB, b = 0.55, the realistic ET detector
    /// ([`crate::CascadeDetector::et_tungsten`]) with the contrast raised from 0.22 so that the background keeps
    /// the level it has with the ideal detector, one default ring at the field centre. See the field
    /// documentation for each value's source.
    pub fn tungsten() -> Self {
        Self::tungsten_with(Detector::default())
    }

    /// The tungsten preset with the earlier ideal detector ([`Detector::Ideal`], contrast 0.22): exactly the
    /// configuration of the tree before the detector model, codes included (`tests/sem.rs` pins a checksum).
    pub fn ideal() -> Self {
        Self::tungsten_with(Detector::Ideal)
    }

    /// The tungsten preset with `detector` (background level kept, see [`SemConfig::with_detector`]).
    pub fn tungsten_with(detector: Detector) -> Self {
        Self::tungsten_ideal_base().with_detector(detector)
    }

    /// [`SemConfig::noisy`] with `detector`.
    pub fn noisy_with(detector: Detector) -> Self {
        Self::noisy_ideal_base().with_detector(detector)
    }

    /// [`SemConfig::clean`] with `detector`.
    pub fn clean_with(detector: Detector) -> Self {
        Self::clean_ideal_base().with_detector(detector)
    }

    /// This configuration with `detector` instead of its own, the contrast c of law (4) changed by
    /// ln(m_old / m_new) / 28, m the detected electrons per primary on the flat background under each model, so
    /// that the background keeps its mean ADC level (as an operator would readjust). Changing to the same
    /// detector changes nothing. The contrast may leave 0..1 for extreme detectors: [`crate::Sem::new`] rejects
    /// that with the field named.
    pub fn with_detector(self, detector: Detector) -> Self {
        if detector == self.detector {
            return self;
        }
        let m_old = self.detector.background_detected(self.background_yield);
        let m_new = detector.background_detected(self.background_yield);
        let contrast =
            if m_old > 0.0 && m_new > 0.0 { self.contrast + (m_old / m_new).ln() / law4::K1 } else { self.contrast };
        Self { detector, contrast, ..self }
    }

    fn tungsten_ideal_base() -> Self {
        Self {
            field_of_view_nm: 20_000.0,
            coil_time_constant_ns: 320.0,
            drift_x_nm_per_s: 0.0,
            drift_y_nm_per_s: 0.0,
            spot_sigma_nm: 5.0,
            probe_current_pa: 50.0,
            background_yield: 0.30,
            shot_noise: true,
            detector: Detector::Ideal,
            detector_gain_lsb_per_electron: 1.0,
            detector_time_constant_ns: 80.0,
            amplifier_noise_lsb: 16.0,
            brightness: 0.55,
            contrast: 0.22,
            patterns: vec![PlacedPattern { spec: PatternSpec::Ring(RingPattern::default()), pose: Pose::default() }],
            fov_settle_ms: 20.0,
            scene: None,
        }
    }

    /// The tungsten preset looking at the work cell ([`crate::SceneConfig::workcell`]): no free patterns, field
    /// of view 1 mm (a low-magnification overview of the 1 x 1 mm working range, 61 nm per LSB), view centred
    /// on the stage origin.
    pub fn workcell() -> Self {
        Self::tungsten().with_scene(crate::scene::SceneConfig::workcell())
    }

    /// This configuration with `scene` instead of the free patterns and a 1 mm field of view.
    pub fn with_scene(self, scene: crate::scene::SceneConfig) -> Self {
        Self { patterns: Vec::new(), scene: Some(scene), field_of_view_nm: 1_000_000.0, ..self }
    }

    /// Poor imaging conditions: 10 pA (2.5 primaries per sample), sigma 8 nm, amplifier noise 60 LSB; contrast
    /// raised by ln(5)/28 so the mean levels equal the tungsten preset's (as an operator would), which makes the
    /// shot noise 5 times larger relative to the signal. Dynamics as tungsten. Single-electron bursts on the
    /// bright walls occasionally reach the top rail: about 5 in 10^6 samples of the bench's tracking sweep clip
    /// (counted, as on a real SEM at this setting).
    pub fn noisy() -> Self {
        Self::noisy_with(Detector::default())
    }

    fn noisy_ideal_base() -> Self {
        Self {
            spot_sigma_nm: 8.0,
            probe_current_pa: 10.0,
            amplifier_noise_lsb: 60.0,
            contrast: 0.22 + 5f64.ln() / law4::K1,
            ..Self::tungsten_ideal_base()
        }
    }

    /// Idealised, low-noise conditions for checking algorithms (not a physical tungsten operating point): 500 pA
    /// (125 primaries per sample), sigma 3 nm, amplifier noise 2 LSB; contrast lowered by ln(10)/28 so the mean
    /// levels equal the tungsten preset's. Dynamics as tungsten.
    pub fn clean() -> Self {
        Self::clean_with(Detector::default())
    }

    fn clean_ideal_base() -> Self {
        Self {
            spot_sigma_nm: 3.0,
            probe_current_pa: 500.0,
            amplifier_noise_lsb: 2.0,
            contrast: 0.22 - 10f64.ln() / law4::K1,
            ..Self::tungsten_ideal_base()
        }
    }

    /// Checks every parameter; the error names the first offending field and its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let fov = self.field_of_view_nm;
        if !(fov.is_finite() && fov > 0.0 && fov <= 1e7) {
            return Err(ConfigError::new("field_of_view_nm".into(), fov, "0 <..= 1e7 nm (finite)".into()));
        }
        check_range("coil_time_constant_ns", self.coil_time_constant_ns, 0.0, 1e6, "ns")?;
        check_range("drift_x_nm_per_s", self.drift_x_nm_per_s, -1e6, 1e6, "nm/s")?;
        check_range("drift_y_nm_per_s", self.drift_y_nm_per_s, -1e6, 1e6, "nm/s")?;
        check_range("spot_sigma_nm", self.spot_sigma_nm, 0.1, 1000.0, "nm")?;
        check_range("probe_current_pa", self.probe_current_pa, 0.0, 1e6, "pA")?;
        check_yield("background_yield", self.background_yield)?;
        self.detector.validate()?;
        check_detector_gain(self.detector_gain_lsb_per_electron)?;
        check_range("detector_time_constant_ns", self.detector_time_constant_ns, 0.0, 1e6, "ns")?;
        check_range("amplifier_noise_lsb", self.amplifier_noise_lsb, 0.0, 16384.0, "LSB")?;
        check_unit("brightness", self.brightness)?;
        check_unit("contrast", self.contrast)?;
        for (i, p) in self.patterns.iter().enumerate() {
            check_pose(&format!("patterns[{i}].pose"), p.pose)?;
            p.spec.validate(&format!("patterns[{i}]"))?;
        }
        check_range("fov_settle_ms", self.fov_settle_ms, 0.0, 10_000.0, "ms")?;
        if let Some(sc) = &self.scene {
            sc.validate()?;
        }
        Ok(())
    }

    /// Size of one DAC LSB in nm: `field_of_view_nm / 16384`.
    pub fn nm_per_lsb(&self) -> f64 {
        self.field_of_view_nm / CODES
    }

    /// Primary electrons per 40 ns sample: I / e * 40 ns (12.48 at 50 pA).
    pub fn primaries_per_sample(&self) -> f64 {
        self.probe_current_pa * 1e-12 / ELEMENTARY_CHARGE_C * SAMPLE_PERIOD_NS * 1e-9
    }

    /// Lag (samples) of the scan coils' discrete low-pass behind a DAC ramp: 1 / (e^(T/tau) - 1) with T = 40 ns
    /// (7.51 for tau = 320 ns).
    pub fn coil_lag_samples_exact(&self) -> f64 {
        lag_of(self.coil_time_constant_ns)
    }

    /// Lag (samples) of the detector signal behind the beam for a uniformly moving beam: the centroid of the
    /// detector low-pass's impulse response, 1 / (e^(T/tau) - 1) (1.54 for tau = 80 ns).
    pub fn detector_lag_samples_exact(&self) -> f64 {
        lag_of(self.detector_time_constant_ns)
    }

    /// [`SemConfig::detector_lag_samples_exact`] rounded to whole samples (2 for the tungsten preset).
    pub fn detector_lag_samples(&self) -> u32 {
        self.detector_lag_samples_exact().round() as u32
    }

    /// Total lag of the ADC code behind the DAC code during a line scan at constant speed (coil + detector),
    /// rounded to whole samples (9 for all three presets): the value for the scan generator's beam-delay
    /// register D.
    pub fn total_lag_samples(&self) -> u32 {
        (self.coil_lag_samples_exact() + self.detector_lag_samples_exact()).round() as u32
    }
}

/// Lag of y[n] = y[n-1] + (1 - e^(-T/tau)) (x[n] - y[n-1]) behind a ramp (samples).
fn lag_of(tau_ns: f64) -> f64 {
    if tau_ns <= 0.0 {
        0.0
    } else {
        1.0 / (SAMPLE_PERIOD_NS / tau_ns).exp_m1()
    }
}

/// Per-sample smoothing factor a = 1 - e^(-T/tau) of a first-order low-pass (exact for a piecewise-constant input).
pub(crate) fn alpha_of(tau_ns: f64) -> f64 {
    if tau_ns <= 0.0 {
        1.0
    } else {
        -(-SAMPLE_PERIOD_NS / tau_ns).exp_m1()
    }
}

/// The detector gain's range, 0 <..= 1e9 LSB (at c = 0) per electron, finite (field `detector_gain_lsb_per_electron`).
pub(crate) fn check_detector_gain(g: f64) -> Result<(), ConfigError> {
    if g.is_finite() && g > 0.0 && g <= 1e9 {
        Ok(())
    } else {
        Err(ConfigError::new(
            "detector_gain_lsb_per_electron".into(),
            g,
            "0 <..= 1e9 LSB (at c = 0) per electron (finite)".into(),
        ))
    }
}

pub(crate) fn check_unit(field: &str, v: f64) -> Result<(), ConfigError> {
    check_range(field, v, 0.0, 1.0, "(fraction of the SEM's 0..100 % setting)")
}

/// Allowed pattern positions (nm, each axis) and angles (rad).
const POSE_NM_MAX: f64 = 1e7;
const POSE_RAD_MAX: f64 = 1e6;

/// Whether [`check_pose`] accepts `p`, without building its field names: the experiments move a pattern every
/// few cycles, and formatting the three names each time cost about a tenth of a closed loop's run time.
#[inline]
pub(crate) fn pose_ok(p: Pose) -> bool {
    let ok = |v: f64, m: f64| v.is_finite() && (-m..=m).contains(&v);
    ok(p.x_nm, POSE_NM_MAX) && ok(p.y_nm, POSE_NM_MAX) && ok(p.angle_rad, POSE_RAD_MAX)
}

pub(crate) fn check_pose(field: &str, p: Pose) -> Result<(), ConfigError> {
    check_range(&format!("{field}.x_nm"), p.x_nm, -POSE_NM_MAX, POSE_NM_MAX, "nm")?;
    check_range(&format!("{field}.y_nm"), p.y_nm, -POSE_NM_MAX, POSE_NM_MAX, "nm")?;
    check_range(&format!("{field}.angle_rad"), p.angle_rad, -POSE_RAD_MAX, POSE_RAD_MAX, "rad")
}
