//! Exact, fast Poisson variates for a mean that changes from sample to sample.
//!
//! The mean lambda of the detected-electron count changes with the beam position, so a single precomputed table
//! for one mean does not do. This sampler splits lambda = lambda0 + delta with lambda0 = j * h on a fixed grid
//! (h = [`LEVEL_STEP`]) and 0 <= delta < h, and uses that the sum of independent Poisson(lambda0) and
//! Poisson(delta) variates is Poisson(lambda): exact in distribution, no rounding of the mean.
//!
//! * Poisson(lambda0): Walker's alias method on a precomputed table per level (one 64-bit draw, one 8-byte table
//!   entry, a branch-free select). Exact up to the 2^-32 quantisation of the column choice and of the keep
//!   probabilities (errors below 1e-9 in any probability) and the dropped tail beyond
//!   lambda0 + 7 sqrt(lambda0) + 10 (probability below 1e-12).
//! * Poisson(delta), delta < h = 1/8: the number of arrivals of a unit-rate Poisson process (exponential
//!   inter-arrival times, `rand_distr::Exp1`, a ziggurat) in the next `delta` of its time axis. Counts of disjoint
//!   intervals of a Poisson process are independent Poisson variates with the intervals' lengths as means, so
//!   this is exact, and per sample it costs a subtraction and a comparison; an exponential variate is drawn only
//!   per arrival (on average once in 16 samples).
//! * lambda > [`TABLE_MAX_MEAN`]: the PTRS transformed-rejection method (W. Hörmann, "The transformed rejection
//!   method for generating Poisson random variables", Insurance: Mathematics and Economics 12, 1993), also exact,
//!   about 1.1 trials per variate.

use std::sync::{Arc, OnceLock};

use rand_distr::{Distribution, Exp1};

use crate::rng::{RngCore, Uniform53, Xoshiro256pp};

/// Grid step h of the tabulated means (electrons).
pub const LEVEL_STEP: f64 = 0.125;
/// Largest mean (electrons) served by the tables; larger means use PTRS.
pub const TABLE_MAX_MEAN: f64 = 64.0;

/// One entry of an alias table: keep the column with probability `keep / 2^32`, else take `alias`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct AliasEntry {
    pub(crate) keep: u32,
    pub(crate) alias: u32,
}

#[derive(Debug)]
struct Tables {
    /// Per level j (mean j * h): (offset into `entries`, table length K).
    levels: Vec<(u32, u32)>,
    entries: Vec<AliasEntry>,
    /// ln(k!) for k < `log_fact.len()`.
    log_fact: Vec<f64>,
}

/// Poisson sampler for varying means; see the module documentation. The tables (about 330 kB) are built once
/// per process and shared by all samplers.
#[derive(Clone, Debug)]
pub struct PoissonSampler {
    t: Arc<Tables>,
    /// Unit-rate Poisson process for the fractional part: intensity left until its next arrival.
    remaining: f64,
}

/// Walker's alias table (Vose's stable construction) for the probabilities `p` (summing to one); the keep
/// probabilities are rounded to multiples of 2^-32.
pub(crate) fn alias_table(p: &[f64], out: &mut Vec<AliasEntry>) {
    let n = p.len();
    let base = out.len();
    let mut scaled: Vec<f64> = p.iter().map(|&x| x * n as f64).collect();
    // keep = u32::MAX with alias = self: the column is always kept, whatever the coin.
    out.extend((0..n).map(|i| AliasEntry { keep: u32::MAX, alias: i as u32 }));
    let mut small: Vec<usize> = (0..n).filter(|&i| scaled[i] < 1.0).collect();
    let mut large: Vec<usize> = (0..n).filter(|&i| scaled[i] >= 1.0).collect();
    while let (Some(&l), Some(&g)) = (small.last(), large.last()) {
        small.pop();
        let keep = (scaled[l] * 4_294_967_296.0).round().min(u32::MAX as f64) as u32;
        out[base + l] = AliasEntry { keep, alias: g as u32 };
        scaled[g] = (scaled[g] + scaled[l]) - 1.0;
        if scaled[g] < 1.0 {
            large.pop();
            small.push(g);
        }
    }
    // Whatever is left has probability one up to rounding and keeps itself (set above).
}

