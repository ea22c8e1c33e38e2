//! The three coordinate systems of line-scan tracking and the affine maps between them.
//!
//! | space | unit | what a point means |
//! |---|---|---|
//! | **scan space** `(c, w)` of one line | pixels | `c`: (fractional) pixel index along the line, as returned by the CoG `sw / sv`; `w`: offset across the line, in pixel lengths (0 on the line) |
//! | **DAC space** | DAC LSB (code units) | the mean 14-bit code the DAC shows; code `k` puts the beam where the SEM maps code `k` |
//! | **SEM space** | nm | the SEM's field frame (for the simulated SEM: origin at code 8192, x and y along increasing codes) |
//!
//! **DAC -> SEM** is the [`Calibration`]: `nm = M (code - origin)`, an [`Affine2`] (for the simulated SEM,
//! `M = nm_per_lsb * I`, origin (8192, 8192); a real SEM may need rotation or anisotropic scale in `M`).
//!
//! **Scan -> DAC** is the [`LineGeometry`] of a planned task, built from the task's *exact* 14.14 start `S` and
//! per-sample increment `d` (not from the nominal end points the task was requested with):
//!
//! * pixel `i` consists of samples `k = i A .. i A + A - 1`; sample `k` has register position `S + k d`, and its
//!   centre of mass over the pixel is at sample `A i + (A - 1)/2`, i.e. register position
//!   `S + d (A c + (A - 1)/2)` for pixel coordinate `c` (pixel centre at index + (A-1)/(2A) pixels measured in
//!   samples from the pixel's first sample);
//! * the DAC shows `floor(position)` (SPEC section 2; with the identity beam transform, section 12). Along an axis
//!   the line moves on (`d != 0`) the fractional part of the position is spread evenly over a pixel, so the mean
//!   code is `position - 1/2`; along an axis the line does not move on, the code is exactly `floor(S)`. Hence
//!   per axis the mean code is `S + d (A c + (A-1)/2) - b` with `b = 1/2` if `d != 0`, else `frac(S)`.
//!
//! This is affine in `c`; with the across-line unit vector (perpendicular to `d`, scaled to one pixel length `A |d|`)
//! as second column it is an invertible [`Affine2`] from `(c, w)` to DAC space, and `Calibration * LineGeometry`
//! maps scan space straight to nm. The beam/detector lag is not part of these maps: the core's beam-delay
//! register D pairs each pixel with the ADC codes of the samples the beam was really at (D = the SEM's total lag).

use nalgebra::{Affine2, Matrix2, Matrix3, Point2, Vector2};
use scan_iface::ScanTask;
use scan_iface::Start;

/// Exact value of one raw 14.14 LSB.
const FRAC: f64 = 1.0 / 16384.0;

/// A scan axis in SEM space: the x line measures x, the y line y.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Axis {
    X,
    Y,
}

impl Axis {
    /// Index 0 for x, 1 for y.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
        }
    }

    /// Unit vector of the axis in SEM space.
    pub fn unit(self) -> Vector2<f64> {
        match self {
            Axis::X => Vector2::new(1.0, 0.0),
            Axis::Y => Vector2::new(0.0, 1.0),
        }
    }

    pub fn name(self) -> char {
        match self {
            Axis::X => 'x',
            Axis::Y => 'y',
        }
    }

    pub const BOTH: [Axis; 2] = [Axis::X, Axis::Y];
}

/// Why a calibration was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("calibration `{field}` = {value}: allowed {allowed}")]
    OutOfRange { field: &'static str, value: String, allowed: &'static str },
}

/// DAC space -> SEM space: `nm = M (code - origin)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    to_nm: Affine2<f64>,
    to_dac: Affine2<f64>,
}

