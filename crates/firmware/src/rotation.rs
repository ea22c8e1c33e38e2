//! Rotation tracking (paper Section II-B, Fig. 5 pattern 2 and Fig. 6b): the rotation-detecting cross is scanned
//! by four line scans on one continuous square; the two horizontal scans give x, the two vertical ones y, their
//! differences the rotation, and the square is rotated to follow, so that any angle (several turns) is tracked.
//!
//! # The pattern and the square
//! The pattern is a plus-shaped bright column (two arms crossing at its centre, the *u arm* along the pattern's
//! local u axis and the *v arm* along v; `sem_sim::CrossPattern` in the simulation). The square has half-side
//! `a` ([`RotationConfig::half_side_nm`], default 600 nm for the default 2 um cross with 400 nm arms and 300 nm
//! trench: each edge crosses exactly one arm's bright core, its corners lie on the background). It is centred on
//! the last known centre and rotated by the last known angle theta^; its edges are scanned counter-clockwise in
//! the square's own frame:
//!
//! | k | edge | direction | crosses | measures |
//! |---|---|---|---|---|
//! | 0 | bottom (v = -a) | +u | v arm | x (horizontal scan) |
//! | 1 | right (u = +a) | +v | u arm | y (vertical scan) |
//! | 2 | top (v = +a) | -u | v arm | x (horizontal scan) |
//! | 3 | left (u = -a) | -v | u arm | y (vertical scan) |
//!
//! Edge 0 is a jump task (jump, settle); edges 1-3 are continue tasks ([`Start::Continue`]): each starts where
//! the previous one's final step leaves the beam, so the square is one connected path with no jump and no settle
//! (SPEC section 5), and the last edge's final step closes it exactly (the four increments are +-d_u, +-d_v in
//! raw 14.14 units). Every edge is a TRACK task with its own threshold and result record.
//!
//! # Formula
//! The CoG of each edge (paper eq. (3)) is the point P_k (SEM nm) where the edge crosses the arm's centre line
//! (the arm's cross-section along the edge is symmetric, so the thresholded CoG is its middle, whatever the
//! crossing angle). P_bottom and P_top lie on the v arm's centre line, P_right and P_left on the u arm's. Hence,
//! with wrap() to (-pi, pi]:
//!
//! * from the horizontal scans: phi_h = theta^ + wrap(atan2(P_top - P_bottom) - pi/2 - theta^)
//! * from the vertical scans:   phi_v = theta^ + wrap(atan2(P_right - P_left) - theta^)
//! * angle: phi = theta^ + (wrap(phi_h - theta^) + wrap(phi_v - theta^)) / 2, accumulated (not wrapped): the
//!   tracked angle is a continuous value and grows without bound over several turns;
//! * centre: with n_v = (cos phi, sin phi) (normal of the v arm) and n_u = (-sin phi, cos phi) (normal of the u
//!   arm), the point on both arms' centre lines closest to the four measurements:
//!   C = n_v (n_v . (P_top + P_bottom)/2) + n_u (n_u . (P_right + P_left)/2).
//!
//! In the square's frame (theta^ = 0, square centred on 0) with P_top = (x_t, a), P_bottom = (x_b, -a),
//! P_right = (a, y_r), P_left = (-a, y_l) and a small relative angle this is the paper's recipe:
//! x = (x_t + x_b)/2 (the horizontal scans give x), y = (y_r + y_l)/2 (the vertical ones y), and
//! tan phi = (x_b - x_t)/(2a) = (y_r - y_l)/(2a) (their differences give the rotation). The exact form above also
//! removes the coupling of that recipe (for a cross displaced by (dx, dy) from the square's centre the naive means
//! are dx + dy tan phi and dy - dx tan phi) and does not assume that the edges are exactly 2a apart.
//!
//! **Noise.** With an along-edge CoG noise sigma_c per edge (independent edges), each centre coordinate has
//! sigma_xy = sigma_c / sqrt 2 and the angle sigma_phi = sigma_c / (2a) = sigma_xy / (sqrt 2 a) (radians): for
//! the sigma_xy = 5.8 nm the simulated tungsten SEM gives with the defaults and a = 600 nm, 6.8 mrad = 0.39 degrees
//! (`scangen rotate` measures 6.6 mrad).
//!
//! **Timing and the rate correction.** The edges are scanned one after the other: edge k's centre of mass at
//! t_k = t_m + (k - 3/2) T_e, T_e = N A cycles, t_m = [`PlannedSquare::mid_cycle`]. For a pattern turning at the
//! rate w, edge k sees the relative angle phi_k = phi_m + w (t_k - t_m). To first order in the angles, in the
//! square's frame: x_b = dx + a phi_0, x_t = dx - a phi_2, y_r = dy + a phi_1, y_l = dy - a phi_3, so
//! * phi_h = (phi_0 + phi_2)/2 = phi_m - w T_e/2 and phi_v = (phi_1 + phi_3)/2 = phi_m + w T_e/2: their mean is
//!   the angle at the square's mid-time, unbiased;
//! * (x_b + x_t)/2 = dx - a w T_e and (y_r + y_l)/2 = dy - a w T_e: the centre is biased by -a w T_e (1, 1) in the
//!   frame of the arms (6.2 nm at 3600 deg/s with the defaults, turning with the pattern, so it looks like noise in
//!   the field frame). The tracker removes it with its rate estimate w^: the centre is C + R(phi) a w^ T_e (1, 1).
//!   w^ is the mean of the angle differences of consecutive poses over their mid-time differences, a running mean
//!   over the first `rate_filter_updates` differences and an exponential one (weight 1/`rate_filter_updates`)
//!   after that; 0 until two poses exist, reset by [`RotationTracker::start`]. Its noise adds
//!   a T_e sigma_w ~ 0.25 nm (defaults, sigma_phi = 7 mrad) to the centre.
//!
//! # How the square is rotated: the hardware beam transform
//! The square is rotated by the core's beam transform (SPEC section 12), not by rotated increments in the scan
//! plan. Every square is the *same* axis-aligned square in position space, centred on the transform centre
//! (8192, 8192) plus a sub-LSB correction; before each square the firmware writes the transform's nine registers
//! with M = M_cal^-1 R(theta^) M_cal (M_cal: the calibration's nm per LSB; for an isotropic calibration
//! M = R(theta^), exactly [`XfRegs::similarity`]`(1, theta^, (8192, 8192), o)`), the integer offset
//! o = round(target code) and ends with `XF_COMMIT`, so the whole set changes atomically between squares, never
//! during one. [`BeamPlanner::set_transform`] is given the same registers, so every path is checked through the
//! transform before it reaches the core. Why this and not the scan plan:
//! * it is what the hardware was built for (the paper's multiplying DACs) and it puts the RTL transform, its
//!   shadow/active registers and its 3-edge pipeline into a closed loop that runs in lockstep with the golden
//!   model, which the property tests alone do not;
//! * the scan plan stays exact and trivially closed: each edge moves along one position axis with one rounded
//!   increment, so the square closes exactly in 14.14 and no per-edge rounding of cos/sin enters the plan;
//! * the microcontroller computes one sin/cos per square instead of rotated geometry per line.
//!
//! Its costs, accounted for: the offset register is an integer (the fraction goes into the position-space centre);
//! the DAC shows floor(o + M trunc_3(p - c)), whose mean over a pixel is modelled as o + M (p - c - 2047/32768)
//! minus 1/2 per axis ([`PlannedEdge::pixel_to_code`]: exact along the edge, at most 1/2 LSB off across it, which
//! enters only at second order); the coefficients are rounded to 2^-16 (15 urad); the nine writes take nine
//! cycles, so [`RotationTracker::poll`] returns the writes first and the four tasks nine cycles later (the first
//! task must not be popped before the commit edge); where the beam rests when a commit applies must map inside
//! the DAC range through the new transform, which after reset (position 0) needs one extra one-sample park task
//! ([`PARK_ID`]). The transform's 3-edge latency is internal: it delays the DAC, the ADC pairing and the records
//! equally (it is in [`PlannedEdge::mid_cycle`]).
//!
//! # Threshold, lost, schedule
//! * Threshold of each edge from the previous square's pmin/pmax of the same edge ([`next_threshold`]); the first
//!   square after [`RotationTracker::start`] is a priming square with T = 0 ([`RotationEvent::Primed`]).
//! * Lost ([`RotationLost`], never with a pose; the last known pose is kept): an edge's record fails the checks of
//!   [`checked_cog`] (sv = 0, low contrast, too few pixels above T; the horizontal edges report [`Axis::X`], the
//!   vertical ones [`Axis::Y`]) or has the wrong pixel count or a SAT/XFSAT flag; the centre moved more than
//!   `tracking_range_nm` along either axis of the square; the relative angle exceeds `rotation_range_deg`; the next
//!   square would leave the DAC range (checked by [`BeamPlanner`], before the hardware).
//! * Schedule as in [`crate::tracker`]: the square issued at t_k (its register writes) returns its fourth record
//!   at r_k, the pose is available at a_k = r_k + `compute_cycles` (default 100 us), and the next square is issued
//!   at max(a_k, t_k + `update_period_cycles`) (default 1 ms: 1 kHz).
//!
//! One pattern per tracker (the transform is global to the core).

use std::collections::VecDeque;
use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Matrix2, Point2, Vector2};
use scan_iface::{
    BeamPlanner, HwTask, Incr, Pos, ResultRecord, ScanTask, Start, TaskSpec, XfRegs, MODE_TRACK, RFLAG_SAT,
    RFLAG_XFSAT, XF_COEF_MAX, XF_COEF_MIN, XF_LATENCY, XF_ONE,
};

use crate::cog::{checked_cog, next_threshold, LostReason, RecordLimits};
use crate::config::SettingsError;
use crate::coords::{Axis, Calibration, LineGeometry};
use crate::tracker::FirmwareError;

/// Position-space centre of the beam transform (DAC LSB): the square is always planned around it.
pub const XF_CENTRE_LSB: f64 = 8192.0;

/// Register writes per square: eight transform registers and the commit.
pub const XF_WRITES: u64 = 9;

/// Task id of the park task (ids 0 ..= 3 are the edges).
pub const PARK_ID: u8 = 4;

