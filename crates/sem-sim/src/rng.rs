//! The crate's own pseudo-random generator, so that a seed gives the same sequence whatever `rand` version or
//! target pointer width is in use (`rand::rngs::SmallRng` makes no such promise).
//!
//! Xoshiro256++ (Blackman and Vigna, 2019; <https://prng.di.unimi.it/>), seeded from a `u64` through SplitMix64 as
//! its authors recommend. It implements [`rand::RngCore`] so that `rand_distr` samplers can draw from it.

use rand::{Error, RngCore};

/// Xoshiro256++ state.
#[derive(Clone, Debug)]
pub struct Xoshiro256pp {
    s: [u64; 4],
}

/// One SplitMix64 step (Steele, Lea and Flood, 2014), used only to expand the seed.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Xoshiro256pp {
    /// The generator for `seed`; every seed (0 included) gives a valid, distinct state.
    pub fn seed_from_u64(seed: u64) -> Self {
        let mut sm = seed;
        let s = [splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm)];
        Self { s }
    }

    /// The next 64 random bits.
    #[inline(always)]
    pub fn gen_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// A uniform double in [0, 1) with 53 random bits.
    #[inline(always)]
    pub fn uniform(&mut self) -> f64 {
        // via i64: the value is below 2^53, and the signed conversion is one instruction on x86-64
        ((self.gen_u64() >> 11) as i64) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

impl RngCore for Xoshiro256pp {
    #[inline(always)]
    fn next_u32(&mut self) -> u32 {
        (self.gen_u64() >> 32) as u32
    }
    #[inline(always)]
    fn next_u64(&mut self) -> u64 {
        self.gen_u64()
    }
    fn fill_bytes(&mut self, dest: &mut [u8]) {
        for chunk in dest.chunks_mut(8) {
            let v = self.gen_u64().to_le_bytes();
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
    }
    fn try_fill_bytes(&mut self, dest: &mut [u8]) -> Result<(), Error> {
        self.fill_bytes(dest);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_vector() {
        // Reference output of xoshiro256++ for state s = [1, 2, 3, 4] (from the authors' C code).
        let mut r = Xoshiro256pp { s: [1, 2, 3, 4] };
        assert_eq!(r.gen_u64(), 41943041);
        assert_eq!(r.gen_u64(), 58720359);
        assert_eq!(r.gen_u64(), 3588806011781223);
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