impl Calibration {
    /// A general calibration: `m` (nm per LSB, may include rotation and anisotropy; must be invertible) and the
    /// DAC code that maps to the SEM origin.
    pub fn new(m: Matrix2<f64>, origin_code: Point2<f64>) -> Result<Calibration, CalibrationError> {
        if !m.iter().all(|v| v.is_finite()) {
            return Err(CalibrationError::OutOfRange {
                field: "m",
                value: format!("{m:?}"),
                allowed: "finite entries",
            });
        }
        let det = m.determinant();
        let scale = m.norm();
        if det.is_nan() || det.abs() <= 1e-12 * scale * scale {
            return Err(CalibrationError::OutOfRange {
                field: "m",
                value: format!("determinant {det}"),
                allowed: "an invertible matrix (|det| > 1e-12 |M|^2)",
            });
        }
        for (f, v) in [("origin_code.x", origin_code.x), ("origin_code.y", origin_code.y)] {
            if !(v.is_finite() && (0.0..=16384.0).contains(&v)) {
                return Err(CalibrationError::OutOfRange {
                    field: f,
                    value: v.to_string(),
                    allowed: "0 ..= 16384 LSB",
                });
            }
        }
        let t = -(m * origin_code.coords);
        let h = Matrix3::new(m[(0, 0)], m[(0, 1)], t.x, m[(1, 0)], m[(1, 1)], t.y, 0.0, 0.0, 1.0);
        let to_nm = Affine2::from_matrix_unchecked(h);
        let to_dac = to_nm.inverse();
        Ok(Calibration { to_nm, to_dac })
    }

    /// Isotropic scale `nm_per_lsb` in both axes, SEM origin at `origin_code` (the simulated SEM: its
    /// `nm_per_lsb()` and 8192).
    pub fn isotropic(nm_per_lsb: f64, origin_code: f64) -> Result<Calibration, CalibrationError> {
        if !(nm_per_lsb.is_finite() && nm_per_lsb > 0.0) {
            return Err(CalibrationError::OutOfRange {
                field: "nm_per_lsb",
                value: nm_per_lsb.to_string(),
                allowed: "> 0 nm (finite)",
            });
        }
        Calibration::new(Matrix2::identity() * nm_per_lsb, Point2::new(origin_code, origin_code))
    }

    /// The affine map DAC code -> nm.
    pub fn dac_to_nm_affine(&self) -> &Affine2<f64> {
        &self.to_nm
    }

    pub fn dac_to_nm(&self, code: Point2<f64>) -> Point2<f64> {
        self.to_nm * code
    }

    pub fn nm_to_dac(&self, nm: Point2<f64>) -> Point2<f64> {
        self.to_dac * nm
    }

    /// A displacement in nm as a displacement in DAC LSB.
    pub fn nm_vec_to_dac(&self, v: Vector2<f64>) -> Vector2<f64> {
        self.to_dac * v
    }

    /// A displacement in DAC LSB as nm.
    pub fn dac_vec_to_nm(&self, v: Vector2<f64>) -> Vector2<f64> {
        self.to_nm * v
    }

    /// SEM-space rectangle covered by the DAC range 0 ..= 16383 (its corners' bounding box, nm).
    pub fn field_bounds_nm(&self) -> (Point2<f64>, Point2<f64>) {
        let cs = [(0.0, 0.0), (16383.0, 0.0), (0.0, 16383.0), (16383.0, 16383.0)];
        let mut lo = Point2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for (x, y) in cs {
            let p = self.dac_to_nm(Point2::new(x, y));
            lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        (lo, hi)
    }
}

/// The exact geometry of one line task: scan space -> DAC space (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineGeometry {
    /// Exact raw 14.14 start (register value of sample 0).
    pub start_raw: (u32, u32),
    /// Exact raw signed 14.14 per-sample increment.
    pub incr_raw: (i64, i64),
    /// Pixel count N.
    pub n: u32,
    /// Samples per pixel A.
    pub avg: u32,
}

impl LineGeometry {
    /// The geometry of a jump task (continue tasks start wherever the beam is: pass its position).
    pub fn of_task(task: &ScanTask, beam_raw: (u32, u32)) -> LineGeometry {
        let s = task.spec();
        let start_raw = match s.start {
            Start::Jump { x, y, .. } => (x.to_bits(), y.to_bits()),
            Start::Continue => beam_raw,
        };
        LineGeometry { start_raw, incr_raw: (s.dx.to_bits() as i64, s.dy.to_bits() as i64), n: s.n, avg: s.avg }
    }

    pub fn start(&self) -> Vector2<f64> {
        Vector2::new(self.start_raw.0 as f64 * FRAC, self.start_raw.1 as f64 * FRAC)
    }

    /// Per-sample increment in LSB.
    pub fn incr(&self) -> Vector2<f64> {
        Vector2::new(self.incr_raw.0 as f64 * FRAC, self.incr_raw.1 as f64 * FRAC)
    }

    /// Samples M = N A.
    pub fn samples(&self) -> u64 {
        self.n as u64 * self.avg as u64
    }

