//! Image-based initialisation and recovery (paper Section III-C): find the target by template matching on SEM
//! images the scan generator itself acquires, coarse to fine, and hand a position over to line-scan tracking.
//!
//! # The state machine
//! [`Acquisition`] is driven from outside like the [`crate::Tracker`]: the caller asks [`Acquisition::poll`] at
//! the current clock cycle for the next [`Action`] (none while it waits for a magnification change to settle or
//! for a match to be computed), carries it out, and hands every acquired image back with
//! [`Acquisition::on_image`]. The firmware never touches the microscope or the core itself.
//!
//! ```text
//!  coarse view ──► coarse image ──► match (coarse template) ──► not found: again (more averaging), then give up
//!   (SetView,        (Image)            │ found (peak NCC and peak-to-second ratio pass)
//!    settle)                            ▼
//!            predicted target = match position + known offset (indirect: tool -> ring; direct: 0)
//!                                       ▼
//!  tracking view centred on the prediction (SetView, settle)
//!                                       ▼
//!  window around the prediction ──► match (fine template) ──► not found: window x grow, up to the whole field,
//!   (Image, constant pixel size)        │                         then back to the coarse view
//!                                       ▼ found
//!             (target_field_nm != 0: shift the view so that the ring lands there; SetView, settle)
//!                               Done(Locked): position in the tracking field -> Tracker::add_pattern
//! ```
//!
//! * **Indirect mode** ([`Mode::Indirect`]): the coarse template is the tool (a microgripper, tens of um) in a
//!   low-magnification image (field of view >= 200 um); the pattern's offset on the tool is known
//!   (`offset_nm`, tool frame at angle 0), so the prediction is tool + offset. The fine template is the ring.
//! * **Direct mode** ([`Mode::Direct`]): the coarse template is the object itself (e.g. the 2 um particle) in an
//!   image whose magnification resolves it; offset 0.
//! * **Recovery** ([`Acquisition::recover`]): after a lost pattern, the window around the last known position in
//!   the tracking view comes first (no zoom), growing by `grow` per miss up to the whole field; only then the
//!   coarse view; the final view is always the tracking view the tracker already works in, so that its field
//!   coordinates (and a trajectory planned in them) stay valid.
//!
//! # Time
//! Every phase is accounted in clock cycles ([`Breakdown`]): imaging (from the [`Action::Image`] to its
//! [`Acquisition::on_image`], i.e. what the core really took), zoom (the stated settle time `settle_ms` after
//! each [`Action::SetView`]: the SEM's magnification and image shift through its remote interface), matching
//! (a stated host budget [`MatchBudget`] per match, since the NCC runs on the host PC that receives the image
//! over USB, not on the microcontroller; the experiments also report the real wall time of each match against
//! it). Priming (the tracker's first pair) follows the hand-over and is the tracker's.
//!
//! # Coordinates
//! Stage coordinates (nm) are those of the microscope's view centre (its image shift, [`View::centre_nm`]); the
//! field frame of a view is stage minus view centre, the frame of the [`crate::Calibration`] the tracker gets
//! ([`View::calibration`]): DAC code `8192 + field_nm / lsb_nm`, `lsb_nm = fov / 16384`.
//!
//! Images are [`ImagePlan`]s of [`crate::imaging`]; the position a pixel looked at is the mean DAC code of its
//! samples ([`PlannedImage::pixel_dac`]), affine over the image. Templates follow the specimen model's
//! convention (`sem_sim::render_template`): template pixel i looks at the object's `(i + 1/2 - w/2) p`, so the
//! reference point is at template index `(w - 1)/2`, and a match with top-left `(px, py)` puts it at the image's
//! fractional pixel index `(px + (w - 1)/2, py + (h - 1)/2)` ([`ImageRequest::reference_to_stage`]).
//!
//! # Decisions
//! "Not found" is an outcome ([`Outcome::NotFound`], with every match's reason), never an error: the best peak
//! of a failed match is kept for figures but never used. Errors ([`AcquireError`]) are bad settings, a template
//! that does not fit the image, or an image of the wrong size.

use scan_vision::snr::match_derived;
use scan_vision::{match_template, MatchConfig, MatchResult, SnrRule, Threshold};

/// The project's 16-bit images (those [`crate::imaging`] assembles and `sem_sim` renders); `scan-vision` matches
/// the same type (one `image` version in the workspace), so images go to the matcher without a copy.
pub use crate::imaging::Gray16;

use crate::config::{SettingsError, CLOCK_HZ};
use crate::coords::{Calibration, CalibrationError};
use crate::imaging::{DacRect, ImageError, ImagePlan, PlannedImage, ROI_MAX};

/// Noise-free NCC of the default tool template against the coarse image at the worst sampling phase seen,
/// rounded down: the lowest over the starts of `cargo test --release -p scan-experiments --test acquire
/// stated_r0_is_the_noise_free_floor` (noise-free SEM: no shot or amplifier noise, no texture).
pub const R0_COARSE: f64 = 0.35;
/// The same for the ring template in the windows.
pub const R0_FINE: f64 = 0.85;

/// DAC codes per axis (14 bits).
pub const DAC_CODES: f64 = 16384.0;

fn bad(field: &'static str, value: impl std::fmt::Display, allowed: impl Into<String>) -> SettingsError {
    SettingsError { field, value: value.to_string(), allowed: allowed.into() }
}

