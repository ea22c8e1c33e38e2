//! The refinement stage's set-up for the experiments: the template of the ring's line profile from the SEM's own
//! noise-free model (the firmware's "known line profile", SPEC section 14, [`scan_firmware::refine`]) and the
//! register writes that load it into the core before the first line pair.

use nalgebra::Point2;
use scan_firmware::{line_profile, Axis, LineGeometry, RefineTemplate, Tracker, TrackerConfig};
use scan_iface::RefineConfig;
use scan_testbench::driver::RegWrite;
use sem_sim::Sem;

use crate::rig::{calibration_of, setting, CoreLoop, ExpError, SemModel};

/// Which estimator gives the position (the CoG always does capture and the lost checks).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Estimator {
    /// The thresholded CoG alone (the paper's).
    Cog,
    /// The template fit from the refinement unit's sums, the CoG as fallback (default).
    #[default]
    Refined,
}

impl Estimator {
    /// `refined` or `cog` (the CLI's `--estimator`).
    pub fn parse(s: &str) -> Result<Estimator, ExpError> {
        match s {
            "refined" => Ok(Estimator::Refined),
            "cog" => Ok(Estimator::Cog),
            _ => Err(setting("estimator", s, "refined or cog")),
        }
    }
}

/// Default candidate count K (2H+1): +-15 pixels around the line centre; needs A >= 31 (the default A is 32).
pub const DEFAULT_CANDIDATES: u32 = 31;
/// Default largest |refined - CoG| (pixels) before the firmware uses the CoG: one more than the search half-span
/// H = 15. The refined position can only lie within +-H (+ < 1) pixels of the line centre, so this check catches a
/// CoG that sees the pattern beyond the search (capture after a jump, a cut-off pattern), not the CoG's own noise.
/// It was 8 pixels: on the realistic detector (`et`) the thresholded CoG's threshold lands on the ring's
/// background level, its one-line noise is 3.3 pixels with a tail at 8-12 pixels, and 12 % of the lines of
/// `scangen crlb --currents 50 --detector et` fell back to the worse estimator (refined sigma 17 / 27 nm, efficiency
/// 0.006 / 0.002; with 16 pixels 1.4 / 1.6 nm, 0.87 / 0.69, 0 fallbacks).
pub const DEFAULT_MAX_DISAGREE_PX: f64 = 16.0;

/// The template for lines of `tcfg` through a pattern at `centre_nm`, from `sem`'s noise-free signal (the pattern
/// where `sem` has it, every other object included as the model shows it): pixel means with the pattern on the
/// line's centre, pixel c0 = (N-1)/2 (where the tracker expects it), entries from pixel B = max(0, N/2 - 128),
/// and their derivative per pixel.
pub fn template_for(
    sem: &Sem,
    tcfg: &TrackerConfig,
    centre_nm: Point2<f64>,
    candidates: u32,
) -> Result<RefineTemplate, ExpError> {
    let cal = calibration_of(sem);
    let probe = TrackerConfig { refine: None, ..tcfg.clone() };
    let t = Tracker::new(probe, cal.clone(), 0)?;
    let task =
        t.line_task(centre_nm, Axis::X, 0, 0).map_err(|e| setting("refine template", e, "a line inside the field"))?;
    let g = LineGeometry::of_task(&task, (0, 0));
    let n = g.n as i64;
    let base = (n / 2 - 128).max(0);
    let pixel_nm = tcfg.line_length_nm / g.n as f64;
    // Pixel (N-1)/2 is the line's centre (the pattern).
    let (mu, dmu) = line_profile(&SemModel(sem), &g, &cal, Axis::X.unit(), 0.0, 0.5);
    let dmu_px: Vec<f64> = dmu.iter().map(|d| d * pixel_nm).collect();
    let c0 = (n as f64 - 1.0) / 2.0;
    RefineTemplate::from_profile(&mu, &dmu_px, candidates, base as u32, c0, DEFAULT_MAX_DISAGREE_PX)
        .map_err(|e| setting("refine template", e, "a valid refinement configuration"))
}

/// Load `cfg` into the (idle) core: TADDR, the 256 entries, REF_CFG with EN, one write per edge; check that no
/// write was refused (CFGERR count unchanged) before the tracker starts.
pub fn program(c: &mut dyn CoreLoop, cfg: &RefineConfig) -> Result<(), ExpError> {
    let before = c.outputs().cnt_cfgerr;
    let at = c.cycle() + 1;
    let w = cfg.writes();
    for (k, &(addr, data)) in w.iter().enumerate() {
        c.push_reg(RegWrite { at_cycle: at + k as u64, addr, data });
    }
    while c.cycle() < at + w.len() as u64 + 2 {
        c.step();
    }
    let after = c.outputs().cnt_cfgerr;
    if after != before {
        return Err(setting("refine registers", after - before, "0 refused writes (the core must be idle)"));
    }
    Ok(())
}
