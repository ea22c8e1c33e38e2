//! The second stage of the two-stage estimator: a least-squares fit of the known line profile, computed from the
//! refinement unit's sums (SPEC section 14). The CoG ([`crate::cog`]) keeps capture: priming, the lost checks and
//! the fallback; the fit gives the position when the unit refined the line and the fit is trustworthy.
//!
//! # Model
//! The template is the expected pixel profile of the pattern centred on pixel coordinate `c0` (k = 0), minus its
//! background, `phi_j`, and its derivative with respect to the pattern's position in pixels, `phi'_j`, quantised
//! to `f_j = round(sf phi_j)`, `g_j = round(sg phi'_j)` (signed 16 bits). For the best candidate k* the unit returns
//! `P = sum p_i`, `F = sum p_i f_j`, `G = sum p_i g_j` (j = i - B - k*). The fit `p_i = a + b f_j + e g_j`
//! (a: background, so brightness drift; b: contrast, so contrast drift; e = b delta sf / sg: the sub-pixel offset)
//! is linear; its normal equations need P, F, G and sums of the template over the pixels the window covers, which
//! the firmware has. One Gauss-Newton step from the integer candidate: `delta = (e / b) (sg / sf)` pixels, position
//! `c0 + k* + delta`.
//!
//! # When the CoG is used instead ([`Fallback`])
//! Not refined by the hardware (EN off, or A < K: "too short a dwell"), the best candidate at the edge of the
//! search (the pattern may lie beyond it), a singular fit (too few pixels under the template), an offset outside
//! the linear range (|delta| > 1 pixel), or the refined and the CoG positions more than `max_disagree_px` apart
//! while the fit's contrast is below `strong_match` (a deviating shape or a cut-off pattern that the template does
//! not describe). A strong match (contrast >= `strong_match`, default 0.6 of the
//! template's) inside the search is kept whatever the CoG says: on a noisy detector the thresholded CoG is the
//! worse estimator by far (`et`, the ring on the tool's top of `scangen square --init image`: 3 of 458 lines had
//! the CoG 17 pixels, 240 nm, from a fit with full contrast, and falling back to it put 283 nm spikes into the
//! square's deviation).
//!
//! # When the pattern is lost ([`Fallback::NoMatch`])
//! The fitted contrast relative to the template's, `b sf` (1 when the line shows the pattern as the template was
//! made, the brightness/contrast tracking keeps it near 1), is a matched filter's output: with no pattern under
//! the line it is 0 within its noise (`scangen crlb --golden-only --detector et --updates 200`, seed 1, ring
//! centred: 1.00 +- 0.034 at 50 pA, 0.98 +- 0.10 over 5 and 10 pA, pixel noise ~800 LSB at 50 pA against a template
//! of ~1000 LSB over ~140 pixels). Below `min_match` (default 0.3, 20 sigma from 1 at 50 pA) the line
//! does not show the pattern at all and the tracker reports the pattern lost: the CoG's own checks (contrast
//! pmax - pmin, pixels above the threshold) cannot see that on a detector whose pixel noise alone spans more than
//! the minimum contrast, and falling back to the CoG would return noise as a position.

use nalgebra::{Matrix3, Point2, Vector2, Vector3};
use scan_iface::{RefineConfig, RefineSums, TaskError, REF_TEMPLATE_LEN};

use crate::coords::{Calibration, LineGeometry};
use crate::crlb::DetectorModel;

/// Why the CoG was used instead of the refined position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fallback {
    /// The hardware did not refine the line (`res_rok_o` = 0).
    NotRefined,
    /// k* is at the edge of the search (+-H, H > 0).
    AtSearchEdge { k: i8 },
    /// The normal equations are singular (too few pixels under the template).
    Singular,
    /// The Gauss-Newton step is larger than one pixel.
    OutOfLinearRange { delta: f64 },
    /// The refined position is more than `max_disagree_px` from the CoG and the match is not strong.
    Disagrees { refined: f64, cog: f64 },
    /// The fitted contrast relative to the template's is below `min_match`: the line does not show the pattern.
    /// Not a fallback: the tracker reports the pattern lost.
    NoMatch { contrast_rel: f64 },
}

