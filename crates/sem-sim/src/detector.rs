//! The secondary-electron detector chain: how many electrons a sample detects and what pulse height each gives.
//!
//! # Two models
//! * [`Detector::Ideal`] (the earlier model, kept for comparison): the detected count per sample is
//!   Poisson(n_p y(x)), n_p the mean primaries per sample and y(x) the specimen's blurred yield read as *detected*
//!   SE per primary; every detected electron gives exactly one unit of signal. Its variance equals its mean.
//! * [`Detector::Cascade`] (the default, [`CascadeDetector::et_tungsten`]): the emission cascade and the
//!   Everhart-Thornley (ET) scintillator/photomultiplier chain, per sample:
//!   1. primaries N_p ~ Poisson(n_p) (the beam's shot noise);
//!   2. detected electrons per primary ~ Poisson(m(x)), independent, so given N_p the detected count is
//!      D ~ Poisson(N_p m(x)) (a sum of N_p independent Poisson variates): one draw, exact for this model. The
//!      per-primary mean is
//!
//!      m(x) = eps delta1 y(x) / y_bg + eps delta1 beta eta + eta delta3eps3,
//!
//!      the first term the position-dependent SE1 (the specimen's yield map y(x), normalised to the flat
//!      background y_bg = [`crate::SemConfig::background_yield`], scaled to the SE1 yield delta1 of the flat
//!      surface), the second the SE2 that backscattered electrons (coefficient eta) release on their way out,
//!      beta times as many per BSE as a primary releases (they leave over a region of about the BSE range, a
//!      micrometre at 15-20 kV in Si, so on the scale of the patterns' walls they are flat: they raise the
//!      background and lower the edge contrast), the third the SE3 that BSE release on the pole piece and
//!      chamber walls and that reach the detector (also flat). delta1 follows from the measured total yield of
//!      the flat surface, delta = delta1 (1 + beta eta). The Poisson law per primary is the usual model for
//!      low yields (Reimer 1998, sec. 4.3; Seiler 1983 sec. IV); the compound count D has mean n_p m and
//!      variance n_p m (1 + m), i.e. (1 + m) times that of a Poisson count with the same mean.
//!   3. pulse heights: each detected electron gives a scintillator/photomultiplier pulse of random height G_j
//!      with mean 1 and E[G^2] = F (F the excess noise factor of the chain; a Gamma law of shape 1/(F - 1) is
//!      the usual model). The sum of D pulses is drawn moment-matched, D + sqrt(D (F - 1)) z with z standard
//!      normal ([`PulseSum`] explains why not the exact Gamma draw). The signal per sample S then has mean
//!      n_p m and variance n_p m (F + m).
//!
//!   Speed: steps 1 and 2 are one draw from precomputed alias tables of the compound pmf (Panjer's recursion,
//!   [`compound_pmf`]) on a grid of m for the SEM's n_p (`CompoundTable`), with the two-stage draw (Poisson
//!   primaries, then Poisson detected electrons) beyond the table's range.
//!
//! Everything downstream (detector low-pass, law (4), amplifier noise, ADC) is common to both models.
//!
//! # The default preset and its sources
//! [`CascadeDetector::et_tungsten`]: a tungsten-cathode SEM at 20 kV (the paper's LEO 1450 at 15-20 kV, 50 pA,
//! 40 ns dwell), a Si specimen with FIB-milled features, an ET detector with its collector grid biased positive.
//!
//! | parameter | value | source |
//! |---|---|---|
//! | total SE yield delta of flat Si at 20 keV | 0.15 | Joy's database (D. C. Joy, "A database on electron-solid interactions", Scanning 17, 1995): delta of Si falls from about 0.3 at 5 keV to 0.1-0.2 at 20 keV; Seiler 1983 (J. Appl. Phys. 54, R1), fig. of delta(E) for light elements |
//! | BSE coefficient eta of Si at 20 keV | 0.17 | Reimer 1998 (L. Reimer, "Scanning Electron Microscopy", 2nd ed., Springer), sec. 4.2, eta(Z) at 20 keV: about 0.17 for Z = 14 |
//! | beta (SE per BSE / SE per primary) | 2.5 | Seiler 1983 sec. IV and Reimer 1998 sec. 4.3: beta about 2-3 at 10-30 keV |
//! | ET collection efficiency eps for SE | 0.5 | Reimer 1998 sec. 5.3 (ET detector with +200..300 V grid collects a large fraction of the SE, less from trenches); the 0.3-0.7 |
//! | detected SE3 per BSE, delta3 eps3 | 0.1 | Reimer 1998 sec. 4.3 (SE3 from pole piece and chamber, comparable to SE1 for heavy specimens, smaller for Si); assumption within that range |
//! | excess noise factor F of the ET chain | 1.4 | Reimer 1998 sec. 5.3 / the 1.2-1.6 (scintillator photon statistics and first-dynode gain fluctuations) |
//!
//! Derived: delta1 = 0.15 / (1 + 2.5 * 0.17) = 0.105; per primary on the flat surface m = 0.5 * 0.105 (SE1)
//! plus 0.5 * 0.105 * 0.425 (SE2) plus 0.017 (SE3) = 0.0526 + 0.0224 + 0.017 = 0.092 detected electrons, 1.15 per
//! 40 ns sample at 50 pA (the ideal model: 0.30 and 3.75). The SE1 share of the flat signal is 57 %, so a wall
//! that emits 4 times the SE1 of the flat surface gives 2.7 times the flat signal instead of 4.
//!
//! [`CascadeDetector::et_tungsten_poor`] is the same chain with a worse collection (0.3, a specimen tilted away
//! from the detector or a low grid bias) and F = 1.6 (an aged scintillator): the lower edge of the typical range.
//!
//! # Levels
//! A detector with fewer detected electrons gives a darker image; [`crate::SemConfig::with_detector`] raises the
//! contrast c of law (4) by ln(m_bg,old / m_bg,new) / 28 so that the flat background keeps its mean ADC level (as an
//! operator would readjust), and only the noise and the edge contrast change.

