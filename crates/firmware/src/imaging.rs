//! Raster imaging through the scan core: IMAGE-mode line tasks for a W x H image with averaging A over a region
//! of interest anywhere in the DAC range, optionally rotated by the core's beam transform, and the assembly of
//! the pixel stream into an image with every dropped pixel counted (paper Section III-C: the same engine acquires
//! the images for the template-matching initialisation).
//!
//! # Geometry
//! The region of interest [`DacRect`] is given in DAC codes (position space, before the beam transform):
//! `0 <= x0 < x1 <= 16383.99993896`, likewise y. With pitches p_x = (x1 - x0)/W and p_y = (y1 - y0)/H and
//! c = (A - 1)/(2A), image row j is one IMAGE task along y_j = y0 + (j + c) p_y, and pixel i of it averages the
//! A samples at x0 + (i + s/A) p_x, s = 0 .. A-1: its centre (mean position) is (x0 + (i + c) p_x, y_j), so the
//! pixel grid is the same in both axes and the line's final step lands exactly on x1 (never beyond it). Raw
//! 14.14 values are rounded down (start, increment), so no sample leaves the rectangle.
//! [`PlannedImage::pixel_dac`] gives the exact mean DAC code of every pixel (through the transform, with the
//! hardware's truncations, SPEC section 12), for comparing with ground truth.
//!
//! **Line averaging** ([`ImagePlan::line_avg`] = L > 1) scans L sub-rows per image row, spread over the
//! pixel's height about the same centre, and the assembler averages them: at low magnification a row is
//! several um apart from the next and would hit or miss a tool's 1 um rim; with L = 4 a 3.66 um pixel sees its
//! whole footprint (peak NCC of the tool template 0.82 instead of 0.41 in `tests/imaging_match.rs` of
//! scan-experiments).
//!
//! # Run-in and settle
//! After the jump to a line's start the scan coils lag the DAC (the simulated SEM: tau = 8 samples; a full-range
//! flyback of 16384 codes decays to 0.014 codes in 64 + 48 samples). Each task therefore starts with `settle`
//! cycles at its start (default 64) and `P = ceil(run_in_samples / A)` run-in pixels (default run-in 48 samples,
//! six coil time constants) before the first image pixel, so that the coil lag has reached its steady state,
//! which the beam-delay register D compensates, when pixel 0 is taken. Likewise each row continues for `Q = ceil(run_out_samples / A)`
//! run-out pixels past x1 (default run-out 16 samples, more than the beam delay D = 9): the ADC code paired with
//! the last image sample is taken D samples after it, and the row must still be ramping then, not flying back to
//! the next row. Run-in and run-out pixels are part of the task (indices 0 .. P-1 and P+W .. P+W+Q-1) and
//! discarded by [`ImageAssembler`]. Where the region lies so close to an edge of the DAC range (or, rotated,
//! maps so close to one) that P or Q pixels do not fit, they are reduced to what fits (0 at x0 = 0 or
//! x1 = 16383.99993896): the first pixels of each row then carry the coil's start-up transient (the beam is
//! ahead of its steady-state lag by up to about 3 samples, decaying with tau), the last ceil(D / A) pixels the
//! start of the flyback. For clean edges keep x0 >= P p_x and x1 <= 16384 - Q p_x.
//!
//! # Rotation
//! With `rotation_rad = Some(theta)` the raster is rotated by theta about the region's centre r_c through the
//! beam transform: M = R(theta), offset o = round(r_c), transform centre c = r_c - R(-theta)(r_c - o), so that a
//! position p shows at r_c + R(theta)(p - r_c) (up to the transform's sub-LSB truncation). The whole rotated
//! raster, run-in included, must map inside the DAC range: [`BeamPlanner`] checks every line through the
//! transform. Because a commit applies to the beam at rest (which after reset sits at code 0, possibly outside
//! the range through the new transform), the sequence is: a one-sample IMAGE *park* task (id [`PARK_ID`]) at the
//! first line's start, then the nine transform writes ending with `XF_COMMIT`, then the lines, then (after the
//! last pixel) the identity transform again ([`PlannedImage::restore_writes`]).
//!
//! # Ids and the assembler
//! Line j carries id `j mod 255` ([`line_id`]); the park pixel id 255. The pixel stream of the core delivers each
//! line's pixels in order (index 0 .. N-1, `last` on N-1); the assembler follows the id sequence, so it places
//! every pixel correctly as long as fewer than 255 consecutive lines are lost entirely. Pixels that never arrive
//! are counted ([`AssembledImage::pixdrop`], run-in pixels included, which equals the hardware's PIXDROP
//! counter `cnt_pixdrop_o` as long as that has not saturated) and left 0 in the image
//! ([`AssembledImage::missing`] counts those inside the image).
//!
//! # Time
//! One row costs settle + (P + W + Q) A cycles; rows follow each other without gaps (the task FIFO holds 4), so
//! an image takes [`PlannedImage::raster_cycles`] = H (settle + (P + W + Q) A) cycles (40 ns each) plus the
//! pipeline (about D + 10 cycles). 512 x 512, A = 4, defaults: 512 (64 + (12 + 512 + 4) 4) = 1 114 112 cycles
//! = 44.6 ms.
//!
//! ```
//! use scan_firmware::imaging::{DacRect, ImagePlan};
//! let plan = ImagePlan::new(DacRect::new(0.0, 0.0, 16383.0, 16383.0), 64, 64, 2);
//! let p = plan.plan().unwrap();
//! assert_eq!(p.lines.len(), 64);
//! assert_eq!(p.preroll_pixels, 0); // x0 = 0: no room for a run-in
//! assert!(ImagePlan { width: 0, ..plan }.plan().unwrap_err().to_string().contains("`width`"));
//! ```