/// What the acquisition could not do (as opposed to not finding the target, an [`Outcome`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AcquireError {
    #[error("{0}")]
    Settings(#[from] SettingsError),
    #[error("template matching: {0}")]
    Vision(String),
    #[error("image of {got_w} x {got_h} pixels handed back for a planned {want_w} x {want_h}")]
    ImageSize { got_w: u32, got_h: u32, want_w: u32, want_h: u32 },
    #[error("an image was handed back while none was requested")]
    UnexpectedImage,
    #[error("{0}")]
    Calibration(#[from] CalibrationError),
    #[error("{0}")]
    Image(#[from] ImageError),
}

impl From<scan_vision::VisionError> for AcquireError {
    fn from(e: scan_vision::VisionError) -> Self {
        AcquireError::Vision(e.to_string())
    }
}

/// A view of the microscope: field of view (the square the 14-bit DAC range spans) and its centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub fov_um: f64,
    /// Stage position (nm) of DAC code 8192.
    pub centre_nm: (f64, f64),
}

impl View {
    /// nm per DAC LSB.
    pub fn lsb_nm(&self) -> f64 {
        self.fov_um * 1000.0 / DAC_CODES
    }

    /// Fractional DAC codes of a stage position.
    pub fn stage_to_dac(&self, p: (f64, f64)) -> (f64, f64) {
        let l = self.lsb_nm();
        (8192.0 + (p.0 - self.centre_nm.0) / l, 8192.0 + (p.1 - self.centre_nm.1) / l)
    }

    /// Stage position of fractional DAC codes.
    pub fn dac_to_stage(&self, c: (f64, f64)) -> (f64, f64) {
        let l = self.lsb_nm();
        (self.centre_nm.0 + (c.0 - 8192.0) * l, self.centre_nm.1 + (c.1 - 8192.0) * l)
    }

    /// Field-frame position (relative to the view centre) of a stage position.
    pub fn stage_to_field(&self, p: (f64, f64)) -> (f64, f64) {
        (p.0 - self.centre_nm.0, p.1 - self.centre_nm.1)
    }

    /// Stage position of a field-frame position.
    pub fn field_to_stage(&self, f: (f64, f64)) -> (f64, f64) {
        (f.0 + self.centre_nm.0, f.1 + self.centre_nm.1)
    }

    /// The tracker's calibration for this view (field frame, origin at code 8192).
    pub fn calibration(&self) -> Result<Calibration, CalibrationError> {
        Calibration::isotropic(self.lsb_nm(), 8192.0)
    }
}

/// A raster image to acquire: the firmware's [`ImagePlan`] in `view`, with the exact geometry of its pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageRequest {
    pub view: View,
    pub plan: ImagePlan,
    pub stage: Stage,
    /// Mean DAC code of pixel (0, 0) and the step per pixel along x and y ([`PlannedImage::pixel_dac`] of the
    /// first and the last pixel: the pixel grid is affine up to the 14.14 truncation).
    origin_dac: (f64, f64),
    step_dac: (f64, f64),
}

impl ImageRequest {
    /// Plans `plan` (every task checked) and takes its pixel geometry.
    pub fn new(view: View, plan: ImagePlan, stage: Stage) -> Result<ImageRequest, ImageError> {
        let planned: PlannedImage = plan.plan()?;
        let (w, h) = (plan.width, plan.height);
        let o = planned.pixel_dac(0, 0);
        let e = planned.pixel_dac(w - 1, h - 1);
        let step = ((e.0 - o.0) / (w.max(2) - 1) as f64, (e.1 - o.1) / (h.max(2) - 1) as f64);
        Ok(ImageRequest { view, plan, stage, origin_dac: o, step_dac: step })
    }

    /// Stage position (nm) of fractional pixel index (u, v) (pixel centres, i.e. the mean positions of their
    /// samples, at integers).
    pub fn pixel_to_stage(&self, u: f64, v: f64) -> (f64, f64) {
        self.view.dac_to_stage((self.origin_dac.0 + u * self.step_dac.0, self.origin_dac.1 + v * self.step_dac.1))
    }

    /// Fractional pixel index of a stage position.
    pub fn stage_to_pixel(&self, p: (f64, f64)) -> (f64, f64) {
        let (cx, cy) = self.view.stage_to_dac(p);
        ((cx - self.origin_dac.0) / self.step_dac.0, (cy - self.origin_dac.1) / self.step_dac.1)
    }

    /// Stage position of the reference point of a `tw x th` template matched with its top-left at (px, py):
    /// template pixel i looks at the object's (i + 1/2 - tw/2) p (`sem_sim::render_template`), so the reference
    /// point is at template index (tw - 1)/2, image index px + (tw - 1)/2.
    pub fn reference_to_stage(&self, px: f64, py: f64, tw: u32, th: u32) -> (f64, f64) {
        self.pixel_to_stage(px + (tw as f64 - 1.0) / 2.0, py + (th as f64 - 1.0) / 2.0)
    }

    /// Pixel size (nm) along x.
    pub fn pixel_nm(&self) -> f64 {
        self.plan.roi.width() * self.view.lsb_nm() / self.plan.width as f64
    }

    /// Side of the region (nm, along x).
    pub fn side_nm(&self) -> f64 {
        self.plan.roi.width() * self.view.lsb_nm()
    }

    /// Samples of the raster alone (no line overhead).
    pub fn samples(&self) -> u64 {
        self.plan.width as u64 * self.plan.height as u64 * self.plan.avg as u64
    }
}

/// Which template an image is matched with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// The coarse view: the tool (indirect) or the object (direct).
    Coarse,
    /// A window in the tracking view: the pattern itself.
    Fine,
}

/// What the caller must do.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Set the microscope's field of view and view centre through its remote interface (now); the firmware
    /// waits its settle time before the next image.
    SetView(View),
    /// Acquire this image through the core and hand it to [`Acquisition::on_image`].
    Image(ImageRequest),
    /// Finished.
    Done(Outcome),
}

/// Direct or indirect initialisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// Find the tool in the coarse view; the target is at `offset_nm` from the tool's reference point (tool
    /// frame, angle 0; the tool's angle is not estimated).
    Indirect { offset_nm: (f64, f64) },
    /// Find the object itself in the coarse view.
    Direct,
}

/// Host compute time charged per match (simulated time): `fixed_ms + per_mpixel_ms * image pixels / 1e6`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MatchBudget {
    /// Per match: USB round trip, set-up, peak search (ms). Default 1.
    pub fixed_ms: f64,
    /// Per million image pixels (FFT NCC, O(N log N), taken as linear over the sizes used) (ms). Default 150:
    /// 39 ms for 512 x 512, against the issue's target of <= 50 ms for 512 x 512 with a 64 x 64 template
    /// (`cargo bench -p scan-vision`; the FFT cost does not depend on the template's size).
    pub per_mpixel_ms: f64,
}

impl Default for MatchBudget {
    fn default() -> Self {
        MatchBudget { fixed_ms: 1.0, per_mpixel_ms: 150.0 }
    }
}

impl MatchBudget {
    /// Cycles charged for matching an image of `pixels` pixels.
    pub fn cycles(&self, pixels: u64) -> u64 {
        ((self.fixed_ms + self.per_mpixel_ms * pixels as f64 * 1e-6) * 1e-3 * CLOCK_HZ).round() as u64
    }
}

