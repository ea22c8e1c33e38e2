//! Template matching for SEM images by zero-mean normalised cross-correlation (NCC).
//!
//! The firmware's initialisation finds the microgripper tool in a low-magnification image and then the ring
//! pattern (or the 2 um particle) in a zoomed one; both steps are [`match_template`] calls on the 16-bit
//! greyscale images the scan generator acquires ([`Gray16`]). This crate is pure image processing: no IO except
//! the explicit template-file loader [`load_template`], and no knowledge of the RTL, the SEM or the firmware.
//!
//! ```
//! use scan_vision::{match_template, Gray16, MatchConfig};
//! // A 200 x 150 scene with a bright square at (120, 40), and a 30 x 30 template of it with a margin.
//! let scene = Gray16::from_fn(200, 150, |x, y| {
//!     let inside = (120..140).contains(&x) && (40..60).contains(&y);
//!     scan_vision::image::Luma([if inside { 30000 } else { 1000 + ((x * 7 + y * 13) % 50) as u16 }])
//! });
//! let template = Gray16::from_fn(30, 30, |x, y| {
//!     let inside = (5..25).contains(&x) && (5..25).contains(&y);
//!     scan_vision::image::Luma([if inside { 30000 } else { 1000 }])
//! });
//! let r = match_template(&scene, &template, &MatchConfig::default()).unwrap();
//! assert!(r.found, "{:?}", r.reason);
//! assert_eq!((r.best.x.round(), r.best.y.round()), (115.0, 35.0)); // template corner = square corner - 5
//! ```
//!
//! # Method
//!
//! * **Score**: zero-mean NCC in [-1, 1] at every window position (the template's top-left corner), computed by
//!   FFT for the correlation and integer summed-area tables for the window sums (see `ncc.rs`). Windows of
//!   zero variance (flat image regions) score exactly 0, never NaN. [`ncc_map`] returns the whole map.
//! * **Best peak**: the global maximum, refined to sub-pixel precision separably in x and in y from the peak and
//!   its two neighbours on that axis: a 3-point Gaussian fit (the vertex of the parabola through the
//!   logarithms) when the three scores are positive, else a plain 3-point parabola. On the map border the
//!   refinement of that axis is skipped. [`Peak::score`] is the NCC at the integer maximum. Measured accuracy:
//!   see "Sub-pixel accuracy" below.
//! * **Second peak**: the highest *local maximum* (>= its 8 neighbours) of the map whose distance from the best
//!   peak is larger than the exclusion radius ([`MatchConfig::exclusion_px`]). Requiring a local maximum keeps
//!   the flank of a broad main lobe from being taken for a second object.
//! * **Ratio**: `ratio = max(best, 0) / max(second, 0.001)` (second = 0 when there is no second peak). Plain
//!   `best / second` was chosen over `(1 - second) / (1 - best)`: the latter diverges as `best -> 1`, so two
//!   copies of the same object that differ only by noise (best 0.99, second 0.98) would give a ratio of 2 and
//!   look unambiguous, while `best / second` gives 1.01 and correctly says "ambiguous". The floor keeps the
//!   ratio finite (at most 1000, serialisable) when every other position correlates negatively.
//! * **Decision**: `found = best.score >= min_score && ratio >= min_ratio`; otherwise `found == false` and
//!   `reason` says which test failed, with the numbers. Not found is an outcome, never an error or a panic, and
//!   `best` is still reported (for figures) but must not be used as a lock.
//! * **Derived thresholds** ([`snr`]): instead of a fixed `min_score`, a caller can derive it from the noise of
//!   the image at hand ([`estimate_noise`]) and the template's contrast ([`derive_threshold`]): the lower bound
//!   of the NCC a true target is expected to reach at that SNR, if it is above the noise-only maximum (else the
//!   image is too noisy for a decision). The firmware's acquisition does this by default.
//!
//! # Why the FFT NCC and not imageproc's `match_template`
//!
//! imageproc (0.27, the current release) offers `match_template` only on 8-bit `GrayImage` (there is no f32 or
//! 16-bit path), and its `CrossCorrelationNormalized` is not zero-mean (`Σ I T / sqrt(Σ I² Σ T²)`): on SEM
//! images with a bright background the DC term dominates, so every position scores close to 1 and the peak
//! hardly stands out. It is also a direct O(W H w h) sum. The FFT path here is zero-mean, works on the full
//! 16-bit values in f64, and costs O(W H log(W H)) whatever the template size.
//!
//! Measured by `cargo bench -p scan-vision --features baseline` (512 x 512 scene of a gripper with a ring
//! pattern, a look-alike, particles and noise, seed 7; 64 x 64 template; single thread; median thread-CPU
//! time on the shared 2-core development machine, load average ~17):
//!
//! | | CPU time | best NCC | peak error (px) | second | ratio | found |
//! |---|---|---|---|---|---|---|
//! | this crate, 16-bit | 31.8 ms | 0.778 | (-0.013, +0.038) | 0.549 | 1.416 | yes |
//! | this crate on the 8-bit-quantised image | | 0.778 | (-0.017, +0.037) | 0.548 | 1.419 | yes |
//! | imageproc 0.27 `CrossCorrelationNormalized`, 8-bit | 1570 ms | 0.996 | (-0.020, +0.040) | 0.990 | 1.006 | no (ambiguous) |
//!
//! The baseline takes 49x the CPU time, and with the same decision rule it cannot tell the pattern from the
//! background (ratio 1.006). On this scene the 8-bit quantisation itself costs little; the zero mean is what
//! matters, and the 16-bit path keeps the full ADC resolution for dim, low-contrast images at no extra cost.
//!
//! # Sub-pixel accuracy
//!
//! Measured by `cargo run --release -p scan-vision --example subpixel` (objects placed at 20 x 20 fractional
//! offsets, step 0.05 px; noise seeds from 5000), error of the template corner, max / rms over x and y:
//!
//! | object, template | noise-free (bias) | with noise |
//! |---|---|---|
//! | ring pattern (3 rings r 6 px, width 1.5 px, amplitude 8000), 48 px | 0.0030 / 0.0021 | std 300: 0.0155 / 0.0051 |
//! | particle (Gaussian sigma 3 px, amplitude 8000), 24 px | 0.0008 / 0.0005 | std 300: 0.1004 / 0.0300 |
//! | gripper outline (jaws 60 px long, gap 14 px, amplitude 9000), 64 px | 0.0217 / 0.0102 | std 600: 0.1234 / 0.0354 |
//!
//! The plain 3-point parabola on the same maps has 4x the bias on the rings (0.0129 / 0.0092) and the
//! 2-D quadratic least-squares fit on the 3 x 3 neighbourhood is no better (0.0328 / 0.0078); with noise all
//! three are within 5 % of one another, i.e. noise-bound. The tests' bounds (`tests/matching.rs`) come from
//! this table.