use image::{ImageBuffer, Luma};
use scan_iface::{
    BeamPlanner, HwTask, Incr, Pixel, Pos, ScanTask, Start, TaskError, TaskSpec, XfRegs, MODE_IMAGE, N_MAX, POS_MAX_RAW,
};

/// A 16-bit greyscale image; here the pixel values are the core's 14-bit pixel codes (0 ..= 16383).
pub type Gray16 = ImageBuffer<Luma<u16>, Vec<u16>>;

/// Id of the park task's pixel (not an image row).
pub const PARK_ID: u8 = 255;
/// Rows cycle through ids 0 ..= 254.
pub const LINE_IDS: usize = 255;
/// Largest image side (pixels): the core's line length.
pub const IMAGE_MAX_PIXELS: u32 = N_MAX;
/// Largest number of rows.
pub const IMAGE_MAX_ROWS: u32 = 16384;
/// Largest coordinate of a region of interest (DAC LSB): the largest 14.14 position.
pub const ROI_MAX: f64 = POS_MAX_RAW as f64 / 16384.0;

/// The id of image row `j`.
pub fn line_id(j: usize) -> u8 {
    (j % LINE_IDS) as u8
}

/// A rectangle in DAC codes (position space): `x0 <= x < x1`, `y0 <= y < y1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DacRect {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl DacRect {
    pub fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> DacRect {
        DacRect { x0, y0, x1, y1 }
    }

    /// The whole DAC range: 0 ..= 16383 in both axes.
    pub fn full() -> DacRect {
        DacRect::new(0.0, 0.0, 16383.0, 16383.0)
    }

    /// A `w` x `h` rectangle centred on (`cx`, `cy`) (not checked; [`ImagePlan::plan`] checks).
    pub fn centred(cx: f64, cy: f64, w: f64, h: f64) -> DacRect {
        DacRect::new(cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h)
    }

    pub fn width(&self) -> f64 {
        self.x1 - self.x0
    }

    pub fn height(&self) -> f64 {
        self.y1 - self.y0
    }

    pub fn centre(&self) -> (f64, f64) {
        (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))
    }
}

