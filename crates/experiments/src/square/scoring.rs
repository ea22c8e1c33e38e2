//! The scores of a run: deviation from the path, per-edge durations, total time, tracking error,
//! brightness/contrast outcome (module docs of [`super`], "Measures").

use scan_control::Path;

use super::run::{cyc_s, Live};
use scan_firmware::CLOCK_HZ;

use super::SquareConfig;
use crate::rig::{mean_std, RunStats};

// ----- results -----------------------------------------------------------------------------------------------

/// Max and RMS of a deviation over a set of samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Deviation {
    pub max_nm: f64,
    pub rms_nm: f64,
    pub samples: usize,
}

impl Deviation {
    fn of(v: impl Iterator<Item = f64>) -> Deviation {
        let (mut max, mut sq, mut n) = (0.0f64, 0.0, 0usize);
        for d in v {
            max = max.max(d);
            sq += d * d;
            n += 1;
        }
        if n == 0 {
            return Deviation { max_nm: f64::NAN, rms_nm: f64::NAN, samples: 0 };
        }
        Deviation { max_nm: max, rms_nm: (sq / n as f64).sqrt(), samples: n }
    }
}

/// One segment ("edge") of the path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeStats {
    pub index: usize,
    pub start_nm: (f64, f64),
    pub end_nm: (f64, f64),
    /// Start of the segment (path time, s).
    pub start_s: f64,
    /// The segment's planned duration (s).
    pub planned_s: f64,
    /// From the segment's start until the true position first came within `corner_tolerance_nm` of its end
    /// point (s); None if it never did.
    pub duration_s: Option<f64>,
    /// Closest approach of the true position to the end point, from the segment's start on (nm).
    pub closest_nm: f64,
    /// Deviation of the true position from the polyline while the segment was the set point's.
    pub deviation: Deviation,
}

/// One tracking update with what the loop did with it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeriesPoint {
    /// Path time of the measurement's time stamp (the pair's second result), s.
    pub t_s: f64,
    /// Set point p(t) at the time stamp (nm).
    pub set_point_nm: (f64, f64),
    /// The robot's true position at the time stamp (nm).
    pub true_nm: (f64, f64),
    /// The tracked position (x from the x line, y from the y line; nm).
    pub tracked_nm: (f64, f64),
    /// Path times at which the x and the y line crossed the pattern's centre (their centre of mass, s).
    pub line_t_s: (f64, f64),
    /// Distance of the true position from the polyline (nm).
    pub deviation_nm: f64,
    /// Distance of the tracked position from the polyline (nm).
    pub tracked_deviation_nm: f64,
    /// The controller's error (after the per-axis alignment; nm).
    pub error_nm: (f64, f64),
    /// Tracked minus true position at each line's centre time (nm).
    pub tracking_error_nm: (f64, f64),
    /// Step frequency commanded (Hz) and whether the controller saturated.
    pub frequency_hz: f64,
    pub saturated: bool,
    /// Segment of the path in progress.
    pub segment: usize,
    /// The SEM's effective brightness, contrast and detector gain after this update.
    pub brightness: f64,
    pub contrast: f64,
    pub detector_gain: f64,
    /// The firmware's brightness and contrast settings after this update.
    pub fw_brightness: f64,
    pub fw_contrast: f64,
    /// Mean darkest and brightest pixel of the update's two lines (LSB).
    pub pmin: f64,
    pub pmax: f64,
}

/// A sample of the robot's true motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruePoint {
    /// Path time (s).
    pub t_s: f64,
    pub x_nm: f64,
    pub y_nm: f64,
}

/// A lost pattern.
#[derive(Clone, Debug, PartialEq)]
pub struct LostEvent {
    /// Path time at which the firmware knew (s).
    pub t_s: f64,
    pub reason: String,
    /// The last known (measured) position (nm).
    pub last_known_nm: (f64, f64),
}

/// How an image-initialised run found the ring.
#[derive(Clone, Debug, PartialEq)]
pub struct InitReport {
    /// "image".
    pub method: String,
    /// The tool's reference point at the start (stage nm).
    pub tool_start_nm: (f64, f64),
    /// The tracking view's centre (stage nm): field = stage - this.
    pub view_centre_nm: (f64, f64),
    /// Where the acquisition handed the ring to the tracker (field nm), and how far that was from the truth.
    pub handover_field_nm: (f64, f64),
    pub handover_error_nm: f64,
    pub coarse_score: Option<f64>,
    pub fine_score: f64,
    /// Cycles: the acquisition's first, the hand-over, the first tracked position.
    pub start_cycle: u64,
    pub handover_cycle: u64,
    pub lock_cycle: Option<u64>,
    /// The first tracked position minus the truth (nm).
    pub lock_error_nm: Option<f64>,
    /// Simulated time per phase (ms): imaging, matching (budget), zoom (settle), priming (hand-over to the
    /// first position).
    pub imaging_ms: f64,
    pub matching_ms: f64,
    pub zoom_ms: f64,
    pub priming_ms: f64,
    /// Wall time of the matches on this machine (ms).
    pub matching_wall_ms: f64,
}