/// Settings of the acquisition. Defaults ([`AcquireConfig::indirect`]) for the simulated work cell: a 1 x 1 mm
/// working range centred on the stage origin, the default microgripper (ring 0 at (35, 9) um on the tool) and
/// the 20 um tracking field of the tracking experiments.
#[derive(Clone, Debug, PartialEq)]
pub struct AcquireConfig {
    pub mode: Mode,
    /// Coarse view. Default 1200 um centred on the origin: the 1 mm working range plus the tool's extent.
    /// Range 1 ..= 2000 um (indirect: >= 200 um, a low magnification).
    pub coarse_view: View,
    /// Coarse image: pixels per side (square over the whole DAC range). Default 512 (2.34 um pixels at
    /// 1200 um). Range 16 ..= 4096.
    pub coarse_pixels: u32,
    /// Samples per coarse pixel. Default 8 (84 ms for 512 x 512 at 25 MSps): on the `et` detector the tool's
    /// signal-to-noise s in the coarse image is 0.5 .. 1.0 at 8 samples (0.4 .. 1.0 at 2, where the detector's
    /// low-pass also correlates neighbouring pixels, rho 0.4, and raises the noise floor from 0.19 to 0.29;
    /// `scangen acquire --golden-only --seeds 1..21 --coarse-avg 2|8`). Range: a power of two 1 ..= 1024.
    pub coarse_avg: u32,
    /// Coarse attempts before giving up; each further one doubles the averaging, and the odd ones shift the
    /// raster by half a pixel (another sampling phase). Default 3. Range 1 ..= 8.
    pub coarse_attempts: u32,
    /// Found / not found in the coarse image: `min_ratio` always; `min_score` only without `coarse_rule` (the fixed
    /// threshold of the ideal-detector calibration). Indirect default: peak NCC >= 0.25, peak-to-second >= 1.2. The
    /// low-magnification image samples the tool's 1 um rim and 8 um jaws with 2.34 um pixels (points along y,
    /// two samples along x), while the template averages each pixel's footprint, so the true tool scores only
    /// 0.28 ... 0.65 (`scangen acquire --golden-only --seeds 0..200`: with min_score 0.5, 24 of 200 starts were
    /// "not found" at peaks 0.28-0.47 on the tool); the ratio keeps ambiguous scenes out, and a wrong coarse
    /// hit has no ring where the fine stage looks (not found there, then the windows grow, then one more coarse
    /// round).
    pub coarse_match: MatchConfig,
    /// Field of view of tracking (um). Default 20 (the tracker's default calibration). Range 1 ..= 2000.
    pub track_fov_um: f64,
    /// Where in the tracking field (field frame, nm) the target should appear at the hand-over. The windows are
    /// imaged in a view centred on the prediction; if this is not (0, 0), the view is then shifted (one more
    /// settle) so that the refined position lands here. Default (0, 0); the square experiment puts it at the
    /// path's start (near the field's edge, where a window could not hold the template).
    pub target_field_nm: (f64, f64),
    /// First window around the prediction (nm, square). Default 10 000. Range > 0 ..= the tracking field.
    pub window_nm: f64,
    /// Pixel size of the windows (nm; the fine template is drawn at it). Default 62.5 (160 pixels for 10 um).
    pub window_pixel_nm: f64,
    /// Samples per window pixel. Default 8 (2.6 ms for 160 x 160): the ring's s on `et` is 0.6 .. 0.7 at 8
    /// (expected NCC 0.45 .. 0.5 against a noise floor of 0.12). Range: a power of two 1 ..= 1024.
    pub window_avg: u32,
    /// Window growth per miss. Default 2. Range > 1 ..= 10.
    pub grow: f64,
    pub fine_match: MatchConfig,
    /// Coarse match threshold derived from each image's own noise and the template's contrast
    /// ([`scan_vision::snr`]: the lower 3-sigma bound of the true target's expected NCC, if it clears the
    /// noise-only maximum; otherwise "SNR too low" and the next attempt doubles the averaging). None: the fixed
    /// `coarse_match.min_score`. `coarse_match.min_ratio` applies either way. Default: r0 0.35, p_fa 0.01, 3
    /// sigma (r0: the lowest noise-free NCC of the tool, [`R0_COARSE`]).
    pub coarse_rule: Option<SnrRule>,
    /// The same for the windows (default r0 [`R0_FINE`]). None: the fixed `fine_match.min_score`.
    pub fine_rule: Option<SnrRule>,
    /// A window whose SNR is too low for a decision is retaken at twice the averaging, at most this many times
    /// per acquisition (the raised averaging is kept when the window then grows). Default 2. Range 0 ..= 6,
    /// window_avg 2^fine_retries <= 1024.
    pub fine_retries: u32,
    /// Settle time the firmware waits after a view change (ms). Default 20 (the simulated SEM's
    /// `fov_settle_ms`). Range 0 ..= 10000.
    pub settle_ms: f64,
    pub budget: MatchBudget,
    /// Threshold fraction alpha the tracker gets at the hand-over ([`crate::TrackerConfig::alpha`]): its
    /// thresholds are primed for the target's surroundings. Indirect default 0.4: a ring milled into the tool's
    /// top has the tool's brighter top around it (tungsten preset, law (4): trench ~1880, tool top ~3770,
    /// column ~4060, walls ~8500 LSB), so the tracker's default 0.25 (T ~3530) puts the whole background above
    /// T; 0.4 gives T ~4530, above the top. Measured (`scangen square --init image --golden-only`, seed 1,
    /// tracking noise in motion): alpha 0.25: 48 nm, 0.3: 34, 0.4: 19, 0.5: 28, 0.6: 40 nm. Direct default 0.25
    /// (the particle lies on the substrate, as in the tracking experiments). Range 0 ..< 1.
    pub tracker_alpha: f64,
}

impl AcquireConfig {
    /// Indirect initialisation on the default microgripper's first ring.
    pub fn indirect() -> AcquireConfig {
        AcquireConfig {
            mode: Mode::Indirect { offset_nm: (35_000.0, 9_000.0) },
            coarse_view: View { fov_um: 1200.0, centre_nm: (0.0, 0.0) },
            coarse_pixels: 512,
            coarse_avg: 8,
            coarse_attempts: 3,
            coarse_match: MatchConfig { min_score: 0.25, min_ratio: 1.2, exclusion_px: 0 },
            track_fov_um: 20.0,
            target_field_nm: (0.0, 0.0),
            window_nm: 10_000.0,
            window_pixel_nm: 62.5,
            window_avg: 8,
            grow: 2.0,
            fine_match: MatchConfig { min_score: 0.5, min_ratio: 1.1, exclusion_px: 0 },
            coarse_rule: Some(SnrRule { r0: R0_COARSE, p_false_alarm: 0.01, sigmas: 3.0 }),
            fine_rule: Some(SnrRule { r0: R0_FINE, p_false_alarm: 0.01, sigmas: 3.0 }),
            fine_retries: 2,
            settle_ms: 20.0,
            budget: MatchBudget::default(),
            tracker_alpha: 0.4,
        }
    }