use rand_distr::{Distribution, StandardNormal};

use crate::error::{check_range, ConfigError};

/// The detector chain model; see the module documentation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Detector {
    /// Detected count Poisson(n_p y), every electron one unit of signal (the earlier model).
    Ideal,
    /// Primaries Poisson, SE per primary Poisson with SE1/SE2/SE3 terms, Gamma pulse heights.
    Cascade(CascadeDetector),
}

impl Default for Detector {
    fn default() -> Self {
        Detector::Cascade(CascadeDetector::et_tungsten())
    }
}

/// Names accepted by [`Detector::by_name`] (and `scangen --detector`), the default first.
pub const DETECTOR_NAMES: [&str; 3] = ["et", "et-poor", "ideal"];

impl Detector {
    /// The preset of `name` ([`DETECTOR_NAMES`]): `et` ([`CascadeDetector::et_tungsten`], the default),
    /// `et-poor` ([`CascadeDetector::et_tungsten_poor`]) or `ideal`.
    pub fn by_name(name: &str) -> Result<Detector, String> {
        match name {
            "et" => Ok(Detector::Cascade(CascadeDetector::et_tungsten())),
            "et-poor" => Ok(Detector::Cascade(CascadeDetector::et_tungsten_poor())),
            "ideal" => Ok(Detector::Ideal),
            _ => Err(format!("unknown detector `{name}`: allowed {}", DETECTOR_NAMES.join(", "))),
        }
    }

    /// The preset's name (`ideal` or the cascade's [`CascadeDetector::name`]).
    pub fn name(&self) -> &'static str {
        match self {
            Detector::Ideal => "ideal",
            Detector::Cascade(c) => c.name,
        }
    }

    /// Checks the parameters; the error names the field (`detector.<field>`) and its range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self {
            Detector::Ideal => Ok(()),
            Detector::Cascade(c) => c.validate(),
        }
    }

    /// The affine map from the specimen's yield y to detected electrons per primary, m = scale y + offset, for
    /// a specimen whose flat background has yield `background_yield`. Ideal: (1, 0).
    pub fn yield_map(&self, background_yield: f64) -> (f64, f64) {
        match self {
            Detector::Ideal => (1.0, 0.0),
            Detector::Cascade(c) => {
                let scale = if background_yield > 0.0 { c.se1_detected() / background_yield } else { 0.0 };
                (scale, c.flat_detected())
            }
        }
    }

    /// Detected electrons per primary on the flat background (yield `background_yield`).
    pub fn background_detected(&self, background_yield: f64) -> f64 {
        let (s, o) = self.yield_map(background_yield);
        s * background_yield + o
    }

    /// Excess noise factor F of the pulse heights (1 for the ideal detector).
    pub fn excess_noise_factor(&self) -> f64 {
        match self {
            Detector::Ideal => 1.0,
            Detector::Cascade(c) => c.excess_noise_factor,
        }
    }

    /// Variance of the per-sample signal S (in detected electrons) whose mean is `lambda` detected electrons, with
    /// `primaries` mean primaries per sample: ideal lambda (Poisson), cascade lambda (F + lambda / n_p).
    pub fn signal_variance(&self, lambda: f64, primaries: f64) -> f64 {
        match self {
            Detector::Ideal => lambda,
            Detector::Cascade(c) => {
                let m = if primaries > 0.0 { lambda / primaries } else { 0.0 };
                lambda * (c.excess_noise_factor + m)
            }
        }
    }
}

