//! Scan tasks: the validated API ([`ScanTask`], [`BeamPlanner`]) and the raw port fields ([`HwTask`]).
//!
//! Every task that reaches the hardware through this API is legal by construction: each field is range-checked
//! and the whole path (every sample and the final step, computed exactly) stays inside the 14-bit DAC range, so
//! the RTL's saturation is never relied on. Raw [`HwTask`]s can still be built by hand to force the hardware's
//! last line of defence in tests.

use fixed::types::{I18F14, U18F14};
use thiserror::Error;

use crate::ports::{AVG_LOG2_MAX, CODE_MAX, MODE_IMAGE, MODE_TRACK, N_MAX, POS_MAX_RAW};

/// A beam position in 14.14 DAC LSBs (stored in a 32-bit fixed-point value; only 0 ..= 16383.99993896 is legal).
pub type Pos = U18F14;
/// A per-sample increment in 14.14 DAC LSBs (stored in 32 bits; only -8192 ..= 8191.99993896 is legal).
pub type Incr = I18F14;

/// The raw port fields of one task, exactly as driven on `task_*_i`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HwTask {
    pub x: u32,
    pub y: u32,
    /// 28-bit two's complement.
    pub dx: u32,
    pub dy: u32,
    pub n: u16,
    pub avg: u8,
    pub settle: u16,
    pub thresh: u16,
    pub id: u8,
    pub mode: u8,
    pub cont: bool,
}

impl HwTask {
    /// Sign-extended increment of the x axis in raw 14.14 units.
    pub fn dx_raw(&self) -> i64 {
        sext28(self.dx)
    }
    pub fn dy_raw(&self) -> i64 {
        sext28(self.dy)
    }
    /// Number of samples M = N * A (as the hardware would execute it, if legal).
    pub fn samples(&self) -> u64 {
        (self.n as u64) << self.avg
    }
}

/// Sign-extend a 28-bit two's complement value.
pub fn sext28(v: u32) -> i64 {
    (((v << 4) as i32) >> 4) as i64
}

/// Encode a raw signed 14.14 value into 28-bit two's complement.
pub fn enc28(v: i64) -> u32 {
    (v as u32) & POS_MAX_RAW
}

/// Where a task starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    /// Jump to `(x, y)` and wait `settle` cycles before the first sample.
    Jump { x: Pos, y: Pos, settle: u32 },
    /// Start where the beam is (connected paths): no jump, no settle.
    Continue,
}

/// The fields of a task before validation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskSpec {
    pub start: Start,
    pub dx: Incr,
    pub dy: Incr,
    /// Pixel count N, 1 ..= 16384.
    pub n: u32,
    /// Samples per pixel A, a power of two in 1 ..= 16384.
    pub avg: u32,
    /// CoG threshold T, 0 ..= 16383.
    pub thresh: u32,
    pub id: u8,
    /// `MODE_TRACK`, `MODE_IMAGE` or both.
    pub mode: u8,
}

/// Why a task was rejected. Every variant names the field and its allowed range.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TaskError {
    #[error("scan task field `{field}` = {value} is out of range: allowed {allowed}")]
    OutOfRange { field: &'static str, value: String, allowed: &'static str },
    #[error(
        "scan task path leaves the DAC range on axis {axis}: {what} at {value:.5} LSB, allowed 0 ..= 16383.99993896"
    )]
    PathLeavesRange { axis: char, what: &'static str, value: f64 },
    #[error(
        "scan task path leaves the DAC range through the beam transform on axis {axis}: {what} maps to {value:.4} LSB, \
         allowed 0 ..= 16383.99993896 minus the transform's truncation margin"
    )]
    TransformLeavesRange { axis: char, what: &'static str, value: f64 },
}

fn oor(field: &'static str, value: impl std::fmt::Display, allowed: &'static str) -> TaskError {
    TaskError::OutOfRange { field, value: value.to_string(), allowed }
}

/// A task whose fields are all legal. Its path still has to be checked against the beam position it starts
/// from, which [`BeamPlanner`] does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanTask {
    spec: TaskSpec,
    avg_log2: u8,
}