/// Why an image cannot be planned; names the field and its allowed range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ImageError {
    #[error("invalid image plan field `{field}` = {value}: allowed {allowed}")]
    Field { field: &'static str, value: String, allowed: String },
    #[error("image plan: {0}")]
    Task(#[from] TaskError),
}

fn bad(field: &'static str, value: impl std::fmt::Display, allowed: impl Into<String>) -> ImageError {
    ImageError::Field { field, value: value.to_string(), allowed: allowed.into() }
}

/// What to image: region, size, averaging, rotation, and the line timing.
#[derive(Clone, Debug, PartialEq)]
pub struct ImagePlan {
    /// Region of interest (DAC codes, before the rotation), `0 <= x0 < x1 <= 16383.99993896`, likewise y.
    pub roi: DacRect,
    /// Pixels per row W, 1 ..= 16384 (run-in included at most 16384 per task).
    pub width: u32,
    /// Rows H, 1 ..= 16384.
    pub height: u32,
    /// Samples per pixel A, a power of two in 1 ..= 16384.
    pub avg: u32,
    /// Rotation of the raster about the region's centre (rad), through the beam transform; None: identity.
    pub rotation_rad: Option<f64>,
    /// Settle cycles after each row's jump, 0 ..= 65535. Default 64 (8 coil time constants of the simulated
    /// SEM; with the run-in the flyback has decayed below 0.02 codes before pixel 0).
    pub settle_cycles: u32,
    /// Samples of run-in before pixel 0 of each row, 0 ..= 16384. Default 48 (6 coil time constants: the coil
    /// lag is within 0.25 % of its steady state).
    pub run_in_samples: u32,
    /// Samples of run-out after the last pixel of each row, 0 ..= 16384. Default 16 (at least the beam delay D,
    /// 9 for the simulated SEM, plus margin).
    pub run_out_samples: u32,
    /// Line averaging L, 1 ..= 64: each image row is the mean of L scanned rows spread over the pixel's height
    /// (sub-row r at y0 + (j + r / L + c - (L - 1) / (2 L)) p_y, so the pixel's centre stays at y0 + (j + c) p_y),
    /// as an SEM's line averaging: features thinner than a row (a tool's rim at low magnification) are
    /// averaged over the pixel's footprint instead of hit or missed. Default 1. With L > A the first sub-row
    /// lies below y0 (the plan is refused if that leaves the DAC range).
    pub line_avg: u32,
}

impl ImagePlan {
    /// A plan with the default settle (64 cycles) and run-in (48 samples), no rotation.
    pub fn new(roi: DacRect, width: u32, height: u32, avg: u32) -> ImagePlan {
        ImagePlan {
            roi,
            width,
            height,
            avg,
            rotation_rad: None,
            settle_cycles: 64,
            run_in_samples: 48,
            run_out_samples: 16,
            line_avg: 1,
        }
    }

    /// Checks the fields (not the path: [`ImagePlan::plan`] does both).
    pub fn validate(&self) -> Result<(), ImageError> {
        if !(1..=IMAGE_MAX_PIXELS).contains(&self.width) {
            return Err(bad("width", self.width, "1 ..= 16384 pixels"));
        }
        if !(1..=IMAGE_MAX_ROWS).contains(&self.height) {
            return Err(bad("height", self.height, "1 ..= 16384 rows"));
        }
        if self.avg == 0 || self.avg > 16384 || !self.avg.is_power_of_two() {
            return Err(bad("avg", self.avg, "a power of two in 1 ..= 16384"));
        }
        let r = &self.roi;
        for (f, v) in [("roi.x0", r.x0), ("roi.y0", r.y0), ("roi.x1", r.x1), ("roi.y1", r.y1)] {
            if !(v.is_finite() && (0.0..=ROI_MAX).contains(&v)) {
                return Err(bad(f, v, "0 ..= 16383.99993896 DAC LSB"));
            }
        }
        if r.x1 <= r.x0 {
            return Err(bad("roi.x1", r.x1, format!("> roi.x0 = {}", r.x0)));
        }
        if r.y1 <= r.y0 {
            return Err(bad("roi.y1", r.y1, format!("> roi.y0 = {}", r.y0)));
        }
        if let Some(t) = self.rotation_rad {
            if !t.is_finite() || t.abs() > 8.0 * std::f64::consts::PI {
                return Err(bad("rotation_rad", t, "a finite angle, |theta| <= 8 pi rad"));
            }
        }
        if self.settle_cycles > 65535 {
            return Err(bad("settle_cycles", self.settle_cycles, "0 ..= 65535 cycles"));
        }
        if self.run_in_samples > 16384 {
            return Err(bad("run_in_samples", self.run_in_samples, "0 ..= 16384 samples"));
        }
        if !(1..=64).contains(&self.line_avg) {
            return Err(bad("line_avg", self.line_avg, "1 ..= 64 rows per image row"));
        }
        if self.height as u64 * self.line_avg as u64 > IMAGE_MAX_ROWS as u64 * 64 {
            return Err(bad("height", self.height, "height * line_avg <= 1048576"));
        }
        if self.run_out_samples > 16384 {
            return Err(bad("run_out_samples", self.run_out_samples, "0 ..= 16384 samples"));
        }
        let step = r.width() / self.width as f64 / self.avg as f64;
        if (step * 16384.0).floor() < 1.0 {
            return Err(bad(
                "roi.x1",
                r.x1,
                format!(
                    "at least width * avg * 2^-14 = {} LSB beyond roi.x0 (one 14.14 step per sample)",
                    self.width as f64 * self.avg as f64 / 16384.0
                ),
            ));
        }
        Ok(())
    }

    /// Pixel pitches (p_x, p_y) in DAC codes.
    pub fn pitch(&self) -> (f64, f64) {
        (self.roi.width() / self.width as f64, self.roi.height() / self.height as f64)
    }

    /// The beam transform of the plan (identity without rotation).
    pub fn transform(&self) -> Result<XfRegs, ImageError> {
        let Some(theta) = self.rotation_rad else { return Ok(XfRegs::identity()) };
        let (cx, cy) = self.roi.centre();
        let o = (cx.round(), cy.round());
        // c = r_c - R(-theta) (r_c - o)
        let (s, c) = theta.sin_cos();
        let (ex, ey) = (cx - o.0, cy - o.1);
        let centre = (cx - (c * ex + s * ey), cy - (-s * ex + c * ey));
        Ok(XfRegs::similarity(1.0, theta, centre, (o.0 as i32, o.1 as i32))?)
    }

    /// Plans the image: every task checked through [`ScanTask`] and [`BeamPlanner`] (through the transform).
    pub fn plan(&self) -> Result<PlannedImage, ImageError> {
        self.validate()?;
        let xf = self.transform()?;
        let (px, py) = self.pitch();
        let a = self.avg as i64;
        let dx_raw = ((px / self.avg as f64) * 16384.0).floor() as i64;
        let x0_raw = (self.roi.x0 * 16384.0).floor() as i64;
        let c = (self.avg - 1) as f64 / (2.0 * self.avg as f64);
        let l = self.line_avg as f64;
        let rows_f: Vec<f64> = (0..self.height * self.line_avg)
            .map(|t| {
                let (j, r) = ((t / self.line_avg) as f64, (t % self.line_avg) as f64);
                (self.roi.y0 + (j + c + r / l - (l - 1.0) / (2.0 * l)) * py) * 16384.0
            })
            .collect();
        if let Some(&y) = rows_f.first().filter(|y| **y < 0.0) {
            return Err(bad(
                "line_avg",
                self.line_avg,
                format!("<= avg at roi.y0 = {} (first sub-row at {})", self.roi.y0, y / 16384.0),
            ));
        }
        let rows: Vec<u32> = rows_f.iter().map(|y| y.floor() as u32).collect();
        let step = a * dx_raw; // raw 14.14 per pixel
        let room = IMAGE_MAX_PIXELS - self.width;
        let want_in = self.run_in_samples.div_ceil(self.avg).min(room);
        let want_out = self.run_out_samples.div_ceil(self.avg).min(room - want_in);
        let end0 = x0_raw + self.width as i64 * step;
        let fits = |p: u32, q: u32| {
            let (s, e) = (x0_raw - p as i64 * step, end0 + q as i64 * step);
            s >= 0
                && e <= POS_MAX_RAW as i64
                && rows.iter().all(|&y| xf.check_line((s as u32, y), (e as u32, y), "row").is_ok())
        };
        // Largest run-in, then largest run-out, with which every row maps inside the DAC range.
        let mut p = want_in.min((x0_raw / step) as u32);
        while p > 0 && !fits(p, 0) {
            p -= 1;
        }
        let mut q = want_out.min(((POS_MAX_RAW as i64 - end0) / step).max(0) as u32);
        while q > 0 && !fits(p, q) {
            q -= 1;
        }
        let start_x = (x0_raw - p as i64 * step) as u32;
        let n = self.width + p + q;
        let mut planner = BeamPlanner::new();
        let mut park = None;
        if self.rotation_rad.is_some() {
            let t = ScanTask::new(TaskSpec {
                start: Start::Jump { x: Pos::from_bits(start_x), y: Pos::from_bits(rows[0]), settle: 0 },
                dx: Incr::ZERO,
                dy: Incr::ZERO,
                n: 1,
                avg: 1,
                thresh: 0,
                id: PARK_ID,
                mode: MODE_IMAGE,
            })?;
            park = Some(planner.plan(&t)?);
        }
        planner.set_transform(xf);
        let mut lines = Vec::with_capacity(rows.len());
        for (j, &y) in rows.iter().enumerate() {
            let t = ScanTask::new(TaskSpec {
                start: Start::Jump { x: Pos::from_bits(start_x), y: Pos::from_bits(y), settle: self.settle_cycles },
                dx: Incr::from_bits(dx_raw as i32),
                dy: Incr::ZERO,
                n,
                avg: self.avg,
                thresh: 0,
                id: line_id(j),
                mode: MODE_IMAGE,
            })?;
            lines.push(planner.plan(&t)?);
        }
        Ok(PlannedImage {
            plan: self.clone(),
            xf,
            park,
            lines,
            preroll_pixels: p,
            runout_pixels: q,
            incr_raw: dx_raw,
            start_x_raw: start_x,
            rows_raw: rows,
        })
    }

    /// The line tasks of [`ImagePlan::plan`] (without the park task and the transform writes).
    pub fn tasks(&self) -> Result<Vec<HwTask>, ImageError> {
        Ok(self.plan()?.lines)
    }
}

/// A planned image: the tasks for the core and the exact geometry.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedImage {
    pub plan: ImagePlan,
    /// The transform the lines are scanned through (identity without rotation).
    pub xf: XfRegs,
    /// The park task to put before the transform writes (rotated plans only).
    pub park: Option<HwTask>,
    /// One IMAGE task per row, in order.
    pub lines: Vec<HwTask>,
    /// Run-in pixels P at the start of every row (discarded).
    pub preroll_pixels: u32,
    /// Run-out pixels Q at the end of every row (discarded).
    pub runout_pixels: u32,
    /// Raw 14.14 per-sample x increment.
    pub incr_raw: i64,
    /// Raw 14.14 x of every row's first sample (run-in included).
    pub start_x_raw: u32,
    /// Raw 14.14 y of every scanned row (H * L of them: image row j is scanned rows j L .. j L + L - 1).
    pub rows_raw: Vec<u32>,
}