mod error;
mod ncc;
pub mod snr;

pub use error::VisionError;
/// Re-exported so that users build [`Gray16`] images with exactly the `image` version this crate uses.
pub use image;
pub use snr::{derive_threshold, estimate_noise, NoiseEstimate, SnrRule, Threshold};

use serde::{Deserialize, Serialize};
use std::path::Path;

/// A 16-bit greyscale image, as the scan generator produces it.
pub type Gray16 = image::ImageBuffer<image::Luma<u16>, Vec<u16>>;

/// The NCC map returned by [`ncc_map`]: one f32 score in [-1, 1] per template position.
pub type NccImage = image::ImageBuffer<image::Luma<f32>, Vec<f32>>;

/// Largest image side accepted: an 8192 x 8192 image needs about 3.5 GiB of working memory (two complex f64
/// FFT grids and two u64 summed-area tables), so larger inputs are refused rather than exhausting memory.
pub const MAX_IMAGE_SIDE: u32 = 8192;

/// The ratio's denominator floor (see the crate docs): keeps `ratio` finite and <= 1 / RATIO_FLOOR.
pub const RATIO_FLOOR: f32 = 1e-3;

/// Thresholds that turn an NCC map into found / not found.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MatchConfig {
    /// Minimum NCC of the best peak, in [-1, 1]. Default 0.6.
    pub min_score: f32,
    /// Minimum peak-to-second-peak ratio (`best / second`, see the crate docs), >= 1. Default 1.1.
    pub min_ratio: f32,
    /// Exclusion radius around the best peak, in pixels of the NCC map, inside which no second peak is sought.
    /// 0 (the default) means half the template's smaller side, at least 1.
    pub exclusion_px: u32,
}

impl Default for MatchConfig {
    fn default() -> Self {
        MatchConfig { min_score: 0.6, min_ratio: 1.1, exclusion_px: 0 }
    }
}

