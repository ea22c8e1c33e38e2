//! Cramer-Rao lower bound of a pattern's position along one line scan, for a detector model given as a trait
//! object (so this crate needs no SEM: the experiments pass the simulated SEM's noise-free model).
//!
//! # Model
//! The line's pixel values p_i (i = 0..N) are treated as jointly Gaussian with means mu_i(theta) and a covariance
//! Sigma that does not depend on theta, theta being the pattern's displacement along the line axis:
//!
//! * **Means.** Sample k of the line sits on the exact DAC code `floor(S + k d)` ([`LineGeometry::sample_code`],
//!   raw 14.14 arithmetic), i.e. at SEM position `x_k = Calibration(code_k)`; its mean ADC value is the model's
//!   noise-free `mean_at(x_k - theta e)` (moving the pattern by theta = moving the beam by -theta), and
//!   `mu_i = (1/A) sum over the pixel's A samples`. **Lag:** the core's DELAY register D = the SEM's total lag
//!   pairs each sample's DAC code with the ADC code produced when the beam was there, so the model uses the
//!   rest-beam mean at the sample's own code; what the lag leaves is (a) the rounding of the lag to whole
//!   samples (9.05 -> 9 for the simulated SEM: a shift of 0.05 samples, 0.02 LSB, which moves all mu_i together
//!   and does not change the information) and (b) the detector low-pass's smoothing over ~1.5 samples (0.5 LSB,
//!   0.6 nm, far below the 5 nm spot that already smooths the profile), both neglected.
//! * **Covariance.** Per sample the model's `covariance(mean, lag)` (shot noise through the detector low-pass,
//!   amplifier noise, ADC rounding; correlated over lags through the low-pass). The covariance of the averages
//!   of pixels i and j = i + q (q >= 0) is `(1/A^2) sum_{r=-(A-1)}^{A-1} (A - |r|) C(m_ij, |q A + r|)`, with
//!   `m_ij = (mu_i + mu_j)/2` (the shot part is linear in the mean, so this is exact to first order within a
//!   pixel). Lags are summed until C drops below `lag_cutoff` times the variance. The hardware's pixel value is
//!   `floor(sum / A)`, which adds 1/12 LSB^2 to each pixel's variance (`pixel_quantisation`). With
//!   `inter_pixel = false` only the diagonal (each pixel's own variance, intra-pixel correlation included) is
//!   kept.
//! * **Fisher information** `I = J^T Sigma^-1 J`, `J_i = d mu_i / d theta` by central differences with step h
//!   (Cholesky solve, nalgebra); its diagonal version `sum J_i^2 / Sigma_ii` is reported beside it.
//!   `CRLB = 1/I` (nm^2); the bound on the standard deviation is `1/sqrt(I)`.
//! * **Compound detector statistics.** The bound needs only the mean and the covariance function of single
//!   samples, which the detector model supplies. For the simulated SEM's cascade detector (primaries Poisson,
//!   SE per primary Poisson with mean m, pulse heights with excess noise factor F) the per-sample signal is not
//!   Poisson: its variance is lambda (F + m), lambda = n_p m (`sem_sim::Sem::noise_variance`), 1.3 to 2.2 times
//!   the Poisson value on the ring, and it is that variance, a function of the position through the mean,
//!   that enters Sigma. This is the Gaussian approximation of the pixel likelihood with exact first and second
//!   moments. Its validity: each pixel is the mean of A samples (32 by default), i.e. of about A * lambda = 37
//!   (flat) to 100 (walls) detected electrons at 50 pA. The compound count's skewness per sample,
//!   (1 + 3m + m^2) / sqrt(n_p m (1 + m)^3) (cumulants n_p E[X^r] of a compound Poisson sum; gain noise left
//!   out), is 1.05 on the flat surface at 50 pA (m = 0.092, n_p = 12.5); the pixel mean divides it by about
//!   sqrt(A), to 0.2, and it falls as 1/sqrt(I). The approximation is therefore for pixel means of tens of
//!   electrons or more (A * lambda >~ 20); at a few electrons per pixel (A = 1, or currents below ~5 pA) the
//!   exact pmf would be needed (`sem_sim::detector::compound_pmf` computes it). Checked: a maximum-likelihood fit of the profile on co-simulated lines reaches
//!   this bound within Monte Carlo error for both detector models (`scan-experiments`, crlb test).
//! * **Neglected:** the theta-dependence of Sigma (for Gaussian data it adds `1/2 tr((Sigma^-1 dSigma)^2)`,
//!   here `~1/(2 A lambda)` relative to the mean term, lambda the detected electrons per sample: < 1 %), and the
//!   non-Gaussian shape of shot noise at a few electrons per sample (pixel averages of 32 samples are close to
//!   Gaussian). The bound is for unbiased estimators from the N pixel values; an estimator with local bias
//!   slope b' is bounded by (1 + b')^2 / I.
//!
//! [`cog_sigma_linearised`] gives, from the same model, the first-order standard deviation of the thresholded CoG
//! itself (delta method), which says how far above the bound the paper's estimator is expected to be.