impl ScanTask {
    /// Validate every field.
    pub fn new(spec: TaskSpec) -> Result<ScanTask, TaskError> {
        if !(1..=N_MAX).contains(&spec.n) {
            return Err(oor("n", spec.n, "1 ..= 16384"));
        }
        if spec.avg == 0 || spec.avg > (1 << AVG_LOG2_MAX) || !spec.avg.is_power_of_two() {
            return Err(oor("avg", spec.avg, "a power of two in 1 ..= 16384"));
        }
        if spec.thresh > CODE_MAX as u32 {
            return Err(oor("thresh", spec.thresh, "0 ..= 16383"));
        }
        if spec.mode == 0 || spec.mode & !(MODE_TRACK | MODE_IMAGE) != 0 {
            return Err(oor("mode", spec.mode, "1 (track), 2 (image) or 3 (both)"));
        }
        let incr_min = -(1i64 << 27);
        let incr_max = (1i64 << 27) - 1;
        for (field, d) in [("dx", spec.dx), ("dy", spec.dy)] {
            let raw = d.to_bits() as i64;
            if raw < incr_min || raw > incr_max {
                return Err(oor(field, d, "-8192 ..= 8191.99993896 (signed 14.14)"));
            }
        }
        if let Start::Jump { x, y, settle } = spec.start {
            for (field, p) in [("x", x), ("y", y)] {
                if p.to_bits() > POS_MAX_RAW {
                    return Err(oor(field, p, "0 ..= 16383.99993896 (unsigned 14.14)"));
                }
            }
            if settle > u16::MAX as u32 {
                return Err(oor("settle", settle, "0 ..= 65535 cycles"));
            }
        }
        Ok(ScanTask { spec, avg_log2: spec.avg.trailing_zeros() as u8 })
    }

    /// A line from `from` to `to` (DAC LSBs) with `n` pixels of `avg` samples each. The increment is rounded to
    /// the nearest 14.14 value; the achieved end point is [`ScanTask::end_from`].
    #[allow(clippy::too_many_arguments)] // the fields of a line scan, all required
    pub fn line(
        from: (f64, f64),
        to: (f64, f64),
        n: u32,
        avg: u32,
        settle: u32,
        thresh: u32,
        id: u8,
        mode: u8,
    ) -> Result<ScanTask, TaskError> {
        for (field, v) in [("from.x", from.0), ("from.y", from.1), ("to.x", to.0), ("to.y", to.1)] {
            if !(0.0..=16383.99993896).contains(&v) {
                return Err(oor(field, v, "0 ..= 16383.99993896 DAC LSB"));
            }
        }
        if n == 0 || avg == 0 {
            // Reported with the same wording as `new`.
            ScanTask::new(TaskSpec {
                start: Start::Continue,
                dx: Incr::ZERO,
                dy: Incr::ZERO,
                n,
                avg,
                thresh,
                id,
                mode,
            })?;
        }
        let m = n as f64 * avg as f64;
        let (x0, y0) = (Pos::from_num(from.0), Pos::from_num(from.1));
        // The nearest 14.14 increment, unless that carries the final step past the DAC range (an end point
        // within M/2 raw LSB of the edge, e.g. `to` = 16383.99993896): then the increment rounded toward zero,
        // whose final step lies between `from` and `to`, both in range.
        let incr = |s: Pos, d: f64| {
            let near = Incr::saturating_from_num(d);
            let end = s.to_bits() as i64 + (m as i64).saturating_mul(near.to_bits() as i64);
            if (0..=POS_MAX_RAW as i64).contains(&end) {
                near
            } else {
                Incr::saturating_from_num((d * 16384.0).trunc() / 16384.0)
            }
        };
        let spec = TaskSpec {
            start: Start::Jump { x: x0, y: y0, settle },
            dx: incr(x0, (to.0 - from.0) / m),
            dy: incr(y0, (to.1 - from.1) / m),
            n,
            avg,
            thresh,
            id,
            mode,
        };
        ScanTask::new(spec)
    }

    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    /// Number of samples M = N * A.
    pub fn samples(&self) -> u64 {
        (self.spec.n as u64) << self.avg_log2
    }

