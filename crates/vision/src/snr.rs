//! Match thresholds derived from the noise of the image at hand, instead of fixed numbers.
//!
//! # The noise of an image ([`estimate_noise`])
//! An SEM raster takes its rows one after the other with a line retrace in between, so the noise of two
//! vertically adjacent pixels is independent, while horizontally adjacent pixels share the detector's low-pass
//! (correlation rho). With d_v the vertical and d_h the horizontal first differences of the image,
//! var(d_v) = 2 sigma^2 and var(d_h) = 2 sigma^2 (1 - rho) where the scene is flat; the scene's edges are
//! outliers, so both variances are estimated robustly, (1.4826 MAD)^2 (the MAD of a zero-mean normal variate is
//! 0.6745 sigma; the differences' median is 0 on a flat scene, so the MAD is the median of |d|):
//! sigma = 1.4826 med|d_v| / sqrt 2, rho = 1 - (med|d_h| / med|d_v|)^2 (clamped to 0 ..= 0.95).
//! Texture and clutter finer than a pixel count as noise: to the matcher they are.
//!
//! # The derivation ([`derive_threshold`])
//! For a template T of n pixels against an image window W = S + N that holds the target's signal S plus noise
//! N of variance sigma^2 per pixel, the zero-mean NCC is cov(T, S) / (sd_T sqrt(var_S + sigma^2)), i.e.
//!
//!   E = r0 * f,   f = s / sqrt(1 + s^2) = 1 / sqrt(1 + 1/s^2),   s^2 = var_S / sigma^2,
//!
//! r0 = corr(T, S) the noise-free NCC of the target, below 1 by the sampling of the image against the
//! footprint-averaged template ([`SnrRule::r0`], measured on noise-free images). var_S is the signal variance
//! of the window the best peak sits on, var_W - sigma^2 (measured: the point-sampled image of a thin bright rim
//! has more variance than the template that averages it over the pixel, so the template's own variance would
//! underrate s). The threshold is thus "what this window would score if it held the target": a structure with
//! contrast but the wrong shape scores well below it. Its scatter is about (1 - E^2) / sqrt(n_eff) (the sampling
//! distribution of a correlation coefficient, Fisher), with n_eff = n (1 - rho) / (1 + rho) the number of
//! independent pixels under the horizontal correlation rho (first-order autoregressive noise). So a true target
//! scores at least
//!
//!   E_lo = E - k (1 - E^2) / sqrt(n_eff)         (k = [`SnrRule::sigmas`], 3: one miss in 740)
//!
//! and anything scoring less is not the target at this image's SNR. Without a target the NCC at one position
//! is about normal with mean 0 and standard deviation 1 / sqrt(n_eff); over the map's N positions its maximum
//! exceeds
//!
//!   F = z / sqrt(n_eff),   P(Z > z) = p_fa / N      (p_fa = [`SnrRule::p_false_alarm`], a union bound)
//!
//! with probability at most p_fa: the noise floor. Texture, clutter and the tool's own structure are not white
//! noise and widen that null distribution: [`match_derived`] takes z times the larger of 1 / sqrt(n_eff) and
//! the NCC map's own robust spread (1.4826 MAD over all positions; the target covers few of them). The
//! threshold is [`Threshold::min_score`] = max(F, E_lo):
//! above the noise floor (false alarms from noise at most p_fa per image) and consistent with the target's
//! expected score. When a peak misses it while the image could not have shown even a worst-phase target
//! reliably ([`Threshold::decidable`] false: E_lo < F at s' = max(s, sd_T / sigma), the larger of the peak
//! window's SNR and the template's own, so that a window without any target, s = 0, is "not there" rather than
//! "too noisy" when the template's contrast would have stood out): "SNR too low", and the caller takes a new
//! image with more
//! averaging (s^2 grows with the samples per pixel as long as shot noise dominates). Structured look-alikes
//! (another ring, the distractor) are not noise: the peak-to-second ratio test stays in front of them.

use crate::{Gray16, VisionError};

/// The noise of an image, estimated from the image itself (module docs).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseEstimate {
    /// Standard deviation of a pixel's noise (image units).
    pub sigma: f64,
    /// Correlation of horizontally adjacent pixels' noise, 0 ..= 0.95.
    pub rho: f64,
}

/// Largest horizontal noise correlation [`estimate_noise`] reports (keeps n_eff above n / 39).
pub const RHO_MAX: f64 = 0.95;

