//! A seeded synthetic detector signal, standing in for the simulated SEM where a test wants a cheap, exactly
//! reproducible ADC stream that still depends on where the beam is (so that a wrong beam delay or a dropped step
//! changes the sums).

use std::collections::VecDeque;

use rand::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use scan_iface::{AdcSource, CODE_MAX};

/// The testbenches' seeded generator: a thin wrapper over `rand_xoshiro`'s Xoshiro256++ (value-stable, seeded
/// through SplitMix64 by `seed_from_u64`), keeping the small API the stimulus code calls.
#[derive(Clone, Debug)]
pub struct XorShift(Xoshiro256PlusPlus);

impl XorShift {
    pub fn new(seed: u64) -> XorShift {
        XorShift(Xoshiro256PlusPlus::seed_from_u64(seed))
    }
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }
    /// Uniform in 0..n (multiply-high of the top 32 bits; n = 0 gives 0).
    #[inline]
    pub fn below(&mut self, n: u32) -> u32 {
        (((self.next_u64() >> 32) * n as u64) >> 32) as u32
    }
}

/// A bright disc on a dark background, seen through a detector that lags the beam by `lag` samples, plus
/// uniform noise and, with probability `rail_per_mille`/1000 per sample, a sample stuck at a rail (0 or 16383).
#[derive(Clone, Debug)]
pub struct SyntheticSource {
    pub centre: (i32, i32),
    pub radius: i32,
    pub background: u16,
    pub peak: u16,
    pub noise: u16,
    pub rail_per_mille: u32,
    past: VecDeque<(u16, u16)>,
    rng: XorShift,
}

impl SyntheticSource {
    /// A disc of radius 400 LSB at the centre of the DAC range, detector lag `lag` samples.
    pub fn new(seed: u64, lag: usize) -> SyntheticSource {
        SyntheticSource {
            centre: (8192, 8192),
            radius: 400,
            background: 1500,
            peak: 12000,
            noise: 600,
            rail_per_mille: 0,

            past: VecDeque::from(vec![(0, 0); lag + 1]),
            rng: XorShift::new(seed),
        }
    }

    /// The noise-free value at a DAC position.
    pub fn ideal(&self, x: u16, y: u16) -> u16 {
        let dx = x as i64 - self.centre.0 as i64;
        let dy = y as i64 - self.centre.1 as i64;
        let r2 = dx * dx + dy * dy;
        let rr = (self.radius as i64) * (self.radius as i64);
        let bump = if r2 < rr { (self.peak as i64 - self.background as i64) * (rr - r2) / rr } else { 0 };
        (self.background as i64 + bump) as u16
    }
}

impl AdcSource for SyntheticSource {
    #[inline]
    fn sample(&mut self, dac_x: u16, dac_y: u16) -> u16 {
        self.past.push_back((dac_x, dac_y));
        let (x, y) = self.past.pop_front().unwrap();
        let r = self.rng.next_u64();
        if self.rail_per_mille > 0 && ((r >> 40) % 1000) < self.rail_per_mille as u64 {
            return if r & 1 == 0 { 0 } else { CODE_MAX };
        }
        let n = if self.noise > 0 { ((r >> 16) % (2 * self.noise as u64 + 1)) as i32 - self.noise as i32 } else { 0 };
        (self.ideal(x, y) as i32 + n).clamp(1, CODE_MAX as i32 - 1) as u16
    }
}

/// A source that returns a fixed sequence (cycled), ignoring the beam: for hand-computed expectations.
#[derive(Clone, Debug)]
pub struct SequenceSource {
    seq: Vec<u16>,
    k: usize,
}

impl SequenceSource {
    pub fn new(seq: Vec<u16>) -> SequenceSource {
        assert!(!seq.is_empty());
        SequenceSource { seq, k: 0 }
    }
}

impl AdcSource for SequenceSource {
    fn sample(&mut self, _x: u16, _y: u16) -> u16 {
        let v = self.seq[self.k];
        self.k = (self.k + 1) % self.seq.len();
        v
    }
}

/// A source whose value is a function of the cycle number alone (`f(cycle)`), for tests that need to know
/// exactly which sample each ADC value was.
pub struct FnSource<F: FnMut(u64) -> u16> {
    f: F,
    cycle: u64,
}

impl<F: FnMut(u64) -> u16> FnSource<F> {
    pub fn new(f: F) -> Self {
        FnSource { f, cycle: 0 }
    }
}

impl<F: FnMut(u64) -> u16> AdcSource for FnSource<F> {
    fn sample(&mut self, _x: u16, _y: u16) -> u16 {
        let v = (self.f)(self.cycle);
        self.cycle += 1;
        v
    }
}
