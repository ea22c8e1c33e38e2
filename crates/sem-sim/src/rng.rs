//! The crate's pseudo-random generator, so that a seed gives the same sequence whatever `rand` version or target
//! pointer width is in use (`rand::rngs::SmallRng` makes no such promise).
//!
//! Xoshiro256++ (Blackman and Vigna, 2019; <https://prng.di.unimi.it/>) from `rand_xoshiro`, which documents its
//! output as value-stable; `SeedableRng::seed_from_u64` expands the `u64` through SplitMix64 as the authors
//! recommend. This is the same stream the crate's earlier hand-written generator gave (the tests below pin the
//! reference vector and the SplitMix64 seeding), so seeded results did not change with the switch.

pub use rand::{RngCore, SeedableRng};
pub use rand_xoshiro::Xoshiro256PlusPlus as Xoshiro256pp;

/// A uniform double in [0, 1) with 53 random bits from one 64-bit draw (the high 53 bits).
pub trait Uniform53 {
    /// The next uniform double in [0, 1).
    fn uniform(&mut self) -> f64;
}

impl<R: RngCore + ?Sized> Uniform53 for R {
    #[inline(always)]
    fn uniform(&mut self) -> f64 {
        // via i64: the value is below 2^53, and the signed conversion is one instruction on x86-64
        ((self.next_u64() >> 11) as i64) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_vector() {
        // Reference output of xoshiro256++ for state s = [1, 2, 3, 4] (from the authors' C code).
        let mut seed = [0u8; 32];
        for (i, w) in [1u64, 2, 3, 4].iter().enumerate() {
            seed[8 * i..8 * i + 8].copy_from_slice(&w.to_le_bytes());
        }
        let mut r = Xoshiro256pp::from_seed(seed);
        assert_eq!(r.next_u64(), 41943041);
        assert_eq!(r.next_u64(), 58720359);
        assert_eq!(r.next_u64(), 3588806011781223);
    }

    /// `seed_from_u64` must be the SplitMix64 expansion (Steele, Lea and Flood, 2014) of the seed, as the earlier
    /// hand-written generator did; written out here from the published constants.
    #[test]
    fn seeding_is_splitmix64() {
        fn splitmix64(state: &mut u64) -> u64 {
            *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = *state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        for seed in [0u64, 1, 42, u64::MAX] {
            let mut sm = seed;
            let mut bytes = [0u8; 32];
            for i in 0..4 {
                bytes[8 * i..8 * i + 8].copy_from_slice(&splitmix64(&mut sm).to_le_bytes());
            }
            let mut a = Xoshiro256pp::from_seed(bytes);
            let mut b = Xoshiro256pp::seed_from_u64(seed);
            for _ in 0..8 {
                assert_eq!(a.next_u64(), b.next_u64(), "seed {seed}");
            }
        }
    }

    #[test]
    fn uniform_range() {
        let mut r = Xoshiro256pp::seed_from_u64(7);
        for _ in 0..10_000 {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