/// Robust noise of `img` from its vertical and horizontal first differences (module docs). The image must be at
/// least 2 x 2 pixels.
pub fn estimate_noise(img: &Gray16) -> Result<NoiseEstimate, VisionError> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w < 2 || h < 2 {
        return Err(VisionError::TooSmallForNoise { width: w as u32, height: h as u32, min: 2 });
    }
    let p = img.as_raw();
    let mut dv: Vec<u32> = Vec::with_capacity(w * (h - 1));
    let mut dh: Vec<u32> = Vec::with_capacity((w - 1) * h);
    for y in 0..h {
        for x in 0..w {
            let c = p[y * w + x] as i32;
            if y + 1 < h {
                dv.push((p[(y + 1) * w + x] as i32 - c).unsigned_abs());
            }
            if x + 1 < w {
                dh.push((p[y * w + x + 1] as i32 - c).unsigned_abs());
            }
        }
    }
    let (mv, mh) = (median(&mut dv), median(&mut dh));
    let sigma = 1.4826 * mv / std::f64::consts::SQRT_2;
    let rho = if mv > 0.0 { (1.0 - (mh / mv).powi(2)).clamp(0.0, RHO_MAX) } else { 0.0 };
    Ok(NoiseEstimate { sigma, rho })
}

/// Median of integer absolute differences, interpolated inside the median's integer bin (the differences of
/// 16-bit codes are integers; for a noise of a few LSB the plain median would be a coarse step function).
fn median(v: &mut [u32]) -> f64 {
    let n = v.len();
    let k = n / 2;
    let (_, &mut m, _) = v.select_nth_unstable(k);
    // Grouped-data median: m - 1/2 + (n/2 - below) / at, with `below` the values < m and `at` those == m.
    let below = v.iter().filter(|&&x| x < m).count() as f64;
    let at = v.iter().filter(|&&x| x == m).count() as f64;
    let lo = if m == 0 { 0.0 } else { m as f64 - 0.5 };
    let width = if m == 0 { 0.5 } else { 1.0 };
    (lo + width * ((n as f64 / 2.0 - below) / at)).max(0.0)
}

/// The parameters of the derivation (module docs).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SnrRule {
    /// Noise-free NCC of the target at the worst sampling phase, (0, 1].
    pub r0: f64,
    /// Probability that pure noise anywhere in the map reaches the floor, (0, 0.5].
    pub p_false_alarm: f64,
    /// Standard deviations of the true peak's scatter below its expectation, 0 ..= 10.
    pub sigmas: f64,
}

impl SnrRule {
    /// Checks every field against its range.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad =
            |field, value: f64, allowed| Err(VisionError::InvalidConfig { field, value: value.to_string(), allowed });
        if !(self.r0.is_finite() && self.r0 > 0.0 && self.r0 <= 1.0) {
            return bad("r0", self.r0, "(0, 1]");
        }
        if !(self.p_false_alarm.is_finite() && self.p_false_alarm > 0.0 && self.p_false_alarm <= 0.5) {
            return bad("p_false_alarm", self.p_false_alarm, "(0, 0.5]");
        }
        if !(self.sigmas.is_finite() && (0.0..=10.0).contains(&self.sigmas)) {
            return bad("sigmas", self.sigmas, "[0, 10]");
        }
        Ok(())
    }
}