use nalgebra::{DMatrix, DVector, Point2, Vector2};

use crate::coords::{Calibration, LineGeometry};

/// The detector as seen by the bound: noise-free mean and noise covariance of single ADC samples.
pub trait DetectorModel {
    /// Mean ADC value (LSB, real-valued) with the beam at rest at `beam_nm` (SEM frame).
    fn mean_at(&self, beam_nm: Point2<f64>) -> f64;
    /// Covariance (LSB^2) of two ADC codes `lag` samples apart where the mean is `mean` (lag 0: the variance).
    fn covariance(&self, mean: f64, lag: u32) -> f64;
}

/// A [`DetectorModel`] from two closures.
pub struct FnModel<M, C> {
    pub mean: M,
    pub cov: C,
}

impl<M: Fn(Point2<f64>) -> f64, C: Fn(f64, u32) -> f64> DetectorModel for FnModel<M, C> {
    fn mean_at(&self, beam_nm: Point2<f64>) -> f64 {
        (self.mean)(beam_nm)
    }
    fn covariance(&self, mean: f64, lag: u32) -> f64 {
        (self.cov)(mean, lag)
    }
}

/// Options of [`line_crlb`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrlbOptions {
    /// Step h of the central difference (nm). Default 0.5 nm (the simulated SEM tabulates its profiles on a
    /// 0.5 nm grid; the pixel average over 32 samples smooths the kinks of its linear interpolation).
    pub derivative_step_nm: f64,
    /// Keep the covariance between pixels (true, default) or only each pixel's variance.
    pub inter_pixel: bool,
    /// Add the 1/12 LSB^2 of the hardware's `floor(sum / A)` to each pixel (default true).
    pub pixel_quantisation: bool,
    /// Sum sample covariances up to the lag where |C(lag)| < `lag_cutoff` C(0) (default 1e-9) ...
    pub lag_cutoff: f64,
    /// ... but at most this many lags (default 4096).
    pub max_lag: u32,
}

impl Default for CrlbOptions {
    fn default() -> Self {
        CrlbOptions {
            derivative_step_nm: 0.5,
            inter_pixel: true,
            pixel_quantisation: true,
            lag_cutoff: 1e-9,
            max_lag: 4096,
        }
    }
}

/// Why the bound could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CrlbError {
    #[error("CRLB option `{field}` = {value}: allowed {allowed}")]
    Option { field: &'static str, value: f64, allowed: &'static str },
    #[error("the pixel covariance matrix is not positive definite (a variance <= 0?)")]
    NotPositiveDefinite,
    #[error("the line carries no information about the position (Fisher information {0})")]
    NoInformation(f64),
}

/// The bound for one line, with the model's pixel means and covariance.
#[derive(Clone, Debug)]
pub struct LineCrlb {
    /// Pixel means mu_i (LSB).
    pub mu: Vec<f64>,
    /// d mu_i / d theta (LSB per nm).
    pub dmu: Vec<f64>,
    /// Pixel covariance Sigma (LSB^2), N x N.
    pub cov: DMatrix<f64>,
    /// J^T Sigma^-1 J (1/nm^2).
    pub fisher: f64,
    /// sum J_i^2 / Sigma_ii (1/nm^2).
    pub fisher_diag: f64,
    /// 1 / sqrt(fisher) (nm): the bound on the standard deviation.
    pub crlb_nm: f64,
    /// 1 / sqrt(fisher_diag) (nm).
    pub crlb_diag_nm: f64,
    /// Pixel length (nm).
    pub pixel_nm: f64,
    /// Largest sample lag summed.
    pub lags: u32,
    /// Whether `cov` includes the 1/12 LSB^2 of the pixel floor.
    pub pixel_quantisation: bool,
}