fn build_tables() -> Tables {
    let n_levels = (TABLE_MAX_MEAN / LEVEL_STEP).round() as usize + 1;
    let mut levels = Vec::with_capacity(n_levels);
    let mut entries = Vec::new();
    for j in 0..n_levels {
        let lam = j as f64 * LEVEL_STEP;
        // The tail beyond lambda + 7 sqrt(lambda) + 10 has probability below 1e-12 for every tabulated mean
        // (largest at lambda = 64); it is dropped and the rest renormalised.
        let kmax = (lam + 7.0 * lam.sqrt() + 10.0) as usize;
        let mut pmf = Vec::with_capacity(kmax + 1);
        let mut p = (-lam).exp();
        pmf.push(p);
        for k in 1..=kmax {
            p *= lam / k as f64;
            pmf.push(p);
        }
        let sum: f64 = pmf.iter().sum();
        for x in &mut pmf {
            *x /= sum;
        }
        let off = entries.len();
        alias_table(&pmf, &mut entries);
        levels.push((off as u32, pmf.len() as u32));
    }
    let mut log_fact = Vec::with_capacity(256);
    let mut acc = 0.0f64;
    log_fact.push(0.0);
    for k in 1..256 {
        acc += (k as f64).ln();
        log_fact.push(acc);
    }
    Tables { levels, entries, log_fact }
}

impl PoissonSampler {
    /// The sampler; builds the shared tables on first use (a few milliseconds) and draws the first arrival of
    /// its fractional-part process from `rng`.
    pub fn new(rng: &mut Xoshiro256pp) -> Self {
        static TABLES: OnceLock<Arc<Tables>> = OnceLock::new();
        let t = TABLES.get_or_init(|| Arc::new(build_tables())).clone();
        Self { t, remaining: Exp1.sample(rng) }
    }

    /// One Poisson(`lambda`) variate, independent of all earlier ones. `lambda <= 0` (or NaN) gives 0.
    #[inline]
    pub fn sample(&mut self, rng: &mut Xoshiro256pp, lambda: f64) -> u32 {
        if lambda > TABLE_MAX_MEAN {
            return self.ptrs(rng, lambda);
        }
        if lambda.is_nan() || lambda <= 0.0 {
            return 0;
        }
        let t = lambda * (1.0 / LEVEL_STEP);
        // SAFETY: 0 < t <= 512 (lambda in (0, TABLE_MAX_MEAN], NaN excluded above), in u32's range; truncation
        // is floor.
        let j = unsafe { t.to_int_unchecked::<u32>() } as usize;
        let delta = lambda - j as f64 * LEVEL_STEP;
        let k0 = self.table_sample(rng, j);
        // Poisson(delta): the arrivals of a unit-rate Poisson process in the next `delta` of its time axis.
        self.remaining -= delta;
        let mut k1 = 0;
        while self.remaining <= 0.0 {
            k1 += 1;
            let e: f64 = Exp1.sample(rng);
            self.remaining += e;
        }
        k0 + k1
    }

    /// Poisson(j h) by the alias method: the high 32 bits of one 64-bit draw pick the column (multiply-high),
    /// the low 32 bits are the coin.
    #[inline(always)]
    fn table_sample(&self, rng: &mut Xoshiro256pp, j: usize) -> u32 {
        let (off, len) = self.t.levels[j];
        let r = rng.next_u64();
        let i = (((r >> 32) * len as u64) >> 32) as usize;
        let e = self.t.entries[off as usize + i];
        std::hint::select_unpredictable((r as u32) < e.keep, i as u32, e.alias)
    }

    fn log_factorial(&self, k: u64) -> f64 {
        if (k as usize) < self.t.log_fact.len() {
            self.t.log_fact[k as usize]
        } else {
            // Stirling series; error < 1e-15 relative for k >= 256.
            let x = k as f64 + 1.0;
            let inv = 1.0 / x;
            let inv2 = inv * inv;
            (x - 0.5) * x.ln() - x
                + 0.918_938_533_204_672_8
                + inv * (1.0 / 12.0 - inv2 * (1.0 / 360.0 - inv2 * (1.0 / 1260.0 - inv2 / 1680.0)))
        }
    }