/// [`crate::match_template`] with the score threshold derived from the image's noise and the best peak's window
/// ([`derive_threshold`]); `cfg.min_score` is not used, `cfg.min_ratio` and `cfg.exclusion_px` are. Found iff
/// the best peak reaches the derived threshold and the ratio passes; a miss on an image that is not
/// [`Threshold::decidable`] gives the reason "SNR too low".
pub fn match_derived(
    image: &Gray16,
    template: &Gray16,
    cfg: &crate::MatchConfig,
    rule: &SnrRule,
) -> Result<(crate::MatchResult, Threshold), VisionError> {
    let map = crate::ncc_map(image, template)?;
    let (tw, th) = template.dimensions();
    let mut r = crate::peaks_from_map(&map, tw, th, &crate::MatchConfig { min_score: -1.0, ..*cfg })?;
    // The map's own spread: texture and clutter are not white, so pure noise may underrate the null's width.
    let mut v: Vec<f32> = map.as_raw().clone();
    let k = v.len() / 2;
    let med = *v.select_nth_unstable_by(k, f32::total_cmp).1;
    let mut dev: Vec<f32> = v.iter().map(|x| (x - med).abs()).collect();
    let mad = *dev.select_nth_unstable_by(k, f32::total_cmp).1 as f64;
    let noise = estimate_noise(image)?;
    let (bx, by) = (r.best.x.round().max(0.0) as u32, r.best.y.round().max(0.0) as u32);
    let var_w = window_variance(image, bx, by, tw, th);
    let var_t = window_variance(template, 0, 0, tw, th);
    let t = derive_threshold((tw, th), image.dimensions(), var_w, var_t, 1.4826 * mad, &noise, rule)?;
    let (score, at) = (r.best.score as f64, (r.best.x, r.best.y));
    r.reason = match t.min_score {
        m if score < m && !t.decidable => Some(format!(
            "SNR too low for a decision: peak NCC {score:.3} at ({:.2}, {:.2}); the target would score {:.3} there \
             (lower bound {:.3}; signal/noise s = {:.2}, noise {:.1} LSB, rho {:.2}), below the noise floor {:.3}",
            at.0, at.1, t.expected, t.expected_low, t.snr, noise.sigma, noise.rho, t.floor
        )),
        m if score < m => Some(format!(
            "not found: peak NCC {score:.3} at ({:.2}, {:.2}) is below the derived min_score {m:.3} (expected {:.3} \
             at s = {:.2}, noise floor {:.3})",
            at.0, at.1, t.expected, t.snr, t.floor
        )),
        _ => r.reason.take(),
    };
    r.found = r.reason.is_none();
    Ok((r, t))
}

/// A derived threshold and the numbers it came from.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Threshold {
    pub noise: NoiseEstimate,
    /// s = sqrt(var_S) / sigma, var_S = window variance - sigma^2 (infinite on a noise-free image).
    pub snr: f64,
    /// E = r0 s / sqrt(1 + s^2): the expected NCC of the true target.
    pub expected: f64,
    /// E_lo = E - k (1 - E^2) / sqrt(n_eff).
    pub expected_low: f64,
    /// F = z / sqrt(n_eff): the noise-only maximum at p_fa.
    pub floor: f64,
    /// n (1 - rho) / (1 + rho).
    pub n_eff: f64,
    /// The NCC map's robust standard deviation 1.4826 MAD (as given to [`derive_threshold`]): the floor is
    /// z max(1 / sqrt(n_eff), null_sd).
    pub null_sd: f64,
    /// max(F, E_lo).
    pub min_score: f64,
    /// E_lo >= F: a target at the worst sampling phase would clear the noise floor.
    pub decidable: bool,
}