impl LineCrlb {
    /// The bound on the variance (nm^2).
    pub fn crlb_var_nm2(&self) -> f64 {
        1.0 / self.fisher
    }
}

/// The Cramer-Rao bound of the pattern position along `axis` (a unit vector in SEM space) from one line with
/// geometry `g`. See the module documentation for the model.
pub fn line_crlb(
    model: &dyn DetectorModel,
    g: &LineGeometry,
    cal: &Calibration,
    axis: Vector2<f64>,
    opt: &CrlbOptions,
) -> Result<LineCrlb, CrlbError> {
    let h = opt.derivative_step_nm;
    if !(h.is_finite() && h > 0.0) {
        return Err(CrlbError::Option { field: "derivative_step_nm", value: h, allowed: "> 0 nm" });
    }
    if !(opt.lag_cutoff.is_finite() && opt.lag_cutoff >= 0.0 && opt.lag_cutoff < 1.0) {
        return Err(CrlbError::Option { field: "lag_cutoff", value: opt.lag_cutoff, allowed: "0 ..< 1" });
    }
    let e = axis.normalize();
    let n = g.n as usize;
    let a = g.avg as u64;
    let mut mu = vec![0.0; n];
    let mut dmu = vec![0.0; n];
    for i in 0..n {
        let (mut s, mut sd) = (0.0, 0.0);
        for k in i as u64 * a..(i as u64 + 1) * a {
            let (cx, cy) = g.sample_code(k);
            let x = cal.dac_to_nm(Point2::new(cx as f64, cy as f64));
            s += model.mean_at(x);
            // Pattern at +h = beam at -h.
            sd += model.mean_at(x - e * h) - model.mean_at(x + e * h);
        }
        mu[i] = s / a as f64;
        dmu[i] = sd / (2.0 * h * a as f64);
    }
    // How many lags carry correlation.
    let mref = mu.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let c0 = model.covariance(mref, 0);
    let mut lags = 0u32;
    while lags < opt.max_lag && model.covariance(mref, lags + 1).abs() > opt.lag_cutoff * c0.abs() {
        lags += 1;
    }
    let af = a as f64;
    let pix_cov = |i: usize, j: usize| -> f64 {
        let q = j.abs_diff(i) as i64;
        let m = 0.5 * (mu[i] + mu[j]);
        let mut s = 0.0;
        for r in -(a as i64 - 1)..=(a as i64 - 1) {
            let lag = (q * a as i64 + r).unsigned_abs();
            if lag > lags as u64 {
                continue;
            }
            s += (af - r.unsigned_abs() as f64) * model.covariance(m, lag as u32);
        }
        s / (af * af)
    };
    let band = if opt.inter_pixel { (lags as usize).div_ceil(a as usize) } else { 0 };
    let mut cov = DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        for j in i..n.min(i + band + 1) {
            let c = pix_cov(i, j);
            cov[(i, j)] = c;
            cov[(j, i)] = c;
        }
        if opt.pixel_quantisation {
            cov[(i, i)] += 1.0 / 12.0;
        }
    }
    if (0..n).any(|i| cov[(i, i)].is_nan() || cov[(i, i)] <= 0.0) {
        return Err(CrlbError::NotPositiveDefinite);
    }
    let fisher_diag: f64 = (0..n).map(|i| dmu[i] * dmu[i] / cov[(i, i)]).sum();
    let j = DVector::from_vec(dmu.clone());
    let fisher = if band == 0 {
        fisher_diag
    } else {
        let ch = cov.clone().cholesky().ok_or(CrlbError::NotPositiveDefinite)?;
        j.dot(&ch.solve(&j))
    };
    if !(fisher.is_finite() && fisher > 0.0) {
        return Err(CrlbError::NoInformation(fisher));
    }
    Ok(LineCrlb {
        mu,
        dmu,
        cov,
        fisher,
        fisher_diag,
        crlb_nm: fisher.powf(-0.5),
        crlb_diag_nm: fisher_diag.powf(-0.5),
        pixel_nm: g.pixel_length_nm(cal),
        lags,
        pixel_quantisation: opt.pixel_quantisation,
    })
}