/// Mean truncation of p - c to 2^-3 LSB (SPEC section 12) for uniformly spread 14.14 fractions: 2047/32768 LSB.
const Q_TRUNC_MEAN: f64 = 2047.0 / 32768.0;

fn bad(field: &'static str, value: impl std::fmt::Display, allowed: impl Into<String>) -> SettingsError {
    SettingsError { field, value: value.to_string(), allowed: allowed.into() }
}

/// Wrap an angle to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let w = a - 2.0 * PI * (a / (2.0 * PI)).round();
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}

/// Settings of the rotation tracker. Times are in 40 ns clock cycles.
#[derive(Clone, Debug, PartialEq)]
pub struct RotationConfig {
    /// Half-side a of the scanned square (nm): each edge is 2a long, at distance a from the centre. Default
    /// 600 nm: for the default cross (arms 2000 x 400 nm, trench 300 nm) the edges cross the arms' bright cores
    /// 400 nm from their tips and pass 100 nm outside the other arm's trench, so the corners are on background.
    /// Range: > 0, and the square's side must fit 8000 DAC LSB with the calibration.
    pub half_side_nm: f64,
    /// Pixels per edge N. Default 128 (9.4 nm pixels). Range 2 ..= 16384.
    pub pixels: u32,
    /// Samples per pixel A. Default 32: four edges of 4096 samples = 0.66 ms, so square + 100 us compute fit the
    /// 1 ms period. Range: a power of two in 1 ..= 16384.
    pub avg: u32,
    /// Settle cycles after the jump to the first corner. Default 64 (as the line tracker). Range 0 ..= 65535.
    pub settle_cycles: u32,
    /// Threshold rule T = pmin + alpha (pmax - pmin) of the previous square's same edge. Default 0.5. Range 0 ..< 1.
    pub alpha: f64,
    /// Lost if pmax - pmin of an edge is below this (LSB). Default 1500 (as the line tracker). Range 0 ..= 16383.
    pub min_contrast_lsb: u16,
    /// Lost if fewer pixels lie above the threshold. Default 2. Range 1 ..= `pixels`.
    pub min_above: u16,
    /// Lost if the centre moves more than this from the last known centre along either axis of the square (nm).
    /// Default 250 nm: an arm crossing stays where the edge's CoG is unbiased (both walls of the 400 nm arm on
    /// the 1200 nm edge, the other arm's wall not reached) for displacements up to about 250 nm combined with the
    /// full rotation range. Range: > 0 ..= half_side_nm.
    pub tracking_range_nm: f64,
    /// Lost if the measured angle differs from the square's by more than this (degrees). Default 10: together
    /// with the 250 nm tracking range the ends of an edge stay outside the other arm's bright wall (for the
    /// default cross (600 - 250) cos 10 deg - 600 sin 10 deg = 240 nm from the arm's centre line, the wall ends at
    /// 200 + 20 nm); beyond about 9 degrees the corners dip into the (dark, harmless) trench. Range > 0 ..< 45 (the
    /// cross is symmetric under 90 degree turns).
    pub rotation_range_deg: f64,
    /// Microcontroller compute time from the fourth record to the pose (cycles). Default 2500 (100 us). Range
    /// 0 ..= 25e6.
    pub compute_cycles: u64,
    /// Target period between squares (cycles). Default 25000 (1 ms, 1 kHz). Range 1 ..= 250e6.
    pub update_period_cycles: u64,
    /// Averaging length of the rotation-rate estimate that corrects the centre for the pattern's turn during the
    /// square (module documentation); 0 switches the correction off. Default 8 (an exponential filter of time
    /// constant 8 ms: the correction's noise 1/4 of the bias it removes at 360 deg/s). Range 0 ..= 1000.
    pub rate_filter_updates: u32,
}

impl Default for RotationConfig {
    fn default() -> Self {
        RotationConfig {
            half_side_nm: 600.0,
            pixels: 128,
            avg: 32,
            settle_cycles: 64,
            alpha: 0.5,
            min_contrast_lsb: 1500,
            min_above: 2,
            tracking_range_nm: 250.0,
            rotation_range_deg: 10.0,
            compute_cycles: 2500,
            update_period_cycles: 25_000,
            rate_filter_updates: 8,
        }
    }
}

impl RotationConfig {
    /// Check every field; `cal` is needed for the square's size in DAC LSB and for the transform's range.
    pub fn validate(&self, cal: &Calibration) -> Result<(), SettingsError> {
        let a = self.half_side_nm;
        if !(a.is_finite() && a > 0.0) {
            return Err(bad("half_side_nm", a, "> 0 nm (finite)"));
        }
        let side = 2.0 * a;
        let codes =
            cal.nm_vec_to_dac(Vector2::new(side, 0.0)).norm().max(cal.nm_vec_to_dac(Vector2::new(0.0, side)).norm());
        if codes > 8000.0 {
            let max = a * 8000.0 / codes;
            return Err(bad(
                "half_side_nm",
                a,
                format!("> 0 ..= {max:.0} nm (a side of 8000 DAC LSB with this calibration)"),
            ));
        }
        if !(2..=16384).contains(&self.pixels) {
            return Err(bad("pixels", self.pixels, "2 ..= 16384"));
        }
        if !(self.avg.is_power_of_two() && self.avg <= 16384) {
            return Err(bad("avg", self.avg, "a power of two in 1 ..= 16384"));
        }
        if self.settle_cycles > 65535 {
            return Err(bad("settle_cycles", self.settle_cycles, "0 ..= 65535 cycles"));
        }
        if !(self.alpha.is_finite() && (0.0..1.0).contains(&self.alpha)) {
            return Err(bad("alpha", self.alpha, "0 ..< 1"));
        }
        if self.min_contrast_lsb > 16383 {
            return Err(bad("min_contrast_lsb", self.min_contrast_lsb, "0 ..= 16383 LSB"));
        }
        if !(1..=self.pixels).contains(&(self.min_above as u32)) {
            return Err(bad("min_above", self.min_above, format!("1 ..= pixels ({})", self.pixels)));
        }
        let r = self.tracking_range_nm;
        if !(r.is_finite() && r > 0.0 && r <= a) {
            return Err(bad("tracking_range_nm", r, format!("> 0 ..= half_side_nm = {a} nm")));
        }
        let rr = self.rotation_range_deg;
        if !(rr.is_finite() && rr > 0.0 && rr < 45.0) {
            return Err(bad("rotation_range_deg", rr, "> 0 ..< 45 degrees (the cross repeats every 90 degrees)"));
        }
        if self.compute_cycles > 25_000_000 {
            return Err(bad("compute_cycles", self.compute_cycles, "0 ..= 25000000 cycles (1 s)"));
        }
        if !(1..=250_000_000).contains(&self.update_period_cycles) {
            return Err(bad("update_period_cycles", self.update_period_cycles, "1 ..= 250000000 cycles (10 s)"));
        }
        if self.rate_filter_updates > 1000 {
            return Err(bad(
                "rate_filter_updates",
                self.rate_filter_updates,
                "0 (no rate correction) ..= 1000 updates",
            ));
        }
        // Every M_cal^-1 R M_cal must fit the signed 2.16 coefficients: its entries are bounded by the condition
        // number of M_cal.
        let m = cal.dac_to_nm_affine().matrix().fixed_view::<2, 2>(0, 0).into_owned();
        let sv = m.singular_values();
        let cond = sv.max() / sv.min();
        if cond > 1.99 {
            return Err(bad(
                "calibration",
                format!("condition number {cond:.3}"),
                "a calibration matrix with condition number <= 1.99 (the rotated transform must fit signed 2.16 coefficients)",
            ));
        }
        Ok(())
    }

    /// Samples of one edge, N A.
    pub fn samples_per_edge(&self) -> u64 {
        self.pixels as u64 * self.avg as u64
    }

    /// Shortest time per square (cycles): the writes, four edges, one settle, the pipeline, the compute time.
    pub fn min_update_cycles(&self) -> u64 {
        XF_WRITES
            + 4 * self.samples_per_edge()
            + self.settle_cycles as u64
            + crate::PIPELINE_SLACK_CYCLES
            + self.compute_cycles
    }

    /// Target update rate (Hz).
    pub fn target_rate_hz(&self) -> f64 {
        crate::CLOCK_HZ / self.update_period_cycles as f64
    }

    /// Expected angle noise (rad, 1 sigma) for a given position noise per axis (nm): sigma_xy / (sqrt 2 a).
    pub fn angle_sigma_from_position_sigma(&self, sigma_xy_nm: f64) -> f64 {
        sigma_xy_nm / (std::f64::consts::SQRT_2 * self.half_side_nm)
    }
}

/// One edge of the square.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Edge {
    Bottom,
    Right,
    Top,
    Left,
}

impl Edge {
    /// In scan order.
    pub const ALL: [Edge; 4] = [Edge::Bottom, Edge::Right, Edge::Top, Edge::Left];

    pub fn index(self) -> usize {
        match self {
            Edge::Bottom => 0,
            Edge::Right => 1,
            Edge::Top => 2,
            Edge::Left => 3,
        }
    }

    /// The coordinate this edge measures: the horizontal edges x, the vertical ones y (in the square's frame).
    pub fn axis(self) -> Axis {
        match self {
            Edge::Bottom | Edge::Top => Axis::X,
            Edge::Right | Edge::Left => Axis::Y,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Edge::Bottom => "bottom",
            Edge::Right => "right",
            Edge::Top => "top",
            Edge::Left => "left",
        }
    }
}

/// A pattern's pose: centre (SEM nm) and angle (rad, counter-clockwise, continuous: not wrapped).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotPose {
    pub centre_nm: Point2<f64>,
    pub angle_rad: f64,
}

impl RotPose {
    pub fn new(x_nm: f64, y_nm: f64, angle_rad: f64) -> RotPose {
        RotPose { centre_nm: Point2::new(x_nm, y_nm), angle_rad }
    }

    /// The angle wrapped to (-pi, pi] (for display; the tracker keeps the continuous value).
    pub fn angle_wrapped(&self) -> f64 {
        wrap_pi(self.angle_rad)
    }
}