/// The upper-tail quantile z of the standard normal, P(Z > z) = q, for 0 < q <= 0.5 (bisection on erfc).
pub fn normal_upper_quantile(q: f64) -> f64 {
    let tail = |z: f64| 0.5 * libm::erfc(z / std::f64::consts::SQRT_2);
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if tail(mid) > q {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Variance of the `w x h` window of `img` with its top-left at (x, y) (clipped to the image).
pub fn window_variance(img: &Gray16, x: u32, y: u32, w: u32, h: u32) -> f64 {
    let (x1, y1) = ((x + w).min(img.width()), (y + h).min(img.height()));
    let (mut n, mut s1, mut s2) = (0.0, 0.0, 0.0);
    for yy in y..y1 {
        for xx in x..x1 {
            let v = img.get_pixel(xx, yy).0[0] as f64;
            n += 1.0;
            s1 += v;
            s2 += v * v;
        }
    }
    if n < 2.0 {
        return 0.0;
    }
    (s2 / n - (s1 / n).powi(2)).max(0.0)
}

/// The threshold for matching a `tw x th` template of variance `template_var` in an image of `image_w x image_h`
/// pixels with `noise`, for a window of variance `window_var`, with the NCC's measured null spread `null_sd`
/// (0: white noise only) (module docs).
pub fn derive_threshold(
    (tw, th): (u32, u32),
    (image_w, image_h): (u32, u32),
    window_var: f64,
    template_var: f64,
    null_sd: f64,
    noise: &NoiseEstimate,
    rule: &SnrRule,
) -> Result<Threshold, VisionError> {
    rule.validate()?;
    if tw == 0 || th == 0 || tw > image_w || th > image_h {
        return Err(VisionError::TemplateLargerThanImage { template_w: tw, template_h: th, image_w, image_h });
    }
    let n = (tw * th) as f64;
    let var_s = (window_var - noise.sigma * noise.sigma).max(0.0);
    let ratio = |v: f64| if noise.sigma > 0.0 { v.sqrt() / noise.sigma } else { f64::INFINITY };
    let snr = ratio(var_s);
    let rho = noise.rho.clamp(0.0, RHO_MAX);
    let n_eff = n * (1.0 - rho) / (1.0 + rho);
    let low = |s: f64| {
        let e = rule.r0 * if s.is_finite() { s / (1.0 + s * s).sqrt() } else { 1.0 };
        (e, e - rule.sigmas * (1.0 - e * e) / n_eff.sqrt())
    };
    let (expected, expected_low) = low(snr);
    let (_, low_decidable) = low(snr.max(ratio(template_var.max(0.0))));
    let positions = ((image_w - tw + 1) as f64) * ((image_h - th + 1) as f64);
    let floor = normal_upper_quantile(rule.p_false_alarm / positions) * (1.0 / n_eff.sqrt()).max(null_sd);
    Ok(Threshold {
        noise: *noise,
        snr,
        expected,
        expected_low,
        floor,
        n_eff,
        null_sd,
        min_score: expected_low.max(floor),
        decidable: low_decidable >= floor,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn noisy(w: u32, h: u32, sigma: f64, rho: f64, seed: u64) -> Gray16 {
        // AR(1) along x with unit-variance innovations scaled to a stationary sigma.
        let mut r = rand::rngs::StdRng::seed_from_u64(seed);
        let g = Normal::new(0.0, 1.0).unwrap();
        let mut img = Gray16::new(w, h);
        for y in 0..h {
            let mut e: f64 = g.sample(&mut r);
            for x in 0..w {
                e = rho * e + (1.0 - rho * rho).sqrt() * g.sample(&mut r);
                img.put_pixel(x, y, image::Luma([(8000.0 + sigma * e).round() as u16]));
            }
        }
        img
    }

    #[test]
    fn the_noise_estimate_recovers_sigma_and_the_horizontal_correlation() {
        for (sigma, rho) in [(40.0, 0.0), (40.0, 0.5), (300.0, 0.3), (5.0, 0.0)] {
            let e = estimate_noise(&noisy(256, 256, sigma, rho, 9)).unwrap();
            // 65 000 differences: the MAD's relative standard error is about 0.5 %; the integer steps cost
            // more at sigma 5 (interpolated median).
            assert!((e.sigma / sigma - 1.0).abs() < 0.04, "sigma {sigma}: {e:?}");
            assert!((e.rho - rho).abs() < 0.05, "rho {rho}: {e:?}");
        }
    }

    #[test]
    fn the_estimate_ignores_a_few_strong_edges() {
        let mut img = noisy(200, 200, 50.0, 0.0, 3);
        for y in 0..200 {
            for x in 100..200 {
                let p = img.get_pixel(x, y).0[0];
                img.put_pixel(x, y, image::Luma([p + 5000]));
            }
        }
        let e = estimate_noise(&img).unwrap();
        assert!((e.sigma / 50.0 - 1.0).abs() < 0.05, "{e:?}");
        assert!(e.rho < 0.05, "{e:?}");
    }

    #[test]
    fn a_one_row_image_is_refused_with_its_size() {
        let e = estimate_noise(&Gray16::new(50, 1)).unwrap_err();
        assert!(e.to_string().contains("50 x 1") && e.to_string().contains(">= 2"), "{e}");
    }

    #[test]
    fn the_normal_quantile_matches_tabulated_values() {
        // Standard normal table: P(Z > 1.959964) = 0.025, P(Z > 3.090232) = 0.001, P(Z > 5.199338) = 1e-7.
        for (q, z) in [(0.025, 1.959964), (0.001, 3.090232), (1e-7, 5.199338), (0.5, 0.0)] {
            assert!((normal_upper_quantile(q) - z).abs() < 1e-5, "{q}");
        }
    }

    #[test]
    fn the_derivation_follows_the_formulae() {
        // A 20 x 20 template on a window of variance 2 * 100^2 with noise 100: var_S = 100^2, s = 1.
        let t = (20, 20);
        let noise = NoiseEstimate { sigma: 100.0, rho: 0.0 };
        let rule = SnrRule { r0: 0.8, p_false_alarm: 0.01, sigmas: 3.0 };
        let th = derive_threshold(t, (119, 119), 2e4, 0.0, 0.0, &noise, &rule).unwrap();
        assert!((th.snr - 1.0).abs() < 1e-12);
        let e = 0.8 / 2f64.sqrt();
        assert!((th.expected - e).abs() < 1e-12);
        assert!((th.expected_low - (e - 3.0 * (1.0 - e * e) / 20.0)).abs() < 1e-12);
        // 100 x 100 positions, p = 1e-6: z = 4.753424.
        assert!((th.floor - 4.753424 / 20.0).abs() < 1e-5, "{th:?}");
        assert_eq!(th.min_score, th.expected_low);
        assert!(th.decidable);
        // Correlated noise: fewer independent pixels, higher floor; 4x the noise: no decision.
        let c =
            derive_threshold(t, (119, 119), 2e4, 0.0, 0.0, &NoiseEstimate { sigma: 100.0, rho: 0.6 }, &rule).unwrap();
        assert!((c.n_eff - 400.0 * 0.4 / 1.6).abs() < 1e-9 && c.floor > th.floor);
        let n400 = NoiseEstimate { sigma: 400.0, rho: 0.0 };
        let low = derive_threshold(t, (119, 119), 1e4 + 160_000.0, 0.0, 0.0, &n400, &rule).unwrap();
        assert!(!low.decidable && low.min_score == low.floor, "{low:?}");
        // A window without signal in an image where the template's contrast would stand out: decidable.
        let blank = derive_threshold(t, (119, 119), 160_000.0, 4e6, 0.0, &n400, &rule).unwrap();
        assert!(blank.decidable && blank.snr == 0.0 && blank.min_score == blank.floor, "{blank:?}");
        // A measured null spread wider than white noise's 1/sqrt(n) = 0.05 raises the floor to z times it.
        let wide = derive_threshold(t, (119, 119), 2e4, 0.0, 0.08, &noise, &rule).unwrap();
        assert!((wide.floor - 4.753424 * 0.08).abs() < 1e-5, "{wide:?}");
        assert!(SnrRule { r0: 1.5, ..rule }.validate().is_err());
    }

    #[test]
    fn pure_noise_is_not_found_and_a_target_in_noise_scores_near_the_expectation() {
        // A ring template; the image's signal is the template itself (r0 = 1) in white noise.
        let t = Gray16::from_fn(24, 24, |x, y| {
            let r = ((x as f64 - 11.5).powi(2) + (y as f64 - 11.5).powi(2)).sqrt();
            image::Luma([if (5.0..8.0).contains(&r) { 9000 } else { 8000 }])
        });
        let rule = SnrRule { r0: 1.0, p_false_alarm: 0.05, sigmas: 3.0 };
        let cfg = crate::MatchConfig { min_score: 0.6, min_ratio: 1.0, exclusion_px: 0 };
        let mut found = 0;
        for seed in 0..20 {
            let img = noisy(128, 128, 200.0, 0.0, 100 + seed);
            let (m, th) = match_derived(&img, &t, &cfg, &rule).unwrap();
            // The noise-only maximum stays below the floor with probability >= 0.95 per image.
            found += m.found as u32;
            assert!(m.found || m.reason.is_some());
            assert!(th.floor > 0.1 && th.floor < 0.3, "{th:?}");
        }
        assert!(found <= 2, "{found} of 20 pure-noise images found a target");
        for seed in 0..10 {
            let mut img = noisy(128, 128, 400.0, 0.0, 200 + seed);
            for y in 0..24 {
                for x in 0..24 {
                    let v = img.get_pixel(50 + x, 40 + y).0[0] as i32 + t.get_pixel(x, y).0[0] as i32 - 8000;
                    img.put_pixel(50 + x, 40 + y, image::Luma([v as u16]));
                }
            }
            let (m, th) = match_derived(&img, &t, &cfg, &rule).unwrap();
            assert!(m.found, "seed {seed}: {m:?} {th:?}");
            assert_eq!((m.best.x.round(), m.best.y.round()), (50.0, 40.0));
            // s from the window: var_T = 1000^2 p (1 - p), p the ring's share, against 400^2.
            let p = t.as_raw().iter().filter(|&&v| v == 9000).count() as f64 / 576.0;
            let s_true = 1000.0 * (p * (1.0 - p)).sqrt() / 400.0;
            assert!((th.snr / s_true - 1.0).abs() < 0.15, "seed {seed}: s {} vs {s_true}", th.snr);
            let sd = (1.0 - th.expected.powi(2)) / th.n_eff.sqrt();
            assert!((m.best.score as f64 - th.expected).abs() < 3.0 * sd, "seed {seed}: {} vs {th:?}", m.best.score);
        }
    }
}