impl PlannedImage {
    /// Whether the plan programs the beam transform.
    pub fn rotated(&self) -> bool {
        self.plan.rotation_rad.is_some()
    }

    /// The transform writes (nine, ending with the commit) to issue after the park task has finished and
    /// before the first row; None without rotation.
    pub fn transform_writes(&self) -> Option<[(u8, u32); 9]> {
        self.rotated().then(|| self.xf.writes())
    }

    /// The writes that restore the identity transform after the last row (None without rotation).
    pub fn restore_writes(&self) -> Option<[(u8, u32); 9]> {
        self.rotated().then(|| XfRegs::identity().writes())
    }

    /// Pixels per task P + W + Q.
    pub fn pixels_per_line(&self) -> u32 {
        self.plan.width + self.preroll_pixels + self.runout_pixels
    }

    /// Cycles of the raster from the first row's pop to the last row's last sample:
    /// H L (settle + (P + W + Q) A).
    pub fn raster_cycles(&self) -> u64 {
        let p = &self.plan;
        (p.height as u64 * p.line_avg as u64) * (p.settle_cycles as u64 + self.pixels_per_line() as u64 * p.avg as u64)
    }

    /// Position-space raw 14.14 position of sample `k` (0 = first run-in sample) of scanned row `j` (image row
    /// j / L).
    pub fn sample_raw(&self, j: u32, k: u64) -> (u32, u32) {
        ((self.start_x_raw as i64 + k as i64 * self.incr_raw) as u32, self.rows_raw[j as usize])
    }