    /// Direct initialisation: the object itself in a 40 um view centred on its expected position (it must lie
    /// within about +-15 um of it), 512 pixels (78 nm: a 2 um particle is 26 pixels across).
    pub fn direct(expected_nm: (f64, f64)) -> AcquireConfig {
        AcquireConfig {
            mode: Mode::Direct,
            coarse_view: View { fov_um: 40.0, centre_nm: expected_nm },
            coarse_match: MatchConfig { min_score: 0.5, min_ratio: 1.1, exclusion_px: 0 },
            tracker_alpha: 0.25,
            ..AcquireConfig::indirect()
        }
    }

    /// Pixel size of the coarse image (nm): the coarse template is drawn at it.
    pub fn coarse_pixel_nm(&self) -> f64 {
        self.coarse_view.fov_um * 1000.0 / self.coarse_pixels as f64
    }

    /// Check every field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let pow2 = |field: &'static str, v: u32| {
            if v.is_power_of_two() && v <= 1024 {
                Ok(())
            } else {
                Err(bad(field, v, "a power of two in 1 ..= 1024"))
            }
        };
        let fov = |field: &'static str, v: f64, lo: f64| {
            if v.is_finite() && (lo..=2000.0).contains(&v) {
                Ok(())
            } else {
                Err(bad(field, v, format!("{lo} ..= 2000 um")))
            }
        };
        let lo = if matches!(self.mode, Mode::Indirect { .. }) { 200.0 } else { 1.0 };
        fov("coarse_view.fov_um", self.coarse_view.fov_um, lo)?;
        fov("track_fov_um", self.track_fov_um, 1.0)?;
        for (f, v) in [
            ("coarse_view.centre_nm.x", self.coarse_view.centre_nm.0),
            ("coarse_view.centre_nm.y", self.coarse_view.centre_nm.1),
        ] {
            if !(v.is_finite() && v.abs() <= 1e6) {
                return Err(bad(f, v, "-1000000 ..= 1000000 nm"));
            }
        }
        if !(16..=4096).contains(&self.coarse_pixels) {
            return Err(bad("coarse_pixels", self.coarse_pixels, "16 ..= 4096"));
        }
        pow2("coarse_avg", self.coarse_avg)?;
        pow2("window_avg", self.window_avg)?;
        if !(1..=8).contains(&self.coarse_attempts) || (self.coarse_avg as u64) << (self.coarse_attempts - 1) > 16384 {
            return Err(bad("coarse_attempts", self.coarse_attempts, "1 ..= 8, coarse_avg 2^(attempts-1) <= 16384"));
        }
        let field = self.track_fov_um * 1000.0;
        if !(self.window_nm.is_finite() && self.window_nm > 0.0 && self.window_nm <= field) {
            return Err(bad("window_nm", self.window_nm, format!("> 0 ..= {field} nm (the tracking field)")));
        }
        let lsb = field / DAC_CODES;
        if !(self.window_pixel_nm.is_finite()
            && self.window_pixel_nm >= lsb
            && self.window_nm / self.window_pixel_nm >= 16.0)
        {
            return Err(bad(
                "window_pixel_nm",
                self.window_pixel_nm,
                format!("{lsb:.3} nm (one DAC LSB) ..= window_nm / 16 = {} nm", self.window_nm / 16.0),
            ));
        }
        if field / self.window_pixel_nm > 4096.0 {
            return Err(bad(
                "window_pixel_nm",
                self.window_pixel_nm,
                format!(">= {} nm (at most 4096 pixels across the field)", field / 4096.0),
            ));
        }
        if !(self.grow.is_finite() && self.grow > 1.0 && self.grow <= 10.0) {
            return Err(bad("grow", self.grow, "> 1 ..= 10"));
        }
        for (f, v) in [("target_field_nm.x", self.target_field_nm.0), ("target_field_nm.y", self.target_field_nm.1)] {
            if !(v.is_finite() && v.abs() <= field / 2.0) {
                return Err(bad(f, v, format!("within +-{} nm (half the tracking field)", field / 2.0)));
            }
        }
        if let Mode::Indirect { offset_nm } = self.mode {
            for (f, v) in [("offset_nm.x", offset_nm.0), ("offset_nm.y", offset_nm.1)] {
                if !(v.is_finite() && v.abs() <= 1e6) {
                    return Err(bad(f, v, "-1000000 ..= 1000000 nm"));
                }
            }
        }
        if !(self.tracker_alpha.is_finite() && (0.0..1.0).contains(&self.tracker_alpha)) {
            return Err(bad("tracker_alpha", self.tracker_alpha, "0 ..< 1"));
        }
        if !(self.settle_ms.is_finite() && (0.0..=10_000.0).contains(&self.settle_ms)) {
            return Err(bad("settle_ms", self.settle_ms, "0 ..= 10000 ms"));
        }
        let b = self.budget;
        if !(b.fixed_ms.is_finite() && (0.0..=10_000.0).contains(&b.fixed_ms)) {
            return Err(bad("budget.fixed_ms", b.fixed_ms, "0 ..= 10000 ms"));
        }
        if !(b.per_mpixel_ms.is_finite() && (0.0..=100_000.0).contains(&b.per_mpixel_ms)) {
            return Err(bad("budget.per_mpixel_ms", b.per_mpixel_ms, "0 ..= 100000 ms"));
        }
        if self.fine_retries > 6 || (self.window_avg as u64) << self.fine_retries > 1024 {
            return Err(bad("fine_retries", self.fine_retries, "0 ..= 6 with window_avg 2^fine_retries <= 1024"));
        }
        for (f, r) in [("coarse_rule", &self.coarse_rule), ("fine_rule", &self.fine_rule)] {
            if let Some(r) = r {
                r.validate().map_err(|e| bad(f, e, "r0 in (0, 1], p_false_alarm in (0, 0.5], sigmas in [0, 10]"))?;
            }
        }
        self.coarse_match.validate().map_err(|e| bad("coarse_match", e, "min_score in [-1, 1], min_ratio >= 1"))?;
        self.fine_match.validate().map_err(|e| bad("fine_match", e, "min_score in [-1, 1], min_ratio >= 1"))?;
        Ok(())
    }
}

/// Cycles spent per phase.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Breakdown {
    pub imaging_cycles: u64,
    pub matching_cycles: u64,
    pub zoom_cycles: u64,
    pub images: u32,
    pub matches: u32,
    pub view_changes: u32,
}

impl Breakdown {
    pub fn total_cycles(&self) -> u64 {
        self.imaging_cycles + self.matching_cycles + self.zoom_cycles
    }
}