/// First-order (delta-method) standard deviation (nm) of the thresholded CoG `c = sum i t(p_i) / sum t(p_i)`
/// under the model of `b`, for a fixed threshold `t`: with `t_i = mu_i - t` on the pixels whose mean is above
/// `t`, `dc/dp_i = (i - c) / sv` there and 0 elsewhere, `var c = g^T Sigma g`, times the pixel length squared.
/// Ignores pixels whose mean is below but near `t` (noise lifts them above it now and then), the noise of `t`
/// itself (taken from the previous scan; its effect `n_above (c - mean index above) / sv` vanishes for a
/// symmetric profile) and the curvature of the ratio, so it is an approximation, not a bound. `None` if no
/// pixel mean is above `t`.
pub fn cog_sigma_linearised(b: &LineCrlb, t: f64) -> Option<f64> {
    let n = b.mu.len();
    let w: Vec<f64> = b.mu.iter().map(|&m| (m - t).max(0.0)).collect();
    let sv: f64 = w.iter().sum();
    if sv <= 0.0 {
        return None;
    }
    let c = w.iter().enumerate().map(|(i, v)| i as f64 * v).sum::<f64>() / sv;
    let g = DVector::from_iterator(n, (0..n).map(|i| if w[i] > 0.0 { (i as f64 - c) / sv } else { 0.0 }));
    let var_c = g.dot(&(&b.cov * &g));
    Some(var_c.sqrt() * b.pixel_nm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use scan_iface::{ScanTask, MODE_TRACK};

    fn cal() -> Calibration {
        Calibration::isotropic(1.0, 8192.0).unwrap()
    }

    fn geom(n: u32, avg: u32) -> LineGeometry {
        // x line over 2 n LSB (not necessarily an exact increment: the bound uses the exact codes).
        let t =
            ScanTask::line((6000.0, 8192.0), (6000.0 + 2.0 * n as f64, 8192.0), n, avg, 0, 0, 0, MODE_TRACK).unwrap();
        LineGeometry::of_task(&t, (0, 0))
    }

    fn ramp(b: f64, cov: impl Fn(f64, u32) -> f64) -> FnModel<impl Fn(Point2<f64>) -> f64, impl Fn(f64, u32) -> f64> {
        FnModel { mean: move |p: Point2<f64>| 3000.0 + b * p.x, cov }
    }

    #[test]
    fn linear_ramp_white_noise_has_the_closed_form_information() {
        // mu(x) = a + b x, white noise sigma^2 per sample: each pixel mean has variance sigma^2 / A and
        // derivative -b, so I = N A b^2 / sigma^2 (+ 1/12 per pixel with quantisation).
        let (b, s2) = (3.5, 400.0);
        for (n, avg) in [(64u32, 1u32), (128, 8), (256, 32)] {
            let g = geom(n, avg);
            let m = ramp(b, move |_, lag| if lag == 0 { s2 } else { 0.0 });
            let opt = CrlbOptions { pixel_quantisation: false, ..CrlbOptions::default() };
            let r = line_crlb(&m, &g, &cal(), Vector2::x(), &opt).unwrap();
            let want = n as f64 * avg as f64 * b * b / s2;
            assert!((r.fisher / want - 1.0).abs() < 1e-9, "N {n} A {avg}: {} vs {want}", r.fisher);
            assert!((r.fisher_diag / want - 1.0).abs() < 1e-9);
            let q = line_crlb(&m, &g, &cal(), Vector2::x(), &CrlbOptions::default()).unwrap();
            let want_q = n as f64 * b * b / (s2 / avg as f64 + 1.0 / 12.0);
            assert!((q.fisher / want_q - 1.0).abs() < 1e-9, "{} vs {want_q}", q.fisher);
            // The bound along y is zero information: rejected, not a fake number.
            assert!(matches!(line_crlb(&m, &g, &cal(), Vector2::y(), &opt), Err(CrlbError::NoInformation(_))));
        }
    }

    #[test]
    fn correlated_noise_closed_forms() {
        // AR(1) samples, C(lag) = s2 rho^lag.
        let (b, s2, rho): (f64, f64, f64) = (2.0, 900.0, 0.6);
        let cov = move |_: f64, lag: u32| s2 * rho.powi(lag as i32);
        let opt = CrlbOptions { pixel_quantisation: false, ..CrlbOptions::default() };
        // A = 1, full covariance: the AR(1) precision matrix is tridiagonal and
        // 1^T Sigma^-1 1 = (2 + (N - 2)(1 - rho)) / (s2 (1 + rho)).
        let n = 100;
        let r = line_crlb(&ramp(b, cov), &geom(n, 1), &cal(), Vector2::x(), &opt).unwrap();
        let want = b * b * (2.0 + (n as f64 - 2.0) * (1.0 - rho)) / (s2 * (1.0 + rho));
        assert!((r.fisher / want - 1.0).abs() < 1e-6, "{} vs {want}", r.fisher);
        // A = 16, diagonal: the variance of a mean of A AR(1) samples is
        // (s2 / A^2) (A + 2 sum_{r=1}^{A-1} (A - r) rho^r).
        let (n, a) = (64u32, 16u32);
        let r = line_crlb(&ramp(b, cov), &geom(n, a), &cal(), Vector2::x(), &opt).unwrap();
        let af = a as f64;
        let var = s2 / (af * af) * (af + 2.0 * (1..a).map(|k| (af - k as f64) * rho.powi(k as i32)).sum::<f64>());
        let want_diag = n as f64 * b * b / var;
        assert!((r.fisher_diag / want_diag - 1.0).abs() < 1e-9, "{} vs {want_diag}", r.fisher_diag);
        // Positively correlated neighbours carry less information than independent ones, and not much less
        // with 16 samples per pixel (only the samples at the pixel borders are correlated across).
        assert!(r.fisher < r.fisher_diag && r.fisher > 0.8 * r.fisher_diag, "{} {}", r.fisher, r.fisher_diag);
        assert!(r.lags > 30 && r.lags < 60, "{}", r.lags);
    }

    #[test]
    fn step_edge_information_scales_with_the_slope() {
        // A blurred edge: only the pixels on the edge carry information; doubling the contrast doubles the
        // slope and quadruples the information (constant white noise).
        let edge = |h: f64| move |p: Point2<f64>| 1000.0 + h / (1.0 + (-(p.x - 50.0) / 3.0).exp());
        let cov = |_: f64, lag: u32| if lag == 0 { 100.0 } else { 0.0 };
        let opt = CrlbOptions { pixel_quantisation: false, ..CrlbOptions::default() };
        let g = geom(64, 4);
        let c = Calibration::new(nalgebra::Matrix2::identity(), Point2::new(6000.0 + 14.0, 8192.0)).unwrap();
        let i1 = line_crlb(&FnModel { mean: edge(500.0), cov }, &g, &c, Vector2::x(), &opt).unwrap().fisher;
        let i2 = line_crlb(&FnModel { mean: edge(1000.0), cov }, &g, &c, Vector2::x(), &opt).unwrap().fisher;
        assert!((i2 / i1 - 4.0).abs() < 1e-6, "{i1} {i2}");
    }

    #[test]
    fn linearised_cog_variance_of_a_box() {
        // Pixels 10..=20 at T + h, the rest below T, white pixel noise s2: c = 15, dc/dp_i = (i - 15)/(11 h),
        // var c = s2 sum (i - 15)^2 / (11 h)^2 = s2 110 / (121 h^2).
        let (h, s2, t) = (500.0, 400.0, 2000.0);
        let n = 32;
        let mut cov = DMatrix::zeros(n, n);
        for i in 0..n {
            cov[(i, i)] = s2;
        }
        let mu = (0..n).map(|i| if (10..=20).contains(&i) { t + h } else { t - 300.0 }).collect();
        let b = LineCrlb {
            mu,
            dmu: vec![0.0; n],
            cov,
            fisher: 1.0,
            fisher_diag: 1.0,
            crlb_nm: 1.0,
            crlb_diag_nm: 1.0,
            pixel_nm: 10.0,
            lags: 0,
            pixel_quantisation: false,
        };
        let s = cog_sigma_linearised(&b, t).unwrap();
        let want = (s2 * 110.0 / (121.0 * h * h)).sqrt() * 10.0;
        assert!((s - want).abs() < 1e-12, "{s} {want}");
        assert_eq!(cog_sigma_linearised(&b, t + h + 1.0), None);
    }
}