    /// The DAC code shown for sample `k` of scanned row `j` (image row j / L): SPEC section 12 exactly (q = floor((p - c) / 2^11),
    /// dac = o + floor((m q) / 2^19), clamped to 0 ..= 16383; the identity gives floor(p)).
    pub fn sample_dac(&self, j: u32, k: u64) -> (u16, u16) {
        xf_apply(&self.xf, self.sample_raw(j, k))
    }

    /// Mean DAC code (x, y) of image pixel (`i`, `j`) over its A samples and L sub-rows: where the pixel really
    /// looked.
    pub fn pixel_dac(&self, i: u32, j: u32) -> (f64, f64) {
        let a = self.plan.avg as u64;
        let l = self.plan.line_avg;
        let k0 = (self.preroll_pixels as u64 + i as u64) * a;
        let (mut sx, mut sy) = (0.0, 0.0);
        for r in j * l..j * l + l {
            for k in k0..k0 + a {
                let (x, y) = self.sample_dac(r, k);
                sx += x as f64;
                sy += y as f64;
            }
        }
        let n = (a * l as u64) as f64;
        (sx / n, sy / n)
    }

    /// The assembler for this plan's pixel stream.
    pub fn assembler(&self) -> ImageAssembler {
        ImageAssembler::with_runout(self.plan.width, self.plan.height, self.preroll_pixels, self.runout_pixels)
            .with_line_avg(self.plan.line_avg)
    }
}

/// The beam transform of SPEC section 12 on a raw 14.14 position (clamped like the hardware).
pub fn xf_apply(xf: &XfRegs, p: (u32, u32)) -> (u16, u16) {
    let qx = (p.0 as i64 - xf.centre.0 as i64) >> 11;
    let qy = (p.1 as i64 - xf.centre.1 as i64) >> 11;
    let u = xf.m[0] as i64 * qx + xf.m[1] as i64 * qy;
    let v = xf.m[2] as i64 * qx + xf.m[3] as i64 * qy;
    let x = (xf.offset.0 as i64 + (u >> 19)).clamp(0, 16383);
    let y = (xf.offset.1 as i64 + (v >> 19)).clamp(0, 16383);
    (x as u16, y as u16)
}

/// Builds the image from the core's pixel stream (see the module documentation).
#[derive(Clone, Debug)]
pub struct ImageAssembler {
    width: u32,
    height: u32,
    preroll: u32,
    runout: u32,
    line_avg: u32,
    image: Gray16,
    sums: Vec<u32>,
    counts: Vec<u8>,
    line: usize,
    last_index: Option<u16>,
    started: bool,
    received: u64,
    park: u64,
    stray: u64,
    last_seen: bool,
}

/// The assembled image and what was lost.
#[derive(Clone, Debug, PartialEq)]
pub struct AssembledImage {
    /// W x H, row j = image row j (increasing DAC y), column i = increasing position-space x.
    pub image: Gray16,
    /// Pixels of the plan's rows (run-in and run-out included) that never arrived: the PIXDROP count.
    pub pixdrop: u64,
    /// Image pixels (run-in excluded) of which no sub-row arrived; left 0 in `image`.
    pub missing: u64,
    /// Pixels that did not belong to the plan (unknown id order, index beyond the line); 0 in a clean run.
    pub stray: u64,
    /// Pixels of the plan that arrived (run-in included).
    pub received: u64,
}