/// Parameters of the cascade detector (see the module documentation for the model and the sources).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CascadeDetector {
    /// Preset name (for reports).
    pub name: &'static str,
    /// Total SE yield delta (SE1 + SE2 per primary) of the flat specimen surface. Range 0 ..= 10.
    pub se_yield: f64,
    /// Backscattered-electron coefficient eta of the specimen. Range 0 ..= 1.
    pub bse_coefficient: f64,
    /// beta: SE released per BSE on its way out, relative to SE1 per primary. Range 0 ..= 10.
    pub se2_per_bse_ratio: f64,
    /// Fraction eps of the specimen's SE the detector collects. Range 0 ..= 1.
    pub collection_efficiency: f64,
    /// Detected SE3 per BSE (delta3 eps3; released on pole piece and chamber). Range 0 ..= 10.
    pub se3_detected_per_bse: f64,
    /// Excess noise factor F of the scintillator/photomultiplier pulse heights (E[G^2]/E[G]^2). 1 = no gain
    /// noise. Range 1 ..= 10.
    pub excess_noise_factor: f64,
}

impl CascadeDetector {
    /// The default: tungsten SEM at 20 kV, Si specimen, ET detector (values and sources in the module docs).
    pub fn et_tungsten() -> Self {
        CascadeDetector {
            name: "et",
            se_yield: 0.15,
            bse_coefficient: 0.17,
            se2_per_bse_ratio: 2.5,
            collection_efficiency: 0.5,
            se3_detected_per_bse: 0.1,
            excess_noise_factor: 1.4,
        }
    }

    /// [`CascadeDetector::et_tungsten`] with collection 0.3 and F = 1.6 (the lower edge of the typical range).
    pub fn et_tungsten_poor() -> Self {
        CascadeDetector { name: "et-poor", collection_efficiency: 0.3, excess_noise_factor: 1.6, ..Self::et_tungsten() }
    }

    /// SE1 yield delta1 = delta / (1 + beta eta) of the flat surface.
    pub fn se1_yield(&self) -> f64 {
        self.se_yield / (1.0 + self.se2_per_bse_ratio * self.bse_coefficient)
    }

    /// Detected SE1 per primary on the flat surface, eps delta1.
    pub fn se1_detected(&self) -> f64 {
        self.collection_efficiency * self.se1_yield()
    }

    /// Detected SE2 + SE3 per primary (position independent), eps delta1 beta eta + eta delta3eps3.
    pub fn flat_detected(&self) -> f64 {
        self.se1_detected() * self.se2_per_bse_ratio * self.bse_coefficient
            + self.bse_coefficient * self.se3_detected_per_bse
    }

    fn validate(&self) -> Result<(), ConfigError> {
        check_range("detector.se_yield", self.se_yield, 0.0, 10.0, "SE per primary")?;
        check_range("detector.bse_coefficient", self.bse_coefficient, 0.0, 1.0, "BSE per primary")?;
        check_range(
            "detector.se2_per_bse_ratio",
            self.se2_per_bse_ratio,
            0.0,
            10.0,
            "(SE per BSE) / (SE per primary)",
        )?;
        check_range("detector.collection_efficiency", self.collection_efficiency, 0.0, 1.0, "(fraction)")?;
        check_range("detector.se3_detected_per_bse", self.se3_detected_per_bse, 0.0, 10.0, "detected SE per BSE")?;
        check_range("detector.excess_noise_factor", self.excess_noise_factor, 1.0, 10.0, "(E[G^2]/E[G]^2)")
    }
}

/// Largest detected count per sample whose pulse-sum standard deviation is precomputed.
const SQRT_TABLE: usize = 128;