impl InitReport {
    /// From the acquisition's first cycle to the first tracked position (ms simulated).
    pub fn lock_time_ms(&self) -> Option<f64> {
        self.lock_cycle.map(|c| (c - self.start_cycle) as f64 / CLOCK_HZ * 1e3)
    }
}

/// A lost pattern that was found again.
#[derive(Clone, Debug, PartialEq)]
pub struct Recovery {
    /// Path time of the loss (s; the path stood still from then until the re-lock).
    pub lost_at_s: f64,
    pub lost_cycle: u64,
    /// From the firmware knowing of the loss to the first tracked position after it (s simulated).
    pub recovered_after_s: f64,
    pub reason: String,
    /// Images the recovery took and the side of the window that found the ring (nm).
    pub images: u32,
    pub window_nm: f64,
    /// The first tracked position after it (field nm).
    pub relocked_at_nm: (f64, f64),
}

/// Brightness/contrast tracking outcome.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BcSummary {
    pub enabled: bool,
    /// d_b, d_d (LSB), once the reference lines were taken.
    pub set_points: Option<(f64, f64)>,
    /// Mean pmax, pmin over the last 20 lines of the run (LSB).
    pub final_pmax: f64,
    pub final_pmin: f64,
    /// (final - set point) / set point, for pmax and pmin.
    pub final_rel_err: (f64, f64),
    /// Largest |pmax - d_b| / d_b and |pmin - d_d| / d_d of the per-update means (two lines) after the
    /// reference lines.
    pub max_rel_err: (f64, f64),
    /// What pmax, pmin would be at the end with the firmware's settings left as they were (law (4) with the
    /// drift at the end applied to the set points).
    pub untracked_final: Option<(f64, f64)>,
    pub lines_fed: u64,
    /// Lines not fed: an extreme on an ADC rail (or no span).
    pub lines_skipped: u64,
    /// The drift at the end (db, dc, gain factor).
    pub drift_at_end: (f64, f64, f64),
    /// The firmware's settings at the end (b, c).
    pub fw_final: (f64, f64),
}

/// Results of the square experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct SquareResult {
    pub path: Path,
    /// Path time 0 in simulated time from reset (s).
    pub path_start_s: f64,
    pub edges: Vec<EdgeStats>,
    /// Deviation of the true position from the polyline, path time 0 .. end + settle (or until lost).
    pub deviation_true: Deviation,
    /// The same excluding `corner_window_ms` around each corner.
    pub deviation_mid_edge: Deviation,
    /// Deviation of the tracked positions from the polyline, same window.
    pub deviation_tracked: Deviation,
    /// |p(t) - true position|, same window.
    pub following_error: Deviation,
    /// Until the true position first came within `final_tolerance_nm` of the end point (s).
    pub total_time_s: Option<f64>,
    /// From when on it stayed within that tolerance until the run's end (s).
    pub settled_time_s: Option<f64>,
    /// Position updates, achieved update rate (Hz, pairs, priming included), target, overruns.
    pub updates: usize,
    pub achieved_rate_hz: f64,
    pub target_rate_hz: f64,
    pub overruns: u64,
    /// Updates whose controller output hit the robot's top speed.
    pub saturated_updates: usize,
    /// Tracking error (tracked - true at the line centres) over the path window: mean and standard
    /// deviation per axis (nm).
    pub tracking_bias_nm: (f64, f64),
    pub tracking_noise_nm: (f64, f64),
    /// The same during the lead-in (robot at rest): the stationary tracking noise.
    pub rest_noise_nm: (f64, f64),
    pub lost: Vec<LostEvent>,
    pub bc: BcSummary,
    pub series: Vec<SeriesPoint>,
    pub trace: Vec<TruePoint>,
    pub robot_steps: u64,
    pub robot_slips: u64,
    /// Line placements clamped so that the next pair's lines stay in the DAC range (a prediction near the
    /// field's edge; the lines are then off the predicted centre by the clamped distance).
    pub placements_clamped: u64,
    /// Line placements the tracker refused (the measured position was used).
    pub placements_refused: u64,
    pub stats: RunStats,
    /// Image initialisation (None: started from the truth).
    pub init: Option<InitReport>,
    /// Every recovery after a lost pattern, in order (a failed one ends the run and is in `lost` only).
    pub recoveries: Vec<Recovery>,
    /// The forced slip: path time (s) and displacement (nm), if it happened.
    pub slip: Option<(f64, (f64, f64))>,
    /// The CAN link's report (`--link can`).
    pub can: Option<can_bus::LinkReport>,
}