impl ImageAssembler {
    /// An assembler for `width` x `height` images with `preroll` run-in pixels and no run-out per row.
    pub fn new(width: u32, height: u32, preroll: u32) -> ImageAssembler {
        ImageAssembler::with_runout(width, height, preroll, 0)
    }

    /// An assembler for `width` x `height` images with `preroll` run-in and `runout` run-out pixels per row
    /// (what [`PlannedImage::assembler`] builds).
    pub fn with_runout(width: u32, height: u32, preroll: u32, runout: u32) -> ImageAssembler {
        ImageAssembler {
            width,
            height,
            preroll,
            runout,
            line_avg: 1,
            image: Gray16::new(width, height),
            sums: vec![0; width as usize * height as usize],
            counts: vec![0; width as usize * height as usize],
            line: 0,
            last_index: None,
            started: false,
            received: 0,
            park: 0,
            stray: 0,
            last_seen: false,
        }
    }

    /// Line averaging: each image row is the mean of `l` scanned rows (1 ..= 64; what
    /// [`PlannedImage::assembler`] sets from the plan).
    pub fn with_line_avg(mut self, l: u32) -> ImageAssembler {
        self.line_avg = l.clamp(1, 64);
        self
    }

    fn scanned_rows(&self) -> usize {
        self.height as usize * self.line_avg as usize
    }

    /// Pixels the plan's rows emit: H L (P + W + Q).
    pub fn expected_pixels(&self) -> u64 {
        self.scanned_rows() as u64 * (self.width + self.preroll + self.runout) as u64
    }

    pub fn received(&self) -> u64 {
        self.received
    }

    /// The last pixel of the last row has arrived (a complete image unless pixels were dropped before it).
    pub fn done(&self) -> bool {
        self.last_seen
    }

    /// One pixel popped from the core.
    pub fn push(&mut self, p: Pixel) {
        if p.id == PARK_ID {
            self.park += 1;
            return;
        }
        let same = self.started && line_id(self.line) == p.id && self.last_index.is_none_or(|li| p.index > li);
        if !same {
            let base = if self.started { self.line + 1 } else { 0 };
            let k = (0..LINE_IDS).find(|&k| line_id(base + k) == p.id).expect("every id below 255 occurs");
            self.line = base + k;
            self.started = true;
            self.last_index = None;
        }
        let n = self.width + self.preroll + self.runout;
        if self.line >= self.scanned_rows() || p.index as u32 >= n {
            self.stray += 1;
            return;
        }
        self.last_index = Some(p.index);
        self.received += 1;
        if p.index as u32 >= self.preroll && (p.index as u32) < self.preroll + self.width {
            let i = (p.index as u32 - self.preroll) as usize;
            let j = self.line / self.line_avg as usize;
            let k = j * self.width as usize + i;
            self.sums[k] += p.value as u32;
            self.counts[k] += 1;
        }
        if self.line + 1 == self.scanned_rows() && p.index as u32 == n - 1 {
            self.last_seen = true;
        }
    }

