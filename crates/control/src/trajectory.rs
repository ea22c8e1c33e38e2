//! Linear trajectories, equation (9), and paths of them.

use crate::ControlError;

/// Equation (9): from `start_nm` to `end_nm` in `duration_s`; p(t) = s + (d - s) t / T for 0 <= t <= T,
/// s before (t < 0) and d after (t > T). A segment with s = d is a pause.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearTrajectory {
    /// s, nm.
    pub start_nm: (f64, f64),
    /// d, nm.
    pub end_nm: (f64, f64),
    /// T, s.
    pub duration_s: f64,
}

impl LinearTrajectory {
    /// A segment; coordinates finite, T finite and > 0.
    pub fn new(start_nm: (f64, f64), end_nm: (f64, f64), duration_s: f64) -> Result<Self, ControlError> {
        for (field, v) in
            [("start_nm.0", start_nm.0), ("start_nm.1", start_nm.1), ("end_nm.0", end_nm.0), ("end_nm.1", end_nm.1)]
        {
            if !v.is_finite() {
                return Err(ControlError::OutOfRange { field, value: v, range: "finite" });
            }
        }
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(ControlError::OutOfRange { field: "duration_s", value: duration_s, range: "> 0 s (finite)" });
        }
        Ok(LinearTrajectory { start_nm, end_nm, duration_s })
    }

    /// The set point at time `t_s` after the segment's start, clamped to 0 ..= T.
    pub fn set_point(&self, t_s: f64) -> (f64, f64) {
        if t_s >= self.duration_s {
            return self.end_nm;
        }
        if t_s <= 0.0 {
            return self.start_nm;
        }
        let a = t_s / self.duration_s;
        (
            self.start_nm.0 + (self.end_nm.0 - self.start_nm.0) * a,
            self.start_nm.1 + (self.end_nm.1 - self.start_nm.1) * a,
        )
    }

    /// (d - s) / T, nm/s: the set point's velocity during the segment.
    pub fn velocity_nm_per_s(&self) -> (f64, f64) {
        ((self.end_nm.0 - self.start_nm.0) / self.duration_s, (self.end_nm.1 - self.start_nm.1) / self.duration_s)
    }

    /// |d - s|, nm.
    pub fn length_nm(&self) -> f64 {
        (self.end_nm.0 - self.start_nm.0).hypot(self.end_nm.1 - self.start_nm.1)
    }
}

/// Where a [`Path`] wants the robot at some time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetPoint {
    /// p(t), nm.
    pub position_nm: (f64, f64),
    /// Index of the segment in progress: segment i covers path times [t_i, t_i + T_i); before the start 0,
    /// after the end the last index.
    pub segment: usize,
    /// Whether the path time is at or after the end of the last segment.
    pub finished: bool,
}

/// Consecutive linear segments, each starting where the previous ended; path time 0 is the first segment's
/// start.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    segments: Vec<LinearTrajectory>,
    /// End time of each segment, path time.
    ends_s: Vec<f64>,
}

/// Segments must join within this distance (rounding of corner coordinates).
const JOIN_TOLERANCE_NM: f64 = 1e-6;

impl Path {
    /// A path of `segments` (at least one; each starting within 1e-6 nm of the previous end).
    pub fn new(segments: Vec<LinearTrajectory>) -> Result<Path, ControlError> {
        if segments.is_empty() {
            return Err(ControlError::EmptyPath);
        }
        let mut ends_s = Vec::with_capacity(segments.len());
        let mut t = 0.0;
        for (i, s) in segments.iter().enumerate() {
            // Re-validate: the fields are public.
            LinearTrajectory::new(s.start_nm, s.end_nm, s.duration_s)?;
            if i > 0 {
                let prev = segments[i - 1].end_nm;
                if (s.start_nm.0 - prev.0).hypot(s.start_nm.1 - prev.1) > JOIN_TOLERANCE_NM {
                    return Err(ControlError::Discontinuous { index: i, x_nm: s.start_nm.0, y_nm: s.start_nm.1 });
                }
            }
            t += s.duration_s;
            ends_s.push(t);
        }
        Ok(Path { segments, ends_s })
    }