impl MatchConfig {
    /// Checks every field against its range.
    pub fn validate(&self) -> Result<(), VisionError> {
        if !(self.min_score.is_finite() && (-1.0..=1.0).contains(&self.min_score)) {
            return Err(VisionError::InvalidConfig {
                field: "min_score",
                value: self.min_score.to_string(),
                allowed: "a number in [-1, 1]",
            });
        }
        if !(self.min_ratio.is_finite() && self.min_ratio >= 1.0) {
            return Err(VisionError::InvalidConfig {
                field: "min_ratio",
                value: self.min_ratio.to_string(),
                allowed: "a finite number >= 1",
            });
        }
        Ok(())
    }

    /// The exclusion radius in effect for a `tw x th` template.
    pub fn exclusion_radius(&self, tw: u32, th: u32) -> u32 {
        if self.exclusion_px == 0 {
            (tw.min(th) / 2).max(1)
        } else {
            self.exclusion_px
        }
    }
}

/// A correlation peak.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Peak {
    /// Sub-pixel x of the template's top-left corner in image pixels.
    pub x: f64,
    /// Sub-pixel y of the template's top-left corner in image pixels.
    pub y: f64,
    /// NCC at the integer maximum, in [-1, 1].
    pub score: f32,
}

/// The outcome of a match: found or not, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MatchResult {
    /// The global maximum of the NCC map (reported even when not found; never a lock then).
    pub best: Peak,
    /// The highest local maximum outside the exclusion radius, if any.
    pub second: Option<Peak>,
    /// `max(best, 0) / max(second, RATIO_FLOOR)`.
    pub ratio: f32,
    /// `best.score >= min_score && ratio >= min_ratio`.
    pub found: bool,
    /// Why not found (None when found).
    pub reason: Option<String>,
}

/// The zero-mean NCC of `template` at every position in `image` (`(W - w + 1) x (H - h + 1)` scores).
pub fn ncc_map(image: &Gray16, template: &Gray16) -> Result<NccImage, VisionError> {
    ncc::check_inputs(image, template)?;
    let m = ncc::ncc_fft(image, template);
    let data = m.data.iter().map(|&v| v as f32).collect();
    Ok(NccImage::from_raw(m.w as u32, m.h as u32, data).expect("map buffer has w * h scores"))
}

/// The found / not-found decision of [`match_template`] applied to an NCC map computed elsewhere (e.g. by
/// [`ncc_map`], or by another library for comparison), for a `template_w x template_h` template. The map's
/// values should be scores in [-1, 1], larger = better.
pub fn peaks_from_map(
    map: &NccImage,
    template_w: u32,
    template_h: u32,
    cfg: &MatchConfig,
) -> Result<MatchResult, VisionError> {
    cfg.validate()?;
    if map.width() == 0 || map.height() == 0 {
        return Err(VisionError::Empty { what: "NCC map", width: map.width(), height: map.height() });
    }
    if let Some(i) = map.as_raw().iter().position(|v| !v.is_finite()) {
        let (x, y) = (i as u32 % map.width(), i as u32 / map.width());
        return Err(VisionError::NonFiniteScore { x, y, value: map.as_raw()[i] });
    }
    let m = ncc::NccMap {
        w: map.width() as usize,
        h: map.height() as usize,
        data: map.as_raw().iter().map(|&v| v as f64).collect(),
    };
    Ok(decide(&m, cfg.exclusion_radius(template_w, template_h), cfg))
}

/// Finds `template` in `image`: best and second peak, ratio, and the found / not-found decision.
pub fn match_template(image: &Gray16, template: &Gray16, cfg: &MatchConfig) -> Result<MatchResult, VisionError> {
    cfg.validate()?;
    ncc::check_inputs(image, template)?;
    let map = ncc::ncc_fft(image, template);
    let radius = cfg.exclusion_radius(template.width(), template.height());
    Ok(decide(&map, radius, cfg))
}

fn decide(map: &ncc::NccMap, radius: u32, cfg: &MatchConfig) -> MatchResult {
    let (bx, by) = argmax(map);
    let best = refine(map, bx, by);
    let second = second_peak(map, bx, by, radius).map(|(x, y)| refine(map, x, y));
    let s2 = second.map_or(0.0, |p| p.score);
    let ratio = best.score.max(0.0) / s2.max(RATIO_FLOOR);
    let reason = if best.score < cfg.min_score {
        Some(format!(
            "not found: peak NCC {:.3} at ({:.2}, {:.2}) is below min_score {:.3}",
            best.score, best.x, best.y, cfg.min_score
        ))
    } else if ratio < cfg.min_ratio {
        let second_txt = match second {
            Some(sp) => format!("second {:.3} at ({:.2}, {:.2})", sp.score, sp.x, sp.y),
            None => "no second peak".to_string(),
        };
        Some(format!(
            "ambiguous: peak-to-second ratio {:.3} (best {:.3} at ({:.2}, {:.2}), {}) is below min_ratio {:.3}",
            ratio, best.score, best.x, best.y, second_txt, cfg.min_ratio
        ))
    } else {
        None
    };
    MatchResult { best, second, ratio, found: reason.is_none(), reason }
}

