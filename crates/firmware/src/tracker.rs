//! The tracking loop of the microcontroller: plan a pair of orthogonal line scans over the last known position
//! of one pattern, turn the two result records into a new position, schedule the next pair (round robin over
//! the patterns) and report every outcome as an [`Event`].
//!
//! The tracker is driven from outside, cycle by cycle, with no IO: the caller asks [`Tracker::poll`] for the
//! tasks due at the current clock cycle (at most one pair at a time; they are already checked by
//! [`scan_iface::BeamPlanner`]) and hands every popped result record to [`Tracker::on_result`]. Outcomes queue up
//! and are taken with [`Tracker::drain_events`].
//!
//! # Schedule
//! A pair issued at cycle `t_k` returns its second record at `r_k`; the microcontroller then needs
//! `compute_cycles` (default 100 us) to divide, map and plan, so the position is *available* at
//! `a_k = r_k + compute_cycles`, and the next pair is issued at `t_{k+1} = max(a_k, t_k + update_period_cycles)`:
//! the target period is kept when the scans fit in it and otherwise the tracker runs as fast as it can, counting
//! the overrun ([`TrackerStats::overruns`]). One pair is one update of one pattern; with P patterns each gets
//! every P-th pair.
//!
//! # A pattern's life
//! [`Tracker::add_pattern`] (or [`Tracker::reacquire`]) starts it with a given position and no thresholds: its
//! first pair is a *priming* pair with T = 0, used only for pmin/pmax and the contrast check
//! ([`Event::Primed`]). Then every pair gives a [`PositionUpdate`] or, once, [`Event::Lost`] (see [`crate::cog`]
//! for the criteria); a lost pattern is skipped until it is reacquired, and its last known position stays what
//! it was: the tracker never reports a position it did not measure.

use std::collections::VecDeque;

use nalgebra::{Point2, Vector2};
use scan_iface::{BeamPlanner, HwTask, Incr, Pos, ResultRecord, ScanTask, Start, TaskSpec, MODE_TRACK, XF_LATENCY};

use crate::cog::{checked_cog, next_threshold, LostReason, RecordLimits};
use crate::config::{SettingsError, TrackerConfig};
use crate::coords::{Axis, Calibration, LineGeometry};
use crate::refine::Fallback;

/// Largest number of patterns (task ids 2p and 2p+1 must fit 8 bits).
pub const MAX_PATTERNS: usize = 128;

/// Handle of a tracked pattern (index in order of addition).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PatternId(pub usize);

/// Protocol errors: the core returned something the firmware did not ask for. (Lost patterns are not errors.)
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FirmwareError {
    #[error("result record with id {got} arrived while {expected}")]
    UnexpectedResult { got: u8, expected: String },
    #[error("pattern id {0} unknown (have {1} patterns)")]
    UnknownPattern(usize, usize),
    #[error("too many patterns: at most {MAX_PATTERNS}")]
    TooManyPatterns,
    #[error("initial position ({x_nm}, {y_nm}) nm is outside the field {lo:?} ..= {hi:?} nm")]
    OutsideField { x_nm: f64, y_nm: f64, lo: (f64, f64), hi: (f64, f64) },
}

/// Whether a pattern is being tracked.
#[derive(Clone, Debug, PartialEq)]
pub enum PatternStatus {
    /// Next pair is a priming pair (thresholds unknown).
    Priming,
    Tracking,
    Lost(LostReason),
}

/// One planned line of a pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannedLine {
    pub axis: Axis,
    /// Exact geometry of the task as planned.
    pub geometry: LineGeometry,
    /// Threshold T of this scan.
    pub threshold: u16,
    pub id: u8,
    /// The hardware task.
    pub task: HwTask,
    /// Estimated cycle of the ADC code paired with the line's centre (the centre of mass of its samples),
    /// assuming the core accepts the pair at once from idle: pop at issue + 1, samples shown on the DAC
    /// `XF_LATENCY` edges after the engine steps them, paired with the ADC code D cycles later (the SEM's beam
    /// reaches the position and emits in between). For comparing a measurement with a moving truth; off by at
    /// most a few cycles if the core was not idle.
    pub mid_cycle: u64,
}

