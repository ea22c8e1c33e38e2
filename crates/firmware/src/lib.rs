//! The scan generator's microcontroller firmware, as plain Rust: line-scan position tracking of Jasper and
//! Fatikow (CASE 2010, Sections II-A and II-C).
//!
//! # What it is for
//! * [`coords`]: the coordinate systems (scan space, DAC codes, SEM nm) and the affine maps between them
//!   (nalgebra), with the exact 14.14 geometry of each task and the calibration taken from the SEM.
//! * [`cog`]: the centre of gravity of a result record, the threshold rule for the next scan and the checks that
//!   declare a pattern lost.
//! * [`tracker`]: two orthogonal line scans per update over the last known position, several patterns round
//!   robin, the microcontroller's compute time and a target update period, every task planned through
//!   [`scan_iface::ScanTask`] / [`scan_iface::BeamPlanner`] so that no invalid task reaches the hardware.
//! * [`rotation`]: rotation tracking of the cross pattern by four connected line scans on a square (one jump, three
//!   continue tasks) that the core's beam transform rotates to follow the measured angle (paper Section II-B).
//! * [`imaging`]: raster images through the core (IMAGE-mode rows over a region of interest, averaging,
//!   optional rotation by the beam transform) and the assembly of the pixel stream with every drop counted.
//! * [`acquire`]: image-based initialisation (direct on the object, indirect through the tool and its known
//!   pattern offset) and recovery after a lost pattern, coarse to fine, every phase's simulated time accounted;
//!   the matching is `scan-vision`'s.
//! * [`config`]: the tracker's settings with their defaults (paper values where the paper has one) and
//!   validation errors that name the field and its allowed range.
//! * [`crlb`]: the Cramer-Rao lower bound of the position from one line, for a detector model passed in as a
//!   trait object, and the linearised variance of the thresholded CoG under the same model.
//!
//! # What it is not for
//! No IO, no clock of its own, no threads: the caller drives it (cycle numbers in, hardware tasks out, result
//! records in, events out). No dependency on the RTL, the golden model, the testbench or the simulated SEM;
//! it knows the core only through `scan-iface` (tasks, records, constants). Not here: brightness/contrast
//! tracking, trajectory control, CAN/USB output, template matching.
//!
//! # Invariants
//! * Every task the tracker emits went through `ScanTask::new` and `BeamPlanner::plan` (from the position the
//!   beam will really be at).
//! * A lost pattern is reported as [`tracker::Event::Lost`] with a [`cog::LostReason`] and no position; its last
//!   known position is never overwritten by an unchecked measurement.
//! * Settings are validated once, in [`tracker::Tracker::new`].
//!
//! ```
//! use scan_firmware::{Calibration, Tracker, TrackerConfig, Event};
//! use nalgebra::Point2;
//! use scan_iface::ResultRecord;
//!
//! let cal = Calibration::isotropic(20000.0 / 16384.0, 8192.0).unwrap(); // the simulated SEM's default field
//! let mut fw = Tracker::new(TrackerConfig::default(), cal, 9).unwrap();
//! let p = fw.add_pattern(Point2::new(0.0, 0.0)).unwrap();
//! let tasks = fw.poll(0); // a priming pair: x line, then y line
//! assert_eq!(tasks.len(), 2);
//! assert_eq!(fw.poll(1).len(), 0); // one pair at a time
//! // ... the core scans; each popped record goes back in:
//! let rec = |id| ResultRecord { id, sw: 1, sv: 1, pmin: 1000, pmax: 9000, count: 256, nabove: 10, flags: 0, ..Default::default() };
//! fw.on_result(20_000, rec(0)).unwrap();
//! fw.on_result(20_100, rec(1)).unwrap();
//! // Next threshold T = pmin + alpha (pmax - pmin) with the default alpha = 1/4: 1000 + 8000 / 4.
//! assert!(matches!(fw.drain_events().next(), Some(Event::Primed { thresholds: [3000, 3000], .. })));
//! // The next pair is due 1 ms after the first, or 100 us after the last result if that is later.
//! assert_eq!(fw.next_issue_cycle(), Some(25_000));
//! # let _ = p;
//! ```

pub mod acquire;
pub mod cog;
pub mod config;
pub mod coords;
pub mod crlb;
pub mod imaging;
pub mod refine;
pub mod rotation;
pub mod tracker;

pub use cog::{checked_cog, next_threshold, record_of_pixels, LostReason, RecordLimits};
pub use config::{SettingsError, TrackerConfig, CLOCK_HZ, PIPELINE_SLACK_CYCLES};
pub use coords::{Axis, Calibration, CalibrationError, LineGeometry};
pub use crlb::{cog_sigma_linearised, line_crlb, CrlbError, CrlbOptions, DetectorModel, FnModel, LineCrlb};
pub use refine::{line_profile, refine_sums_of_pixels, Fallback, RefineTemplate};
pub use rotation::{
    solve_square, CoreAction, Edge, RotPose, RotationConfig, RotationEvent, RotationLost, RotationStatus,
    RotationTracker,
};
pub use tracker::{
    Event, FirmwareError, LineMeasurement, PatternId, PatternStatus, PlannedLine, PositionUpdate, Tracker,
    TrackerStats, MAX_PATTERNS,
};