/// The summed pulse heights of the detected electrons, moment-matched: S = D + sqrt(D (F - 1)) z, z standard
/// normal, i.e. the mean D and the variance D (F - 1) of the sum of D Gamma(1/(F-1), F-1) pulses. A Gamma draw
/// per sample (exact) halved the simulator's speed; what the scan core sees is the detector low-pass over ~2.5
/// samples and the pixel mean over 32 or more, so only the first two moments of S reach the pixels (the pixel
/// noise is a sum of many such terms), and those are exact. The price: for D = 1 a pulse below zero has
/// probability 3 % at F = 1.4 (a negative excursion of one sample, never visible after the filter as anything
/// but noise).
#[derive(Clone, Debug)]
pub struct PulseSum {
    /// sqrt(d (F - 1)) for d < SQRT_TABLE; empty if F = 1.
    sd: Vec<f64>,
    f_minus_1: f64,
}

impl PulseSum {
    /// The pulse sum for excess noise factor F (F <= 1: no gain noise, the sum is D).
    pub fn new(excess_noise_factor: f64) -> Self {
        let f1 = (excess_noise_factor - 1.0).max(0.0);
        if f1 == 0.0 {
            return PulseSum { sd: Vec::new(), f_minus_1: 0.0 };
        }
        PulseSum { sd: (0..SQRT_TABLE).map(|d| (d as f64 * f1).sqrt()).collect(), f_minus_1: f1 }
    }

    /// The summed pulse heights of `d` detected electrons (mean d, variance d (F - 1)).
    #[inline]
    pub fn sample<R: rand::Rng + Clone>(&self, rng: &mut R, d: u32) -> f64 {
        if self.sd.is_empty() {
            return d as f64;
        }
        // No draw for d = 0 (no pulses), one normal otherwise. `d == 0` is data-random (a third of the samples
        // on the flat surface), so instead of branching on it the normal is drawn from a copy of the generator
        // and the copy kept only for d > 0: the same stream as the branch, without its mispredictions.
        let mut drawn = rng.clone();
        let z: f64 = StandardNormal.sample(&mut drawn);
        *rng = std::hint::select_unpredictable(d != 0, drawn, rng.clone());
        let sd = if (d as usize) < SQRT_TABLE { self.sd[d as usize] } else { (d as f64 * self.f_minus_1).sqrt() };
        // sd = 0 for d = 0 (the table's first entry): the sum is 0.
        d as f64 + sd * z
    }
}

/// Grid step of the per-primary mean m in [`CompoundTable`].
pub const COMPOUND_STEP: f64 = 1.0 / 512.0;
/// Largest per-primary mean m the table serves; larger means use the two-stage draw.
pub const COMPOUND_MAX_M: f64 = 1.0;
/// Largest n_p * COMPOUND_MAX_M for which the table is built (else the two-stage draw throughout).
pub const COMPOUND_MAX_MEAN: f64 = 200.0;

/// The probabilities of the compound count D = sum of N_p ~ Poisson(n_p) independent Poisson(m) variates
/// (Neyman's type A distribution) for k = 0 ..= kmax, by Panjer's recursion (H. H. Panjer, "Recursive
/// evaluation of a family of compound distributions", ASTIN Bulletin 12, 1981) for a Poisson number of claims:
/// f(0) = exp(n_p (e^-m - 1)), f(k) = (n_p / k) sum_{j=1..k} j g(j) f(k - j), g the Poisson(m) pmf.
pub fn compound_pmf(n_p: f64, m: f64, kmax: usize) -> Vec<f64> {
    let mut g = Vec::with_capacity(kmax + 1);
    let mut p = (-m).exp();
    g.push(p);
    for j in 1..=kmax {
        p *= m / j as f64;
        g.push(p);
    }
    let mut f = Vec::with_capacity(kmax + 1);
    f.push((n_p * ((-m).exp() - 1.0)).exp());
    for k in 1..=kmax {
        let mut s = 0.0;
        for j in 1..=k {
            s += j as f64 * g[j] * f[k - j];
        }
        f.push(n_p / k as f64 * s);
    }
    f
}

/// Alias tables of the compound count D for the fixed n_p of a SEM and a grid of per-primary means m_j = j h
/// (h = [`COMPOUND_STEP`]); a mean between two grid points draws from the lower or upper table with
/// probabilities (1 - t, t) (t the fractional position). The mixture has the exact mean n_p m; its variance
/// exceeds n_p m (1 + m) by t (1 - t) h^2 n_p (1 + n_p) (< 2e-4 of the variance for the default 12.5 primaries
/// per sample and m > 0.05): one 64-bit draw, one coin and one table entry per sample instead of two Poisson
/// draws. Tails beyond mean + 8 sd + 12 (probability < 1e-14) are dropped and the rest renormalised.
#[derive(Debug)]
pub(crate) struct CompoundTable {
    levels: Vec<(u32, u32)>,
    entries: Vec<crate::poisson::AliasEntry>,
}