    /// The exact raw 14.14 start of the path when the beam rests at `beam` (raw).
    pub fn start_from(&self, beam: (u32, u32)) -> (u32, u32) {
        match self.spec.start {
            Start::Jump { x, y, .. } => (x.to_bits(), y.to_bits()),
            Start::Continue => beam,
        }
    }

    /// The exact raw end point (after the final step) when starting with the beam at `beam`, or the error if
    /// any sample or the final step would leave the DAC range. The path is linear, so checking both ends is exact.
    pub fn end_from(&self, beam: (u32, u32)) -> Result<(u32, u32), TaskError> {
        let (sx, sy) = self.start_from(beam);
        let m = self.samples() as i64;
        let mut end = [0u32; 2];
        for (i, (axis, s, d)) in
            [('x', sx, self.spec.dx.to_bits()), ('y', sy, self.spec.dy.to_bits())].into_iter().enumerate()
        {
            let e = s as i64 + m * d as i64;
            if e < 0 || e > POS_MAX_RAW as i64 {
                return Err(TaskError::PathLeavesRange { axis, what: "final step", value: e as f64 / 16384.0 });
            }
            end[i] = e as u32;
        }
        Ok((end[0], end[1]))
    }

    /// The raw port fields.
    pub fn to_hw(&self) -> HwTask {
        let (x, y, settle, cont) = match self.spec.start {
            Start::Jump { x, y, settle } => (x.to_bits(), y.to_bits(), settle as u16, false),
            Start::Continue => (0, 0, 0, true),
        };
        HwTask {
            x,
            y,
            dx: enc28(self.spec.dx.to_bits() as i64),
            dy: enc28(self.spec.dy.to_bits() as i64),
            n: self.spec.n as u16,
            avg: self.avg_log2,
            settle,
            thresh: self.spec.thresh as u16,
            id: self.spec.id,
            mode: self.spec.mode,
            cont,
        }
    }
}

/// Follows the beam through a sequence of tasks so that every path, including continue tasks, is checked from
/// the position it will really start at. The only way tasks should reach the hardware.
#[derive(Clone, Debug, Default)]
pub struct BeamPlanner {
    /// Raw 14.14 position where the beam rests after the last planned task.
    beam: (u32, u32),
    /// The beam transform the hardware applies (identity after reset).
    xf: crate::XfRegs,
}

impl BeamPlanner {
    /// A planner for a core just out of reset (beam at 0.0).
    pub fn new() -> BeamPlanner {
        BeamPlanner::default()
    }

    /// The raw 14.14 position after the last accepted task.
    pub fn beam(&self) -> (u32, u32) {
        self.beam
    }

    /// The transform tasks are checked through from now on (program the same registers into the hardware).
    pub fn set_transform(&mut self, xf: crate::XfRegs) {
        self.xf = xf;
    }

    pub fn transform(&self) -> &crate::XfRegs {
        &self.xf
    }

    /// Check `task`'s path from the current beam position, in position space and through the beam transform;
    /// on success return its port fields and advance.
    pub fn plan(&mut self, task: &ScanTask) -> Result<HwTask, TaskError> {
        let end = task.end_from(self.beam)?;
        self.xf.check_line(task.start_from(self.beam), end, "path")?;
        self.beam = end;
        Ok(task.to_hw())
    }
}

/// The refinement unit's settings (SPEC section 14), validated; [`RefineConfig::writes`] gives the register
/// writes (`REF_TADDR`, 256 x `REF_TDATA`, `REF_CFG`) that program it. They are refused while the core is busy,
/// so issue them between line scans.
#[derive(Clone, Debug, PartialEq)]
pub struct RefineConfig {
    /// Candidates K = 2H+1 (odd, 1 ..= 31).
    pub candidates: u8,
    /// Base pixel index B (0 ..= 16383): candidate k pairs pixel i with template entry i - B - k.
    pub base: u16,
    /// The template (f_j, g_j), exactly 256 entries.
    pub template: Vec<(i16, i16)>,
}