    /// Mean-code offset b per axis (1/2 on a moving axis, frac(S) on a fixed one).
    fn floor_bias(&self) -> Vector2<f64> {
        let b = |d: i64, s: u32| if d != 0 { 0.5 } else { (s & 0x3fff) as f64 * FRAC };
        Vector2::new(b(self.incr_raw.0, self.start_raw.0), b(self.incr_raw.1, self.start_raw.1))
    }

    /// Scan space `(c, w)` -> DAC space, as an affine map.
    pub fn scan_to_dac_affine(&self) -> Affine2<f64> {
        let d = self.incr();
        let a = self.avg as f64;
        let along = d * a; // one pixel
        let across = Vector2::new(-along.y, along.x);
        let t = self.start() + d * ((a - 1.0) / 2.0) - self.floor_bias();
        let h = Matrix3::new(along.x, across.x, t.x, along.y, across.y, t.y, 0.0, 0.0, 1.0);
        Affine2::from_matrix_unchecked(h)
    }

    /// Mean DAC code at pixel coordinate `c` (on the line).
    pub fn pixel_to_dac(&self, c: f64) -> Point2<f64> {
        self.scan_to_dac_affine() * Point2::new(c, 0.0)
    }

    /// Scan-space coordinates `(c, w)` of a DAC-space point (inverse map; `None` for a line with zero increment).
    pub fn dac_to_scan(&self, code: Point2<f64>) -> Option<Point2<f64>> {
        self.scan_to_dac_affine().try_inverse().map(|inv| inv * code)
    }

    /// SEM position (nm) of pixel coordinate `c`.
    pub fn pixel_to_nm(&self, c: f64, cal: &Calibration) -> Point2<f64> {
        cal.dac_to_nm(self.pixel_to_dac(c))
    }

    /// Scan space -> nm as one affine map (`Calibration * LineGeometry`).
    pub fn scan_to_nm_affine(&self, cal: &Calibration) -> Affine2<f64> {
        cal.dac_to_nm_affine() * self.scan_to_dac_affine()
    }

    /// The exact DAC code of sample `k` (0 <= k < M), per axis `floor(S + k d)` in raw arithmetic.
    pub fn sample_code(&self, k: u64) -> (u16, u16) {
        let f = |s: u32, d: i64| -> u16 {
            let p = s as i64 + k as i64 * d;
            (p.clamp(0, (1 << 28) - 1) >> 14) as u16
        };
        (f(self.start_raw.0, self.incr_raw.0), f(self.start_raw.1, self.incr_raw.1))
    }