/// Why the rotating pattern is no longer tracked. Never accompanied by a pose.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RotationLost {
    #[error("{} edge: {reason}", edge.name())]
    Edge { edge: Edge, reason: LostReason },
    #[error("{} edge: record flags {flags:#x} (beam or transform saturated)", edge.name())]
    Saturated { edge: Edge, flags: u8 },
    #[error("centre moved {jump_nm:.1} nm along the square's {} axis, beyond the tracking range +-{range_nm} nm", axis.name())]
    JumpBeyondRange { axis: Axis, jump_nm: f64, range_nm: f64 },
    #[error(
        "measured rotation {rotation_deg:.2} degrees from the square's angle, beyond the range +-{range_deg} degrees"
    )]
    RotationBeyondRange { rotation_deg: f64, range_deg: f64 },
    #[error("the next square would leave the DAC range: {0}")]
    OutOfField(String),
}

/// Why [`RotationTracker::start`] refused a pose.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Field(#[from] FirmwareError),
    #[error("initial angle {0} rad is not finite")]
    Angle(f64),
}

/// What the tracker is doing.
#[derive(Clone, Debug, PartialEq)]
pub enum RotationStatus {
    /// Not started.
    Idle,
    /// Next square primes the thresholds.
    Priming,
    Tracking,
    Lost(RotationLost),
}

/// One planned edge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannedEdge {
    pub edge: Edge,
    /// Exact position-space geometry (14.14 start and increment, before the transform).
    pub geometry: LineGeometry,
    /// The transform the edge is scanned through.
    pub xf: XfRegs,
    pub threshold: u16,
    pub id: u8,
    pub task: HwTask,
    /// Estimated cycle of the ADC code paired with the edge's centre of mass (tasks popped at once from idle).
    pub mid_cycle: u64,
}

impl PlannedEdge {
    /// Mean DAC code of pixel coordinate `c` (real-valued model of the transform, see the module documentation).
    pub fn pixel_to_code(&self, c: f64) -> Point2<f64> {
        let g = &self.geometry;
        let a = g.avg as f64;
        let p = g.start() + g.incr() * (a * c + (a - 1.0) / 2.0);
        let q = Vector2::new(
            p.x - self.xf.centre.0 as f64 / 16384.0 - Q_TRUNC_MEAN,
            p.y - self.xf.centre.1 as f64 / 16384.0 - Q_TRUNC_MEAN,
        );
        let m = xf_matrix(&self.xf);
        let o = Vector2::new(self.xf.offset.0 as f64, self.xf.offset.1 as f64);
        Point2::from(o + m * q - Vector2::new(0.5, 0.5))
    }

    /// SEM position (nm) of pixel coordinate `c`.
    pub fn pixel_to_nm(&self, c: f64, cal: &Calibration) -> Point2<f64> {
        cal.dac_to_nm(self.pixel_to_code(c))
    }

    /// Length of one pixel (nm).
    pub fn pixel_length_nm(&self, cal: &Calibration) -> f64 {
        (self.pixel_to_nm(1.0, cal) - self.pixel_to_nm(0.0, cal)).norm()
    }
}

/// The real-valued matrix of a transform's coefficient registers.
pub fn xf_matrix(xf: &XfRegs) -> Matrix2<f64> {
    let k = 1.0 / XF_ONE as f64;
    Matrix2::new(xf.m[0] as f64 * k, xf.m[1] as f64 * k, xf.m[2] as f64 * k, xf.m[3] as f64 * k)
}

/// A planned square: its transform and its four edges.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannedSquare {
    /// Cycle of the first register write.
    pub issued_cycle: u64,
    /// Cycle at which the four tasks are put on the task stream (after the commit).
    pub tasks_cycle: u64,
    /// The pose the square was centred on and rotated by.
    pub pose: RotPose,
    pub xf: XfRegs,
    pub edges: [PlannedEdge; 4],
    /// Mean of the edges' `mid_cycle`: the time the measured pose refers to.
    pub mid_cycle: u64,
    pub priming: bool,
    /// Which [`RotationTracker::start`] the square belongs to (a square of an earlier start is not evaluated).
    pub epoch: u64,
    /// The park task issued with the writes (see [`RotationTracker::poll`]), if one was needed.
    pub park: Option<HwTask>,
}

/// The measurement of one edge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeMeasurement {
    pub edge: PlannedEdge,
    pub record: ResultRecord,
    pub result_cycle: u64,
    /// sw / sv.
    pub cog_pixels: f64,
    /// SEM position of the CoG (nm).
    pub point_nm: Point2<f64>,
    /// Along-edge offset of the CoG from the edge's middle (nm, in the edge's scan direction).
    pub offset_nm: f64,
    pub next_threshold: u16,
}

/// The pose solved from four edge points (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SquareSolution {
    pub centre_nm: Point2<f64>,
    /// Continuous angle: reference + relative.
    pub angle_rad: f64,
    /// Angle relative to the reference (rad), the mean of the next two.
    pub rel_rad: f64,
    /// Relative angle of the v arm, from the horizontal (bottom, top) edges.
    pub rel_from_horizontal_rad: f64,
    /// Relative angle of the u arm, from the vertical (right, left) edges.
    pub rel_from_vertical_rad: f64,
}

/// Solve centre and angle from the crossing points `p` (bottom, right, top, left; SEM nm) near `reference_rad`.
pub fn solve_square(p: &[Point2<f64>; 4], reference_rad: f64) -> SquareSolution {
    let [bottom, right, top, left] = *p;
    let dv = top - bottom;
    let du = right - left;
    let rel_h = wrap_pi(dv.y.atan2(dv.x) - FRAC_PI_2 - reference_rad);
    let rel_v = wrap_pi(du.y.atan2(du.x) - reference_rad);
    let rel = 0.5 * (rel_h + rel_v);
    let phi = reference_rad + rel;
    let (s, c) = phi.sin_cos();
    let n_v = Vector2::new(c, s);
    let n_u = Vector2::new(-s, c);
    let mv = 0.5 * (top.coords + bottom.coords);
    let mu = 0.5 * (right.coords + left.coords);
    let centre = n_v * n_v.dot(&mv) + n_u * n_u.dot(&mu);
    SquareSolution {
        centre_nm: Point2::from(centre),
        angle_rad: phi,
        rel_rad: rel,
        rel_from_horizontal_rad: rel_h,
        rel_from_vertical_rad: rel_v,
    }
}

/// A new pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseUpdate {
    pub square: PlannedSquare,
    /// Cycle at which the pose is available (fourth record + compute time).
    pub available_cycle: u64,
    pub pose: RotPose,
    /// The pose the square was planned on.
    pub previous: RotPose,
    pub solution: SquareSolution,
    /// Centre displacement in the square's frame (nm).
    pub displacement_nm: Vector2<f64>,
    /// Rotation-rate estimate used for the centre correction (rad/s; 0 while unknown or switched off).
    pub rate_rad_s: f64,
    /// Correction added to the solved centre for the turn during the square (nm, field frame).
    pub rate_correction_nm: Vector2<f64>,
    pub edges: [EdgeMeasurement; 4],
}

/// What the rotation tracker reports. (A pose update is much larger than the other variants; one comes per
/// millisecond, so it is not boxed.)
#[derive(Clone, Debug, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum RotationEvent {
    /// A priming square set the four thresholds (no pose).
    Primed {
        available_cycle: u64,
        thresholds: [u16; 4],
    },
    Pose(PoseUpdate),
    /// Lost; no pose.
    Lost {
        cycle: u64,
        reason: RotationLost,
    },
}

/// What the caller puts on the core's inputs, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CoreAction {
    /// A register write (one per edge, in order, at or after the cycle of the poll).
    Reg { addr: u8, data: u32 },
    /// A task for the task stream.
    Task(HwTask),
}

/// Counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RotationStats {
    /// Squares issued (priming included).
    pub squares: u64,
    pub poses: u64,
    pub lost: u64,
    /// Transform commits written.
    pub commits: u64,
    /// Park tasks issued before a commit (after reset or a far restart).
    pub parks: u64,
    /// Squares issued later than `update_period_cycles` after the previous one.
    pub overruns: u64,
    pub overrun_cycles: u64,
    pub first_issue: Option<u64>,
    pub last_issue: Option<u64>,
}

impl RotationStats {
    /// Achieved square (update) rate between the first and the last issue (Hz).
    pub fn achieved_rate_hz(&self) -> Option<f64> {
        match (self.first_issue, self.last_issue) {
            (Some(a), Some(b)) if b > a && self.squares >= 2 => {
                Some((self.squares - 1) as f64 * crate::CLOCK_HZ / (b - a) as f64)
            }
            _ => None,
        }
    }
}

#[derive(Clone, Debug)]
enum Phase {
    Idle,
    /// Transform written; tasks due at `tasks_at`.
    Committing {
        square: PlannedSquare,
        tasks_at: u64,
        planner: BeamPlanner,
    },
    Scanning {
        square: PlannedSquare,
        recs: Vec<(u64, ResultRecord)>,
    },
}

/// The rotation rate from consecutive poses (see the module documentation).
#[derive(Clone, Copy, Debug, Default)]
struct RateEstimate {
    /// rad per cycle.
    omega: f64,
    differences: u32,
    last: Option<(u64, f64)>,
}

impl RateEstimate {
    fn update(&mut self, mid_cycle: u64, angle: f64, length: u32) {
        if let Some((m, a)) = self.last {
            if mid_cycle > m && length > 0 {
                let raw = (angle - a) / (mid_cycle - m) as f64;
                self.differences += 1;
                let n = self.differences.min(length) as f64;
                self.omega += (raw - self.omega) / n;
            }
        }
        self.last = Some((mid_cycle, angle));
    }
}

/// The rotation-tracking firmware. See the module documentation.
#[derive(Clone, Debug)]
pub struct RotationTracker {
    cfg: RotationConfig,
    cal: Calibration,
    planner: BeamPlanner,
    beam_delay: u32,
    pose: RotPose,
    thresholds: [u16; 4],
    status: RotationStatus,
    phase: Phase,
    next_issue: u64,
    epoch: u64,
    /// A park task's record is still to come (and to be discarded).
    park_pending: bool,
    /// Rotation-rate estimate: rad per cycle, differences averaged, last (mid-cycle, angle).
    rate: RateEstimate,
    events: VecDeque<RotationEvent>,
    stats: RotationStats,
}

