//! A simulated scanning electron microscope (SEM) for the scan-generator co-simulation: DAC codes in, ADC codes
//! out, one call per 40 ns clock cycle, seeded and bit-reproducible.
//!
//! # What it is for
//! The FPGA scan generator of Jasper and Fatikow (CASE 2010) drives the SEM's beam through two 14-bit DACs and
//! digitises the secondary-electron (SE) detector with a 14-bit ADC at 25 MSps. [`Sem`] stands in for everything
//! between those converters: scan coils, specimen with target patterns, beam spot, SE emission with topographic
//! contrast, shot noise, detector and amplifier, the SEM's brightness/contrast stage (the paper's law (4)), and
//! the ADC. It implements [`scan_iface::AdcSource`], so the lockstep harness calls
//! [`AdcSource::sample`](scan_iface::AdcSource::sample) with the DAC codes shown after clock edge e and presents
//! the returned code on `adc_i` before edge e+1. A robot model moves the patterns between samples
//! ([`Sem::set_pattern_pose`]); the firmware's brightness/contrast tracking sets b and c ([`Sem::set_brightness`],
//! [`Sem::set_contrast`]); the Cramer-Rao bound computation uses the noise-free model
//! ([`Sem::expected_signal_at`], [`Sem::noise_variance`], [`Sem::noise_covariance`]).
//!
//! # What it is not
//! No IO, no files, no threads, no RTL and no knowledge of the scan core; no electron-matter Monte Carlo
//! (no backscattered electrons, charging, contamination, focus/depth of field, beam-induced damage), no image
//! processing. Geometry and yields are plausible models of the paper's description, not measurements.
//!
//! # The model, per sample (T = 40 ns)
//! 1. **Beam.** DAC code k (14 bit) maps to field position x = (k - 8192) * F / 16384 nm (F the field of view;
//!    field centre at code 8192, x and y along increasing codes). The scan coils are a first-order low-pass,
//!    exact for the piecewise-constant DAC output: `b[n] = b[n-1] + (1 - e^(-T/tau_coil)) (x[n] - b[n-1])`.
//!    Specimen drift shifts every pattern by (v_x, v_y) * n T.
//! 2. **Specimen.** Background yield plus, for each pattern, a yield profile over the signed distance to its
//!    outline, convolved at construction with the Gaussian spot's line-spread function (kernel summing to one),
//!    tabulated and linearly interpolated (see [`specimen`]). Patterns: the FIB-milled ring ([`RingPattern`],
//!    bright column, dark trench, bright sloped walls), the irregular particle of Fig. 3 ([`ParticlePattern`],
//!    secant-law bright rim, shape deviation at negative y) and the rotation-detecting cross ([`CrossPattern`],
//!    with how a square scan yields x, y and angle). Each pattern's position (nm) and angle (rad) is settable.
//! 3. **Emission and detection** ([`detector`], [`SemConfig::detector`]), with
//!    `n_p = I / e * T = 6.24 * I[pA] * 0.04` mean primaries per sample. Default, the cascade
//!    ([`CascadeDetector::et_tungsten`]): primaries N_p ~ Poisson(n_p); detected electrons
//!    D ~ Poisson(N_p m(x)), m(x) the detected SE per primary (SE1 following the specimen's yield map, plus the
//!    flat SE2/SE3 that backscattered electrons release); summed Everhart-Thornley pulse heights
//!    N ~ Gamma(D k, 1/k), k = 1/(F - 1), F the excess noise factor (mean D, variance D (F - 1)). Mean
//!    lambda = n_p m(x), variance lambda (F + m). The `ideal` detector ([`SemConfig::ideal`], the earlier model):
//!    N ~ Poisson(lambda), lambda = n_p * yield(beam). Exact samplers ([`poisson`], `rand_distr::Gamma`).
//! 4. **Detector bandwidth.** `s[n] = s[n-1] + (1 - e^(-T/tau_det)) (g N[n] - s[n-1])`, g the detector gain.
//! 5. **Law (4)** ([`law4`]): p = s e^(28 c) + (b - 0.496) 26000, plus amplifier noise ~ N(0, sigma_amp^2) LSB.
//! 6. **ADC.** Round to nearest; below 0 or above 16383 clips to the rail and counts
//!    ([`Sem::clipped_samples`], [`Sem::clipped_low`], [`Sem::clipped_high`], sticky [`Sem::clip_flag`]).
//!
//! # Parameters ([`SemConfig`]; defaults = [`SemConfig::tungsten`])
//! | field | unit | tungsten | noisy | clean | source of the default |
//! |---|---|---|---|---|---|
//! | `field_of_view_nm` | nm | 20000 (1.2207 nm/LSB) | = | = | holds the paper's 16 um square (Fig. 9) |
//! | `coil_time_constant_ns` | ns | 320 (8 samples) | = | = | assumption, 0.5 MHz scan-coil bandwidth |
//! | `drift_x_nm_per_s`, `drift_y_nm_per_s` | nm/s | 0 | 0 | 0 | set per experiment |
//! | `spot_sigma_nm` | nm | 5 | 8 | 3 | W cathode at tens of pA (LEO 1450: 3.5 nm at low current) |
//! | `probe_current_pa` | pA | 50 (12.5 e/sample) | 10 | 500 | "tens of pA", tungsten SEM |
//! | `background_yield` | SE/primary | 0.30 | = | = | assumption (delta times collection efficiency) |
//! | `shot_noise` | bool | true | true | true | |
//! | `detector` | | `et` cascade | = | = | [`detector`] module: yields, collection and F cited there; [`SemConfig::ideal`]: the earlier model |
//! | `detector_gain_lsb_per_electron` | LSB at c = 0 per electron | 1 | = | = | normalisation: s counts electrons |
//! | `detector_time_constant_ns` | ns | 80 | = | = | assumption, 2 MHz detector chain |
//! | `amplifier_noise_lsb` | LSB rms | 16 | 60 | 2 | assumption |
//! | `brightness` b | 0..1 | 0.55 | 0.55 | 0.55 | offset 1404 LSB keeps the trench off code 0 |
//! | `contrast` c | 0..1 | 0.22 (+ ln(0.30/0.092)/28 = 0.262 with `et`) | 0.2775 (+) | 0.1378 (+) | 473 LSB/electron (ideal); the detector's shift keeps the background level; noisy/clean keep the mean levels |
//! | `patterns` | | one ring at (0, 0) | = | = | paper Fig. 6a, 2 um |
//! | `fov_settle_ms` | ms | 20 | = | = | assumption: scan-coil range switch and eddy currents settle in tens of ms |
//! | `scene` | | None | = | = | [`SemConfig::workcell`] selects [`SceneConfig::workcell`] (1 mm field) |
//!
//! Pattern defaults (each documented on its field): ring outer/column diameter 2000/1000 nm, walls 40 nm; yields
//! column 0.45, walls 1.2, trench 0.08, outer wall 0.30; particle 2000 nm with a 35 nm bulge at -155 degrees (the shape Fig. 4 implies; `bulge_down` the earlier 200 nm towards -y); cross
//! arms 2000 x 400 nm in a 300 nm trench.
//!
//! **Normalisation of s.** With gain 1 the detector signal s is the (bandwidth-filtered) number of detected
//! electrons per sample, and the contrast gain e^(28 c) is the LSB per electron. With the ideal detector at
//! b = 0.55, c = 0.22 (473 LSB per electron, offset 1404 LSB) the default ring gives mean levels of 1877 LSB in the
//! trench, 3177 on the background, 4063 on the column and up to 8.5 k on the blurred bright walls; shot-noise
//! peaks stay below 16383, so a 50 M-sample tracking sweep does not clip (the bench reports the count), while
//! code 0 is 1400 LSB (about 90 amplifier sigma) away.
//!
//! # Magnification, view centre, stage, and the work cell (image-based initialisation)
//! Everything that takes nm takes **stage coordinates**: origin at the centre of the working range, x and y
//! along increasing DAC x and y. The field of view (DAC code 8192 at its centre) is centred on the *view
//! centre*, (0, 0) by default, so for every experiment that does not move it the stage frame is the old field
//! frame and nothing changes (the default presets give bit-for-bit the codes of the tree before these
//! additions; `tests/scene.rs` pins a checksum computed on that tree).
//! * [`Sem::set_field_of_view_um`] (1 ..= 2000 um) and [`Sem::set_view_centre_nm`] (within +-1 mm) act through
//!   the microscope's remote interface like brightness and contrast, but settle: the nominal values
//!   ([`Sem::field_of_view_um`], [`Sem::nm_per_lsb`], [`Sem::view_centre_nm`], [`Sem::dac_to_stage_nm`],
//!   [`Sem::stage_nm_to_dac`]) change at once, the beam follows exponentially and is exact after
//!   [`SemConfig::fov_settle_ms`] ([`Sem::fov_settled`], [`Sem::fov_settle_remaining_samples`]). The view
//!   centre models the SEM's stage/image shift: the specimen and the robot stay put in stage coordinates.
//! * The work cell ([`scene`], [`SceneConfig::workcell`], selected by [`SemConfig::workcell`] or
//!   [`SemConfig::with_scene`]): a microgripper-like tool with two FIB-milled rings, the 2 um particle, a
//!   ring-like and a gripper-like distractor, 60 clutter particles and texture in a 1 x 1 mm working range.
//!   The robot moves the tool with [`Sem::set_tool_pose`] (reference point in stage nm, angle in rad); ground
//!   truth: [`Sem::tool_pose`], [`Sem::pattern_positions_nm`] (the rings on the tool),
//!   [`Sem::particle_pose`], [`Sem::distractor_positions_nm`], [`Sem::clutter_positions_nm`], [`Sem::scene`].
//! * Templates for the matcher, noise-free from the same specimen model: [`render_template`] /
//!   [`render_template_with`] / [`Sem::render_template`] ([`TemplateKind::Tool`], [`TemplateKind::ToolRing`],
//!   [`TemplateKind::Particle`]) as [`Gray16`] (`image::ImageBuffer<Luma<u16>, Vec<u16>>`, 14-bit codes).
//!
//! # Lags and the beam-delay register D
//! Both low-passes delay a uniformly moving signal by 1/(e^(T/tau) - 1) samples: the coils put the beam
//! 7.51 samples behind a DAC ramp, the detector puts the signal 1.54 samples behind the beam
//! ([`Sem::detector_lag_samples`] = 2). During a constant-speed line scan the ADC code therefore lags the DAC code
//! by 9.05 samples, [`Sem::total_lag_samples`] = **9**, the value for the scan core's beam-delay register D. All
//! three presets share these dynamics (detector lag 2, total lag 9). After a jump the coils need about
//! 4.6 tau_coil (37 samples) to settle within 1 %.
//!
//! # Reproducibility and speed
//! The random stream is Xoshiro256++ from `rand_xoshiro` ([`rng`]) seeded from the `u64` passed to [`Sem::new`];
//! the same seed, configuration and call sequence give the same codes bit for bit (on the same platform and
//! math library, since table construction uses `exp`/`ln`, and with the `rand_distr` version of `Cargo.lock`,
//! whose ziggurat draws the amplifier noise and the exponential variates). The per-sample path has no allocation, no square root for
//! the ring, two to four random draws; `cargo bench -p sem-sim --bench throughput` measures it (README: 19.8 M
//! samples/s per CPU second for the default cascade detector on the shared machine, 0.77 of the ideal
//! detector's rate in the same run).
//!
//! ```
//! use scan_iface::AdcSource;
//! use sem_sim::{Sem, SemConfig, PatternId};
//!
//! let mut sem = Sem::new(SemConfig::tungsten(), 42).unwrap();
//! let centre = sem.nm_to_dac(0.0) as u16; // code 8192: the ring's centre
//! sem.settle_beam(centre, centre);
//! let code = sem.sample(centre, centre);
//! assert!(code > 3000);                    // the bright column
//! sem.set_pattern_position(PatternId(0), 250.0, 0.0).unwrap(); // a robot moved it
//! assert_eq!(sem.total_lag_samples(), 9);  // beam-delay register D
//! ```

#![warn(missing_docs)]

mod config;
pub mod detector;
mod error;
pub mod law4;
pub mod poisson;
pub mod rng;
pub mod scene;
mod sem;
pub mod specimen;
mod template;

pub use config::*;
pub use detector::{CascadeDetector, Detector, DETECTOR_NAMES};
pub use scene::{Distractor, SceneConfig, TemplateKind, ToolSpec};
pub use sem::{Gray16, PatternId, Sem, FOV_MAX_UM, FOV_MIN_UM, VIEW_CENTRE_MAX_NM};
pub use specimen::{
    CrossPattern, MilledProfile, ParticlePattern, PatternSpec, PlacedPattern, Pose, RingPattern, SpotKernel,
};
pub use template::{render_template, render_template_with, TEMPLATE_MAX_PIXELS};