    /// A path from `start_nm` through each (waypoint, duration to reach it).
    pub fn from_waypoints(start_nm: (f64, f64), waypoints: &[((f64, f64), f64)]) -> Result<Path, ControlError> {
        let mut segs = Vec::with_capacity(waypoints.len());
        let mut from = start_nm;
        for &(to, duration_s) in waypoints {
            segs.push(LinearTrajectory::new(from, to, duration_s)?);
            from = to;
        }
        Path::new(segs)
    }

    /// The paper's square (section IV, Fig. 9): from `origin_nm` along +x, +y, -x, -y back to the origin, each
    /// edge `side_nm` long in `edge_duration_s` (16000 nm in 0.050 s: 320 um/s). Segment i is edge i.
    pub fn square(origin_nm: (f64, f64), side_nm: f64, edge_duration_s: f64) -> Result<Path, ControlError> {
        if !(side_nm.is_finite() && side_nm > 0.0) {
            return Err(ControlError::OutOfRange { field: "side_nm", value: side_nm, range: "> 0 nm (finite)" });
        }
        let (x, y) = origin_nm;
        Path::from_waypoints(
            origin_nm,
            &[
                ((x + side_nm, y), edge_duration_s),
                ((x + side_nm, y + side_nm), edge_duration_s),
                ((x, y + side_nm), edge_duration_s),
                ((x, y), edge_duration_s),
            ],
        )
    }

    /// The segments, in order.
    pub fn segments(&self) -> &[LinearTrajectory] {
        &self.segments
    }

    /// Start time of segment `i` (path time).
    pub fn segment_start_s(&self, i: usize) -> f64 {
        if i == 0 {
            0.0
        } else {
            self.ends_s[i - 1]
        }
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        *self.ends_s.last().expect("non-empty")
    }

    /// The set point and segment at path time `t_s` (clamped: the start before 0, the end after the end).
    pub fn set_point(&self, t_s: f64) -> SetPoint {
        let n = self.segments.len();
        if t_s >= self.duration_s() {
            return SetPoint { position_nm: self.segments[n - 1].end_nm, segment: n - 1, finished: true };
        }
        // First segment whose end lies after t (segment i covers [start_i, end_i)).
        let i = self.ends_s.partition_point(|&e| e <= t_s);
        let seg = &self.segments[i];
        SetPoint { position_nm: seg.set_point(t_s - self.segment_start_s(i)), segment: i, finished: false }
    }

    /// Mean set-point velocity between path times `t0_s` and `t1_s` (t1 > t0), nm/s.
    pub fn mean_velocity_nm_per_s(&self, t0_s: f64, t1_s: f64) -> (f64, f64) {
        let a = self.set_point(t0_s).position_nm;
        let b = self.set_point(t1_s).position_nm;
        let dt = t1_s - t0_s;
        ((b.0 - a.0) / dt, (b.1 - a.1) / dt)
    }

    /// The set point's velocity at path time `t_s`, nm/s, right-continuous: 0 before path time 0 and from the
    /// end on, else the velocity of the segment in progress (the one starting at `t_s` at a knot).
    pub fn velocity_at(&self, t_s: f64) -> (f64, f64) {
        if t_s < 0.0 || t_s >= self.duration_s() {
            return (0.0, 0.0);
        }
        self.segments[self.ends_s.partition_point(|&e| e <= t_s)].velocity_nm_per_s()
    }

    /// The knots (path times where the set point's velocity may jump: 0, every segment's end) in the half-open
    /// interval (`t0_s`, `t1_s`], in time order.
    pub fn knots_in(&self, t0_s: f64, t1_s: f64) -> impl Iterator<Item = f64> + '_ {
        std::iter::once(0.0).chain(self.ends_s.iter().copied()).filter(move |&k| k > t0_s && k <= t1_s)
    }

    /// Distance from `p_nm` to the nearest point of the path's polyline, nm (the geometric path deviation).
    pub fn distance_to_polyline_nm(&self, p_nm: (f64, f64)) -> f64 {
        self.segments.iter().map(|s| point_segment_distance(p_nm, s.start_nm, s.end_nm)).fold(f64::INFINITY, f64::min)
    }
}

fn point_segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p.0 - (a.0 + t * dx)).hypot(p.1 - (a.1 + t * dy))
}