/// The measurement of one line of a pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineMeasurement {
    pub line: PlannedLine,
    pub record: ResultRecord,
    /// Cycle at which the record was popped.
    pub result_cycle: u64,
    /// CoG in pixel units, sw / sv.
    pub cog_pixels: f64,
    /// The refined position in pixel units (the template fit, [`crate::refine`]), when it was used.
    pub refined_pixels: Option<f64>,
    /// Why the CoG was used although the refinement stage is configured (None: refined, or no refinement).
    pub fallback: Option<Fallback>,
    /// SEM position (nm) on the line of the estimate used (refined, else the CoG).
    pub point_nm: Point2<f64>,
    /// The measured coordinate: `point_nm` along the line's axis.
    pub coord_nm: f64,
    /// Threshold for this pattern's next scan on this axis.
    pub next_threshold: u16,
}

/// A new position of one pattern.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionUpdate {
    pub pattern: PatternId,
    /// Cycle at which the position is available (second result + compute time).
    pub available_cycle: u64,
    /// Cycle at which the pair was issued.
    pub issued_cycle: u64,
    /// x from the x line, y from the y line (nm).
    pub position_nm: Point2<f64>,
    /// Previous known position (nm), which the pair was centred on.
    pub previous_nm: Point2<f64>,
    pub lines: [LineMeasurement; 2],
}

/// Everything the tracker reports. (A position update is much larger than the other variants; events come a
/// few per millisecond, so it is not boxed.)
#[derive(Clone, Debug, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum Event {
    /// A priming pair set the thresholds (no position).
    Primed {
        pattern: PatternId,
        available_cycle: u64,
        thresholds: [u16; 2],
    },
    Position(PositionUpdate),
    /// The pattern is lost; no position.
    Lost {
        pattern: PatternId,
        cycle: u64,
        reason: LostReason,
    },
}

/// Counters of a tracker's run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrackerStats {
    /// Pairs issued (priming ones included).
    pub pairs: u64,
    pub positions: u64,
    pub lost: u64,
    /// Pairs issued later than `update_period_cycles` after the previous one.
    pub overruns: u64,
    /// Sum of the lateness of the overruns (cycles).
    pub overrun_cycles: u64,
    pub first_issue: Option<u64>,
    pub last_issue: Option<u64>,
    /// Lines whose position came from the refinement stage, and lines that fell back to the CoG although it is
    /// configured.
    pub refined: u64,
    pub fallbacks: u64,
}

impl TrackerStats {
    /// Achieved pair (update) rate between the first and the last issue (Hz), if at least two pairs went out.
    pub fn achieved_rate_hz(&self) -> Option<f64> {
        match (self.first_issue, self.last_issue) {
            (Some(a), Some(b)) if b > a && self.pairs >= 2 => {
                Some((self.pairs - 1) as f64 * crate::CLOCK_HZ / (b - a) as f64)
            }
            _ => None,
        }
    }
}

#[derive(Clone, Debug)]
struct PatternState {
    position_nm: Point2<f64>,
    thresholds: [u16; 2],
    status: PatternStatus,
}

#[derive(Clone, Debug)]
enum Phase {
    Idle,
    Scanning { pattern: usize, issued: u64, lines: [PlannedLine; 2], recs: Vec<(u64, ResultRecord)>, priming: bool },
}

/// The tracking firmware. See the module documentation.
#[derive(Clone, Debug)]
pub struct Tracker {
    cfg: TrackerConfig,
    cal: Calibration,
    planner: BeamPlanner,
    beam_delay: u32,
    patterns: Vec<PatternState>,
    next_rr: usize,
    phase: Phase,
    next_issue: u64,
    events: VecDeque<Event>,
    stats: TrackerStats,
}

impl Tracker {
    /// A tracker for a core just out of reset (beam at 0.0, identity transform). `beam_delay` is the value
    /// programmed into the core's DELAY register (only used for the [`PlannedLine::mid_cycle`] estimate).
    pub fn new(cfg: TrackerConfig, cal: Calibration, beam_delay: u32) -> Result<Tracker, SettingsError> {
        cfg.validate(&cal)?;
        if beam_delay > 63 {
            return Err(SettingsError {
                field: "beam_delay",
                value: beam_delay.to_string(),
                allowed: "0 ..= 63 samples".into(),
            });
        }
        Ok(Tracker {
            cfg,
            cal,
            planner: BeamPlanner::new(),
            beam_delay,
            patterns: Vec::new(),
            next_rr: 0,
            phase: Phase::Idle,
            next_issue: 0,
            events: VecDeque::new(),
            stats: TrackerStats::default(),
        })
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }

    pub fn stats(&self) -> &TrackerStats {
        &self.stats
    }