fn argmax(map: &ncc::NccMap) -> (usize, usize) {
    let mut best = (0usize, f64::NEG_INFINITY);
    for (i, &v) in map.data.iter().enumerate() {
        if v > best.1 {
            best = (i, v);
        }
    }
    (best.0 % map.w, best.0 / map.w)
}

fn is_local_max(map: &ncc::NccMap, x: usize, y: usize) -> bool {
    let c = map.at(x, y);
    let (x0, x1) = (x.saturating_sub(1), (x + 1).min(map.w - 1));
    let (y0, y1) = (y.saturating_sub(1), (y + 1).min(map.h - 1));
    (y0..=y1).all(|yy| (x0..=x1).all(|xx| map.at(xx, yy) <= c))
}

fn second_peak(map: &ncc::NccMap, bx: usize, by: usize, radius: u32) -> Option<(usize, usize)> {
    let r2 = radius as i64 * radius as i64;
    let mut best: Option<(usize, usize, f64)> = None;
    for y in 0..map.h {
        let dy = y as i64 - by as i64;
        for x in 0..map.w {
            let dx = x as i64 - bx as i64;
            if dx * dx + dy * dy <= r2 {
                continue;
            }
            let v = map.at(x, y);
            if best.is_some_and(|b| v <= b.2) {
                continue;
            }
            if is_local_max(map, x, y) {
                best = Some((x, y, v));
            }
        }
    }
    best.map(|(x, y, _)| (x, y))
}

/// Sub-pixel offset of the peak from three samples (-1, l), (0, c), (1, r) with `c` the maximum: the vertex of
/// the parabola through the logarithms (a 3-point Gaussian fit) when all three are positive, else the vertex of
/// the parabola through the values; 0 when the three are not a strict maximum.
fn peak_offset(l: f64, c: f64, r: f64) -> f64 {
    let (l, c, r) = if l > 0.0 && c > 0.0 && r > 0.0 { (l.ln(), c.ln(), r.ln()) } else { (l, c, r) };
    let curv = l - 2.0 * c + r;
    if curv >= 0.0 {
        return 0.0;
    }
    (0.5 * (l - r) / curv).clamp(-0.5, 0.5)
}

fn refine(map: &ncc::NccMap, x: usize, y: usize) -> Peak {
    let c = map.at(x, y);
    let dx = if x > 0 && x + 1 < map.w { peak_offset(map.at(x - 1, y), c, map.at(x + 1, y)) } else { 0.0 };
    let dy = if y > 0 && y + 1 < map.h { peak_offset(map.at(x, y - 1), c, map.at(x, y + 1)) } else { 0.0 };
    Peak { x: x as f64 + dx, y: y as f64 + dy, score: c as f32 }
}

/// Loads a template from an image file (PNG, TIFF). Only 8-bit (scaled by 257 to the 16-bit range, so 255 ->
/// 65535) or 16-bit greyscale without alpha is accepted; anything else is [`VisionError::NotGreyscale`].
pub fn load_template(path: &Path) -> Result<Gray16, VisionError> {
    let unreadable = |source| VisionError::Unreadable { path: path.to_path_buf(), source };
    let reader = image::ImageReader::open(path).map_err(|e| unreadable(image::ImageError::IoError(e)))?;
    let reader = reader.with_guessed_format().map_err(|e| unreadable(image::ImageError::IoError(e)))?;
    let img = reader.decode().map_err(unreadable)?;
    let out = match img {
        image::DynamicImage::ImageLuma16(g) => g,
        image::DynamicImage::ImageLuma8(g) => {
            let (w, h) = g.dimensions();
            let data = g.into_raw().into_iter().map(|p| p as u16 * 257).collect();
            Gray16::from_raw(w, h, data).expect("same size")
        }
        other => {
            return Err(VisionError::NotGreyscale {
                path: path.to_path_buf(),
                color_type: format!("{:?}", other.color()),
            })
        }
    };
    if out.width() == 0 || out.height() == 0 {
        return Err(VisionError::Empty { what: "template", width: out.width(), height: out.height() });
    }
    Ok(out)
}
