//! Bit timing of the CAN node (CAN_SPEC section 2): the configuration register and the choice of a timing for a
//! clock and a bit rate, refused where the clock cannot produce it.

use thiserror::Error;

/// Bit timing in time quanta: a bit is `1 + tseg1 + tseg2` quanta of `brp` clocks, sampled after `1 + tseg1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BitTiming {
    /// Clocks per time quantum, 1..=64.
    pub brp: u32,
    /// Quanta from the sync segment to the sample point (propagation + phase 1), 2..=32.
    pub tseg1: u32,
    /// Quanta after the sample point (phase 2), 2..=16.
    pub tseg2: u32,
    /// Synchronisation jump width, 1..=4, at most `tseg1` and `tseg2`.
    pub sjw: u32,
}

/// A bit timing the node cannot run.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TimingError {
    #[error("bit timing field {field} = {value} is out of range: allowed {min}..={max}")]
    Field { field: &'static str, value: u32, min: u32, max: u32 },
    #[error("bit timing: 1 + tseg1 + tseg2 = {0} time quanta per bit; allowed 8..=25")]
    BitLength(u32),
    #[error("bit timing: sjw = {sjw} exceeds tseg1 = {tseg1} or tseg2 = {tseg2}; allowed sjw <= min(tseg1, tseg2)")]
    Sjw { sjw: u32, tseg1: u32, tseg2: u32 },
    #[error(
        "bit rate {bitrate} bit/s cannot be produced from a {clock_hz} Hz clock: clock / bitrate must be brp x \
         (8..=25 quanta) with brp 1..=64 exactly"
    )]
    Unreachable { clock_hz: u64, bitrate: u64 },
    #[error("sample point {0} is out of range: allowed 0.5..=0.9 of the bit")]
    SamplePoint(f64),
}

impl Default for BitTiming {
    /// 1 Mbit/s at 25 MHz, sample point 80 % (CAN_SPEC section 2).
    fn default() -> Self {
        BitTiming { brp: 1, tseg1: 19, tseg2: 5, sjw: 4 }
    }
}

impl BitTiming {
    /// Checks every field and the combined rules of CAN_SPEC section 2.
    pub fn validate(&self) -> Result<(), TimingError> {
        let check = |field, value, min, max| {
            if value < min || value > max {
                Err(TimingError::Field { field, value, min, max })
            } else {
                Ok(())
            }
        };
        check("brp", self.brp, 1, 64)?;
        check("tseg1", self.tseg1, 2, 32)?;
        check("tseg2", self.tseg2, 2, 16)?;
        check("sjw", self.sjw, 1, 4)?;
        let n = self.quanta();
        if !(8..=25).contains(&n) {
            return Err(TimingError::BitLength(n));
        }
        if self.sjw > self.tseg1 || self.sjw > self.tseg2 {
            return Err(TimingError::Sjw { sjw: self.sjw, tseg1: self.tseg1, tseg2: self.tseg2 });
        }
        Ok(())
    }

    /// Quanta per bit.
    pub fn quanta(&self) -> u32 {
        1 + self.tseg1 + self.tseg2
    }

    /// Clocks per bit.
    pub fn clocks_per_bit(&self) -> u32 {
        self.brp * self.quanta()
    }

    /// The register value `cfg_i` (CAN_SPEC section 2), for a validated timing. Fields outside their register
    /// width are not representable: call [`BitTiming::validate`] first (the RTL also refuses illegal values).
    pub fn to_reg(&self) -> u32 {
        ((self.sjw - 1) & 3) << 15
            | ((self.tseg2 - 1) & 15) << 11
            | ((self.tseg1 - 1) & 31) << 6
            | ((self.brp - 1) & 63)
    }

    /// Decodes a register value (every value decodes; [`BitTiming::validate`] says whether it is legal).
    pub fn from_reg(reg: u32) -> BitTiming {
        BitTiming {
            brp: (reg & 63) + 1,
            tseg1: ((reg >> 6) & 31) + 1,
            tseg2: ((reg >> 11) & 15) + 1,
            sjw: ((reg >> 15) & 3) + 1,
        }
    }