/// Default `min_match`: the smallest fitted contrast, relative to the template's, that counts as the pattern
/// (module doc: 0 is no pattern, 1 the template's own).
pub const DEFAULT_MIN_MATCH: f64 = 0.3;

/// A template as loaded into the unit, with what the fit needs.
#[derive(Clone, Debug, PartialEq)]
pub struct RefineTemplate {
    /// The validated register settings (candidates, base, the 256 integer entries).
    pub config: RefineConfig,
    /// Pixel coordinate of the pattern centre at candidate 0 (where the profile the template came from had it).
    pub c0: f64,
    /// Quantisation scales: f_j = round(sf phi_j), g_j = round(sg phi'_j).
    pub sf: f64,
    pub sg: f64,
    /// Largest accepted |refined - CoG| (pixels) before the CoG is used.
    pub max_disagree_px: f64,
    /// Smallest fitted contrast relative to the template's (0 < min_match < 1) that counts as the pattern; below
    /// it the pattern is lost ([`Fallback::NoMatch`]). [`DEFAULT_MIN_MATCH`] unless set.
    pub min_match: f64,
    /// Fitted contrast (relative to the template's) from which the fit is kept even when the CoG disagrees
    /// (>= `min_match`; above about 2, never: the CoG always has its veto). [`DEFAULT_STRONG_MATCH`] unless set.
    pub strong_match: f64,
}

/// Default `strong_match`: 0.6 of the template's contrast, 4 sigma below the fit's 0.98 +- 0.10 at 5-10 pA on `et`
/// (module doc), far above the no-pattern 0 +- 0.1.
pub const DEFAULT_STRONG_MATCH: f64 = 0.6;

/// Noise-free pixel means of a line and their derivative with respect to the pattern's displacement along `axis`
/// (LSB per nm), with the pattern moved by `theta_nm` from where the model has it: the same sampling as
/// [`crate::line_crlb`] (each pixel the mean of its A samples at their exact DAC codes).
pub fn line_profile(
    model: &dyn DetectorModel,
    g: &LineGeometry,
    cal: &Calibration,
    axis: Vector2<f64>,
    theta_nm: f64,
    h_nm: f64,
) -> (Vec<f64>, Vec<f64>) {
    let e = axis.normalize();
    let a = g.avg as u64;
    let mut mu = vec![0.0; g.n as usize];
    let mut dmu = vec![0.0; g.n as usize];
    for i in 0..g.n as usize {
        let (mut s, mut sd) = (0.0, 0.0);
        for k in i as u64 * a..(i as u64 + 1) * a {
            let (cx, cy) = g.sample_code(k);
            let x: Point2<f64> = cal.dac_to_nm(Point2::new(cx as f64, cy as f64)) - e * theta_nm;
            s += model.mean_at(x);
            sd += model.mean_at(x - e * h_nm) - model.mean_at(x + e * h_nm);
        }
        mu[i] = s / a as f64;
        dmu[i] = sd / (2.0 * h_nm * a as f64);
    }
    (mu, dmu)
}