/// One match the acquisition made.
#[derive(Clone, Debug, PartialEq)]
pub struct MatchRecord {
    pub stage: Stage,
    pub request: ImageRequest,
    pub result: MatchResult,
    /// Stage position of the template's reference point at the best peak (whether found or not).
    pub best_stage_nm: (f64, f64),
    /// Cycle at which the image was handed back.
    pub cycle: u64,
    /// The derived threshold and the numbers behind it (None: the fixed `min_score` of the stage's
    /// [`MatchConfig`]).
    pub threshold: Option<Threshold>,
}

/// A found target.
#[derive(Clone, Debug, PartialEq)]
pub struct Lock {
    /// The tracking view to track in (already set on the microscope).
    pub view: View,
    /// The target's position in that view's field frame (nm): for [`crate::Tracker::add_pattern`] /
    /// [`crate::Tracker::reacquire`].
    pub field_nm: (f64, f64),
    /// The same in stage coordinates.
    pub stage_nm: (f64, f64),
    /// The coarse match (None when a recovery found the target in a window first).
    pub coarse: Option<MatchRecord>,
    /// The fine match that decided.
    pub fine: MatchRecord,
}

/// How an acquisition ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Locked(Box<Lock>),
    /// Not found: every reason, in order.
    NotFound {
        reasons: Vec<String>,
    },
}

#[derive(Clone, Debug, PartialEq)]
enum St {
    /// Emit SetView(view) next; then go to `then`.
    SetView {
        view: View,
        then: Box<St>,
    },
    /// Waiting until `until`; then `then`.
    Wait {
        until: u64,
        then: Box<St>,
    },
    /// Emit the coarse image of attempt `attempt`.
    Coarse {
        attempt: u32,
    },
    /// Emit a window of side `side_nm` centred on stage `centre`, at window_avg 2^retry samples per pixel.
    Window {
        centre: (f64, f64),
        side_nm: f64,
        retry: u32,
    },
    /// An image is being acquired.
    Awaiting {
        req: ImageRequest,
        since: u64,
        attempt: u32,
        centre: (f64, f64),
    },
    Finished,
}

/// The initialisation / recovery state machine (module docs).
#[derive(Clone, Debug)]
pub struct Acquisition {
    cfg: AcquireConfig,
    coarse_template: Gray16,
    fine_template: Gray16,
    state: St,
    /// The view the microscope is in (as this firmware last set it, or as it was given).
    view: View,
    /// The tracking view to end in (recovery: fixed; initialisation: set after the coarse match).
    track_view: Option<View>,
    recovery: bool,
    breakdown: Breakdown,
    matches: Vec<MatchRecord>,
    reasons: Vec<String>,
    coarse_found: Option<MatchRecord>,
    /// Coarse rounds left (recovery: the fall-back from the windows).
    coarse_rounds: u32,
    started: Option<u64>,
    done: Option<Outcome>,
}

impl Acquisition {
    /// Initialisation from an unknown state; the microscope is in `current` (a first view change is skipped if
    /// it equals the coarse view). `coarse_template` is drawn at [`AcquireConfig::coarse_pixel_nm`], the fine
    /// one at `window_pixel_nm`.
    pub fn new(
        cfg: AcquireConfig,
        coarse_template: Gray16,
        fine_template: Gray16,
        current: View,
    ) -> Result<Acquisition, AcquireError> {
        cfg.validate()?;
        let first = St::Coarse { attempt: 0 };
        let state = if current == cfg.coarse_view {
            first
        } else {
            St::SetView { view: cfg.coarse_view, then: Box::new(first) }
        };
        Ok(Acquisition {
            cfg,
            coarse_template,
            fine_template,
            state,
            view: current,
            track_view: None,
            recovery: false,
            breakdown: Breakdown::default(),
            matches: Vec::new(),
            reasons: Vec::new(),
            coarse_found: None,
            coarse_rounds: 1,
            started: None,
            done: None,
        })
    }

    /// Recovery after a lost pattern: the microscope is in the tracking view `track`, the pattern was last at
    /// `last_field_nm` (its field frame). Windows around it first, then (once) the coarse view and back to
    /// `track`.
    pub fn recover(
        cfg: AcquireConfig,
        coarse_template: Gray16,
        fine_template: Gray16,
        track: View,
        last_field_nm: (f64, f64),
    ) -> Result<Acquisition, AcquireError> {
        let mut a = Acquisition::new(cfg, coarse_template, fine_template, track)?;
        a.track_view = Some(track);
        a.recovery = true;
        a.state = St::Window { centre: track.field_to_stage(last_field_nm), side_nm: a.cfg.window_nm, retry: 0 };
        Ok(a)
    }

    pub fn config(&self) -> &AcquireConfig {
        &self.cfg
    }

    /// The coarse and the fine template.
    pub fn templates(&self) -> (&Gray16, &Gray16) {
        (&self.coarse_template, &self.fine_template)
    }

    pub fn breakdown(&self) -> &Breakdown {
        &self.breakdown
    }

    /// Every match so far, in order.
    pub fn matches(&self) -> &[MatchRecord] {
        &self.matches
    }

    /// The view the microscope is in.
    pub fn view(&self) -> View {
        self.view
    }

    /// Cycle of the first poll.
    pub fn started_cycle(&self) -> Option<u64> {
        self.started
    }

    /// The outcome, once done.
    pub fn outcome(&self) -> Option<&Outcome> {
        self.done.as_ref()
    }

    /// The earliest cycle at which [`Acquisition::poll`] has something to do (None while an image is awaited or
    /// when finished).
    pub fn next_due(&self) -> Option<u64> {
        match &self.state {
            St::Wait { until, .. } => Some(*until),
            St::Awaiting { .. } => None,
            St::Finished => None,
            _ => Some(self.started.unwrap_or(0)),
        }
    }

    fn settle_cycles(&self) -> u64 {
        (self.cfg.settle_ms * 1e-3 * CLOCK_HZ).round() as u64
    }