impl CompoundTable {
    pub(crate) fn new(n_p: f64) -> Option<Self> {
        if !(n_p > 0.0 && n_p * COMPOUND_MAX_M <= COMPOUND_MAX_MEAN) {
            return None;
        }
        let n_levels = (COMPOUND_MAX_M / COMPOUND_STEP).round() as usize + 2;
        let mut levels = Vec::with_capacity(n_levels);
        let mut entries = Vec::new();
        for j in 0..n_levels {
            let m = j as f64 * COMPOUND_STEP;
            let mean = n_p * m;
            let sd = (n_p * m * (1.0 + m)).sqrt();
            let kmax = (mean + 8.0 * sd + 12.0) as usize;
            let mut pmf = compound_pmf(n_p, m, kmax);
            let sum: f64 = pmf.iter().sum();
            for x in &mut pmf {
                *x /= sum;
            }
            let off = entries.len();
            crate::poisson::alias_table(&pmf, &mut entries);
            levels.push((off as u32, pmf.len() as u32));
        }
        Some(CompoundTable { levels, entries })
    }

    /// One compound count for per-primary mean `m`, or `None` (no draw made) unless 0 <= m <=
    /// [`COMPOUND_MAX_M`] (the caller then draws the two stages).
    #[inline(always)]
    pub(crate) fn sample<R: rand::RngCore + ?Sized>(&self, rng: &mut R, m: f64) -> Option<u32> {
        // A predictable branch instead of a clamp on the sample's dependency chain (a saturating conversion adds
        // a min, a max and a NaN test to it).
        if !(0.0..=COMPOUND_MAX_M).contains(&m) {
            return None;
        }
        let t = m * (1.0 / COMPOUND_STEP);
        // SAFETY: 0 <= t <= COMPOUND_MAX_M / COMPOUND_STEP = 512 (checked above, NaN excluded), in u32's range.
        let j = unsafe { t.to_int_unchecked::<u32>() } as usize;
        let frac = t - j as f64;
        // First draw: the mixture's coin (53 bits); second: the alias column (high 32 bits) and keep coin (low 32).
        let coin = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        let lvl = if coin < frac { j + 1 } else { j };
        let (off, len) = self.levels[lvl];
        let r2 = rng.next_u64();
        let i = (((r2 >> 32) * len as u64) >> 32) as usize;
        let e = self.entries[off as usize + i];
        // The keep coin is data-random: a select, not a branch (a mispredicted branch per sample cost more than
        // the rest of the draw).
        Some(std::hint::select_unpredictable((r2 as u32) < e.keep, i as u32, e.alias))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{SeedableRng, Xoshiro256pp};

    #[test]
    fn preset_arithmetic() {
        let c = CascadeDetector::et_tungsten();
        // delta1 = 0.15 / 1.425, detected SE1 = 0.5 delta1, SE2 = 0.425 SE1, SE3 = 0.017.
        let d1 = 0.15 / 1.425;
        assert!((c.se1_yield() - d1).abs() < 1e-15);
        assert!((c.flat_detected() - (0.5 * d1 * 0.425 + 0.017)).abs() < 1e-15);
        let d = Detector::Cascade(c);
        assert!((d.background_detected(0.3) - (0.5 * d1 * 1.425 + 0.017)).abs() < 1e-15);
        // A wall with 4 x the flat yield: 4 SE1 + the flat part.
        let (s, o) = d.yield_map(0.3);
        let wall = s * 1.2 + o;
        assert!((wall / d.background_detected(0.3) - (4.0 * 0.5 * d1 + o) / (0.5 * d1 + o)).abs() < 1e-12);
        assert_eq!(Detector::Ideal.yield_map(0.3), (1.0, 0.0));
    }

    #[test]
    fn names_round_trip_and_bad_names_are_rejected() {
        for n in DETECTOR_NAMES {
            assert_eq!(Detector::by_name(n).unwrap().name(), n);
        }
        let e = Detector::by_name("ccd").unwrap_err();
        assert!(e.contains("et, et-poor, ideal"), "{e}");
    }

    #[test]
    fn validation_names_the_field() {
        let d = Detector::Cascade(CascadeDetector { collection_efficiency: 1.5, ..CascadeDetector::et_tungsten() });
        assert_eq!(d.validate().unwrap_err().field, "detector.collection_efficiency");
        let d = Detector::Cascade(CascadeDetector { excess_noise_factor: 0.9, ..CascadeDetector::et_tungsten() });
        assert_eq!(d.validate().unwrap_err().field, "detector.excess_noise_factor");
    }

    #[test]
    fn pulse_sum_moments() {
        // Sum of d Gamma(k, 1/k) pulses: mean d, variance d (F - 1); 5 standard errors.
        let mut rng = Xoshiro256pp::seed_from_u64(3);
        let p = PulseSum::new(1.4);
        for d in [1u32, 3, 40, 300] {
            let n = 200_000;
            let (mut s, mut s2) = (0.0, 0.0);
            for _ in 0..n {
                let v = p.sample(&mut rng, d);
                s += v;
                s2 += v * v;
            }
            let nf = n as f64;
            let mean = s / nf;
            let var = s2 / nf - mean * mean;
            let df = d as f64;
            let want_var = df * 0.4;
            assert!((mean - df).abs() < 5.0 * (want_var / nf).sqrt(), "d {d}: mean {mean}");
            // Standard error of the sample variance of a normal variate: sigma^2 sqrt(2 / n).
            let se_var = want_var * (2.0 / nf).sqrt();
            assert!((var - want_var).abs() < 5.0 * se_var, "d {d}: var {var} vs {want_var}");
        }
        assert_eq!(PulseSum::new(1.0).sample(&mut rng, 7), 7.0);
    }

    #[test]
    fn panjer_pmf_matches_the_direct_sum() {
        // Direct: P(D = k) = sum_n Poisson(n; n_p) Poisson(k; n m).
        let (np, m) = (12.48, 0.3);
        let f = compound_pmf(np, m, 30);
        for (k, &fk) in f.iter().enumerate() {
            let mut direct = 0.0;
            let mut pn = (-np).exp();
            for n in 0..200usize {
                if n > 0 {
                    pn *= np / n as f64;
                }
                let lam = n as f64 * m;
                let mut pk = (-lam).exp();
                for i in 1..=k {
                    pk *= lam / i as f64;
                }
                direct += pn * pk;
            }
            assert!((fk - direct).abs() < 1e-12 * direct.max(1e-30) + 1e-300, "k {k}: {fk} vs {direct}");
        }
        // Mean n_p m, variance n_p m (1 + m).
        let f = compound_pmf(np, m, 80);
        let mean: f64 = f.iter().enumerate().map(|(k, p)| k as f64 * p).sum();
        let var: f64 = f.iter().enumerate().map(|(k, p)| (k as f64 - mean).powi(2) * p).sum();
        assert!((mean - np * m).abs() < 1e-9 && (var - np * m * 1.3).abs() < 1e-9, "{mean} {var}");
    }

    #[test]
    fn compound_table_draws_have_the_compound_moments() {
        let np = 12.48;
        let t = CompoundTable::new(np).unwrap();
        let mut rng = Xoshiro256pp::seed_from_u64(9);
        for m in [0.0, 0.03, 0.0926, 0.3377, 0.9999] {
            let n = 400_000;
            let (mut s, mut s2) = (0.0, 0.0);
            for _ in 0..n {
                let d = t.sample(&mut rng, m).expect("m in the table's range") as f64;
                s += d;
                s2 += d * d;
            }
            let nf = n as f64;
            let mean = s / nf;
            let var = s2 / nf - mean * mean;
            let (mu, v) = (np * m, np * m * (1.0 + m));
            assert!((mean - mu).abs() <= 5.0 * (v / nf).sqrt() + 1e-12, "m {m}: mean {mean} vs {mu}");
            // Standard error of the sample variance: sqrt((mu4 - v^2) / n); mu4 < 3 v^2 + v (1 + 7 m + 6 m^2) n_p
            // bounds it generously (Neyman A kurtosis); use sqrt((2 v^2 + 8 v) / n).
            let se = ((2.0 * v * v + 8.0 * v) / nf).sqrt();
            assert!((var - v).abs() <= 5.0 * se + 1e-12, "m {m}: var {var} vs {v}");
        }
        assert!(CompoundTable::new(300.0).is_none());
    }
}