impl RotationTracker {
    /// A tracker for a core just out of reset (beam at 0.0, identity transform); `beam_delay` is the DELAY
    /// register value (for [`PlannedEdge::mid_cycle`]).
    pub fn new(cfg: RotationConfig, cal: Calibration, beam_delay: u32) -> Result<RotationTracker, SettingsError> {
        cfg.validate(&cal)?;
        if beam_delay > 63 {
            return Err(bad("beam_delay", beam_delay, "0 ..= 63 samples"));
        }
        Ok(RotationTracker {
            cfg,
            cal,
            planner: BeamPlanner::new(),
            beam_delay,
            pose: RotPose::new(0.0, 0.0, 0.0),
            thresholds: [0; 4],
            status: RotationStatus::Idle,
            phase: Phase::Idle,
            next_issue: 0,
            epoch: 0,
            park_pending: false,
            rate: RateEstimate::default(),
            events: VecDeque::new(),
            stats: RotationStats::default(),
        })
    }

    pub fn config(&self) -> &RotationConfig {
        &self.cfg
    }

    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }

    pub fn stats(&self) -> &RotationStats {
        &self.stats
    }

    /// Last known pose (measured or given).
    pub fn pose(&self) -> RotPose {
        self.pose
    }

    pub fn status(&self) -> &RotationStatus {
        &self.status
    }

    /// Thresholds of the next square's edges (0 while priming).
    pub fn thresholds(&self) -> [u16; 4] {
        self.thresholds
    }

    /// The transform the core holds (as last committed by this tracker; identity before the first square).
    pub fn transform(&self) -> &XfRegs {
        self.planner.transform()
    }

    /// Start (or restart) tracking at `pose` (from initialisation): the next square primes the thresholds. If a
    /// square is in flight, the restart applies after it.
    pub fn start(&mut self, pose: RotPose) -> Result<(), StartError> {
        let (lo, hi) = self.cal.field_bounds_nm();
        let c = pose.centre_nm;
        if !(c.x.is_finite() && c.y.is_finite() && c.x >= lo.x && c.x <= hi.x && c.y >= lo.y && c.y <= hi.y) {
            return Err(FirmwareError::OutsideField { x_nm: c.x, y_nm: c.y, lo: (lo.x, lo.y), hi: (hi.x, hi.y) }.into());
        }
        if !pose.angle_rad.is_finite() {
            return Err(StartError::Angle(pose.angle_rad));
        }
        self.epoch += 1;
        self.rate = RateEstimate::default();
        self.pose = pose;
        self.thresholds = [0; 4];
        self.status = RotationStatus::Priming;
        Ok(())
    }

    pub fn busy(&self) -> bool {
        !matches!(self.phase, Phase::Idle)
    }

    /// The earliest cycle at which [`RotationTracker::poll`] returns something: the next square's writes, or its
    /// tasks after the commit. `None` while a square is being scanned or nothing is tracked.
    pub fn next_issue_cycle(&self) -> Option<u64> {
        match &self.phase {
            Phase::Committing { tasks_at, .. } => Some(*tasks_at),
            Phase::Scanning { .. } => None,
            Phase::Idle => match self.status {
                RotationStatus::Priming | RotationStatus::Tracking => Some(self.next_issue),
                _ => None,
            },
        }
    }

    pub fn drain_events(&mut self) -> impl Iterator<Item = RotationEvent> + '_ {
        self.events.drain(..)
    }

    /// The transform registers that rotate position space by `pose.angle_rad` about [`XF_CENTRE_LSB`] and put
    /// the position-space point returned with them on `pose.centre_nm`.
    pub fn transform_for(&self, pose: &RotPose) -> Result<(XfRegs, Vector2<f64>), RotationLost> {
        let mcal = self.cal.dac_to_nm_affine().matrix().fixed_view::<2, 2>(0, 0).into_owned();
        let inv = mcal.try_inverse().expect("a calibration is invertible");
        let (s, c) = pose.angle_rad.sin_cos();
        let r = Matrix2::new(c, -s, s, c);
        let m = inv * r * mcal;
        let q = |v: f64| ((v * XF_ONE as f64).round() as i64).clamp(XF_COEF_MIN as i64, XF_COEF_MAX as i64) as i32;
        let target = self.cal.nm_to_dac(pose.centre_nm);
        let oof = |what: &str, v: f64| RotationLost::OutOfField(format!("{what} = {v:.3} LSB is outside 0 ..= 16383"));
        for (what, v) in [("centre code x", target.x), ("centre code y", target.y)] {
            if !(0.0..16384.0).contains(&v) {
                return Err(oof(what, v));
            }
        }
        let o = (target.x.round() as i32, target.y.round() as i32);
        let centre_raw = (XF_CENTRE_LSB * 16384.0) as u32;
        let xf = XfRegs {
            m: [q(m[(0, 0)]), q(m[(0, 1)]), q(m[(1, 0)]), q(m[(1, 1)])],
            centre: (centre_raw, centre_raw),
            offset: (o.0 as i16, o.1 as i16),
        };
        // Position-space centre p_c with o + M (p_c - c - trunc) - 1/2 = target.
        let mq = xf_matrix(&xf);
        let minv = mq.try_inverse().ok_or_else(|| RotationLost::OutOfField("singular transform".into()))?;
        let rhs = Vector2::new(target.x + 0.5 - o.0 as f64, target.y + 0.5 - o.1 as f64);
        let pc = Vector2::new(XF_CENTRE_LSB + Q_TRUNC_MEAN, XF_CENTRE_LSB + Q_TRUNC_MEAN) + minv * rhs;
        Ok((xf, pc))
    }

    /// Plan the square for the current pose at cycle `now` (writes at `now`, tasks at `now + XF_WRITES`).
    fn plan_square(&self, now: u64, priming: bool) -> Result<(PlannedSquare, BeamPlanner), RotationLost> {
        let cfg = &self.cfg;
        let (xf, pc) = self.transform_for(&self.pose)?;
        let mut planner = self.planner.clone();
        let m = cfg.samples_per_edge();
        let side = 2.0 * cfg.half_side_nm;
        // Position-space edge vectors: the nm square through M_cal^-1 (the transform rotates them).
        let eu = self.cal.nm_vec_to_dac(Vector2::new(side, 0.0));
        let ev = self.cal.nm_vec_to_dac(Vector2::new(0.0, side));
        let raw = |v: f64| (v / m as f64 * 16384.0).round() as i64;
        let du = (raw(eu.x), raw(eu.y));
        let dv = (raw(ev.x), raw(ev.y));
        let mf = m as f64 / 16384.0;
        let half = Vector2::new((du.0 + dv.0) as f64 * mf, (du.1 + dv.1) as f64 * mf) * 0.5;
        let s0 = pc - half;
        let oof = |what: &str, v: f64| {
            RotationLost::OutOfField(format!("{what} = {v:.3} LSB is outside 0 ..= 16383.99993896"))
        };
        for (what, v) in [("corner.x", s0.x), ("corner.y", s0.y)] {
            if !(0.0..16384.0).contains(&v) {
                return Err(oof(what, v));
            }
        }
        let s0_raw = |v: f64| Pos::from_bits((v * 16384.0).round() as u32);
        // Where the beam rests when the commit applies must map into the DAC range through the new transform
        // (else XFSAT): true between squares (the rest is the previous square's closing corner, within a few LSB
        // of the new one), not after reset (position 0) or a restart far away. Then a one-sample park task at the
        // new first corner goes first, planned through the old transform.
        let rest = planner.beam();
        let park = if xf.check_line(rest, rest, "beam at rest").is_err() {
            let t = ScanTask::new(TaskSpec {
                start: Start::Jump { x: s0_raw(s0.x), y: s0_raw(s0.y), settle: 0 },
                dx: Incr::ZERO,
                dy: Incr::ZERO,
                n: 1,
                avg: 1,
                thresh: 0,
                id: PARK_ID,
                mode: MODE_TRACK,
            })
            .map_err(|e| RotationLost::OutOfField(e.to_string()))?;
            Some(planner.plan(&t).map_err(|e| RotationLost::OutOfField(e.to_string()))?)
        } else {
            None
        };
        planner.set_transform(xf);
        let incr = [du, dv, (-du.0, -du.1), (-dv.0, -dv.1)];
        let tasks_at = now + XF_WRITES;
        let s = cfg.settle_cycles as u64;
        let mut edges = Vec::with_capacity(4);
        for e in Edge::ALL {
            let k = e.index();
            let start = if k == 0 {
                Start::Jump { x: s0_raw(s0.x), y: s0_raw(s0.y), settle: cfg.settle_cycles }
            } else {
                Start::Continue
            };
            let (dx, dy) = incr[k];
            let spec = TaskSpec {
                start,
                dx: Incr::from_bits(dx as i32),
                dy: Incr::from_bits(dy as i32),
                n: cfg.pixels,
                avg: cfg.avg,
                thresh: self.thresholds[k] as u32,
                id: k as u8,
                mode: MODE_TRACK,
            };
            let task = ScanTask::new(spec).map_err(|e| RotationLost::OutOfField(e.to_string()))?;
            let geometry = LineGeometry::of_task(&task, planner.beam());
            let hw = planner.plan(&task).map_err(|e| RotationLost::OutOfField(e.to_string()))?;
            // Popped at tasks_at + 1; edge k's sample i is in the position register after edge
            // tasks_at + 1 + s + k M + i, on the DAC XF_LATENCY later, its ADC code D after that.
            let mid_cycle = tasks_at + 1 + s + k as u64 * m + (m - 1) / 2 + XF_LATENCY + self.beam_delay as u64;
            edges.push(PlannedEdge {
                edge: e,
                geometry,
                xf,
                threshold: self.thresholds[k],
                id: k as u8,
                task: hw,
                mid_cycle,
            });
        }
        let edges = [edges[0], edges[1], edges[2], edges[3]];
        let mid_cycle = (edges[0].mid_cycle + edges[3].mid_cycle) / 2;
        let square = PlannedSquare {
            issued_cycle: now,
            tasks_cycle: tasks_at,
            pose: self.pose,
            xf,
            edges,
            mid_cycle,
            priming,
            epoch: self.epoch,
            park,
        };
        Ok((square, planner))
    }

    /// What to put on the core's inputs at cycle `now`: the next square's nine transform writes (when due), or,
    /// [`XF_WRITES`] cycles later, its four tasks; otherwise nothing. A square that would leave the DAC range loses
    /// the pattern (event) before anything reaches the core.
    ///
    /// The caller issues the writes one per edge from `now` on (so the commit is at edge `now + 8`) and the tasks
    /// at the cycle they are returned; the core is idle then (the previous square's records are all in), so the
    /// first task is popped one edge after it is offered, after the commit. When the beam's rest position would
    /// map outside the DAC range through the new transform (after reset or a far restart), the writes come after
    /// a one-sample park task ([`PARK_ID`]) at the new first corner: popped at `now + 1`, before the commit, it
    /// moves the beam where the new transform maps it inside. Its record is discarded by
    /// [`RotationTracker::on_result`].
    pub fn poll(&mut self, now: u64) -> Vec<CoreAction> {
        match std::mem::replace(&mut self.phase, Phase::Idle) {
            Phase::Committing { square, tasks_at, planner } => {
                if now < tasks_at {
                    self.phase = Phase::Committing { square, tasks_at, planner };
                    return Vec::new();
                }
                self.planner = planner;
                let out = square.edges.iter().map(|e| CoreAction::Task(e.task)).collect();
                self.phase = Phase::Scanning { square, recs: Vec::with_capacity(4) };
                out
            }
            Phase::Scanning { square, recs } => {
                self.phase = Phase::Scanning { square, recs };
                Vec::new()
            }
            Phase::Idle => {
                let priming = match self.status {
                    RotationStatus::Priming => true,
                    RotationStatus::Tracking => false,
                    _ => return Vec::new(),
                };
                if now < self.next_issue {
                    return Vec::new();
                }
                match self.plan_square(now, priming) {
                    Ok((square, planner)) => {
                        if let Some(last) = self.stats.last_issue {
                            let due = last + self.cfg.update_period_cycles;
                            if now > due {
                                self.stats.overruns += 1;
                                self.stats.overrun_cycles += now - due;
                            }
                        }
                        self.stats.squares += 1;
                        self.stats.commits += 1;
                        self.stats.first_issue.get_or_insert(now);
                        self.stats.last_issue = Some(now);
                        let mut out: Vec<CoreAction> = Vec::with_capacity(10);
                        if let Some(p) = square.park {
                            out.push(CoreAction::Task(p));
                            self.park_pending = true;
                            self.stats.parks += 1;
                        }
                        out.extend(square.xf.writes().iter().map(|&(addr, data)| CoreAction::Reg { addr, data }));
                        self.phase = Phase::Committing { square, tasks_at: now + XF_WRITES, planner };
                        out
                    }
                    Err(reason) => {
                        self.lose(now, reason);
                        Vec::new()
                    }
                }
            }
        }
    }

    fn lose(&mut self, cycle: u64, reason: RotationLost) {
        self.status = RotationStatus::Lost(reason.clone());
        self.stats.lost += 1;
        self.events.push_back(RotationEvent::Lost { cycle, reason });
    }

    /// A result record popped from the core at cycle `now`.
    pub fn on_result(&mut self, now: u64, rec: ResultRecord) -> Result<(), FirmwareError> {
        if self.park_pending && rec.id == PARK_ID {
            self.park_pending = false;
            return Ok(());
        }
        let Phase::Scanning { square, recs } = &mut self.phase else {
            return Err(FirmwareError::UnexpectedResult {
                got: rec.id,
                expected: "no square was being scanned".into(),
            });
        };
        let k = recs.len();
        let want = square.edges[k];
        if rec.id != want.id {
            return Err(FirmwareError::UnexpectedResult {
                got: rec.id,
                expected: format!("the {} edge (id {}) was expected", want.edge.name(), want.id),
            });
        }
        recs.push((now, rec));
        if recs.len() < 4 {
            return Ok(());
        }
        let square = *square;
        let recs = [recs[0], recs[1], recs[2], recs[3]];
        self.phase = Phase::Idle;
        let available = now + self.cfg.compute_cycles;
        self.next_issue = available.max(square.issued_cycle + self.cfg.update_period_cycles);
        if square.epoch != self.epoch {
            return Ok(()); // restarted meanwhile: the square belongs to the old start
        }
        match self.evaluate(&square, available, recs) {
            Ok(ev) => self.events.push_back(ev),
            Err(reason) => self.lose(available, reason),
        }
        Ok(())
    }

    fn evaluate(
        &mut self,
        sq: &PlannedSquare,
        available: u64,
        recs: [(u64, ResultRecord); 4],
    ) -> Result<RotationEvent, RotationLost> {
        let lim = RecordLimits { min_contrast: self.cfg.min_contrast_lsb, min_above: self.cfg.min_above };
        let mut meas = Vec::with_capacity(4);
        for (pe, (rc, rec)) in sq.edges.iter().zip(recs) {
            let edge = pe.edge;
            if rec.count as u32 != pe.geometry.n {
                return Err(RotationLost::Edge {
                    edge,
                    reason: LostReason::BadRecord { axis: edge.axis(), count: rec.count, planned: pe.geometry.n },
                });
            }
            if rec.flags & (RFLAG_SAT | RFLAG_XFSAT) != 0 {
                return Err(RotationLost::Saturated { edge, flags: rec.flags });
            }
            let c = checked_cog(&rec, pe.threshold, edge.axis(), lim)
                .map_err(|reason| RotationLost::Edge { edge, reason })?;
            let point_nm = pe.pixel_to_nm(c, &self.cal);
            let mid = (pe.geometry.n as f64 - 1.0) / 2.0;
            let offset_nm = (c - mid) * pe.pixel_length_nm(&self.cal);
            meas.push(EdgeMeasurement {
                edge: *pe,
                record: rec,
                result_cycle: rc,
                cog_pixels: c,
                point_nm,
                offset_nm,
                next_threshold: next_threshold(rec.pmin, rec.pmax, self.cfg.alpha),
            });
        }
        let thresholds =
            [meas[0].next_threshold, meas[1].next_threshold, meas[2].next_threshold, meas[3].next_threshold];
        if sq.priming {
            self.thresholds = thresholds;
            self.status = RotationStatus::Tracking;
            return Ok(RotationEvent::Primed { available_cycle: available, thresholds });
        }
        let pts = [meas[0].point_nm, meas[1].point_nm, meas[2].point_nm, meas[3].point_nm];
        let sol = solve_square(&pts, sq.pose.angle_rad);
        let range = self.cfg.rotation_range_deg;
        if sol.rel_rad.to_degrees().abs() > range {
            return Err(RotationLost::RotationBeyondRange { rotation_deg: sol.rel_rad.to_degrees(), range_deg: range });
        }
        let omega = if self.cfg.rate_filter_updates > 0 { self.rate.omega } else { 0.0 };
        let te = (sq.edges[1].mid_cycle - sq.edges[0].mid_cycle) as f64;
        let k = self.cfg.half_side_nm * omega * te;
        let (sp, cp) = sol.angle_rad.sin_cos();
        let correction = Vector2::new(cp * k - sp * k, sp * k + cp * k);
        let (s, c) = sq.pose.angle_rad.sin_cos();
        let centre = sol.centre_nm + correction;
        let d = centre - sq.pose.centre_nm;
        let local = Vector2::new(c * d.x + s * d.y, -s * d.x + c * d.y);
        for axis in Axis::BOTH {
            let j = local[axis.index()];
            if j.abs() > self.cfg.tracking_range_nm {
                return Err(RotationLost::JumpBeyondRange { axis, jump_nm: j, range_nm: self.cfg.tracking_range_nm });
            }
        }
        let pose = RotPose { centre_nm: centre, angle_rad: sol.angle_rad };
        self.rate.update(sq.mid_cycle, sol.angle_rad, self.cfg.rate_filter_updates);
        let previous = self.pose;
        self.pose = pose;
        self.thresholds = thresholds;
        self.stats.poses += 1;
        Ok(RotationEvent::Pose(PoseUpdate {
            square: *sq,
            available_cycle: available,
            pose,
            previous,
            solution: sol,
            displacement_nm: local,
            rate_rad_s: omega * crate::CLOCK_HZ,
            rate_correction_nm: correction,
            edges: [meas[0], meas[1], meas[2], meas[3]],
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scan_iface::{REG_XF_COMMIT, REG_XF_M00};

    const NM_PER_LSB: f64 = 20000.0 / 16384.0;

    fn cal() -> Calibration {
        Calibration::isotropic(NM_PER_LSB, 8192.0).unwrap()
    }

    fn tracker() -> RotationTracker {
        RotationTracker::new(RotationConfig::default(), cal(), 9).unwrap()
    }

    /// Poll until the writes and then the tasks of the next square are out; returns (writes, tasks, square).
    fn issue(t: &mut RotationTracker, now: &mut u64) -> (Vec<(u8, u32)>, Vec<HwTask>) {
        *now = t.next_issue_cycle().expect("a square is due").max(*now);
        let mut acts = t.poll(*now);
        if let Some(CoreAction::Task(p)) = acts.first().copied() {
            // A park task goes before the writes; the core pops it at now + 1 and returns its record.
            assert_eq!((p.id, p.n, p.avg, p.settle, p.cont), (PARK_ID, 1, 0, 0, false), "{p:?}");
            acts.remove(0);
            t.on_result(*now + 20, ResultRecord { id: PARK_ID, count: 1, ..ResultRecord::default() }).unwrap();
        }
        let w: Vec<(u8, u32)> = acts
            .into_iter()
            .map(|a| match a {
                CoreAction::Reg { addr, data } => (addr, data),
                CoreAction::Task(_) => panic!("tasks before the commit"),
            })
            .collect();
        assert!(t.poll(*now + XF_WRITES - 1).is_empty(), "tasks only after the nine writes");
        *now += XF_WRITES;
        assert_eq!(t.next_issue_cycle(), Some(*now));
        let tasks: Vec<HwTask> = t
            .poll(*now)
            .into_iter()
            .map(|a| match a {
                CoreAction::Task(h) => h,
                CoreAction::Reg { .. } => panic!("a write after the commit"),
            })
            .collect();
        (w, tasks)
    }

    fn planned(t: &RotationTracker) -> PlannedSquare {
        match &t.phase {
            Phase::Scanning { square, .. } => *square,
            p => panic!("not scanning: {p:?}"),
        }
    }

    /// The pixel coordinate where edge `e` crosses the line through `through` with direction `dir` (nm).
    fn crossing(e: &PlannedEdge, through: Point2<f64>, dir: Vector2<f64>) -> f64 {
        let p0 = e.pixel_to_nm(0.0, &cal());
        let p1 = e.pixel_to_nm(1.0, &cal());
        let d = p1 - p0;
        // p0 + c d = through + s dir
        let m = Matrix2::new(d.x, -dir.x, d.y, -dir.y);
        let sol = m.try_inverse().unwrap() * (through - p0);
        sol.x
    }

    /// Records of a cross at `truth` for the planned square: each CoG exactly where the edge crosses the arm's
    /// centre line, with good contrast.
    fn records(sq: &PlannedSquare, truth: RotPose) -> [ResultRecord; 4] {
        records_turning(sq, truth, 0.0)
    }

    /// As [`records`], for a cross turning at `omega` rad per cycle: each edge sees the angle at its own centre
    /// time (`truth` is the pose at the square's mid-time).
    fn records_turning(sq: &PlannedSquare, truth: RotPose, omega: f64) -> [ResultRecord; 4] {
        let mut out = [ResultRecord::default(); 4];
        for (k, e) in sq.edges.iter().enumerate() {
            let angle = truth.angle_rad + omega * (e.mid_cycle as f64 - sq.mid_cycle as f64);
            let (s, c) = angle.sin_cos();
            let u_dir = Vector2::new(c, s);
            let v_dir = Vector2::new(-s, c);
            let dir = if e.edge.axis() == Axis::X { v_dir } else { u_dir };
            let cog = crossing(e, truth.centre_nm, dir);
            let sv = 1u32 << 24;
            out[k] = ResultRecord {
                id: e.id,
                sw: (cog * sv as f64).round() as u64,
                sv,
                pmin: 2000,
                pmax: 9000,
                count: e.geometry.n as u16,
                nabove: 20,
                flags: 0,
                ..Default::default()
            };
        }
        out
    }

    /// Run one square against a cross at `truth`; returns the events.
    fn square(t: &mut RotationTracker, now: &mut u64, truth: RotPose) -> Vec<RotationEvent> {
        issue(t, now);
        let sq = planned(t);
        let recs = records(&sq, truth);
        for (k, r) in recs.into_iter().enumerate() {
            *now += 4096 + 10 * k as u64;
            t.on_result(*now, r).unwrap();
        }
        t.drain_events().collect()
    }

    fn started(p: RotPose) -> (RotationTracker, u64) {
        started_with(RotationConfig::default(), p)
    }

    fn started_with(cfg: RotationConfig, p: RotPose) -> (RotationTracker, u64) {
        let mut t = RotationTracker::new(cfg, cal(), 9).unwrap();
        t.start(p).unwrap();
        let mut now = 0;
        let ev = square(&mut t, &mut now, p);
        assert!(matches!(ev[..], [RotationEvent::Primed { thresholds: [5500, 5500, 5500, 5500], .. }]), "{ev:?}");
        (t, now)
    }

    #[test]
    fn wrap_pi_range() {
        for (a, w) in [(0.0, 0.0), (PI, PI), (-PI, PI), (3.0 * PI, PI), (7.0, 7.0 - 2.0 * PI), (-4.0, -4.0 + 2.0 * PI)]
        {
            assert!((wrap_pi(a) - w).abs() < 1e-12, "{a} -> {}", wrap_pi(a));
        }
    }

    #[test]
    fn solver_recovers_a_synthetic_cross_exactly() {
        // Points on the arms' centre lines of a cross at (x, y, phi), on a square of half-side a rotated by th about
        // (cx, cy): solved exactly, whatever the displacement, rotation and reference.
        let a = 600.0;
        for &(th, cx, cy, x, y, phi) in &[
            (0.0, 0.0, 0.0, 31.0, -17.0, 0.06),
            (0.5, 100.0, 200.0, 180.0, 120.0, 0.5 - 0.12),
            (3.1, -2000.0, 500.0, -1900.0, 430.0, 3.1 + 0.1), // across +pi
            (-7.0, 0.0, 0.0, -150.0, 90.0, -7.0 + 0.15),
        ] {
            let (s, c) = f64::sin_cos(th);
            let rot = |u: f64, v: f64| Point2::new(cx + c * u - s * v, cy + s * u + c * v);
            let (sp, cp) = f64::sin_cos(phi);
            // Intersection of the edge (square frame) with the arm line through (x, y).
            let hit = |edge_pt: Point2<f64>, edge_dir: Vector2<f64>, arm_dir: Vector2<f64>| {
                let m = Matrix2::new(edge_dir.x, -arm_dir.x, edge_dir.y, -arm_dir.y);
                let st = m.try_inverse().unwrap() * (Point2::new(x, y) - edge_pt);
                edge_pt + edge_dir * st.x
            };
            let ex = Vector2::new(c, s);
            let ey = Vector2::new(-s, c);
            let (u_arm, v_arm) = (Vector2::new(cp, sp), Vector2::new(-sp, cp));
            let p = [
                hit(rot(0.0, -a), ex, v_arm),
                hit(rot(a, 0.0), ey, u_arm),
                hit(rot(0.0, a), ex, v_arm),
                hit(rot(-a, 0.0), ey, u_arm),
            ];
            let sol = solve_square(&p, th);
            assert!((sol.centre_nm - Point2::new(x, y)).norm() < 1e-9, "{th}: {} vs ({x}, {y})", sol.centre_nm);
            assert!((sol.angle_rad - phi).abs() < 1e-12, "{th}: {} vs {phi}", sol.angle_rad);
            assert!((sol.rel_from_horizontal_rad - (phi - th)).abs() < 1e-12);
            assert!((sol.rel_from_vertical_rad - (phi - th)).abs() < 1e-12);
            if th == 0.0 {
                // The paper's small-angle recipe in the square's frame: x from the horizontal scans, y from the
                // vertical ones, tan(phi) from their differences; its means carry the coupling dy tan(phi).
                let (xt, xb, yr, yl) = (p[2].x, p[0].x, p[1].y, p[3].y);
                assert!(((xb - xt) / (2.0 * a) - phi.tan()).abs() < 1e-12);
                assert!(((yr - yl) / (2.0 * a) - phi.tan()).abs() < 1e-12);
                assert!(((xt + xb) / 2.0 - (x + y * phi.tan())).abs() < 1e-9);
                assert!(((yr + yl) / 2.0 - (y - x * phi.tan())).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn square_is_one_jump_and_three_continues_through_the_committed_transform() {
        let p = RotPose::new(1500.0, -800.0, 0.7);
        let mut t = tracker();
        t.start(p).unwrap();
        let mut now = 1000;
        let (w, tasks) = issue(&mut t, &mut now);
        assert_eq!(w.len(), 9);
        assert_eq!(w[0].0, REG_XF_M00);
        assert_eq!(w[8], (REG_XF_COMMIT, 1), "the commit is the last write");
        assert_eq!(tasks.len(), 4);
        assert!(!tasks[0].cont && tasks[0].settle == 64, "edge 0 jumps and settles");
        for (k, h) in tasks.iter().enumerate() {
            assert_eq!(h.id, k as u8);
            assert_eq!(h.mode, MODE_TRACK);
            assert_eq!((h.n, h.avg), (128, 5));
            if k > 0 {
                assert!(h.cont && h.settle == 0 && h.x == 0 && h.y == 0, "edge {k} continues");
            }
        }
        // Position space: an axis-aligned square that closes exactly.
        assert_eq!(tasks[2].dx_raw(), -tasks[0].dx_raw());
        assert_eq!(tasks[3].dy_raw(), -tasks[1].dy_raw());
        assert_eq!((tasks[0].dy_raw(), tasks[1].dx_raw()), (0, 0));
        let sq = planned(&t);
        let o = sq.xf.offset;
        assert_eq!(
            sq.xf,
            XfRegs::similarity(1.0, 0.7, (8192.0, 8192.0), (o.0 as i32, o.1 as i32)).unwrap(),
            "isotropic: a similarity"
        );
        assert_eq!(t.transform(), &sq.xf, "the planner checks through the committed transform");
        for k in 1..4 {
            let prev = &sq.edges[k - 1].geometry;
            let end = (
                prev.start_raw.0 as i64 + prev.incr_raw.0 * prev.samples() as i64,
                prev.start_raw.1 as i64 + prev.incr_raw.1 * prev.samples() as i64,
            );
            assert_eq!(
                (sq.edges[k].geometry.start_raw.0 as i64, sq.edges[k].geometry.start_raw.1 as i64),
                end,
                "edge {k} starts where {} ended",
                k - 1
            );
        }
        // Through the transform: the edges' middles lie at distance a from the centre, in the directions of the
        // square rotated by 0.7 rad; one pixel is 2a / N.
        let a = 600.0;
        // The geometric middle of an edge (sample M/2 of the path from corner to corner) is pixel coordinate
        // (M/2 - (A - 1)/2) / A; pixel (N - 1)/2 is the mean of the samples, half a sample earlier.
        let mid = (2048.0 - 15.5) / 32.0;
        let dirs = [-FRAC_PI_2, 0.0, FRAC_PI_2, PI];
        for (e, d) in sq.edges.iter().zip(dirs) {
            let m = e.pixel_to_nm(mid, &cal());
            let want = p.centre_nm + Vector2::new((0.7 + d).cos(), (0.7 + d).sin()) * a;
            // Up to the increment's rounding: 1/2 raw LSB per sample over M/2 samples = 1/16 LSB = 0.08 nm per axis.
            assert!((m - want).norm() < 0.12, "{:?}: {m} vs {want}", e.edge);
            assert!((e.pixel_length_nm(&cal()) - 2.0 * a / 128.0).abs() < 1e-3);
        }
        // Edge timing: 4096 samples apart, after the commit and the settle.
        assert_eq!(sq.edges[1].mid_cycle - sq.edges[0].mid_cycle, 4096);
        assert_eq!(sq.edges[0].mid_cycle, sq.tasks_cycle + 1 + 64 + 2047 + 3 + 9);
    }

    #[test]
    fn tracks_synthetic_squares_and_unwraps_across_pi() {
        // Start just below +pi and turn 5 degrees per square for 60 squares (300 degrees): through +pi, where a
        // wrapped angle would jump to -pi, to 475 degrees, with a drifting centre.
        // The synthetic crosses stand still during each square: no rate correction.
        let start = RotPose::new(-300.0, 400.0, 175f64.to_radians());
        let (mut t, mut now) =
            started_with(RotationConfig { rate_filter_updates: 0, ..RotationConfig::default() }, start);
        let mut truth = start;
        for k in 0..60 {
            truth.angle_rad += 5f64.to_radians();
            truth.centre_nm += Vector2::new(3.0, -2.0);
            let ev = square(&mut t, &mut now, truth);
            let RotationEvent::Pose(u) = &ev[0] else { panic!("square {k}: {ev:?}") };
            assert!(
                (u.pose.angle_rad - truth.angle_rad).abs() < 1e-6,
                "square {k}: {} vs {}",
                u.pose.angle_rad,
                truth.angle_rad
            );
            assert!(
                (u.pose.centre_nm - truth.centre_nm).norm() < 1e-3,
                "square {k}: {} vs {}",
                u.pose.centre_nm,
                truth.centre_nm
            );
            assert!((u.solution.rel_rad - 5f64.to_radians()).abs() < 1e-6);
        }
        assert!(
            (t.pose().angle_rad - 475f64.to_radians()).abs() < 1e-6,
            "continuous, not wrapped: {}",
            t.pose().angle_rad.to_degrees()
        );
        assert!((t.pose().angle_wrapped() - 115f64.to_radians()).abs() < 1e-6);
        assert_eq!(t.stats().poses, 60);
        assert_eq!(t.status(), &RotationStatus::Tracking);
    }

    #[test]
    fn the_turn_during_the_square_biases_the_centre_by_a_w_te_unless_corrected() {
        // A cross at a fixed centre turning at 3600 deg/s, each edge seeing the angle at its own time. Without the
        // correction the centre is off by a w T_e (1, 1) in the arms' frame (6.2 nm per axis); with it, once
        // the rate estimate has settled, by its second-order residue only. The angle is unbiased either way.
        let omega = 3600f64.to_radians() / 25e6; // rad per cycle
        let centre = Point2::new(800.0, -300.0);
        let run = |filter: u32| -> (Vector2<f64>, f64, f64) {
            let start = RotPose { centre_nm: centre, angle_rad: 0.4 };
            let (mut t, mut now) =
                started_with(RotationConfig { rate_filter_updates: filter, ..RotationConfig::default() }, start);
            let mut last = (Vector2::zeros(), 0.0, 0.0);
            for _ in 0..40 {
                issue(&mut t, &mut now);
                let sq = planned(&t);
                let truth = RotPose { centre_nm: centre, angle_rad: 0.4 + omega * (sq.mid_cycle as f64 - 0.0) };
                for (k, r) in records_turning(&sq, truth, omega).into_iter().enumerate() {
                    t.on_result(sq.edges[k].mid_cycle + 4096, r).unwrap();
                }
                now = sq.edges[3].mid_cycle + 4096;
                let ev: Vec<_> = t.drain_events().collect();
                let RotationEvent::Pose(u) = &ev[0] else { panic!("{ev:?}") };
                // Error in the frame of the measured arms.
                let (s, c) = u.pose.angle_rad.sin_cos();
                let e = u.pose.centre_nm - centre;
                last = (
                    Vector2::new(c * e.x + s * e.y, -s * e.x + c * e.y),
                    u.pose.angle_rad - truth.angle_rad,
                    u.rate_rad_s,
                );
            }
            last
        };
        let a_w_te = 600.0 * omega * 4096.0;
        assert!((a_w_te - 6.177).abs() < 0.01, "{a_w_te}");
        let (e, ea, w) = run(0);
        assert!((e.x + a_w_te).abs() < 0.1 && (e.y + a_w_te).abs() < 0.1, "uncorrected bias {e} vs -{a_w_te} (1, 1)");
        assert!(ea.abs() < 1e-4, "angle unbiased: {ea}");
        assert_eq!(w, 0.0);
        let (e, ea, w) = run(8);
        assert!(e.norm() < 0.1, "corrected: {e}");
        assert!(ea.abs() < 1e-4, "{ea}");
        assert!((w - 3600f64.to_radians()).abs() < 1e-3 * 3600f64.to_radians(), "rate estimate {w} rad/s");
    }

    #[test]
    fn each_edge_keeps_its_own_threshold_from_the_previous_square() {
        let p = RotPose::new(0.0, 0.0, 0.2);
        let (mut t, mut now) = started(p);
        issue(&mut t, &mut now);
        let sq = planned(&t);
        assert!(sq.edges.iter().all(|e| e.threshold == 5500 && e.task.thresh == 5500));
        let mut recs = records(&sq, p);
        for (k, (lo, hi)) in [(1000, 9000), (2000, 6000), (1500, 12001), (3000, 3000 + 1500)].into_iter().enumerate() {
            recs[k].pmin = lo;
            recs[k].pmax = hi;
        }
        for r in recs {
            now += 4096;
            t.on_result(now, r).unwrap();
        }
        assert!(matches!(t.drain_events().next(), Some(RotationEvent::Pose(_))));
        // T = round(pmin + (pmax - pmin) / 2) per edge.
        assert_eq!(t.thresholds(), [5000, 4000, 6751, 3750]);
        let (_, tasks) = issue(&mut t, &mut now);
        assert_eq!(tasks.iter().map(|h| h.thresh).collect::<Vec<_>>(), vec![5000, 4000, 6751, 3750]);
    }

    #[test]
    fn schedule_keeps_the_period_and_the_compute_delay() {
        let (mut t, now) = started(RotPose::new(0.0, 0.0, 0.0));
        // Priming square issued at 0; last record at 4 * 4096 + 60 + 9: the period wins.
        assert_eq!(t.next_issue_cycle(), Some(25_000));
        assert!(t.poll(24_999).is_empty());
        let mut n = 25_000;
        issue(&mut t, &mut n);
        let sq = planned(&t);
        let recs = records(&sq, RotPose::new(0.0, 0.0, 0.0));
        for r in recs {
            t.on_result(60_000, r).unwrap();
        }
        assert_eq!(t.next_issue_cycle(), Some(62_500), "a late square: 100 us after its last record");
        let _ = now;
        assert!(matches!(t.drain_events().next(), Some(RotationEvent::Pose(_))));
        let mut n = 62_500;
        issue(&mut t, &mut n);
        let s = *t.stats();
        assert_eq!((s.squares, s.commits, s.overruns, s.overrun_cycles), (3, 3, 1, 12_500));
    }

    #[test]
    fn lost_cases_report_no_pose() {
        let start = RotPose::new(100.0, 200.0, 0.3);
        let lost_with = |f: &dyn Fn(&mut [ResultRecord; 4]), truth: RotPose| -> RotationLost {
            let (mut t, mut now) = started(start);
            issue(&mut t, &mut now);
            let sq = planned(&t);
            let mut recs = records(&sq, truth);
            f(&mut recs);
            for r in recs {
                now += 4096;
                t.on_result(now, r).unwrap();
            }
            let ev: Vec<_> = t.drain_events().collect();
            assert_eq!(ev.len(), 1, "{ev:?}");
            assert_eq!(t.pose(), start, "the last known pose is kept");
            assert_eq!(t.next_issue_cycle(), None);
            assert!(t.poll(now + 1_000_000).is_empty());
            match &ev[0] {
                RotationEvent::Lost { reason, .. } => {
                    assert_eq!(t.status(), &RotationStatus::Lost(reason.clone()));
                    reason.clone()
                }
                e => panic!("expected Lost, got {e:?}"),
            }
        };
        let none = |_: &mut [ResultRecord; 4]| {};
        let r = lost_with(&|r| r[2] = ResultRecord { sv: 0, sw: 0, ..r[2] }, start);
        assert!(
            matches!(
                r,
                RotationLost::Edge {
                    edge: Edge::Top,
                    reason: LostReason::NoPixelAboveThreshold { axis: Axis::X, threshold: 5500 }
                }
            ),
            "{r:?}"
        );
        let r = lost_with(&|r| r[1] = ResultRecord { pmin: 3000, pmax: 3400, ..r[1] }, start);
        assert!(
            matches!(
                r,
                RotationLost::Edge {
                    edge: Edge::Right,
                    reason: LostReason::LowContrast { axis: Axis::Y, contrast: 400, .. }
                }
            ),
            "{r:?}"
        );
        let r = lost_with(&|r| r[3] = ResultRecord { nabove: 1, ..r[3] }, start);
        assert!(matches!(r, RotationLost::Edge { edge: Edge::Left, reason: LostReason::TooFewAbove { .. } }), "{r:?}");
        let r = lost_with(&|r| r[0] = ResultRecord { flags: RFLAG_XFSAT, ..r[0] }, start);
        assert!(matches!(r, RotationLost::Saturated { edge: Edge::Bottom, .. }), "{r:?}");
        let r = lost_with(&|r| r[0] = ResultRecord { count: 64, ..r[0] }, start);
        assert!(
            matches!(r, RotationLost::Edge { reason: LostReason::BadRecord { count: 64, planned: 128, .. }, .. }),
            "{r:?}"
        );
        // Turned 12 degrees in one square, beyond the 10 degree range (9 degrees is tracked).
        let r = lost_with(&none, RotPose { angle_rad: start.angle_rad + 12f64.to_radians(), ..start });
        match r {
            RotationLost::RotationBeyondRange { rotation_deg, range_deg } => {
                assert!((rotation_deg - 12.0).abs() < 1e-6 && range_deg == 10.0, "{rotation_deg}")
            }
            r => panic!("{r:?}"),
        }
        let r = lost_with(&none, RotPose { angle_rad: start.angle_rad - 12f64.to_radians(), ..start });
        assert!(matches!(r, RotationLost::RotationBeyondRange { rotation_deg, .. } if rotation_deg < -11.9), "{r:?}");
        // Moved 300 nm along the square's v axis (rotated by 0.3 rad), beyond 250 nm.
        let (s, c) = start.angle_rad.sin_cos();
        let moved = RotPose { centre_nm: start.centre_nm + Vector2::new(-s, c) * 300.0, ..start };
        match lost_with(&none, moved) {
            RotationLost::JumpBeyondRange { axis: Axis::Y, jump_nm, range_nm } => {
                assert!((jump_nm - 300.0).abs() < 1e-3 && range_nm == 250.0)
            }
            r => panic!("{r:?}"),
        }
        // Within both ranges: tracked.
        let (mut t, mut now) = started(start);
        let ok = RotPose {
            centre_nm: start.centre_nm + Vector2::new(c, s) * 240.0,
            angle_rad: start.angle_rad + 9f64.to_radians(),
        };
        assert!(matches!(square(&mut t, &mut now, ok)[..], [RotationEvent::Pose(_)]));
        // Restarted after a loss, it primes again.
        let (mut t, mut now) = started(start);
        square(&mut t, &mut now, RotPose { angle_rad: 1.0, ..start });
        assert!(matches!(t.status(), RotationStatus::Lost(_)));
        t.start(start).unwrap();
        assert_eq!(t.status(), &RotationStatus::Priming);
        assert_eq!(t.thresholds(), [0; 4]);
        assert!(!t.poll(t.next_issue_cycle().unwrap()).is_empty());
    }

    #[test]
    fn park_task_only_when_the_rest_position_would_saturate_and_restarts_drop_the_square_in_flight() {
        let p = RotPose::new(1500.0, -800.0, 0.35);
        let mut t = tracker();
        t.start(p).unwrap();
        // After reset the beam rests at position 0, which the rotated transform maps far outside: park first.
        let acts = t.poll(0);
        assert_eq!(acts.len(), 10);
        let CoreAction::Task(park) = acts[0] else { panic!("{acts:?}") };
        assert_eq!(park.id, PARK_ID);
        assert!(acts[1..].iter().all(|a| matches!(a, CoreAction::Reg { .. })));
        let sq = match &t.phase {
            Phase::Committing { square, .. } => *square,
            p => panic!("{p:?}"),
        };
        assert_eq!((park.x, park.y), (sq.edges[0].task.x, sq.edges[0].task.y), "parked on the first corner");
        assert!(XfRegs::identity().check_line((park.x, park.y), (park.x, park.y), "p").is_ok());
        assert!(sq.xf.check_line((0, 0), (0, 0), "p").is_err(), "position 0 would saturate through the new transform");
        // The park's record is dropped, in any phase; a second one is a protocol error.
        t.on_result(25, ResultRecord { id: PARK_ID, count: 1, ..ResultRecord::default() }).unwrap();
        assert!(t.on_result(26, ResultRecord { id: PARK_ID, count: 1, ..ResultRecord::default() }).is_err());
        assert_eq!(t.poll(XF_WRITES).len(), 4);
        for r in records(&planned(&t), p) {
            t.on_result(20_000, r).unwrap();
        }
        assert!(matches!(t.drain_events().next(), Some(RotationEvent::Primed { .. })));
        // Between squares the beam rests on the closing corner: no park.
        let mut now = 0;
        let acts = t.poll(t.next_issue_cycle().unwrap().max(now));
        assert_eq!(acts.len(), 9, "{acts:?}");
        assert_eq!(t.stats().parks, 1);
        now = t.next_issue_cycle().unwrap();
        assert_eq!(t.poll(now).len(), 4);
        // A restart while the square is being scanned: its records are taken but not evaluated.
        let sq = planned(&t);
        t.start(RotPose::new(-2000.0, 3000.0, 1.0)).unwrap();
        for r in records(&sq, p) {
            t.on_result(now + 20_000, r).unwrap();
        }
        assert_eq!(t.drain_events().count(), 0);
        assert_eq!(t.status(), &RotationStatus::Priming);
        assert_eq!(t.pose(), RotPose::new(-2000.0, 3000.0, 1.0));
    }

    #[test]
    fn squares_that_would_leave_the_field_are_lost_before_the_hardware() {
        let mut t = tracker();
        // 9.7 um from the centre of the 20 um field: the square's corner at 9.7 + 0.85 um is outside.
        t.start(RotPose::new(9700.0, 0.0, 0.785)).unwrap();
        assert!(t.poll(0).is_empty());
        match &t.drain_events().collect::<Vec<_>>()[..] {
            [RotationEvent::Lost { reason: RotationLost::OutOfField(msg), .. }] => {
                assert!(msg.contains("DAC range") || msg.contains("outside"), "{msg}")
            }
            e => panic!("{e:?}"),
        }
        assert!(matches!(
            t.start(RotPose::new(20000.0, 0.0, 0.0)),
            Err(StartError::Field(FirmwareError::OutsideField { .. }))
        ));
        let e = t.start(RotPose::new(0.0, 0.0, f64::NAN)).unwrap_err();
        assert!(e.to_string().contains("angle"), "{e}");
    }

    #[test]
    fn unexpected_results_are_protocol_errors() {
        let mut t = tracker();
        let r = ResultRecord { id: 0, count: 128, ..ResultRecord::default() };
        assert!(matches!(t.on_result(5, r), Err(FirmwareError::UnexpectedResult { got: 0, .. })));
        t.start(RotPose::new(0.0, 0.0, 0.0)).unwrap();
        let mut now = 0;
        issue(&mut t, &mut now);
        let e = t.on_result(5, ResultRecord { id: 1, ..r }).unwrap_err();
        assert!(e.to_string().contains("bottom edge (id 0)"), "{e}");
    }

    #[test]
    fn each_bad_setting_names_its_field_and_range() {
        let d = RotationConfig::default;
        let cases: Vec<(RotationConfig, &str)> = vec![
            (RotationConfig { half_side_nm: 0.0, ..d() }, "half_side_nm"),
            (RotationConfig { half_side_nm: f64::INFINITY, ..d() }, "half_side_nm"),
            (RotationConfig { half_side_nm: 6000.0, ..d() }, "half_side_nm"),
            (RotationConfig { pixels: 1, ..d() }, "pixels"),
            (RotationConfig { pixels: 16385, ..d() }, "pixels"),
            (RotationConfig { avg: 3, ..d() }, "avg"),
            (RotationConfig { avg: 0, ..d() }, "avg"),
            (RotationConfig { settle_cycles: 65536, ..d() }, "settle_cycles"),
            (RotationConfig { alpha: 1.0, ..d() }, "alpha"),
            (RotationConfig { min_contrast_lsb: 16384, ..d() }, "min_contrast_lsb"),
            (RotationConfig { min_above: 0, ..d() }, "min_above"),
            (RotationConfig { min_above: 129, ..d() }, "min_above"),
            (RotationConfig { tracking_range_nm: 0.0, ..d() }, "tracking_range_nm"),
            (RotationConfig { tracking_range_nm: 700.0, ..d() }, "tracking_range_nm"),
            (RotationConfig { rotation_range_deg: 0.0, ..d() }, "rotation_range_deg"),
            (RotationConfig { rotation_range_deg: 45.0, ..d() }, "rotation_range_deg"),
            (RotationConfig { rotation_range_deg: f64::NAN, ..d() }, "rotation_range_deg"),
            (RotationConfig { compute_cycles: 25_000_001, ..d() }, "compute_cycles"),
            (RotationConfig { update_period_cycles: 0, ..d() }, "update_period_cycles"),
            (RotationConfig { rate_filter_updates: 1001, ..d() }, "rate_filter_updates"),
        ];
        for (c, field) in cases {
            let e = RotationTracker::new(c, cal(), 9).unwrap_err();
            let msg = e.to_string();
            assert_eq!(e.field, field, "{msg}");
            assert!(msg.contains(&format!("`{field}`")) && msg.contains("allowed"), "{msg}");
        }
        let e = RotationTracker::new(d(), cal(), 64).unwrap_err();
        assert_eq!(e.field, "beam_delay");
        let aniso = Calibration::new(Matrix2::new(3.0, 0.0, 0.0, 1.0), Point2::new(8192.0, 8192.0)).unwrap();
        let e = RotationTracker::new(d(), aniso, 9).unwrap_err();
        assert_eq!(e.field, "calibration", "{e}");
        // The defaults fit 1 ms.
        assert!(d().min_update_cycles() <= d().update_period_cycles, "{}", d().min_update_cycles());
        assert!((d().angle_sigma_from_position_sigma(2.0) - 2.0 / (2f64.sqrt() * 600.0)).abs() < 1e-15);
    }

    #[test]
    fn anisotropic_calibration_still_gives_a_square_in_nm() {
        let th: f64 = 0.2;
        let m = Matrix2::new(th.cos(), -th.sin(), th.sin(), th.cos()) * Matrix2::new(1.3, 0.0, 0.0, 1.0);
        let cal = Calibration::new(m, Point2::new(8000.0, 8300.0)).unwrap();
        let mut t = RotationTracker::new(RotationConfig::default(), cal.clone(), 9).unwrap();
        let p = RotPose::new(500.0, 700.0, -1.1);
        t.start(p).unwrap();
        let mut now = 0;
        issue(&mut t, &mut now);
        let sq = planned(&t);
        let dirs = [-FRAC_PI_2, 0.0, FRAC_PI_2, PI];
        for (e, d) in sq.edges.iter().zip(dirs) {
            let mid = e.pixel_to_nm((2048.0 - 15.5) / 32.0, &cal);
            let want = p.centre_nm + Vector2::new((-1.1 + d).cos(), (-1.1 + d).sin()) * 600.0;
            assert!((mid - want).norm() < 0.15, "{:?}: {mid} vs {want}", e.edge);
        }
    }
}