impl SquareResult {
    /// The set point at path time `t_s`.
    pub fn set_point(&self, t_s: f64) -> (f64, f64) {
        self.path.set_point(t_s).position_nm
    }
}

/// Linear interpolation of the true trace at path time `t`.
fn true_at(trace: &[TruePoint], t: f64) -> Option<(f64, f64)> {
    let i = trace.partition_point(|p| p.t_s < t);
    if i == 0 || i >= trace.len() {
        return None;
    }
    let (a, b) = (trace[i - 1], trace[i]);
    let w = if b.t_s > a.t_s { (t - a.t_s) / (b.t_s - a.t_s) } else { 0.0 };
    Some((a.x_nm + w * (b.x_nm - a.x_nm), a.y_nm + w * (b.y_nm - a.y_nm)))
}

pub(super) fn summarise(
    cfg: &SquareConfig,
    live: Live<'_>,
    fw: scan_firmware::TrackerStats,
    stats: RunStats,
    end_cycle: u64,
) -> SquareResult {
    let path = live.path.clone();
    let trace = live.trace;
    let dist = |x: f64, y: f64| path.distance_to_polyline_nm((x, y));
    let path_end = path.duration_s();
    let window_end = path_end + cfg.settle_ms * 1e-3;
    let in_window = |t: f64| (0.0..=window_end).contains(&t);
    let series: Vec<SeriesPoint> = live
        .raw
        .into_iter()
        .map(|r| {
            let mut p = r.p;
            if let (Some(tx), Some(ty)) = (true_at(&trace, r.mid_s[0]), true_at(&trace, r.mid_s[1])) {
                p.tracking_error_nm = (p.tracked_nm.0 - tx.0, p.tracked_nm.1 - ty.1);
            }
            p
        })
        .collect();
    let deviation_true = Deviation::of(trace.iter().filter(|p| in_window(p.t_s)).map(|p| dist(p.x_nm, p.y_nm)));
    let w = cfg.corner_window_ms * 1e-3;
    let mid_edge = |t: f64| {
        path.segments().iter().enumerate().any(|(i, s)| {
            let t0 = path.segment_start_s(i);
            s.length_nm() > 0.0 && t > t0 + w && t < t0 + s.duration_s - w
        })
    };
    let deviation_mid_edge =
        Deviation::of(trace.iter().filter(|p| in_window(p.t_s) && mid_edge(p.t_s)).map(|p| dist(p.x_nm, p.y_nm)));
    let deviation_tracked = Deviation::of(series.iter().filter(|p| in_window(p.t_s)).map(|p| p.tracked_deviation_nm));
    let following_error = Deviation::of(trace.iter().filter(|p| in_window(p.t_s)).map(|p| {
        let s = path.set_point(p.t_s).position_nm;
        (p.x_nm - s.0).hypot(p.y_nm - s.1)
    }));
    let near = |p: &TruePoint, q: (f64, f64)| (p.x_nm - q.0).hypot(p.y_nm - q.1);
    let edges: Vec<EdgeStats> = path
        .segments()
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let t0 = path.segment_start_s(i);
            let after: Vec<&TruePoint> = trace.iter().filter(|p| p.t_s >= t0).collect();
            let duration_s = after.iter().find(|p| near(p, s.end_nm) <= cfg.corner_tolerance_nm).map(|p| p.t_s - t0);
            let closest_nm = after.iter().map(|p| near(p, s.end_nm)).fold(f64::NAN, f64::min);
            let seg_end = t0 + s.duration_s;
            let deviation = Deviation::of(
                trace.iter().filter(|p| p.t_s >= t0 && p.t_s < seg_end && p.t_s >= 0.0).map(|p| dist(p.x_nm, p.y_nm)),
            );
            EdgeStats {
                index: i,
                start_nm: s.start_nm,
                end_nm: s.end_nm,
                start_s: t0,
                planned_s: s.duration_s,
                duration_s,
                closest_nm,
                deviation,
            }
        })
        .collect();
    let last = path.segments().len() - 1;
    let goal = path.segments()[last].end_nm;
    let t_last = path.segment_start_s(last);
    let total_time_s = trace.iter().find(|p| p.t_s >= t_last && near(p, goal) <= cfg.final_tolerance_nm).map(|p| p.t_s);
    let settled_time_s = total_time_s.and_then(|_| {
        let outside = trace.iter().rposition(|p| near(p, goal) > cfg.final_tolerance_nm);
        match outside {
            None => trace.first().map(|p| p.t_s),
            Some(i) if i + 1 < trace.len() && trace[i + 1].t_s >= t_last => Some(trace[i + 1].t_s),
            _ => None,
        }
    });
    let moving: Vec<&SeriesPoint> =
        series.iter().filter(|p| in_window(p.t_s) && p.tracking_error_nm.0.is_finite()).collect();
    let rest: Vec<&SeriesPoint> = series.iter().filter(|p| p.t_s < 0.0 && p.tracking_error_nm.0.is_finite()).collect();
    let ms = |v: &[&SeriesPoint], y: bool| {
        mean_std(&v.iter().map(|p| if y { p.tracking_error_nm.1 } else { p.tracking_error_nm.0 }).collect::<Vec<_>>())
    };
    let ((bx, sx), (by, sy)) = (ms(&moving, false), ms(&moving, true));
    let ((_, rx), (_, ry)) = (ms(&rest, false), ms(&rest, true));
    // Brightness/contrast.
    let set_points = live.bc.as_ref().map(|b| (b.config().desired_bright, b.config().desired_dark));
    let tail = &live.lines[live.lines.len().saturating_sub(20)..];
    let tn = tail.len().max(1) as f64;
    let (final_pmax, final_pmin) = if tail.is_empty() {
        (f64::NAN, f64::NAN)
    } else {
        (tail.iter().map(|l| l.1).sum::<f64>() / tn, tail.iter().map(|l| l.2).sum::<f64>() / tn)
    };
    let end_t = cyc_s(end_cycle) - live.path_start_s;
    let drift_at_end = cfg.drift.at(end_t);
    let (b0, c0) = (cfg.sem.brightness, cfg.sem.contrast);
    let (final_rel_err, max_rel_err, untracked_final) = match set_points {
        Some((d_b, d_d)) => {
            let first_tracked = live.lines.first().map_or(f64::INFINITY, |l| l.0);
            let mx = series.iter().filter(|p| p.t_s >= first_tracked).fold((0.0f64, 0.0f64), |m, p| {
                (m.0.max(((p.pmax - d_b) / d_b).abs()), m.1.max(((p.pmin - d_d) / d_d).abs()))
            });
            // Law (4) with the firmware's settings as at the reference: p = s G + off, scaled by the drift.
            let off0 = scan_control::law4::pixel(0.0, b0, c0);
            let (db, dc, gf) = drift_at_end;
            let open = |d: f64| {
                let off = scan_control::law4::pixel(0.0, (b0 + db).clamp(0.0, 1.0), c0);
                (d - off0) * gf * (scan_control::law4::K1 * ((c0 + dc).clamp(0.0, 1.0) - c0)).exp() + off
            };
            (((final_pmax - d_b) / d_b, (final_pmin - d_d) / d_d), mx, Some((open(d_b), open(d_d))))
        }
        None => ((f64::NAN, f64::NAN), (f64::NAN, f64::NAN), None),
    };
    let bc = BcSummary {
        enabled: cfg.bc.enabled,
        set_points,
        final_pmax,
        final_pmin,
        final_rel_err,
        max_rel_err,
        untracked_final,
        lines_fed: live.lines_fed,
        lines_skipped: live.lines_skipped,
        drift_at_end,
        fw_final: (live.b_fw, live.c_fw),
    };
    let rs = live.robot.stats();
    SquareResult {
        path_start_s: live.path_start_s,
        edges,
        deviation_true,
        deviation_mid_edge,
        deviation_tracked,
        following_error,
        total_time_s,
        settled_time_s,
        updates: series.len(),
        achieved_rate_hz: fw.achieved_rate_hz().unwrap_or(f64::NAN),
        target_rate_hz: cfg.tracker.target_rate_hz(),
        overruns: fw.overruns,
        saturated_updates: series.iter().filter(|p| p.saturated).count(),
        tracking_bias_nm: (bx, by),
        tracking_noise_nm: (sx, sy),
        rest_noise_nm: (rx, ry),
        lost: live.lost,
        bc,
        series,
        trace,
        robot_steps: rs.steps,
        robot_slips: rs.slips,
        placements_clamped: live.placements_clamped,
        placements_refused: live.placements_refused,
        stats,
        init: live.init,
        recoveries: live.recoveries,
        slip: live.slipped_at.map(|t| (t, live.slip_nm)),
        can: live.can.as_ref().map(|l| l.report()),
        path,
    }
}
