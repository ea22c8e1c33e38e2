//! Lockstep co-simulation of the scan engine core: the Verilated RTL ([`rtl_sim::RtlCore`]) and the golden
//! model ([`scan_golden::Golden`]) get the same inputs every cycle and every output is compared bit for bit.
//!
//! * [`lockstep`]: the checker, mismatch collection, the failure report and its VCD window;
//! * [`driver`]: the bus-functional driver (task stream, register writes, consumer backpressure, ADC source)
//!   and the transaction log for scoreboards;
//! * [`stimulus`]: seeded random task streams;
//! * [`source`]: synthetic ADC sources behind [`scan_iface::AdcSource`] (the simulated SEM implements the same
//!   trait);
//! * [`cosim`]: driver + checker wired together, and the random run shared by tests, CLI and bench;
//! * [`coverage`]: named functional cover points over what the lockstep sees, and their summary;
//! * [`regression`]: the default regression (random streams and directed corners) with each stream's points.
//!
//! Not here: command-line parsing or file output other than the mismatch waveform.

pub mod cosim;
pub mod coverage;
pub mod driver;
pub mod lockstep;
pub mod regression;
pub mod source;
pub mod stimulus;

pub use cosim::{
    drive_random, drive_random_covered, random_source, run_random, run_random_covered, Cosim, GoldenSide, OverlapCosim,
    RandomRunStats,
};
pub use coverage::Coverage;
pub use lockstep::{LeadLockstep, Lockstep, Mismatch, Mode, OverlapLockstep, Piped, Report, RunInfo, Unchecked};

/// The seed of a test: `SCAN_SEED` from the environment if set (to replay a failure), else `default`.
pub fn seed_or(default: u64) -> u64 {
    std::env::var("SCAN_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

/// A multiplier for the length of random runs: `SCAN_CYCLES_SCALE` (default 1).
pub fn cycles_scale() -> u64 {
    std::env::var("SCAN_CYCLES_SCALE").ok().and_then(|s| s.parse().ok()).unwrap_or(1)
}