impl RefineTemplate {
    /// The template from a line profile: `mu[i]` the pixel means with the pattern centred on pixel coordinate
    /// `c0` (template entry j holds pixel base + j), `dmu_px[i]` their derivative per pixel of displacement. The
    /// background is the mean of the two end pixels. Put `c0` where the pattern is expected (the line's centre,
    /// (N-1)/2, for a tracker that centres its lines on the last position): the Gauss-Newton step is then short.
    pub fn from_profile(
        mu: &[f64],
        dmu_px: &[f64],
        candidates: u32,
        base: u32,
        c0: f64,
        max_disagree_px: f64,
    ) -> Result<RefineTemplate, TaskError> {
        let n = mu.len();
        let bg = if n == 0 { 0.0 } else { (mu[0] + mu[n - 1]) / 2.0 };
        let at = |v: &[f64], j: usize, off: f64| v.get(base as usize + j).map_or(0.0, |x| x - off);
        let phi: Vec<f64> = (0..REF_TEMPLATE_LEN).map(|j| at(mu, j, bg)).collect();
        let dphi: Vec<f64> = (0..REF_TEMPLATE_LEN).map(|j| at(dmu_px, j, 0.0)).collect();
        let amax = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-12);
        let sf = 32767.0 / amax(&phi);
        let sg = 32767.0 / amax(&dphi);
        let q = |x: f64| x.round().clamp(-32768.0, 32767.0) as i16;
        let template = phi.iter().zip(&dphi).map(|(&f, &g)| (q(f * sf), q(g * sg))).collect();
        let config = RefineConfig::new(candidates, base, template)?;
        Ok(RefineTemplate {
            config,
            c0,
            sf,
            sg,
            max_disagree_px,
            min_match: DEFAULT_MIN_MATCH,
            strong_match: DEFAULT_STRONG_MATCH,
        })
    }

    /// The refined position (pixel coordinate, like the CoG's) of a line of `n` pixels from the unit's sums, or
    /// why the CoG `cog_px` is to be used.
    pub fn estimate(&self, n: u16, rs: &RefineSums, cog_px: f64) -> Result<f64, Fallback> {
        if !rs.ok {
            return Err(Fallback::NotRefined);
        }
        // At the edge of the search the pattern may lie beyond it: the CoG (capture) decides, whatever the fit's
        // contrast (a pattern far beyond the edge leaves the fit no contrast either).
        let h = self.config.half() as i8;
        if h > 0 && rs.k.abs() >= h {
            return Err(Fallback::AtSearchEdge { k: rs.k });
        }
        // Template entries under the line for candidate k*: pixel i = B + k* + j in 0..n.
        let off = self.config.base as i64 + rs.k as i64;
        let mut m = Matrix3::zeros();
        m[(0, 0)] = n as f64;
        for (j, &(f, g)) in self.config.template.iter().enumerate() {
            let i = off + j as i64;
            if i < 0 || i >= n as i64 {
                continue;
            }
            let (f, g) = (f as f64, g as f64);
            m[(0, 1)] += f;
            m[(0, 2)] += g;
            m[(1, 1)] += f * f;
            m[(1, 2)] += f * g;
            m[(2, 2)] += g * g;
        }
        m[(1, 0)] = m[(0, 1)];
        m[(2, 0)] = m[(0, 2)];
        m[(2, 1)] = m[(1, 2)];
        let rhs = Vector3::new(rs.p as f64, rs.f as f64, rs.g as f64);
        let sol = m.lu().solve(&rhs).ok_or(Fallback::Singular)?;
        if !sol.iter().all(|v| v.is_finite()) {
            return Err(Fallback::Singular);
        }
        let (b, e) = (sol[1], sol[2]);
        let contrast_rel = b * self.sf;
        if contrast_rel < self.min_match {
            return Err(Fallback::NoMatch { contrast_rel });
        }
        let delta = e / b * self.sg / self.sf;
        if delta.abs() > 1.0 {
            return Err(Fallback::OutOfLinearRange { delta });
        }
        let refined = self.c0 + rs.k as f64 + delta;
        if contrast_rel < self.strong_match && (refined - cog_px).abs() > self.max_disagree_px {
            return Err(Fallback::Disagrees { refined, cog: cog_px });
        }
        Ok(refined)
    }
}

