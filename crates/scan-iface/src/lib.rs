//! The port-level interface of the scan engine core (`rtl/scan_core.v`), shared by the RTL binding, the golden
//! model, the testbenches, the simulated SEM and the firmware.
//!
//! What is here: the per-cycle [`Inputs`]/[`Outputs`] of `scan_core` (bit layouts as in `rtl/SPEC.md`, section 3),
//! the validated [`ScanTask`] API that rejects every task the hardware must never see, the [`ResultRecord`] of a
//! line, the register map, and the [`AdcSource`] trait through which a signal source (synthetic or the simulated
//! SEM) turns DAC codes into ADC codes.
//!
//! What is not here: any behaviour of the core. This crate has no IO and no dependency on the RTL or the model.

mod ports;
mod task;
mod xform;

pub use ports::*;
pub use task::*;
pub use xform::*;

/// Something that produces the ADC code of each clock cycle from the DAC codes the core drives.
///
/// The lockstep harness calls [`AdcSource::sample`] once per cycle with the DAC codes shown after edge e; the
/// returned code is presented on `adc_i` before edge e+1. A detector lag of L samples inside the source is what
/// the core's beam-delay register D = L compensates.
pub trait AdcSource {
    /// The ADC code (0..=16383) for the cycle after the DAC shows `(dac_x, dac_y)`.
    fn sample(&mut self, dac_x: u16, dac_y: u16) -> u16;
}

impl<T: AdcSource + ?Sized> AdcSource for Box<T> {
    fn sample(&mut self, dac_x: u16, dac_y: u16) -> u16 {
        (**self).sample(dac_x, dac_y)
    }
}