impl RefineConfig {
    /// Check every field; errors name it and its allowed range. `buffer_len` is the template length.
    pub fn new(candidates: u32, base: u32, template: Vec<(i16, i16)>) -> Result<RefineConfig, TaskError> {
        if !(candidates % 2 == 1 && (1..=2 * crate::REF_H_MAX as u32 + 1).contains(&candidates)) {
            return Err(oor("candidates", candidates, "an odd count in 1 ..= 31 (2H+1 candidate centres)"));
        }
        if base > 16383 {
            return Err(oor("base", base, "0 ..= 16383 (pixel index of template entry 0 at candidate 0)"));
        }
        if template.len() != crate::REF_TEMPLATE_LEN {
            return Err(oor("template length", template.len(), "exactly 256 entries (the unit's template buffer)"));
        }
        Ok(RefineConfig { candidates: candidates as u8, base: base as u16, template })
    }

    /// H = (K - 1) / 2.
    pub fn half(&self) -> u8 {
        (self.candidates - 1) / 2
    }

    /// The `REF_CFG` data word with EN = `enable`.
    pub fn cfg_word(&self, enable: bool) -> u32 {
        enable as u32 | (self.half() as u32) << 1 | (self.base as u32) << 5
    }

    /// Register writes (address, data) that load the template from entry 0 and then enable the unit.
    pub fn writes(&self) -> Vec<(u8, u32)> {
        let mut w = Vec::with_capacity(self.template.len() + 2);
        w.push((crate::REG_REF_TADDR, 0));
        for &(f, g) in &self.template {
            w.push((crate::REG_REF_TDATA, (f as u16 as u32) | ((g as u16 as u32) << 16)));
        }
        w.push((crate::REG_REF_CFG, self.cfg_word(true)));
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_to_the_top_of_the_dac_range_is_accepted() {
        // The nearest increment of (16383.99993896 - 16000) / 16 is exactly 24: the final step would land on
        // 16384.0, outside the range; the increment is rounded toward zero instead.
        let t = ScanTask::line((16000.0, 8192.0), (16383.99993896, 16383.99993896), 16, 1, 25, 100, 1, MODE_TRACK)
            .expect("end points inside the documented range");
        let (ex, ey) = t.end_from((0, 0)).expect("final step in range");
        assert!(ex <= POS_MAX_RAW && ey <= POS_MAX_RAW);
        assert_eq!(t.spec().dx.to_bits(), 393_215, "one raw LSB below 24.0");
        // Downwards to 0 from near the bottom: no rounding below 0 either.
        let t = ScanTask::line((383.99993896, 10.0), (0.0, 0.0), 16, 1, 25, 100, 1, MODE_TRACK).unwrap();
        t.end_from((0, 0)).expect("final step in range");
        // Lines away from the edges keep the nearest increment.
        let t = ScanTask::line((100.0, 100.0), (100.0 + 1.0 / 3.0, 100.0), 1, 1, 0, 0, 1, MODE_TRACK).unwrap();
        assert_eq!(t.spec().dx.to_bits(), 5461, "nearest to 16384 / 3 = 5461.33");
    }

    fn spec() -> TaskSpec {
        TaskSpec {
            start: Start::Jump { x: Pos::from_num(100), y: Pos::from_num(200), settle: 10 },
            dx: Incr::from_num(0.5),
            dy: Incr::ZERO,
            n: 100,
            avg: 4,
            thresh: 1000,
            id: 7,
            mode: MODE_TRACK,
        }
    }

    #[test]
    fn legal_task_encodes_fields() {
        let t = ScanTask::new(spec()).unwrap();
        let hw = t.to_hw();
        assert_eq!(hw.x, 100 << 14);
        assert_eq!(hw.dx, 1 << 13);
        assert_eq!(hw.avg, 2);
        assert_eq!(hw.n, 100);
        assert_eq!(t.end_from((0, 0)).unwrap(), ((100 + 200) << 14, 200 << 14));
    }

    #[test]
    fn each_bad_field_is_named() {
        let cases: Vec<(TaskSpec, &str)> = vec![
            (TaskSpec { n: 0, ..spec() }, "`n`"),
            (TaskSpec { n: 16385, ..spec() }, "`n`"),
            (TaskSpec { avg: 3, ..spec() }, "`avg`"),
            (TaskSpec { avg: 32768, ..spec() }, "`avg`"),
            (TaskSpec { thresh: 16384, ..spec() }, "`thresh`"),
            (TaskSpec { mode: 0, ..spec() }, "`mode`"),
            (TaskSpec { dx: Incr::from_num(8192), ..spec() }, "`dx`"),
            (TaskSpec { start: Start::Jump { x: Pos::from_num(16384), y: Pos::ZERO, settle: 0 }, ..spec() }, "`x`"),
            (TaskSpec { start: Start::Jump { x: Pos::ZERO, y: Pos::ZERO, settle: 70000 }, ..spec() }, "`settle`"),
        ];
        for (s, field) in cases {
            let msg = ScanTask::new(s).unwrap_err().to_string();
            assert!(msg.contains(field) && msg.contains("allowed"), "{msg}");
        }
    }

    #[test]
    fn path_out_of_range_is_rejected_before_hardware() {
        let t = ScanTask::new(TaskSpec { dx: Incr::from_num(100), ..spec() }).unwrap();
        let mut p = BeamPlanner::new();
        let e = p.plan(&t).unwrap_err();
        assert!(matches!(e, TaskError::PathLeavesRange { axis: 'x', .. }), "{e}");
        assert_eq!(p.beam(), (0, 0), "a rejected task must not move the planned beam");
        // Continue tasks are checked from where the previous one ended.
        let a = ScanTask::new(TaskSpec { dx: Incr::from_num(-0.25), ..spec() }).unwrap(); // ends at x = 0
        p.plan(&a).unwrap();
        assert_eq!(p.beam().0, 0);
        let c = ScanTask::new(TaskSpec { start: Start::Continue, dx: Incr::from_num(-0.001), ..spec() }).unwrap();
        assert!(p.plan(&c).is_err());
    }

    #[test]
    fn line_reaches_its_end() {
        let t = ScanTask::line((10.0, 20.0), (110.0, 20.0), 200, 1, 0, 0, 1, MODE_TRACK).unwrap();
        let (ex, ey) = t.end_from((0, 0)).unwrap();
        assert!((ex as f64 / 16384.0 - 110.0).abs() < 1.0 / 16384.0 * 200.0);
        assert_eq!(ey, 20 << 14);
    }

    #[test]
    fn refine_config_names_bad_fields() {
        let t = vec![(0i16, 0i16); 256];
        for (k, b, len, field) in
            [(0, 0, 256, "candidates"), (4, 0, 256, "candidates"), (33, 0, 256, "candidates"), (3, 16384, 256, "base")]
                .into_iter()
                .chain([(3, 0, 255, "template length"), (3, 0, 257, "template length")])
        {
            let e = RefineConfig::new(k, b, vec![(0, 0); len]).unwrap_err().to_string();
            assert!(e.contains(&format!("`{field}`")) && e.contains("allowed"), "{e}");
        }
        let c = RefineConfig::new(31, 16383, t).unwrap();
        assert_eq!(c.cfg_word(true), 1 | 15 << 1 | 16383 << 5);
        assert!(c.cfg_word(true) >> 19 == 0, "fits the REF_CFG fields");
        let mut c = RefineConfig::new(5, 7, vec![(0, 0); 256]).unwrap();
        c.template[1] = (-1, 2);
        let w = c.writes();
        assert_eq!(w.len(), 258);
        assert_eq!(w[0], (crate::REG_REF_TADDR, 0));
        assert_eq!(w[2], (crate::REG_REF_TDATA, 0x0002_ffff));
        assert_eq!(w[257], (crate::REG_REF_CFG, 1 | 2 << 1 | 7 << 5));
    }
}
