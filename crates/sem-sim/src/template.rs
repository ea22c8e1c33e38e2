//! Noise-free templates of the scene's objects for template matching (paper Section III-C): rendered from the
//! specimen model itself, so that a template and an image of the same object agree up to noise, sampling and
//! brightness/contrast (which normalised cross-correlation ignores).

use crate::config::{ConfigError, SemConfig};
use crate::error::check_range;
use crate::scene::{SceneConfig, SceneRt, TemplateKind};
use crate::sem::Gray16;
use crate::specimen::{PatternRt, PatternSpec, Pose, SpotKernel};
use crate::{law4, CODE_MAX};

/// Largest template side [`render_template`] draws (pixels).
pub const TEMPLATE_MAX_PIXELS: u32 = 4096;

/// A noise-free `width` x `height` template of `kind` at `pixel_nm` nm per pixel, with the tungsten preset's
/// spot, background yield, brightness and contrast ([`SemConfig::tungsten`]) and the default work cell's
/// objects ([`SceneConfig::workcell`]). Equivalent to [`render_template_with`]`(&SemConfig::workcell(), ...)`.
///
/// To match an image of W pixels across a region of R DAC codes taken at field of view F um, use
/// `pixel_nm = F * 1000 / 16384 * R / W` (e.g. the full DAC range at F = 1000 um in 512 pixels: 1953 nm).
pub fn render_template(kind: TemplateKind, pixel_nm: f64, width: u32, height: u32) -> Result<Gray16, ConfigError> {
    render_template_with(&SemConfig::workcell(), kind, pixel_nm, width, height)
}

/// [`render_template`] with the spot (`spot_sigma_nm`), `background_yield`, probe current, detector gain,
/// `brightness`, `contrast` and scene geometry of `cfg` (its scene, or the default work cell if it has none).
///
/// The object sits at angle 0 with its reference point on the template's centre: pixel (i, j) covers
/// [(i - W/2) p, (i + 1 - W/2) p] x [(j - H/2) p, (j + 1 - H/2) p] in the object's frame (p = `pixel_nm`, y
/// down the rows as in a raster image whose rows go along increasing DAC y). Its value is the mean ADC level
/// (law (4), no noise, no detector or coil lag) over that footprint, averaged over k x k sub-samples,
/// k = clamp(ceil(p / (2 sigma)), 1, 16), rounded to the nearest code in 0 ..= 16383:
/// * [`TemplateKind::Tool`]: the tool alone on plain substrate (no texture, clutter or distractors);
/// * [`TemplateKind::ToolRing`]: the tool's first ring ([`crate::ToolSpec::rings_nm`]\[0\]) with the tool's top
///   around it;
/// * [`TemplateKind::Particle`]: the scene's particle alone on plain substrate.
///
/// Errors: `pixel_nm` outside 0.01 ..= 100 000 nm, `width`/`height` outside 1 ..= 4096, a tool without rings for
/// `ToolRing`, or an invalid `cfg`.
pub fn render_template_with(
    cfg: &SemConfig,
    kind: TemplateKind,
    pixel_nm: f64,
    width: u32,
    height: u32,
) -> Result<Gray16, ConfigError> {
    check_range("pixel_nm", pixel_nm, 0.01, 100_000.0, "nm")?;
    for (f, v) in [("width", width), ("height", height)] {
        if !(1..=TEMPLATE_MAX_PIXELS).contains(&v) {
            return Err(ConfigError::new(f.into(), v as f64, format!("1 ..= {TEMPLATE_MAX_PIXELS} pixels")));
        }
    }
    let base = SemConfig { scene: None, patterns: Vec::new(), ..cfg.clone() };
    base.validate()?;
    let scene = cfg.scene.clone().unwrap_or_else(SceneConfig::workcell);
    scene.validate()?;
    let kernel = SpotKernel::new(cfg.spot_sigma_nm, SpotKernel::default_step(cfg.spot_sigma_nm));
    let bg = cfg.background_yield;
    let only_tool = SceneConfig {
        tool_pose: Pose::default(),
        distractors: Vec::new(),
        clutter_count: 0,
        texture_amplitude: 0.0,
        particle_pose: Pose::new(1e12, 1e12, 0.0),
        ..scene.clone()
    };
    let eval: Box<dyn Fn(f64, f64) -> f64> = match kind {
        TemplateKind::Tool => {
            let rt = SceneRt::new(&only_tool, &kernel, bg);
            Box::new(move |x, y| bg + rt.contrast_at(x, y))
        }
        TemplateKind::ToolRing => {
            let Some(&(u, v)) = scene.tool.rings_nm.first() else {
                return Err(ConfigError::new("scene.tool.rings_nm".into(), 0.0, "at least one ring".into()));
            };
            let rt = SceneRt::new(&only_tool, &kernel, bg);
            Box::new(move |x, y| bg + rt.contrast_at(x + u, y + v))
        }
        TemplateKind::Particle => {
            let p = PatternRt::new(PatternSpec::Particle(scene.particle), Pose::default(), &kernel, bg);
            Box::new(move |x, y| bg + p.contrast_at(x, y))
        }
    };
    let primaries = cfg.primaries_per_sample();
    // Specimen yield to detected electrons per primary under the configured detector.
    let (ys, yo) = cfg.detector.yield_map(cfg.background_yield);
    let gain = cfg.detector_gain_lsb_per_electron * law4::contrast_gain(cfg.contrast);
    let offset = law4::brightness_offset(cfg.brightness);
    let k = ((pixel_nm / (2.0 * cfg.spot_sigma_nm)).ceil() as u32).clamp(1, 16);
    let (w2, h2) = (0.5 * width as f64, 0.5 * height as f64);
    let mut img = Gray16::new(width, height);
    for (i, j, px) in img.enumerate_pixels_mut() {
        let mut acc = 0.0;
        for sj in 0..k {
            let y = (j as f64 - h2 + (sj as f64 + 0.5) / k as f64) * pixel_nm;
            for si in 0..k {
                let x = (i as f64 - w2 + (si as f64 + 0.5) / k as f64) * pixel_nm;
                acc += eval(x, y).max(0.0);
            }
        }
        let yld = acc / (k * k) as f64;
        let p = offset + gain * primaries * (ys * yld + yo);
        px.0[0] = p.round().clamp(0.0, CODE_MAX as f64) as u16;
    }
    Ok(img)
}