    /// A timing for `bitrate` from `clock_hz` with the sample point nearest `sample_point` (fraction of the bit,
    /// 0.5..=0.9), the most quanta per bit first; SJW = min(4, tseg2). Refuses rates the clock cannot produce
    /// exactly.
    pub fn for_bitrate(clock_hz: u64, bitrate: u64, sample_point: f64) -> Result<BitTiming, TimingError> {
        if !(0.5..=0.9).contains(&sample_point) {
            return Err(TimingError::SamplePoint(sample_point));
        }
        if bitrate == 0 || !clock_hz.is_multiple_of(bitrate) {
            return Err(TimingError::Unreachable { clock_hz, bitrate });
        }
        let clocks = clock_hz / bitrate;
        for n in (8..=25u64).rev() {
            if !clocks.is_multiple_of(n) || clocks / n > 64 {
                continue;
            }
            let brp = (clocks / n) as u32;
            let n = n as u32;
            let mut best: Option<BitTiming> = None;
            for tseg2 in 2..=16u32.min(n - 3) {
                let tseg1 = n - 1 - tseg2;
                if !(2..=32).contains(&tseg1) {
                    continue;
                }
                let t = BitTiming { brp, tseg1, tseg2, sjw: tseg2.min(4) };
                let err = |t: &BitTiming| ((1 + t.tseg1) as f64 / n as f64 - sample_point).abs();
                if best.as_ref().is_none_or(|b| err(&t) < err(b)) {
                    best = Some(t);
                }
            }
            if let Some(t) = best {
                t.validate()?;
                return Ok(t);
            }
        }
        Err(TimingError::Unreachable { clock_hz, bitrate })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_one_megabit_at_25_mhz() {
        let t = BitTiming::default();
        t.validate().unwrap();
        assert_eq!(t.clocks_per_bit(), 25);
        assert_eq!(BitTiming::for_bitrate(25_000_000, 1_000_000, 0.8).unwrap(), t);
        // {sjw-1 = 3, tseg2-1 = 4, tseg1-1 = 18, brp-1 = 0}, by hand.
        assert_eq!(t.to_reg(), (3 << 15) | (4 << 11) | (18 << 6));
        assert_eq!(BitTiming::from_reg(t.to_reg()), t);
    }

    #[test]
    fn unreachable_rates_are_refused() {
        // 25 MHz / 3 Mbit/s is not an integer; 25 MHz / 10 kbit/s = 2500 = 100 x 25 needs brp 100 > 64.
        assert!(matches!(BitTiming::for_bitrate(25_000_000, 3_000_000, 0.8), Err(TimingError::Unreachable { .. })));
        assert!(matches!(BitTiming::for_bitrate(25_000_000, 10_000, 0.8), Err(TimingError::Unreachable { .. })));
        // 25 MHz / 500 kbit/s = 50 = 2 x 25.
        let t = BitTiming::for_bitrate(25_000_000, 500_000, 0.8).unwrap();
        assert_eq!((t.brp, t.quanta()), (2, 25));
        assert!(matches!(BitTiming::for_bitrate(25_000_000, 1_000_000, 0.95), Err(TimingError::SamplePoint(_))));
    }

    #[test]
    fn illegal_fields_name_the_field() {
        let e = BitTiming { tseg2: 1, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e, TimingError::Field { field: "tseg2", value: 1, min: 2, max: 16 });
        assert!(e.to_string().contains("tseg2"));
        let e = BitTiming { tseg1: 30, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e, TimingError::BitLength(36));
        let e = BitTiming { brp: 1, tseg1: 3, tseg2: 4, sjw: 4 }.validate().unwrap_err();
        assert!(matches!(e, TimingError::Sjw { .. }));
    }
}