    /// Start tracking a pattern at `initial_nm` (from initialisation, e.g. template matching). Its first pair
    /// primes the thresholds.
    pub fn add_pattern(&mut self, initial_nm: Point2<f64>) -> Result<PatternId, FirmwareError> {
        if self.patterns.len() >= MAX_PATTERNS {
            return Err(FirmwareError::TooManyPatterns);
        }
        self.check_inside(initial_nm)?;
        self.patterns.push(PatternState {
            position_nm: initial_nm,
            thresholds: [0; 2],
            status: PatternStatus::Priming,
        });
        Ok(PatternId(self.patterns.len() - 1))
    }

    /// Restart a (lost or tracked) pattern at `position_nm`, with a priming pair. If its pair is in flight, the
    /// restart applies after it.
    pub fn reacquire(&mut self, p: PatternId, position_nm: Point2<f64>) -> Result<(), FirmwareError> {
        self.check_pattern(p)?;
        self.check_inside(position_nm)?;
        let s = &mut self.patterns[p.0];
        s.position_nm = position_nm;
        s.status = PatternStatus::Priming;
        s.thresholds = [0; 2];
        Ok(())
    }

    /// Move a pattern's last known position to `position_nm` (an external correction, e.g. from the robot
    /// controller or an image), keeping its thresholds and status: the next pair is centred there.
    pub fn place(&mut self, p: PatternId, position_nm: Point2<f64>) -> Result<(), FirmwareError> {
        self.check_pattern(p)?;
        self.check_inside(position_nm)?;
        self.patterns[p.0].position_nm = position_nm;
        Ok(())
    }

    /// Last known (measured or given) position.
    pub fn position(&self, p: PatternId) -> Option<Point2<f64>> {
        self.patterns.get(p.0).map(|s| s.position_nm)
    }

    pub fn status(&self, p: PatternId) -> Option<&PatternStatus> {
        self.patterns.get(p.0).map(|s| &s.status)
    }

    /// Thresholds (x, y) the next pair of this pattern will use (0 while priming).
    pub fn thresholds(&self, p: PatternId) -> Option<[u16; 2]> {
        self.patterns.get(p.0).map(|s| s.thresholds)
    }

    /// Whether a pair is in flight.
    pub fn busy(&self) -> bool {
        matches!(self.phase, Phase::Scanning { .. })
    }

    /// The earliest cycle at which [`Tracker::poll`] may issue the next pair: `None` while a pair is in flight
    /// or no pattern is active.
    pub fn next_issue_cycle(&self) -> Option<u64> {
        if self.busy() || !self.patterns.iter().any(|s| !matches!(s.status, PatternStatus::Lost(_))) {
            None
        } else {
            Some(self.next_issue)
        }
    }

