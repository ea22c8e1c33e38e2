//! The paper's tracking experiments (Jasper and Fatikow, CASE 2010, Section II-A and Fig. 4) as closed loops:
//! the tracking firmware ([`scan_firmware`]) against the scan core, with the simulated SEM ([`sem_sim`]) as the
//! ADC source.
//!
//! # What it is for
//! * [`errmap`]: Fig. 4, the measurement error of a line-scan pair over scan offsets from an irregular
//!   particle's centre, and its maximum inside +-0.6 um;
//! * [`track`]: a stationary and a constant-velocity ring tracked alternately at 1 kHz (achieved update rate,
//!   noise, bias) and a velocity sweep for the highest velocity still tracked;
//! * [`crlb`]: the Cramer-Rao bound of one line scan against the measured noise over a sweep of probe currents,
//!   and the efficiency;
//! * [`imaging`]: raster images acquired through the core (IMAGE-mode rows planned by
//!   [`scan_firmware::imaging`], pixels from the pixel stream, RTL in lockstep by default) for the
//!   template-matching initialisation;
//! * [`square`]: Section IV, Fig. 9, the headline experiment: the robot model carries the ring along a 16 um
//!   square at 320 um/s under trajectory control from the tracked positions, with brightness/contrast tracking
//!   against a drifting SEM (also other paths, from TOML scenario files).
//!
//! Every run builds the co-simulation with [`scan_testbench::Cosim::rtl_vs_golden`] (the Verilated RTL and the
//! golden model in lockstep, every output compared every cycle) unless the config's `golden_only` is set (the
//! golden model alone, for speed), programs the core's DELAY register to [`sem_sim::Sem::total_lag_samples`]
//! before the first task, and reports in its [`RunStats`] the lockstep mismatch count (which must be 0), the
//! simulated cycles and the wall-time cycles per second.
//!
//! # What it is not for
//! No file IO, no printing, no argument parsing: each experiment takes a config struct (with `new(preset,
//! seed)` defaults) and returns a data struct; the `scangen` CLI writes CSVs and figures. (The lockstep checker
//! itself writes a VCD window if RTL and golden model diverge; golden-only runs write nothing.)
//!
//! # Invariants
//! * Each experiment is reproducible from its config: the SEM's seed is the config's (sweeps offset it per run,
//!   documented there), the core and the firmware are deterministic.
//! * Tasks reach the core only from the firmware's tracker, i.e. through `ScanTask`/`BeamPlanner`.
//! * The truth an error is measured against is the SEM's pattern pose (for a moving pattern, at the time its
//!   line crossed the pattern).

pub mod acquire;
pub mod crlb;
pub mod errmap;
pub mod imaging;
pub mod progress;
pub mod refine;
pub mod rig;
pub mod rotate;
pub mod square;
pub mod track;
pub mod usb_link;

pub use rig::{calibration_of, mean_std, ExpError, Preset, RunStats, SemModel};