    /// The next action at cycle `now`, if any is due.
    pub fn poll(&mut self, now: u64) -> Option<Action> {
        self.started.get_or_insert(now);
        loop {
            match std::mem::replace(&mut self.state, St::Finished) {
                St::Finished => {
                    return self.done.clone().map(Action::Done);
                }
                St::Wait { until, then } => {
                    if now < until {
                        self.state = St::Wait { until, then };
                        return None;
                    }
                    self.state = *then;
                }
                St::SetView { view, then } => {
                    self.view = view;
                    let s = self.settle_cycles();
                    self.breakdown.zoom_cycles += s;
                    self.breakdown.view_changes += 1;
                    self.state = St::Wait { until: now + s, then };
                    return Some(Action::SetView(view));
                }
                St::Coarse { attempt } => {
                    let v = self.cfg.coarse_view;
                    let n = self.cfg.coarse_pixels;
                    // Odd attempts shift the raster by half a pixel in x and y: the rows point-sample the tool's
                    // 1 um rim at 2.34 um pitch, so its noise-free NCC depends on the sampling phase (0.35 ..
                    // 0.91 over random starts); a second phase rescues a bad one that more averaging cannot.
                    let full = DacRect::full();
                    let half = 0.5 * full.x1 / n as f64;
                    let roi = if attempt % 2 == 1 { DacRect::new(half, half, full.x1, full.y1) } else { full };
                    let plan = ImagePlan::new(roi, n, n, self.cfg.coarse_avg << attempt);
                    let req = match ImageRequest::new(v, plan, Stage::Coarse) {
                        Ok(r) => r,
                        Err(e) => return Some(Action::Done(self.fail(format!("coarse image: {e}")))),
                    };
                    self.state = St::Awaiting { req: req.clone(), since: now, attempt, centre: v.centre_nm };
                    return Some(Action::Image(req));
                }
                St::Window { centre, side_nm, retry } => {
                    let v = self.view;
                    let field = v.fov_um * 1000.0;
                    let px = self.cfg.window_pixel_nm;
                    let n = ((side_nm.min(field) / px).round() as u32).clamp(16, (field / px).floor() as u32);
                    // The window in DAC codes, shifted (never shrunk) to stay inside the DAC range.
                    let side = (n as f64 * px / v.lsb_nm()).min(ROI_MAX);
                    let (cx, cy) = v.stage_to_dac(centre);
                    let place = |c: f64| (c - side / 2.0).clamp(0.0, ROI_MAX - side);
                    let (x0, y0) = (place(cx), place(cy));
                    let plan =
                        ImagePlan::new(DacRect::new(x0, y0, x0 + side, y0 + side), n, n, self.cfg.window_avg << retry);
                    let req = match ImageRequest::new(v, plan, Stage::Fine) {
                        Ok(r) => r,
                        Err(e) => return Some(Action::Done(self.fail(format!("window image: {e}")))),
                    };
                    self.state = St::Awaiting { req: req.clone(), since: now, attempt: retry, centre };
                    return Some(Action::Image(req));
                }
                s @ St::Awaiting { .. } => {
                    self.state = s;
                    return None;
                }
            }
        }
    }

    /// The image requested by the last [`Action::Image`], acquired and handed back at cycle `now`. Matches it and
    /// schedules what follows (after the match budget).
    pub fn on_image(&mut self, now: u64, img: &Gray16) -> Result<(), AcquireError> {
        let St::Awaiting { req, since, attempt, centre } = self.state.clone() else {
            return Err(AcquireError::UnexpectedImage);
        };
        let (w, h) = (req.plan.width, req.plan.height);
        if img.width() != w || img.height() != h {
            return Err(AcquireError::ImageSize { got_w: img.width(), got_h: img.height(), want_w: w, want_h: h });
        }
        let (tpl, mc, rule) = match req.stage {
            Stage::Coarse => (&self.coarse_template, &self.cfg.coarse_match, &self.cfg.coarse_rule),
            Stage::Fine => (&self.fine_template, &self.cfg.fine_match, &self.cfg.fine_rule),
        };
        // The threshold: derived from this image's noise and the best peak's window, or the fixed one.
        let (result, threshold) = match rule {
            Some(r) => {
                let (m, t) = match_derived(img, tpl, mc, r)?;
                (m, Some(t))
            }
            None => (match_template(img, tpl, mc)?, None),
        };
        let too_noisy =
            !result.found && threshold.is_some_and(|t| !t.decidable && (result.best.score as f64) < t.min_score);
        self.breakdown.imaging_cycles += now.saturating_sub(since);
        self.breakdown.images += 1;
        let mcyc = self.cfg.budget.cycles(w as u64 * h as u64);
        self.breakdown.matching_cycles += mcyc;
        self.breakdown.matches += 1;
        let refp = req.reference_to_stage(result.best.x, result.best.y, tpl.width(), tpl.height());
        let stage = req.stage;
        let view = req.view;
        let side = req.side_nm();
        let rec =
            MatchRecord { stage, request: req, result: result.clone(), best_stage_nm: refp, cycle: now, threshold };
        self.matches.push(rec.clone());
        let until = now + mcyc;
        let next = if !result.found {
            let why = result.reason.clone().unwrap_or_default();
            self.reasons.push(format!("{stage:?} image {}: {why}", self.breakdown.images));
            match stage {
                Stage::Coarse if attempt + 1 < self.cfg.coarse_attempts => St::Coarse { attempt: attempt + 1 },
                Stage::Coarse => self.finish(Outcome::NotFound { reasons: self.reasons.clone() }),
                Stage::Fine if too_noisy && attempt < self.cfg.fine_retries => {
                    St::Window { centre, side_nm: side, retry: attempt + 1 }
                }
                Stage::Fine => {
                    let field = view.fov_um * 1000.0;
                    if side < field * 0.99 {
                        St::Window { centre, side_nm: (side * self.cfg.grow).min(field), retry: attempt }
                    } else if self.coarse_rounds > 0 {
                        self.coarse_rounds -= 1;
                        self.coarse_found = None;
                        if !self.recovery {
                            self.track_view = None;
                        }
                        St::SetView { view: self.cfg.coarse_view, then: Box::new(St::Coarse { attempt: 0 }) }
                    } else {
                        self.finish(Outcome::NotFound { reasons: self.reasons.clone() })
                    }
                }
            }
        } else {
            match stage {
                Stage::Coarse => {
                    let target = self.predict(refp);
                    let tv = match self.track_view {
                        Some(v) => v,
                        None => {
                            // Windows in a view centred on the prediction: the ring far from the field's edges.
                            let v = View { fov_um: self.cfg.track_fov_um, centre_nm: target };
                            self.track_view = Some(v);
                            v
                        }
                    };
                    self.coarse_found = Some(rec);
                    St::SetView {
                        view: tv,
                        then: Box::new(St::Window { centre: target, side_nm: self.cfg.window_nm, retry: 0 }),
                    }
                }
                Stage::Fine => {
                    let t = self.cfg.target_field_nm;
                    // Initialisation with a target off the field's centre: shift the view (image shift, one more
                    // settle) so that the ring lands there; a recovery stays in the view it tracks in.
                    let shift = !self.recovery && t != (0.0, 0.0);
                    let final_view = if shift {
                        View { fov_um: view.fov_um, centre_nm: (refp.0 - t.0, refp.1 - t.1) }
                    } else {
                        view
                    };
                    let lock = Lock {
                        view: final_view,
                        field_nm: final_view.stage_to_field(refp),
                        stage_nm: refp,
                        coarse: self.coarse_found.clone(),
                        fine: rec,
                    };
                    let done = self.finish(Outcome::Locked(Box::new(lock)));
                    if shift {
                        St::SetView { view: final_view, then: Box::new(done) }
                    } else {
                        done
                    }
                }
            }
        };
        self.state = St::Wait { until, then: Box::new(next) };
        Ok(())
    }