    /// PTRS for lambda >= 10 (Hörmann 1993, algorithm PTRS, constants as published).
    fn ptrs(&self, rng: &mut Xoshiro256pp, lam: f64) -> u32 {
        let slam = lam.sqrt();
        let loglam = lam.ln();
        let b = 0.931 + 2.53 * slam;
        let a = -0.059 + 0.02483 * b;
        let invalpha = 1.1239 + 1.1328 / (b - 3.4);
        let vr = 0.9277 - 3.6224 / (b - 2.0);
        loop {
            let u = rng.uniform() - 0.5;
            let v = rng.uniform();
            let us = 0.5 - u.abs();
            let k = ((2.0 * a / us + b) * u + lam + 0.43).floor();
            if us >= 0.07 && v <= vr {
                return k as u32;
            }
            if k < 0.0 || (us < 0.013 && v > us) {
                continue;
            }
            let lhs = v.ln() + invalpha.ln() - (a / (us * us) + b).ln();
            let rhs = -lam + k * loglam - self.log_factorial(k as u64);
            if lhs <= rhs {
                return k as u32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SeedableRng;

    /// Mean and variance of `n` variates; both must equal lambda within 5 standard errors. The standard error of
    /// the sample variance of a Poisson variable is sqrt((mu4 - sigma^4)/n) = sqrt((lambda + 2 lambda^2)/n).
    fn check(lambda: f64, n: usize, seed: u64) {
        let mut rng = Xoshiro256pp::seed_from_u64(seed);
        let mut s = PoissonSampler::new(&mut rng);
        let mut sum = 0.0;
        let mut sum2 = 0.0;
        for _ in 0..n {
            let k = s.sample(&mut rng, lambda) as f64;
            sum += k;
            sum2 += k * k;
        }
        let nf = n as f64;
        let mean = sum / nf;
        let var = (sum2 - sum * sum / nf) / (nf - 1.0);
        let se_mean = (lambda / nf).sqrt();
        let se_var = ((lambda + 2.0 * lambda * lambda) / nf).sqrt();
        assert!((mean - lambda).abs() < 5.0 * se_mean, "lambda {lambda}: mean {mean}, 5 se = {}", 5.0 * se_mean);
        assert!((var - lambda).abs() < 5.0 * se_var, "lambda {lambda}: variance {var}, 5 se = {}", 5.0 * se_var);
    }

    #[test]
    fn variance_equals_mean() {
        for (i, &lam) in [0.03, 0.2, 0.9, 2.7, 4.99, 7.3, 15.6, 33.3, 63.9, 64.1, 150.0, 1234.5].iter().enumerate() {
            check(lam, 400_000, 100 + i as u64);
        }
    }

    /// Frequencies of k = 0..=kmax against the pmf, 5 binomial standard errors each.
    fn check_pmf(lam: f64, kmax: usize, n: usize, seed: u64) {
        let mut rng = Xoshiro256pp::seed_from_u64(seed);
        let mut s = PoissonSampler::new(&mut rng);
        let mut hist = vec![0usize; kmax + 1];
        for _ in 0..n {
            let k = s.sample(&mut rng, lam) as usize;
            if k <= kmax {
                hist[k] += 1;
            }
        }
        let mut log_p = -lam;
        for (k, &h) in hist.iter().enumerate() {
            if k > 0 {
                log_p += lam.ln() - (k as f64).ln();
            }
            let p = log_p.exp();
            let f = h as f64 / n as f64;
            let se = (p * (1.0 - p) / n as f64).sqrt();
            assert!((f - p).abs() < 5.0 * se + 1e-7, "lambda {lam}, k {k}: freq {f} vs pmf {p}");
        }
    }

    #[test]
    fn pmf_matches() {
        check_pmf(0.06, 4, 1_000_000, 4); // fractional part only (the Poisson process)
        check_pmf(3.3, 12, 1_000_000, 5); // table + process
        check_pmf(30.05, 60, 1_000_000, 6);
        check_pmf(100.0, 160, 1_000_000, 7); // PTRS
    }

    #[test]
    fn varying_means_stay_independent_and_exact() {
        // The fractional-part process carries state from sample to sample; with a mean that jumps between
        // levels every sample, each level's counts must still have mean = variance = lambda, and successive
        // counts must be uncorrelated.
        let lams = [0.07, 3.36, 0.124, 12.5, 1.0, 64.0, 70.0];
        let n = 200_000usize;
        let mut rng = Xoshiro256pp::seed_from_u64(8);
        let mut s = PoissonSampler::new(&mut rng);
        let mut sums = [(0.0f64, 0.0f64); 7];
        let mut prev = 0.0;
        let mut cross = 0.0;
        for i in 0..n * lams.len() {
            let j = i % lams.len();
            let k = s.sample(&mut rng, lams[j]) as f64;
            sums[j].0 += k;
            sums[j].1 += k * k;
            if j == 1 {
                prev = k - lams[1];
            } else if j == 2 {
                cross += prev * (k - lams[2]);
            }
        }
        let nf = n as f64;
        for (j, &lam) in lams.iter().enumerate() {
            let mean = sums[j].0 / nf;
            let var = sums[j].1 / nf - mean * mean;
            assert!((mean - lam).abs() < 5.0 * (lam / nf).sqrt(), "lambda {lam}: mean {mean}");
            let se_var = ((lam + 2.0 * lam * lam) / nf).sqrt();
            assert!((var - lam).abs() < 5.0 * se_var, "lambda {lam}: variance {var}");
        }
        // Covariance of consecutive counts (3.36 then 0.124): standard error sqrt(3.36 * 0.124 / n).
        let cov = cross / nf;
        assert!(cov.abs() < 5.0 * (3.36f64 * 0.124 / nf).sqrt(), "covariance {cov}");
    }

    #[test]
    fn zero_and_negative_mean() {
        let mut rng = Xoshiro256pp::seed_from_u64(1);
        let mut s = PoissonSampler::new(&mut rng);
        for _ in 0..1000 {
            assert_eq!(s.sample(&mut rng, 0.0), 0);
            assert_eq!(s.sample(&mut rng, -1.0), 0);
            assert_eq!(s.sample(&mut rng, f64::NAN), 0);
        }
    }
}