    /// The image and the losses.
    pub fn finish(mut self) -> AssembledImage {
        let missing = self.counts.iter().filter(|c| **c == 0).count() as u64;
        // The mean of the sub-rows that arrived, rounded down like the core's pixel averaging.
        for (px, (s, c)) in self.image.iter_mut().zip(self.sums.iter().zip(&self.counts)) {
            *px = if *c == 0 { 0 } else { (*s / *c as u32) as u16 };
        }
        AssembledImage {
            pixdrop: self.expected_pixels().saturating_sub(self.received),
            missing,
            stray: self.stray,
            received: self.received,
            image: self.image,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn px(id: u8, index: u16, value: u16, last: bool) -> Pixel {
        Pixel { value, index, id, last }
    }

    #[test]
    fn geometry_of_an_unrotated_plan() {
        let plan = ImagePlan::new(DacRect::new(1000.0, 2000.0, 1640.0, 2320.0), 64, 32, 4);
        let p = plan.plan().unwrap();
        assert_eq!(p.lines.len(), 32);
        // pitch 10 codes, A = 4: 2.5 codes per sample; run-in ceil(48 / 4) = 12 pixels fits left of x0 = 1000.
        assert_eq!(p.preroll_pixels, 12);
        assert_eq!(p.incr_raw, (2.5 * 16384.0) as i64);
        let t = &p.lines[0];
        assert_eq!(p.runout_pixels, 4);
        assert_eq!(t.n, 80);
        assert_eq!(t.avg, 2); // log2(4)
        assert_eq!(t.mode, MODE_IMAGE);
        assert_eq!(t.x, ((1000.0 - 12.0 * 10.0) * 16384.0) as u32);
        // row j at y0 + (j + 3/8) p_y, p_y = 10
        assert_eq!(t.y, ((2000.0 + 0.375 * 10.0) * 16384.0) as u32);
        assert_eq!(p.lines[5].y, ((2000.0 + 5.375 * 10.0) * 16384.0) as u32);
        assert_eq!(p.lines[5].id, 5);
        // Pixel (0, 0) samples x = 1000, 1002.5, 1005, 1007.5 -> DAC 1000, 1002, 1005, 1007: mean 1003.5.
        assert_eq!(p.pixel_dac(0, 0), (1003.5, 2003.0));
        assert_eq!(p.raster_cycles(), 32 * (64 + 80 * 4));
        assert!(p.park.is_none() && p.transform_writes().is_none());
    }

    #[test]
    fn roi_at_the_corners_of_the_dac_range() {
        for roi in [
            DacRect::new(0.0, 0.0, 64.0, 64.0),
            DacRect::new(ROI_MAX - 64.0, 0.0, ROI_MAX, 64.0),
            DacRect::new(0.0, ROI_MAX - 64.0, 64.0, ROI_MAX),
            DacRect::new(ROI_MAX - 64.0, ROI_MAX - 64.0, ROI_MAX, ROI_MAX),
            DacRect::full(),
        ] {
            let p = ImagePlan::new(roi, 64, 64, 1).plan().unwrap_or_else(|e| panic!("{roi:?}: {e}"));
            let last = (p.preroll_pixels + 64) as u64 - 1; // the last image sample (A = 1)
            let (x, _) = p.sample_dac(63, last);
            // The last image sample is one sample step before x1 (within 2^-14 per sample of rounding down the
            // increment); the DAC shows its floor.
            let step = roi.width() / 64.0;
            let (lo, hi) = (roi.x1 - step - 1.0, roi.x1 - step);
            assert!(x as f64 >= lo && x as f64 <= hi, "{roi:?}: last sample at {x}, expected {lo} ..= {hi}");
        }
        // At x0 = 0 there is no room for a run-in; at x0 = 24 (pitch 1) 24 of the 48 fit; likewise the run-out
        // at the top of the range.
        let pq = |x0: f64, x1: f64| {
            let p = ImagePlan::new(DacRect::new(x0, 0.0, x1, 64.0), 64, 64, 1).plan().unwrap();
            (p.preroll_pixels, p.runout_pixels)
        };
        assert_eq!(pq(0.0, 64.0), (0, 16));
        assert_eq!(pq(24.0, 88.0), (24, 16));
        assert_eq!(pq(ROI_MAX - 64.0, ROI_MAX), (48, 0));
        assert_eq!(pq(ROI_MAX - 74.0, ROI_MAX - 10.0), (48, 10)); // the final step may land on the top code
    }

    #[test]
    fn bad_fields_are_named() {
        let ok = ImagePlan::new(DacRect::new(100.0, 100.0, 200.0, 200.0), 16, 16, 1);
        let err = |p: ImagePlan| p.plan().unwrap_err().to_string();
        assert!(err(ImagePlan { width: 0, ..ok.clone() }).contains("`width` = 0"));
        assert!(err(ImagePlan { width: 20000, ..ok.clone() }).contains("1 ..= 16384"));
        assert!(err(ImagePlan { height: 0, ..ok.clone() }).contains("`height`"));
        assert!(err(ImagePlan { avg: 3, ..ok.clone() }).contains("`avg` = 3"));
        assert!(err(ImagePlan { avg: 32768, ..ok.clone() }).contains("`avg`"));
        let e = err(ImagePlan { roi: DacRect::new(-1.0, 0.0, 10.0, 10.0), ..ok.clone() });
        assert!(e.contains("`roi.x0` = -1") && e.contains("16383.99993896"), "{e}");
        assert!(err(ImagePlan { roi: DacRect::new(0.0, 0.0, 16384.5, 10.0), ..ok.clone() }).contains("`roi.x1`"));
        assert!(err(ImagePlan { roi: DacRect::new(50.0, 0.0, 40.0, 10.0), ..ok.clone() }).contains("> roi.x0"));
        assert!(err(ImagePlan { roi: DacRect::new(0.0, 50.0, 40.0, 50.0), ..ok.clone() }).contains("`roi.y1`"));
        assert!(err(ImagePlan { rotation_rad: Some(f64::NAN), ..ok.clone() }).contains("`rotation_rad`"));
        assert!(err(ImagePlan { settle_cycles: 70000, ..ok.clone() }).contains("`settle_cycles`"));
        // A rotated full-range raster cannot map inside the DAC range.
        let e = err(ImagePlan { roi: DacRect::full(), rotation_rad: Some(0.3), ..ok.clone() });
        assert!(e.contains("beam transform"), "{e}");
    }

    #[test]
    fn rotated_plan_maps_about_the_roi_centre() {
        let theta = 0.5f64;
        let roi = DacRect::centred(8000.3, 9000.7, 640.0, 640.0);
        let plan = ImagePlan { rotation_rad: Some(theta), ..ImagePlan::new(roi, 64, 64, 1) };
        let p = plan.plan().unwrap();
        assert!(p.park.is_some() && p.transform_writes().is_some() && p.restore_writes().is_some());
        let (cx, cy) = roi.centre();
        let (s, c) = theta.sin_cos();
        for (i, j) in [(0, 0), (63, 0), (0, 63), (63, 63), (32, 32)] {
            let (dx, dy) = p.pixel_dac(i, j);
            // Unrotated position of the pixel centre (A = 1: the sample itself), rotated about the centre; the
            // DAC shows the floor, up to the transform's truncation (SPEC section 12: < 1.604 LSB).
            let (ux, uy) = {
                let r = p.sample_raw(j, (p.preroll_pixels + i) as u64);
                (r.0 as f64 / 16384.0, r.1 as f64 / 16384.0)
            };
            let ex = cx + c * (ux - cx) - s * (uy - cy);
            let ey = cy + s * (ux - cx) + c * (uy - cy);
            assert!((dx - ex).abs() < 1.7 && (dy - ey).abs() < 1.7, "({i}, {j}): {dx}, {dy} vs {ex}, {ey}");
        }
    }

    #[test]
    fn assembler_places_pixels_and_counts_losses() {
        let mut a = ImageAssembler::with_runout(3, 2, 1, 1);
        a.push(px(PARK_ID, 0, 9, true));
        for (i, v) in [(0u16, 1u16), (1, 10), (2, 11), (3, 12), (4, 13)] {
            a.push(px(0, i, v, i == 4));
        }
        // row 1: index 2 dropped
        a.push(px(1, 0, 5, false));
        a.push(px(1, 1, 20, false));
        a.push(px(1, 3, 22, false));
        assert!(!a.done());
        a.push(px(1, 4, 23, true));
        assert!(a.done());
        let r = a.finish();
        assert_eq!(r.pixdrop, 1);
        assert_eq!(r.missing, 1);
        assert_eq!(r.stray, 0);
        assert_eq!(r.image.as_raw(), &vec![10, 11, 12, 20, 0, 22]);
    }

    #[test]
    fn line_averaging_scans_sub_rows_and_averages_them() {
        let plan = ImagePlan { line_avg: 4, ..ImagePlan::new(DacRect::new(1000.0, 2000.0, 1640.0, 2320.0), 64, 32, 4) };
        let p = plan.plan().unwrap();
        assert_eq!(p.lines.len(), 128);
        assert_eq!(p.raster_cycles(), 128 * (64 + 80 * 4));
        // Image row 0: sub-rows at y0 + (3/8 + r/4 - 3/8) 10 = 2000, 2002.5, 2005, 2007.5; their floors average
        // to 2003.5, the same centre as x (A = 4).
        assert_eq!(p.pixel_dac(0, 0), (1003.5, 2003.5));
        assert_eq!(p.lines[5].id, 5);
        let mut a = ImageAssembler::with_runout(1, 2, 0, 0).with_line_avg(2);
        for (id, v) in [(0u8, 10u16), (1, 13), (2, 20)] {
            a.push(px(id, 0, v, true));
        }
        let r = a.finish();
        assert_eq!(r.image.as_raw(), &vec![11, 20]); // floor((10 + 13) / 2); row 1 has only one sub-row
        assert_eq!((r.pixdrop, r.missing), (1, 0));
        let e = ImagePlan { line_avg: 8, ..ImagePlan::new(DacRect::new(0.0, 0.0, 64.0, 64.0), 8, 8, 1) };
        assert!(e.plan().unwrap_err().to_string().contains("`line_avg` = 8"));
        let e = ImagePlan { line_avg: 0, ..plan };
        assert!(e.plan().unwrap_err().to_string().contains("1 ..= 64"));
    }

    #[test]
    fn assembler_skips_whole_lost_rows_by_id() {
        let mut a = ImageAssembler::new(2, 300, 0);
        a.push(px(0, 0, 1, false));
        a.push(px(0, 1, 2, true));
        // rows 1 ..= 3 lost, then row 4
        a.push(px(4, 0, 3, false));
        // rows 5 ..= 258 lost (254 rows), row 259 has id 259 mod 255 = 4 again
        a.push(px(4, 0, 7, false));
        let r = a.finish();
        assert_eq!(r.image.get_pixel(0, 4).0[0], 3);
        assert_eq!(r.image.get_pixel(0, 259).0[0], 7);
        assert_eq!(r.received, 4);
        assert_eq!(r.pixdrop, 600 - 4);
        // Too many rows: stray.
        let mut b = ImageAssembler::new(1, 1, 0);
        b.push(px(0, 0, 1, true));
        b.push(px(1, 0, 1, true));
        b.push(px(0, 5, 1, true));
        assert_eq!(b.finish().stray, 2);
    }
}