    fn predict(&self, coarse_stage: (f64, f64)) -> (f64, f64) {
        match self.cfg.mode {
            Mode::Indirect { offset_nm } => (coarse_stage.0 + offset_nm.0, coarse_stage.1 + offset_nm.1),
            Mode::Direct => coarse_stage,
        }
    }

    fn fail(&mut self, why: String) -> Outcome {
        self.reasons.push(why);
        let o = Outcome::NotFound { reasons: self.reasons.clone() };
        self.done = Some(o.clone());
        self.state = St::Finished;
        o
    }

    fn finish(&mut self, o: Outcome) -> St {
        self.done = Some(o);
        St::Finished
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic work cell: a bright 60 x 24 um tool body with a brighter 12 x 8 um jaw block (so that the
    /// outline is not symmetric), and a 2 um disk (the "ring") at `offset` from the tool's reference point.
    struct World {
        tool: (f64, f64),
        offset: (f64, f64),
    }

    impl World {
        fn at(&self, x: f64, y: f64) -> u16 {
            let (u, v) = (x - self.tool.0, y - self.tool.1);
            let (du, dv) = (u - self.offset.0, v - self.offset.1);
            if du.hypot(dv) < 1000.0 {
                return 12000;
            }
            if (-30_000.0..30_000.0).contains(&u) && (-12_000.0..12_000.0).contains(&v) {
                if u > 18_000.0 && v > 4_000.0 {
                    return 9000;
                }
                return 6000;
            }
            2000
        }

        /// The image a request asks for, written from the imaging module's documented geometry (not with
        /// `ImageRequest`'s maps): row j at y0 + (j + c) p_y, pixel i averaging samples at x0 + (i + s/A) p_x,
        /// c = (A - 1)/(2A), each sample at DAC code floor(position); code k at centre + (k - 8192) fov/16384.
        fn image(&self, r: &ImageRequest) -> Gray16 {
            let p = &r.plan;
            let lsb = r.view.fov_um * 1000.0 / 16384.0;
            let (px, py) = (p.roi.width() / p.width as f64, p.roi.height() / p.height as f64);
            let a = p.avg as f64;
            let c = (a - 1.0) / (2.0 * a);
            Gray16::from_fn(p.width, p.height, |i, j| {
                let y = (p.roi.y0 + (j as f64 + c) * py).floor();
                let sum: f64 = (0..p.avg)
                    .map(|s| {
                        let x = (p.roi.x0 + (i as f64 + s as f64 / a) * px).floor();
                        self.at(r.view.centre_nm.0 + (x - 8192.0) * lsb, r.view.centre_nm.1 + (y - 8192.0) * lsb) as f64
                    })
                    .sum();
                image::Luma([(sum / a).round() as u16])
            })
        }
    }

    /// Template of the world's object centred on its reference point (pixel i spans [(i - w/2) p, (i+1-w/2) p]).
    fn template(f: impl Fn(f64, f64) -> u16, p: f64, w: u32, h: u32) -> Gray16 {
        Gray16::from_fn(w, h, |i, j| {
            image::Luma([f((i as f64 + 0.5 - w as f64 / 2.0) * p, (j as f64 + 0.5 - h as f64 / 2.0) * p)])
        })
    }

    fn cfg() -> AcquireConfig {
        AcquireConfig { mode: Mode::Indirect { offset_nm: (24_000.0, -6_000.0) }, ..AcquireConfig::indirect() }
    }

    fn templates(c: &AcquireConfig) -> (Gray16, Gray16) {
        let w0 = World { tool: (0.0, 0.0), offset: (1e9, 1e9) };
        let coarse = template(|x, y| w0.at(x, y), c.coarse_pixel_nm(), 40, 20);
        let ring = World { tool: (-1e9, -1e9), offset: (0.0, 0.0) };
        let fine = template(
            |x, y| if x.hypot(y) < 1000.0 { 12000 } else { ring.at(x, y).min(6000) },
            c.window_pixel_nm,
            48,
            48,
        );
        (coarse, fine)
    }

    /// Drive the machine against a world until done; returns the outcome, the actions seen and the end cycle.
    fn drive(a: &mut Acquisition, world: &World, image_cycles: u64) -> (Outcome, Vec<Action>, u64) {
        let mut now = 100;
        let mut seen = Vec::new();
        for _ in 0..100 {
            match a.poll(now) {
                Some(Action::Done(o)) => return (o, seen, now),
                Some(Action::Image(r)) => {
                    now += image_cycles;
                    a.on_image(now, &world.image(&r)).unwrap();
                    seen.push(Action::Image(r));
                }
                Some(act) => seen.push(act),
                None => now = a.next_due().expect("waiting for time, not for an image"),
            }
        }
        panic!("no outcome after 100 steps");
    }

    #[test]
    fn indirect_finds_the_ring_through_the_tool_and_accounts_every_phase() {
        let c = cfg();
        let (ct, ft) = templates(&c);
        let world = World { tool: (123_456.0, -234_567.0), offset: (24_000.0, -6_000.0) };
        let start = View { fov_um: 20.0, centre_nm: (0.0, 0.0) };
        let mut a = Acquisition::new(c.clone(), ct, ft, start).unwrap();
        let (o, seen, end) = drive(&mut a, &world, 1000);
        let Outcome::Locked(lock) = o else { panic!("not locked: {o:?}") };
        let truth = (123_456.0 + 24_000.0, -234_567.0 - 6_000.0);
        // Sampled pixel centres of 62.5 nm with a parabola fit: well inside a quarter pixel.
        let err = (lock.stage_nm.0 - truth.0).hypot(lock.stage_nm.1 - truth.1);
        assert!(err < 16.0, "error {err:.1} nm at {:?}", lock.stage_nm);
        // The tracking view is centred on the prediction (target_field_nm = 0), so the ring is near its centre,
        // off by the coarse error only (a fraction of a 2.34 um coarse pixel).
        assert_eq!(lock.view.fov_um, 20.0);
        assert!(lock.field_nm.0.abs() < 2343.75 && lock.field_nm.1.abs() < 2343.75, "{:?}", lock.field_nm);
        assert!((lock.view.field_to_stage(lock.field_nm).0 - lock.stage_nm.0).abs() < 1e-6);
        // Actions: coarse view, coarse image, tracking view, one window.
        assert!(matches!(seen[0], Action::SetView(v) if v == c.coarse_view));
        assert!(
            matches!(&seen[1], Action::Image(r) if r.stage == Stage::Coarse && r.plan.width == 512 && r.plan.avg == 8)
        );
        assert!(matches!(seen[2], Action::SetView(v) if v == lock.view));
        assert!(matches!(&seen[3], Action::Image(r) if r.stage == Stage::Fine && r.plan.width == 160));
        assert_eq!(seen.len(), 4);
        let b = a.breakdown();
        let settle = 500_000; // 20 ms
        assert_eq!(b.zoom_cycles, 2 * settle);
        assert_eq!(b.imaging_cycles, 2 * 1000);
        let budget = c.budget.cycles(512 * 512) + c.budget.cycles(160 * 160);
        assert_eq!(b.matching_cycles, budget);
        // Done comes when the last match's budget has elapsed: start + every phase.
        assert_eq!(end, 100 + b.total_cycles());
    }

    #[test]
    fn a_blank_field_is_not_found_after_every_attempt_with_doubled_averaging() {
        let c = cfg();
        let (ct, ft) = templates(&c);
        // The tool far outside the coarse view.
        let world = World { tool: (5e6, 5e6), offset: (24_000.0, -6_000.0) };
        let mut a = Acquisition::new(c.clone(), ct, ft, c.coarse_view).unwrap();
        let (o, seen, _) = drive(&mut a, &world, 10);
        let Outcome::NotFound { reasons } = o else { panic!("locked on a blank field: {o:?}") };
        assert_eq!(reasons.len(), 3, "{reasons:?}");
        // Already in the coarse view: no view change; two coarse images, the second with twice the averaging.
        let avgs: Vec<u32> = seen.iter().map(|s| if let Action::Image(r) = s { r.plan.avg } else { 0 }).collect();
        assert_eq!(avgs, vec![8, 16, 32]);
        // The second attempt samples another phase: the raster shifted by half a 32-code pixel.
        let y0: Vec<f64> =
            seen.iter().filter_map(|s| if let Action::Image(r) = s { Some(r.plan.roi.y0) } else { None }).collect();
        assert!(y0[0] == 0.0 && (y0[1] - 16383.0 / 1024.0).abs() < 1e-9 && y0[2] == 0.0, "{y0:?}");
        assert!(a.matches().iter().all(|m| !m.result.found));
    }

    #[test]
    fn recovery_grows_the_window_until_the_pattern_is_in_it() {
        let c = cfg();
        let (ct, ft) = templates(&c);
        let track = View { fov_um: 20.0, centre_nm: (50_000.0, 50_000.0) };
        // The ring 7 um from the last known position: outside the first 10 um window (+-5 um), inside the
        // second (the whole 20 um field).
        let ring = (50_000.0 + 1_000.0 + 7_000.0, 50_000.0 - 500.0);
        let world = World { tool: (ring.0 - 24_000.0, ring.1 + 6_000.0), offset: (24_000.0, -6_000.0) };
        let mut a = Acquisition::recover(c.clone(), ct, ft, track, (1_000.0, -500.0)).unwrap();
        let (o, seen, _) = drive(&mut a, &world, 10);
        let Outcome::Locked(lock) = o else { panic!("not recovered: {o:?}") };
        assert_eq!(lock.view, track, "a recovery ends in the tracking view it started in");
        assert!(lock.coarse.is_none());
        let err = (lock.stage_nm.0 - ring.0).hypot(lock.stage_nm.1 - ring.1);
        assert!(err < 16.0, "error {err:.1} nm");
        let sides: Vec<u32> =
            seen.iter().filter_map(|s| if let Action::Image(r) = s { Some(r.plan.width) } else { None }).collect();
        assert_eq!(sides, vec![160, 320], "10 um then the 20 um field at 62.5 nm");
        assert!(!seen.iter().any(|s| matches!(s, Action::SetView(_))), "no zoom while the windows suffice");
    }

    #[test]
    fn recovery_falls_back_to_the_coarse_view_and_returns_to_the_tracking_view() {
        let c = cfg();
        let (ct, ft) = templates(&c);
        let track = View { fov_um: 20.0, centre_nm: (0.0, 0.0) };
        // The ring 9.5 um off the field's centre (inside the field, at its edge: the 48-pixel template does not
        // fit there), the tool well inside the coarse view.
        let ring = (0.0, 60_000.0);
        let world = World { tool: (ring.0 - 24_000.0, ring.1 + 6_000.0), offset: (24_000.0, -6_000.0) };
        let mut a = Acquisition::recover(c.clone(), ct, ft, track, (0.0, 0.0)).unwrap();
        let (o, seen, _) = drive(&mut a, &world, 10);
        // The ring is outside the tracking view, so the fine window there cannot find it: not found, after the
        // coarse view found the tool and the firmware went back to the tracking view.
        let Outcome::NotFound { reasons } = o else { panic!("{o:?}") };
        let views: Vec<View> =
            seen.iter().filter_map(|s| if let Action::SetView(v) = s { Some(*v) } else { None }).collect();
        assert_eq!(views, vec![c.coarse_view, track], "{reasons:?}");
        assert!(a.matches().iter().any(|m| m.stage == Stage::Coarse && m.result.found));
    }

    #[test]
    fn settings_out_of_range_name_the_field() {
        let mut c = AcquireConfig::indirect();
        c.coarse_view.fov_um = 150.0;
        let e = c.validate().unwrap_err();
        assert_eq!(e.field, "coarse_view.fov_um");
        assert!(e.allowed.contains("200 ..= 2000"), "{e}");
        let mut c = AcquireConfig::indirect();
        c.window_nm = 30_000.0;
        assert_eq!(c.validate().unwrap_err().field, "window_nm");
        let mut c = AcquireConfig::indirect();
        c.coarse_avg = 3;
        assert_eq!(c.validate().unwrap_err().field, "coarse_avg");
        assert!(AcquireConfig::direct((0.0, 0.0)).validate().is_ok());
    }

    #[test]
    fn a_wrong_image_size_or_an_unrequested_image_is_an_error() {
        let c = cfg();
        let (ct, ft) = templates(&c);
        let mut a = Acquisition::new(c.clone(), ct, ft, c.coarse_view).unwrap();
        assert_eq!(a.on_image(0, &Gray16::new(512, 512)), Err(AcquireError::UnexpectedImage));
        assert!(matches!(a.poll(0), Some(Action::Image(_))));
        assert!(matches!(a.on_image(5, &Gray16::new(100, 512)), Err(AcquireError::ImageSize { got_w: 100, .. })));
    }
}