    /// Length of one pixel along the line, nm.
    pub fn pixel_length_nm(&self, cal: &Calibration) -> f64 {
        cal.dac_vec_to_nm(self.incr() * self.avg as f64).norm()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scan_iface::{Incr, Pos, TaskSpec, MODE_TRACK};

    fn rotated_cal() -> Calibration {
        let th: f64 = 0.3;
        let m = Matrix2::new(th.cos(), -th.sin(), th.sin(), th.cos()) * Matrix2::new(1.2, 0.0, 0.0, 0.9);
        Calibration::new(m, Point2::new(8000.0, 8400.0)).unwrap()
    }

    #[test]
    fn calibration_round_trips() {
        for cal in [Calibration::isotropic(20000.0 / 16384.0, 8192.0).unwrap(), rotated_cal()] {
            for &(x, y) in &[(0.0, 0.0), (8192.0, 8192.0), (16383.0, 3.25), (1234.5, 15000.75)] {
                let p = Point2::new(x, y);
                let back = cal.nm_to_dac(cal.dac_to_nm(p));
                assert!((back - p).norm() < 1e-9, "{p} -> {back}");
            }
            let v = Vector2::new(3.0, -7.0);
            assert!((cal.dac_vec_to_nm(cal.nm_vec_to_dac(v)) - v).norm() < 1e-12);
        }
        // The simulated SEM's convention: code 8192 is 0 nm, one code is FOV/16384 nm.
        let cal = Calibration::isotropic(20000.0 / 16384.0, 8192.0).unwrap();
        let p = cal.dac_to_nm(Point2::new(8192.0 + 16384.0 / 20.0, 8192.0));
        assert!((p.x - 1000.0).abs() < 1e-9 && p.y.abs() < 1e-12, "{p}");
    }

    #[test]
    fn calibration_rejects_singular_and_bad_origin() {
        let e = Calibration::new(Matrix2::new(1.0, 2.0, 2.0, 4.0), Point2::new(0.0, 0.0)).unwrap_err();
        assert!(e.to_string().contains("`m`") && e.to_string().contains("invertible"), "{e}");
        let e = Calibration::isotropic(-1.0, 8192.0).unwrap_err();
        assert!(e.to_string().contains("nm_per_lsb"), "{e}");
        let e = Calibration::isotropic(1.0, 20000.0).unwrap_err();
        assert!(e.to_string().contains("origin_code.x"), "{e}");
    }

    fn task(x: f64, y: f64, dx: f64, dy: f64, n: u32, avg: u32) -> ScanTask {
        ScanTask::new(TaskSpec {
            start: Start::Jump { x: Pos::from_num(x), y: Pos::from_num(y), settle: 0 },
            dx: Incr::from_num(dx),
            dy: Incr::from_num(dy),
            n,
            avg,
            thresh: 0,
            id: 0,
            mode: MODE_TRACK,
        })
        .unwrap()
    }

    #[test]
    fn line_geometry_matches_the_mean_dac_code_of_each_pixel() {
        // x line, 0.36 LSB per sample, 32 samples per pixel, y fixed at a fractional start.
        let t = task(7000.125, 8192.75, 0.359375, 0.0, 64, 32);
        let g = LineGeometry::of_task(&t, (0, 0));
        for i in [0u32, 1, 17, 63] {
            let (mut sx, mut sy) = (0.0, 0.0);
            for k in (i * 32) as u64..((i + 1) * 32) as u64 {
                let (cx, cy) = g.sample_code(k);
                sx += cx as f64;
                sy += cy as f64;
            }
            let mean = Point2::new(sx / 32.0, sy / 32.0);
            let model = g.pixel_to_dac(i as f64);
            // The fixed axis is exact; on the moving axis the -1/2 mean floor is exact up to the pixel's
            // uneven coverage of fractional parts (< one increment).
            assert_eq!(model.y, 8192.0, "fixed axis shows floor(S)");
            assert!((model.x - mean.x).abs() < 0.36, "pixel {i}: model {} mean code {}", model.x, mean.x);
        }
        // Averaged over the whole line the floor bias is exact to well below one increment.
        let mut s = 0.0;
        for k in 0..g.samples() {
            s += g.sample_code(k).0 as f64;
        }
        let line_mean = s / g.samples() as f64;
        let model_mid = g.pixel_to_dac((g.n as f64 - 1.0) / 2.0).x;
        assert!((line_mean - model_mid).abs() < 0.02, "{line_mean} vs {model_mid}");
    }

    #[test]
    fn scan_space_round_trips_and_composes_with_calibration() {
        let cal = rotated_cal();
        for t in [
            task(5000.0, 6000.5, 0.25, 0.0, 100, 4),
            task(9000.0, 100.0, 0.0, 0.5, 50, 1),
            task(3000.0, 3000.0, 0.3, -0.2, 200, 8),
        ] {
            let g = LineGeometry::of_task(&t, (0, 0));
            for &(c, w) in &[(0.0, 0.0), (12.34, 0.0), (49.5, 2.0), (-3.0, -1.5)] {
                let p = Point2::new(c, w);
                let back = g.dac_to_scan(g.scan_to_dac_affine() * p).unwrap();
                assert!((back - p).norm() < 1e-9, "{p} -> {back}");
                let direct = g.scan_to_nm_affine(&cal) * p;
                let two_step = cal.dac_to_nm(g.scan_to_dac_affine() * p);
                assert!((direct - two_step).norm() < 1e-9);
            }
            // One pixel step moves A * d along the line.
            let d = g.pixel_to_dac(1.0) - g.pixel_to_dac(0.0);
            assert!((d - g.incr() * g.avg as f64).norm() < 1e-12);
        }
    }

    #[test]
    fn pixel_centre_uses_the_exact_task_start_and_increment() {
        // Start 1000, d = 1/3 LSB rounded to 14.14, A = 4: pixel 0's centre is at sample 1.5.
        let t = ScanTask::line((1000.0, 2000.0), (1100.0, 2000.0), 75, 4, 0, 0, 0, MODE_TRACK).unwrap();
        let g = LineGeometry::of_task(&t, (0, 0));
        let d = (100.0f64 / 300.0 * 16384.0).round() / 16384.0;
        assert_eq!(g.incr().x, d);
        let c0 = g.pixel_to_dac(0.0).x;
        assert!((c0 - (1000.0 + 1.5 * d - 0.5)).abs() < 1e-12, "{c0}");
    }
}