/// The unit's sums for a line of pixel values, exactly as SPEC section 14 defines them (for tests and for the
/// Monte Carlo of the CRLB experiment).
pub fn refine_sums_of_pixels(pixels: &[u16], cfg: &RefineConfig) -> RefineSums {
    let h = cfg.half() as i64;
    let mut best: Option<(i64, i64, i64)> = None;
    for k in -h..=h {
        let (mut f, mut g) = (0i64, 0i64);
        for (i, &p) in pixels.iter().enumerate() {
            let j = i as i64 - cfg.base as i64 - k;
            if (0..REF_TEMPLATE_LEN as i64).contains(&j) {
                let (tf, tg) = cfg.template[j as usize];
                f += p as i64 * tf as i64;
                g += p as i64 * tg as i64;
            }
        }
        if best.is_none_or(|(_, bf, _)| f > bf) {
            best = Some((k, f, g));
        }
    }
    let (k, f, g) = best.expect("K >= 1");
    RefineSums { ok: true, k: k as i8, p: pixels.iter().map(|&p| p as u32).sum(), f, g }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth synthetic profile: a bright Gaussian ridge pair (two walls) of a 40-pixel-wide pattern centred on
    /// `c`, on a background of 2000.
    fn profile(n: usize, c: f64, amp: f64, bg: f64) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let x = i as f64 - c;
                bg + amp * ((-(x - 20.0).powi(2) / 8.0).exp() + (-(x + 20.0).powi(2) / 8.0).exp())
                    + 0.3 * amp * (-(x * x) / 200.0).exp()
            })
            .collect()
    }

    fn template(k: u32) -> RefineTemplate {
        let mu = profile(256, 128.0, 4000.0, 2000.0);
        let d: Vec<f64> = (0..256)
            .map(|i| {
                let a = profile(256, 128.0 + 1e-3, 4000.0, 2000.0)[i];
                let b = profile(256, 128.0 - 1e-3, 4000.0, 2000.0)[i];
                (a - b) / 2e-3
            })
            .collect();
        RefineTemplate::from_profile(&mu, &d, k, 0, 128.0, 8.0).unwrap()
    }

    fn px(v: &[f64]) -> Vec<u16> {
        v.iter().map(|x| x.round().clamp(0.0, 16383.0) as u16).collect()
    }

    #[test]
    fn noise_free_lines_are_located_to_a_small_fraction_of_a_pixel() {
        let t = template(11);
        for c in [128.0, 128.3, 127.6, 131.45, 124.8] {
            let p = px(&profile(256, c, 4000.0, 2000.0));
            let rs = refine_sums_of_pixels(&p, &t.config);
            let est = t.estimate(256, &rs, c).unwrap();
            assert!((est - c).abs() < 0.05, "c = {c}: {est} (k* {})", rs.k);
        }
    }

    #[test]
    fn brightness_and_contrast_drift_do_not_move_the_estimate() {
        let t = template(5);
        for (amp, bg) in [(4000.0, 2000.0), (2000.0, 2000.0), (6000.0, 500.0), (3000.0, 6000.0)] {
            let p = px(&profile(256, 129.2, amp, bg));
            let est = t.estimate(256, &refine_sums_of_pixels(&p, &t.config), 129.0).unwrap();
            assert!((est - 129.2).abs() < 0.05, "amp {amp} bg {bg}: {est}");
        }
    }

    #[test]
    fn cut_off_pattern_is_still_located_or_falls_back() {
        // The pattern near the end of the line: its right wall is off the line.
        let t = template(31);
        let c = 243.3;
        let p = px(&profile(256, c, 4000.0, 2000.0));
        let rs = refine_sums_of_pixels(&p, &t.config);
        match t.estimate(256, &rs, 240.0) {
            Ok(e) => assert!((e - c).abs() < 0.1, "{e}"),
            Err(f) => assert!(matches!(f, Fallback::AtSearchEdge { .. }), "{f:?}"),
        }
        // Within the search: 10 pixels off centre, one wall partly cut by a shortened line.
        let c = 138.6;
        let full = px(&profile(256, c, 4000.0, 2000.0));
        let est = t.estimate(165, &refine_sums_of_pixels(&full[..165], &t.config), c).unwrap();
        assert!((est - c).abs() < 0.1, "{est}");
    }

    #[test]
    fn partly_deviating_shape_biases_little() {
        // A bump on one side (above the threshold, away from the walls) moves the fit far less than the CoG.
        let t = template(5);
        let c = 128.0;
        let mut v = profile(256, c, 4000.0, 2000.0);
        for (i, x) in v.iter_mut().enumerate() {
            let d = i as f64 - (c + 30.0);
            *x += 1500.0 * (-(d * d) / 4.0).exp();
        }
        let p = px(&v);
        let rec = crate::cog::record_of_pixels(&p, 2500, 0);
        let cog = rec.sw as f64 / rec.sv as f64;
        let est = t.estimate(256, &refine_sums_of_pixels(&p, &t.config), cog).unwrap();
        assert!((est - c).abs() < 0.5 * (cog - c).abs(), "fit {est}, CoG {cog}");
    }

    /// Noise alone (Gaussian pixels of sigma 800 LSB on a 3000 LSB background, the `et` detector's pixel noise at
    /// 50 pA, wider than any minimum contrast): never a position from the fit, although pmax - pmin is several
    /// thousand LSB.
    #[test]
    fn noise_alone_is_no_match() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let t = template(31);
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let n = Normal::new(3000.0, 800.0).unwrap();
        let (mut no_match, mut at_edge) = (0, 0);
        for _ in 0..200 {
            let v: Vec<f64> = (0..256).map(|_| n.sample(&mut rng)).collect();
            let p = px(&v);
            let range = p.iter().max().unwrap() - p.iter().min().unwrap();
            assert!(range > 3000, "{range}");
            match t.estimate(256, &refine_sums_of_pixels(&p, &t.config), 128.0) {
                Err(Fallback::NoMatch { .. }) => no_match += 1,
                Err(Fallback::AtSearchEdge { .. }) => at_edge += 1,
                r => panic!("noise gave {r:?}"),
            }
        }
        // k* of noise lands on the search edge on some lines (the CoG then decides: capture), never a position
        // from the fit; most lines are no match, so a lost pattern is reported within a few updates.
        assert!(no_match > at_edge, "no match {no_match}, at the edge {at_edge}");
    }

    #[test]
    fn fallbacks_give_no_number() {
        let t = template(5);
        let p = px(&profile(256, 128.0, 4000.0, 2000.0));
        let rs = refine_sums_of_pixels(&p, &t.config);
        assert_eq!(t.estimate(256, &RefineSums { ok: false, ..rs }, 128.0), Err(Fallback::NotRefined));
        assert_eq!(t.estimate(256, &RefineSums { k: 2, ..rs }, 128.0), Err(Fallback::AtSearchEdge { k: 2 }));
        // A CoG 12 pixels away: vetoes a weak match (strong_match above the fit's contrast of 1), not a strong one.
        let weak = RefineTemplate { strong_match: 1.5, ..t.clone() };
        assert!(matches!(weak.estimate(256, &rs, 140.0), Err(Fallback::Disagrees { .. })));
        assert!((t.estimate(256, &rs, 140.0).unwrap() - 128.0).abs() < 0.05);
        // A flat line, an inverted pattern: no position (no match, or k* on the search edge where the CoG decides).
        let no_match = |r: Result<f64, Fallback>| matches!(r, Err(Fallback::NoMatch { .. }));
        let flat = vec![3000u16; 256];
        assert!(t.estimate(256, &refine_sums_of_pixels(&flat, &t.config), 128.0).is_err());
        let inv: Vec<u16> = p.iter().map(|&v| 8000 - v).collect();
        assert!(t.estimate(256, &refine_sums_of_pixels(&inv, &t.config), 128.0).is_err());
        // With k* inside the search, b <= 0 is no match.
        let rs_flat = RefineSums { k: 0, ..refine_sums_of_pixels(&flat, &t.config) };
        assert!(no_match(t.estimate(256, &rs_flat, 128.0)));
        // The pattern at a third of its contrast is still a match at min_match 0.3, at a quarter it is not.
        let scaled = |s: f64| px(&profile(256, 128.0, 4000.0 * s, 2000.0));
        assert!(t.estimate(256, &refine_sums_of_pixels(&scaled(0.34), &t.config), 128.0).is_ok());
        assert!(no_match(t.estimate(256, &refine_sums_of_pixels(&scaled(0.25), &t.config), 128.0)));
        // Too few pixels under the template: a 2-pixel line.
        assert!(t.estimate(2, &refine_sums_of_pixels(&p[..2], &t.config), 1.0).is_err());
    }
}