    /// Take the queued events.
    pub fn drain_events(&mut self) -> impl Iterator<Item = Event> + '_ {
        self.events.drain(..)
    }

    fn check_pattern(&self, p: PatternId) -> Result<(), FirmwareError> {
        if p.0 < self.patterns.len() {
            Ok(())
        } else {
            Err(FirmwareError::UnknownPattern(p.0, self.patterns.len()))
        }
    }

    fn check_inside(&self, nm: Point2<f64>) -> Result<(), FirmwareError> {
        let (lo, hi) = self.cal.field_bounds_nm();
        if nm.x.is_finite() && nm.y.is_finite() && nm.x >= lo.x && nm.x <= hi.x && nm.y >= lo.y && nm.y <= hi.y {
            Ok(())
        } else {
            Err(FirmwareError::OutsideField { x_nm: nm.x, y_nm: nm.y, lo: (lo.x, lo.y), hi: (hi.x, hi.y) })
        }
    }

    /// The line task along `axis` centred on `centre_nm`, with threshold `thresh` and task id `id`: N pixels of A
    /// samples, increment = line length / (N A) rounded to 14.14, start chosen so that the mean DAC code at the
    /// line's middle (pixel coordinate (N-1)/2) is the centre. Fields are validated by [`ScanTask::new`]; the
    /// path is checked by the caller's [`BeamPlanner`].
    pub fn line_task(&self, centre_nm: Point2<f64>, axis: Axis, thresh: u16, id: u8) -> Result<ScanTask, LostReason> {
        let cfg = &self.cfg;
        let m = cfg.samples_per_line() as f64;
        let centre = self.cal.nm_to_dac(centre_nm).coords;
        let along = self.cal.nm_vec_to_dac(axis.unit() * cfg.line_length_nm);
        let d_raw = (along.x / m * 16384.0).round() as i64;
        let d_raw_y = (along.y / m * 16384.0).round() as i64;
        let d = Vector2::new(d_raw as f64, d_raw_y as f64) / 16384.0;
        // Mean code at the middle = S + d (M - 1)/2 - b; b = 1/2 on a moving axis, frac(S) on a fixed one
        // (choose S = the centre there, so that floor(S) is the centre's code).
        let mut s = centre - d * ((m - 1.0) / 2.0);
        if d_raw != 0 {
            s.x += 0.5;
        }
        if d_raw_y != 0 {
            s.y += 0.5;
        }
        let oof =
            |what: &str, v: f64| LostReason::OutOfField(format!("{what} = {v:.3} LSB is outside 0 ..= 16383.99993896"));
        for (what, v) in [("start.x", s.x), ("start.y", s.y)] {
            if !(0.0..16384.0).contains(&v) {
                return Err(oof(what, v));
            }
        }
        let spec = TaskSpec {
            start: Start::Jump {
                x: Pos::from_bits((s.x * 16384.0).round().min(((1u64 << 28) - 1) as f64) as u32),
                y: Pos::from_bits((s.y * 16384.0).round().min(((1u64 << 28) - 1) as f64) as u32),
                settle: cfg.settle_cycles,
            },
            dx: Incr::from_bits(d_raw as i32),
            dy: Incr::from_bits(d_raw_y as i32),
            n: cfg.pixels,
            avg: cfg.avg,
            thresh: thresh as u32,
            id,
            mode: MODE_TRACK,
        };
        ScanTask::new(spec).map_err(|e| LostReason::OutOfField(e.to_string()))
    }

    fn plan_pair(&self, p: usize, now: u64) -> Result<(BeamPlanner, [PlannedLine; 2]), LostReason> {
        let st = &self.patterns[p];
        let mut planner = self.planner.clone();
        let s = self.cfg.settle_cycles as u64;
        let m = self.cfg.samples_per_line();
        let mut out = Vec::with_capacity(2);
        for axis in Axis::BOTH {
            let thr = st.thresholds[axis.index()];
            let id = (2 * p + axis.index()) as u8;
            let task = self.line_task(st.position_nm, axis, thr, id)?;
            let geometry = LineGeometry::of_task(&task, planner.beam());
            let hw = planner.plan(&task).map_err(|e| LostReason::OutOfField(e.to_string()))?;
            // Line k (0, 1) is popped at issue + 1 + k (s + M); its centre of mass at sample (M - 1)/2, shown
            // XF_LATENCY later, its ADC code D after that.
            let k = axis.index() as u64;
            let mid_cycle = now + 1 + k * (s + m) + s + (m - 1) / 2 + XF_LATENCY + self.beam_delay as u64;
            out.push(PlannedLine { axis, geometry, threshold: thr, id, task: hw, mid_cycle });
        }
        Ok((planner, [out[0], out[1]]))
    }

    /// The tasks to put on the task stream at cycle `now`: a pair for the next active pattern (round robin) if
    /// none is in flight and `now >= next_issue_cycle()`, else nothing. A pattern whose pair would leave the DAC
    /// range is reported lost and the next one is tried.
    pub fn poll(&mut self, now: u64) -> Vec<HwTask> {
        if self.busy() || now < self.next_issue {
            return Vec::new();
        }
        let n = self.patterns.len();
        for step in 0..n {
            let p = (self.next_rr + step) % n;
            if matches!(self.patterns[p].status, PatternStatus::Lost(_)) {
                continue;
            }
            match self.plan_pair(p, now) {
                Ok((planner, lines)) => {
                    self.planner = planner;
                    let priming = self.patterns[p].status == PatternStatus::Priming;
                    if let Some(last) = self.stats.last_issue {
                        let due = last + self.cfg.update_period_cycles;
                        if now > due {
                            self.stats.overruns += 1;
                            self.stats.overrun_cycles += now - due;
                        }
                    }
                    self.stats.pairs += 1;
                    self.stats.first_issue.get_or_insert(now);
                    self.stats.last_issue = Some(now);
                    self.phase =
                        Phase::Scanning { pattern: p, issued: now, lines, recs: Vec::with_capacity(2), priming };
                    return vec![lines[0].task, lines[1].task];
                }
                Err(reason) => {
                    self.patterns[p].status = PatternStatus::Lost(reason.clone());
                    self.stats.lost += 1;
                    self.events.push_back(Event::Lost { pattern: PatternId(p), cycle: now, reason });
                }
            }
        }
        Vec::new()
    }

    /// A result record popped from the core at cycle `now`.
    pub fn on_result(&mut self, now: u64, rec: ResultRecord) -> Result<(), FirmwareError> {
        let Phase::Scanning { pattern, issued, lines, recs, priming } = &mut self.phase else {
            return Err(FirmwareError::UnexpectedResult { got: rec.id, expected: "no line scan was in flight".into() });
        };
        let k = recs.len();
        if rec.id != lines[k].id {
            return Err(FirmwareError::UnexpectedResult {
                got: rec.id,
                expected: format!(
                    "the {:?} line of pattern {} (id {}) was expected",
                    lines[k].axis, pattern, lines[k].id
                ),
            });
        }
        recs.push((now, rec));
        if recs.len() < 2 {
            return Ok(());
        }
        let (p, issued, lines, priming) = (*pattern, *issued, *lines, *priming);
        let recs = [recs[0], recs[1]];
        self.phase = Phase::Idle;
        let available = now + self.cfg.compute_cycles;
        self.next_issue = available.max(issued + self.cfg.update_period_cycles);
        self.next_rr = (p + 1) % self.patterns.len();
        let ev = self.evaluate(p, issued, available, lines, recs, priming);
        if let Event::Lost { reason, .. } = &ev {
            self.patterns[p].status = PatternStatus::Lost(reason.clone());
            self.stats.lost += 1;
        }
        self.events.push_back(ev);
        Ok(())
    }

    fn evaluate(
        &mut self,
        p: usize,
        issued: u64,
        available: u64,
        lines: [PlannedLine; 2],
        recs: [(u64, ResultRecord); 2],
        priming: bool,
    ) -> Event {
        let lim = RecordLimits { min_contrast: self.cfg.min_contrast_lsb, min_above: self.cfg.min_above };
        let lost = |reason| Event::Lost { pattern: PatternId(p), cycle: available, reason };
        let mut meas = Vec::with_capacity(2);
        for (line, (rc, rec)) in lines.iter().zip(recs) {
            if rec.count as u32 != line.geometry.n {
                return lost(LostReason::BadRecord { axis: line.axis, count: rec.count, planned: line.geometry.n });
            }
            let c = match checked_cog(&rec, line.threshold, line.axis, lim) {
                Ok(c) => c,
                Err(r) => return lost(r),
            };
            // Second stage: the template fit, if configured and trustworthy; else the CoG (module doc).
            let (pos, refined_pixels, fallback) = match &self.cfg.refine {
                None => (c, None, None),
                Some(t) => match t.estimate(rec.count, &rec.refine, c) {
                    Ok(r) => {
                        self.stats.refined += 1;
                        (r, Some(r), None)
                    }
                    Err(Fallback::NoMatch { contrast_rel }) => {
                        return lost(LostReason::NoMatch { axis: line.axis, contrast_rel, min: t.min_match });
                    }
                    Err(f) => {
                        self.stats.fallbacks += 1;
                        (c, None, Some(f))
                    }
                },
            };
            let point_nm = line.geometry.pixel_to_nm(pos, &self.cal);
            meas.push(LineMeasurement {
                line: *line,
                record: rec,
                result_cycle: rc,
                cog_pixels: c,
                refined_pixels,
                fallback,
                point_nm,
                coord_nm: point_nm[line.axis.index()],
                next_threshold: next_threshold(rec.pmin, rec.pmax, self.cfg.alpha),
            });
        }
        let st = &mut self.patterns[p];
        let thresholds = [meas[0].next_threshold, meas[1].next_threshold];
        if priming {
            st.thresholds = thresholds;
            st.status = PatternStatus::Tracking;
            return Event::Primed { pattern: PatternId(p), available_cycle: available, thresholds };
        }
        let new = Point2::new(meas[0].coord_nm, meas[1].coord_nm);
        for axis in Axis::BOTH {
            let jump = new[axis.index()] - st.position_nm[axis.index()];
            if jump.abs() > self.cfg.tracking_range_nm {
                return lost(LostReason::JumpBeyondRange { axis, jump_nm: jump, range_nm: self.cfg.tracking_range_nm });
            }
        }
        let previous = st.position_nm;
        st.position_nm = new;
        st.thresholds = thresholds;
        self.stats.positions += 1;
        Event::Position(PositionUpdate {
            pattern: PatternId(p),
            available_cycle: available,
            issued_cycle: issued,
            position_nm: new,
            previous_nm: previous,
            lines: [meas[0], meas[1]],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NM_PER_LSB: f64 = 20000.0 / 16384.0;

    fn cal() -> Calibration {
        Calibration::isotropic(NM_PER_LSB, 8192.0).unwrap()
    }

    /// The expectations below are worked out by hand for alpha = 1/2 (T halfway between pmin and pmax), pinned
    /// here so that they do not follow the default.
    fn tracker() -> Tracker {
        Tracker::new(TrackerConfig { alpha: 0.5, ..TrackerConfig::default() }, cal(), 9).unwrap()
    }

    /// A record whose CoG is pixel `c` (in tenths), with good contrast.
    fn rec(id: u8, c_tenths: u64) -> ResultRecord {
        ResultRecord {
            id,
            sw: c_tenths * 100,
            sv: 1000,
            pmin: 2000,
            pmax: 8000,
            count: 256,
            nabove: 8,
            flags: 0,
            ..Default::default()
        }
    }

    fn events(t: &mut Tracker) -> Vec<Event> {
        t.drain_events().collect()
    }

    /// Issue the due pair and answer it with CoGs `cx`, `cy` (tenths of a pixel); returns the events.
    fn cycle(t: &mut Tracker, now: &mut u64, cx: u64, cy: u64) -> Vec<Event> {
        *now = t.next_issue_cycle().expect("a pair is due").max(*now);
        let tasks = t.poll(*now);
        assert_eq!(tasks.len(), 2);
        let m = t.config().samples_per_line();
        *now += 2 * m + 200;
        t.on_result(*now - 100, rec(tasks[0].id, cx)).unwrap();
        t.on_result(*now, rec(tasks[1].id, cy)).unwrap();
        events(t)
    }

    #[test]
    fn centred_cog_gives_the_centre_and_offsets_scale_with_the_pixel() {
        let mut t = tracker();
        let start = Point2::new(1234.5, -2345.25);
        let p = t.add_pattern(start).unwrap();
        let mut now = 0;
        let ev = cycle(&mut t, &mut now, 0, 0);
        assert!(matches!(ev[..], [Event::Primed { thresholds: [5000, 5000], .. }]), "{ev:?}");
        // CoG at the middle pixel (N - 1)/2 = 127.5: the measured position is the centre the lines were put on.
        let ev = cycle(&mut t, &mut now, 1275, 1275);
        let Event::Position(u) = &ev[0] else { panic!("{ev:?}") };
        assert!((u.position_nm - start).norm() < 0.01, "{} vs {start}", u.position_nm);
        assert_eq!(u.previous_nm, start);
        // Ten pixels further along x: 10 pixel lengths (line length / N, up to the 14.14 increment rounding).
        let ev = cycle(&mut t, &mut now, 1375, 1275);
        let Event::Position(u2) = &ev[0] else { panic!("{ev:?}") };
        let pix = u2.lines[0].line.geometry.pixel_length_nm(&cal());
        assert!((pix - 3600.0 / 256.0).abs() < 1e-3, "{pix}");
        assert!((u2.position_nm.x - u.position_nm.x - 10.0 * pix).abs() < 0.01);
        assert!((u2.position_nm.y - u.position_nm.y).abs() < 0.01);
        assert_eq!(t.position(p), Some(u2.position_nm));
        // The lines of the next pair are centred on the new position.
        let tasks = t.poll(t.next_issue_cycle().unwrap());
        let gx =
            LineGeometry { start_raw: (tasks[0].x, tasks[0].y), incr_raw: (tasks[0].dx_raw(), 0), n: 256, avg: 32 };
        let mid = gx.pixel_to_nm(127.5, &cal());
        assert!((mid.x - u2.position_nm.x).abs() < 0.01 && (mid.y - u2.position_nm.y).abs() < NM_PER_LSB);
    }

    #[test]
    fn lost_cases_report_no_position() {
        let lost_with = |r: ResultRecord| -> LostReason {
            let mut t = tracker();
            let p = t.add_pattern(Point2::new(0.0, 0.0)).unwrap();
            let mut now = 0;
            cycle(&mut t, &mut now, 0, 0);
            now = t.next_issue_cycle().unwrap();
            let tasks = t.poll(now);
            t.on_result(now + 20000, ResultRecord { id: tasks[0].id, ..r }).unwrap();
            t.on_result(now + 20001, rec(tasks[1].id, 1275)).unwrap();
            let ev = events(&mut t);
            assert_eq!(ev.len(), 1);
            assert_eq!(t.position(p), Some(Point2::new(0.0, 0.0)), "a lost pattern keeps its last known position");
            assert_eq!(t.next_issue_cycle(), None, "nothing left to track");
            assert!(t.poll(now + 100_000).is_empty());
            match &ev[0] {
                Event::Lost { reason, .. } => {
                    assert_eq!(t.status(p), Some(&PatternStatus::Lost(reason.clone())));
                    reason.clone()
                }
                e => panic!("expected Lost, got {e:?}"),
            }
        };
        assert!(matches!(
            lost_with(ResultRecord { sv: 0, sw: 0, ..rec(0, 0) }),
            LostReason::NoPixelAboveThreshold { axis: Axis::X, threshold: 5000 }
        ));
        assert!(matches!(
            lost_with(ResultRecord { pmin: 3000, pmax: 3500, ..rec(0, 1275) }),
            LostReason::LowContrast { contrast: 500, .. }
        ));
        assert!(matches!(
            lost_with(ResultRecord { nabove: 1, ..rec(0, 1275) }),
            LostReason::TooFewAbove { nabove: 1, .. }
        ));
        // 50 pixels = 703 nm > 600 nm.
        match lost_with(rec(0, 1775)) {
            LostReason::JumpBeyondRange { axis: Axis::X, jump_nm, range_nm } => {
                assert!((jump_nm - 50.0 * 3600.0 / 256.0).abs() < 0.1 && range_nm == 600.0, "{jump_nm}");
            }
            r => panic!("{r:?}"),
        }
        // 40 pixels = 562 nm is still tracked.
        let mut t = tracker();
        t.add_pattern(Point2::new(0.0, 0.0)).unwrap();
        let mut now = 0;
        cycle(&mut t, &mut now, 0, 0);
        assert!(matches!(cycle(&mut t, &mut now, 1675, 875)[..], [Event::Position(_)]));
    }

    #[test]
    fn priming_pair_rejects_a_flat_line() {
        let mut t = tracker();
        let p = t.add_pattern(Point2::new(0.0, 0.0)).unwrap();
        let tasks = t.poll(0);
        assert_eq!((tasks[0].thresh, tasks[1].thresh), (0, 0), "priming scans use T = 0");
        t.on_result(17000, ResultRecord { pmin: 3000, pmax: 3900, ..rec(0, 1275) }).unwrap();
        t.on_result(17001, rec(1, 1275)).unwrap();
        assert!(matches!(&events(&mut t)[..], [Event::Lost { reason: LostReason::LowContrast { .. }, .. }]));
        // Reacquired, it primes again.
        t.reacquire(p, Point2::new(100.0, 0.0)).unwrap();
        assert_eq!(t.status(p), Some(&PatternStatus::Priming));
        assert_eq!(t.poll(t.next_issue_cycle().unwrap()).len(), 2);
    }

    #[test]
    fn place_recentres_without_repriming() {
        let mut t = tracker();
        let p = t.add_pattern(Point2::new(0.0, 0.0)).unwrap();
        let mut now = 0;
        cycle(&mut t, &mut now, 0, 0);
        t.place(p, Point2::new(500.0, -200.0)).unwrap();
        assert_eq!(t.status(p), Some(&PatternStatus::Tracking));
        assert_eq!(t.thresholds(p), Some([5000, 5000]));
        let ev = cycle(&mut t, &mut now, 1275, 1275);
        let Event::Position(u) = &ev[0] else { panic!("{ev:?}") };
        assert!((u.position_nm - Point2::new(500.0, -200.0)).norm() < 0.01, "{}", u.position_nm);
        assert!(t.place(p, Point2::new(1e6, 0.0)).is_err());
    }

    #[test]
    fn patterns_alternate_round_robin_and_lost_ones_are_skipped() {
        let mut t = tracker();
        let a = t.add_pattern(Point2::new(-3000.0, 0.0)).unwrap();
        let b = t.add_pattern(Point2::new(3000.0, 1000.0)).unwrap();
        let c = t.add_pattern(Point2::new(0.0, -4000.0)).unwrap();
        let mut order = Vec::new();
        let mut now = 0;
        for k in 0..7 {
            now = t.next_issue_cycle().unwrap().max(now);
            let tasks = t.poll(now);
            order.push(tasks[0].id / 2);
            assert_eq!(tasks[1].id, tasks[0].id + 1);
            now += 17000;
            let lose = k == 4; // the 5th pair is b's second: make it lose b
            let r0 = if lose { ResultRecord { sv: 0, ..rec(tasks[0].id, 0) } } else { rec(tasks[0].id, 1275) };
            t.on_result(now, r0).unwrap();
            t.on_result(now + 1, rec(tasks[1].id, 1275)).unwrap();
        }
        assert_eq!(order, vec![0, 1, 2, 0, 1, 2, 0]);
        let mut now2 = t.next_issue_cycle().unwrap();
        let mut order2 = Vec::new();
        for _ in 0..4 {
            let tasks = t.poll(now2);
            order2.push(tasks[0].id / 2);
            t.on_result(now2 + 17000, rec(tasks[0].id, 1275)).unwrap();
            t.on_result(now2 + 17001, rec(tasks[1].id, 1275)).unwrap();
            now2 = t.next_issue_cycle().unwrap();
        }
        assert_eq!(order2, vec![2, 0, 2, 0], "b is lost and skipped");
        assert!(matches!(t.status(b), Some(PatternStatus::Lost(_))));
        assert_eq!(t.status(a), Some(&PatternStatus::Tracking));
        assert_eq!(t.status(c), Some(&PatternStatus::Tracking));
    }

    #[test]
    fn schedule_keeps_the_period_or_reports_overruns() {
        let mut t = tracker();
        t.add_pattern(Point2::new(0.0, 0.0)).unwrap();
        assert_eq!(t.poll(0).len(), 2);
        assert_eq!(t.next_issue_cycle(), None, "in flight");
        t.on_result(16800, rec(0, 1275)).unwrap();
        t.on_result(16900, rec(1, 1275)).unwrap();
        // 16900 + 2500 < 25000: the period wins.
        assert_eq!(t.next_issue_cycle(), Some(25_000));
        assert!(t.poll(24_999).is_empty());
        assert_eq!(t.poll(25_000).len(), 2);
        // A late result: the compute time wins and the issue is an overrun.
        t.on_result(50_000, rec(0, 1275)).unwrap();
        t.on_result(50_100, rec(1, 1275)).unwrap();
        assert_eq!(t.next_issue_cycle(), Some(52_600));
        assert_eq!(t.poll(52_600).len(), 2);
        let s = *t.stats();
        assert_eq!((s.pairs, s.overruns, s.overrun_cycles), (3, 1, 2600));
        assert!((s.achieved_rate_hz().unwrap() - 2.0 * 25e6 / 52_600.0).abs() < 1e-9);
    }

    #[test]
    fn unexpected_results_are_protocol_errors() {
        let mut t = tracker();
        assert!(matches!(t.on_result(5, rec(0, 0)), Err(FirmwareError::UnexpectedResult { got: 0, .. })));
        t.add_pattern(Point2::new(0.0, 0.0)).unwrap();
        t.poll(0);
        let e = t.on_result(5, rec(1, 0)).unwrap_err();
        assert!(e.to_string().contains("X line of pattern 0 (id 0)"), "{e}");
    }

    #[test]
    fn lines_that_would_leave_the_field_lose_the_pattern_before_the_hardware() {
        let mut t = tracker();
        // 9.5 um from the centre of a 20 um field: a 3.6 um line would reach 11.3 um.
        let p = t.add_pattern(Point2::new(9500.0, 0.0)).unwrap();
        assert!(t.poll(0).is_empty());
        match &events(&mut t)[..] {
            [Event::Lost { pattern, reason: LostReason::OutOfField(msg), .. }] => {
                assert_eq!(*pattern, p);
                assert!(msg.contains("DAC range") || msg.contains("outside"), "{msg}");
            }
            e => panic!("{e:?}"),
        }
        assert!(matches!(t.add_pattern(Point2::new(20000.0, 0.0)), Err(FirmwareError::OutsideField { .. })));
        assert!(matches!(t.reacquire(PatternId(5), Point2::origin()), Err(FirmwareError::UnknownPattern(5, 1))));
    }

    #[test]
    fn invalid_settings_are_rejected_by_new() {
        let e = Tracker::new(TrackerConfig { alpha: 1.5, ..TrackerConfig::default() }, cal(), 9).unwrap_err();
        assert_eq!(e.field, "alpha");
        let e = Tracker::new(TrackerConfig::default(), cal(), 64).unwrap_err();
        assert_eq!(e.field, "beam_delay");
    }
}
