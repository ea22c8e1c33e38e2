//! Specimen: background and patterns, their secondary-electron yield, and the yield blurred by the beam spot.
//!
//! # Coordinates
//! Specimen coordinates are nanometres in the SEM field frame: origin at the centre of the field of view (DAC code
//! 8192 in both axes), x along increasing DAC x, y along increasing DAC y. Each pattern has a [`Pose`]: its centre
//! (nm) and its angle (rad, counter-clockwise from +x to the pattern's local u axis).
//!
//! # Yield
//! "Yield" here is the number of *detected* secondary electrons per primary electron: the SE yield delta of the
//! surface times the collection efficiency of the Everhart-Thornley detector (about 0.3..0.6). The defaults are
//! order-of-magnitude assumptions chosen so that, with the paper's description, the FIB-milled column is bright
//! ("the secondary electrons can easily escape the central column"), the trench dark ("they get trapped in the
//! trench"), sloped walls brighter than flat surfaces (topographic edge contrast), and the background in between.
//!
//! # Beam spot and blurring
//! The spot is a circular 2D Gaussian of standard deviation sigma (nm). Every pattern is described by a yield
//! profile over the *signed distance* d from its outline (negative inside), and its blurred yield is that
//! profile convolved with the spot's line-spread function, which for a Gaussian spot is the 1D Gaussian of the
//! same sigma (the marginal of the 2D spot). This is exact for straight edges; for an outline of curvature radius
//! R it shifts the edge by about sigma^2/R (0.05 nm for the default ring with R = 500 nm and sigma = 5 nm). The
//! convolution is done once, at construction, with a precomputed kernel ([`SpotKernel`], weights summing to one)
//! on a fine grid (step min(0.5 nm, sigma/8)), each raw cell being the average of 8 sub-samples so that step
//! edges fall at their true sub-cell position. Per sample only the signed distance and one linearly interpolated
//! table look-up are computed.
//!
//! Several patterns may be present; where their (bounded) supports overlap, their yield contrasts against the
//! background add.

use crate::error::{check_range, check_yield, ConfigError};

/// Position (nm, field frame) and angle (rad) of a pattern.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose {
    /// Centre x (nm).
    pub x_nm: f64,
    /// Centre y (nm).
    pub y_nm: f64,
    /// Rotation (rad, counter-clockwise).
    pub angle_rad: f64,
}

impl Pose {
    /// A pose at (`x_nm`, `y_nm`) with angle `angle_rad`.
    pub fn new(x_nm: f64, y_nm: f64, angle_rad: f64) -> Self {
        Self { x_nm, y_nm, angle_rad }
    }
}

/// The cross-section of a FIB-milled column-in-trench pattern, shared by [`RingPattern`] and [`CrossPattern`].
///
/// Raw yield over the signed distance d from the column outline (d = 0 at the middle of the column's sidewall),
/// with T the trench width and w the wall width:
///
/// | region | d | yield |
/// |---|---|---|
/// | column top | d < -w/2 | `column_yield` |
/// | inner sidewall (sloped, bright edge) | -w/2 <= d < w/2 | `wall_yield` |
/// | trench floor (SEs trapped) | w/2 <= d < T - w/2 | `trench_yield` |
/// | outer trench wall | T - w/2 <= d < T + w/2 | `outer_wall_yield` |
/// | background | d >= T + w/2 | [`crate::SemConfig::background_yield`] |
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MilledProfile {
    /// Horizontal extent of each sloped sidewall (nm). Default 40 nm: a FIB-milled wall of a few hundred nm depth
    /// at the typical 80..85 degree sidewall angle (assumption).
    pub wall_width_nm: f64,
    /// Detected SE per primary on the column top. Default 0.45 (brighter than the background: the elevated
    /// column lets SEs escape, paper Section II-B).
    pub column_yield: f64,
    /// Detected SE per primary on the column's sloped sidewall. Default 1.2 (edge/slope contrast, roughly the
    /// secant law at ~70 degrees tilt, assumption).
    pub wall_yield: f64,
    /// Detected SE per primary on the trench floor. Default 0.08 (SEs trapped, paper Section II-B).
    pub trench_yield: f64,
    /// Detected SE per primary on the outer trench wall. Default 0.30 (a sloped wall facing into the trench:
    /// brighter than the floor, partly trapped, assumption).
    pub outer_wall_yield: f64,
}

impl Default for MilledProfile {
    fn default() -> Self {
        Self { wall_width_nm: 40.0, column_yield: 0.45, wall_yield: 1.2, trench_yield: 0.08, outer_wall_yield: 0.30 }
    }
}

impl MilledProfile {
    fn raw(&self, d: f64, trench_width: f64, background: f64) -> f64 {
        let h = 0.5 * self.wall_width_nm;
        if d < -h {
            self.column_yield
        } else if d < h {
            self.wall_yield
        } else if d < trench_width - h {
            self.trench_yield
        } else if d < trench_width + h {
            self.outer_wall_yield
        } else {
            background
        }
    }

    fn validate(&self, prefix: &str, trench_width: f64, inner_half_width: f64) -> Result<(), ConfigError> {
        let w = self.wall_width_nm;
        let limit = trench_width.min(2.0 * inner_half_width);
        if !(w.is_finite() && (0.0..limit).contains(&w)) {
            return Err(ConfigError::new(
                format!("{prefix}.wall_width_nm"),
                w,
                format!("0 ..< {limit} nm (below the trench width and the column width)"),
            ));
        }
        for (name, v) in [
            ("column_yield", self.column_yield),
            ("wall_yield", self.wall_yield),
            ("trench_yield", self.trench_yield),
            ("outer_wall_yield", self.outer_wall_yield),
        ] {
            check_yield(&format!("{prefix}.{name}"), v)?;
        }
        Ok(())
    }
}

/// The rotationally invariant FIB-milled ring pattern of the paper's Fig. 6a: a bright circular column inside a
/// dark annular trench. Diameters are measured at the middle of the sloped walls.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RingPattern {
    /// Outer diameter of the trench (nm). Default 2000 nm: the paper's 2 um patterns (Fig. 6, Section II-B).
    pub outer_diameter_nm: f64,
    /// Diameter of the inner column (nm). Default 1000 nm (assumption: half the outer size, so that a line scan
    /// shows bright column and dark trench of equal extent).
    pub column_diameter_nm: f64,
    /// Cross-section (wall width and yields).
    pub profile: MilledProfile,
}

impl Default for RingPattern {
    fn default() -> Self {
        Self { outer_diameter_nm: 2000.0, column_diameter_nm: 1000.0, profile: MilledProfile::default() }
    }
}

/// An irregular particle like the paper's Fig. 3: about 2 um, almost circular, with a shape deviation on one side.
///
/// **Which side (the default, [`ParticlePattern::fig4`]).** The paper's Fig. 4 (Section II-A) has the error
/// below 50 nm for scan offsets within +-0.6 um, growing "for y < -0.1 um, virtually independent of the
/// x-offset". The x estimate comes from the horizontal line, the y estimate from the vertical one; an error that
/// depends on the y offset and not on the x offset is therefore one that a horizontal line picks up once it runs
/// below y = -0.1 um, whatever its x offset, while no vertical line within +-0.6 um does. A bulge on the lower
/// *side* does that: centred at -155 degrees (lower left) with a 25 degree half-width, it spans the outline from
/// -130 to -180 degrees, i.e. y = -0.77 .. 0 um at x = -0.64 .. -1.0 um: horizontal lines at y < -0.1 um cross
/// it (their left crossing moves out, the CoG moves left; the more, the lower the line inside +-0.6 um),
/// while no vertical line at |x| <= 0.6 um does (at x = -0.6 um it meets the outline at -127 degrees, 3 degrees
/// outside the bulge). Its height, 35 nm, keeps the largest systematic error inside +-0.6 um (the bottom row,
/// y = -0.6 um: 29-34 nm of thresholded-CoG error on the `et` detector, 300 pairs per offset) far enough under
/// the paper's 50 nm that the map's own noise (a standard error of 8 nm per point by default) does not lift it
/// over, with the error growth below y = -0.1 um (the height of the shape deviation in Fig. 3a is not readable in the
/// paper's scan). Issue 11 suggested 45 nm at -155 degrees, 25 degrees wide, from the ideal detector's CoG; on
/// `et` (threshold fraction 0.35) 45 nm gives 38-46 nm on the bottom row, 50 nm at -150 degrees with 30 degrees
/// half-width 39-50 nm (it also reached the vertical lines at x = -0.6 um, whose bottom crossing at -127 degrees
/// lay inside it).
/// [`ParticlePattern::bulge_down`] is the earlier default (200 nm straight down), which every vertical line near
/// x = 0 sees, so its map is the paper's turned by 90 degrees.
///
/// Outline radius R(theta) = R0 + A * q^2, q = max(0, (cos(theta - theta_d) - cos(w)) / (1 - cos(w))): a smooth
/// bulge of height A centred on direction theta_d, vanishing at |theta - theta_d| = w. Inside, the particle is a
/// dome whose yield follows the secant law of SE emission: yield(r) = `yield_centre` / cos(tilt) with
/// cos(tilt) = sqrt(1 - (r/R0)^2) at distance r from the centre (r = R0 - depth below the outline), capped at
/// `max_edge_gain`: a bright rim fading towards the centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticlePattern {
    /// Nominal diameter 2 R0 (nm). Default 2000 nm (paper Fig. 3: "about 2 um in diameter").
    pub diameter_nm: f64,
    /// Height A of the shape deviation (nm, outwards > 0, inwards < 0). Default 35 nm (see above).
    pub deviation_nm: f64,
    /// Direction theta_d of the deviation in the pattern frame (rad). Default -155 degrees (lower left).
    pub deviation_direction_rad: f64,
    /// Angular half-width w of the deviation (rad), in (0, pi). Default 25 degrees.
    pub deviation_half_width_rad: f64,
    /// Detected SE per primary at the particle's centre (flat top). Default 0.45 (assumption: like the ring's
    /// column top).
    pub yield_centre: f64,
    /// Cap of the secant-law gain at the rim (>= 1). Default 2.7 (reached at 68 degrees tilt, the outer 70 nm of
    /// the rim; assumption, keeps the rim's yield 1.2 like the ring's walls so the default contrast does not
    /// clip).
    pub max_edge_gain: f64,
}

impl Default for ParticlePattern {
    fn default() -> Self {
        Self::fig4()
    }
}

impl ParticlePattern {
    /// The default: the shape the paper's Fig. 4 implies, a 35 nm bulge at -155 degrees, 25 degrees half-width
    /// (see the type's documentation).
    pub fn fig4() -> Self {
        Self {
            diameter_nm: 2000.0,
            deviation_nm: 35.0,
            deviation_direction_rad: (-155f64).to_radians(),
            deviation_half_width_rad: 25f64.to_radians(),
            yield_centre: 0.45,
            max_edge_gain: 2.7,
        }
    }

    /// The earlier default: a 200 nm bulge straight down (-90 degrees), 40 degrees (0.7 rad) half-width.
    pub fn bulge_down() -> Self {
        Self {
            deviation_nm: 200.0,
            deviation_direction_rad: -std::f64::consts::FRAC_PI_2,
            deviation_half_width_rad: 0.7,
            ..Self::fig4()
        }
    }

    /// The particle of `name`: `fig4` (the default) or `bulge-down` (the earlier default).
    pub fn by_name(name: &str) -> Result<Self, String> {
        match name {
            "fig4" => Ok(Self::fig4()),
            "bulge-down" => Ok(Self::bulge_down()),
            _ => Err(format!("unknown particle `{name}`: allowed fig4, bulge-down")),
        }
    }
}

/// The rotation-detecting pattern (paper Fig. 6b, scanned along a continuous square): a cross-shaped (plus sign)
/// FIB-milled column in a trench that follows its outline at constant width.
///
/// Geometry in the pattern frame (u, v): two bright arms of width `arm_width_nm`, one along u and one along v,
/// each `arm_length_nm` tip to tip, crossing at the centre; a trench of width `trench_width_nm` around the whole
/// cross (the outline dilated by the trench width); the same [`MilledProfile`] cross-section as the ring.
///
/// How a square scan measures x, y and angle: scan the four edges of a square of half-side a centred on the
/// estimated centre (w/2 + trench < a < L/2, e.g. a = 600 nm with the defaults, so each edge crosses one arm's
/// bright core and the corners lie on background). For a cross at (x, y) rotated by phi, the top edge (at y + a)
/// crosses the v-arm at x_top = x - a tan(phi), the bottom edge (y - a) at x_bottom = x + a tan(phi), the right
/// edge (x + a) crosses the u-arm at y_right = y + a tan(phi) and the left edge at y_left = y - a tan(phi).
/// Hence x = (x_top + x_bottom)/2, y = (y_left + y_right)/2 (the two horizontal scans give x, the vertical ones
/// y, paper Section II-B) and tan(phi) = (x_bottom - x_top)/(2a) = (y_right - y_left)/(2a) (their differences give
/// the rotation); the square is then rotated by phi to follow. Each CoG is the arm's centre line, so the result
/// does not depend on the arm profile as long as it is symmetric.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossPattern {
    /// Length of each arm, tip to tip (nm). Default 2000 nm (the paper's 2 um pattern size).
    pub arm_length_nm: f64,
    /// Width of each arm (nm). Default 400 nm (assumption: a clear bright core on each square edge).
    pub arm_width_nm: f64,
    /// Width of the trench around the cross (nm). Default 300 nm (assumption).
    pub trench_width_nm: f64,
    /// Cross-section (wall width and yields).
    pub profile: MilledProfile,
}

impl Default for CrossPattern {
    fn default() -> Self {
        Self { arm_length_nm: 2000.0, arm_width_nm: 400.0, trench_width_nm: 300.0, profile: MilledProfile::default() }
    }
}

/// One kind of pattern with its geometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PatternSpec {
    /// FIB-milled ring (rotationally invariant).
    Ring(RingPattern),
    /// Irregular particle with a shape deviation.
    Particle(ParticlePattern),
    /// Cross-shaped rotation-detecting pattern.
    Cross(CrossPattern),
}

impl PatternSpec {
    /// Checks the geometry and yields; `prefix` names the pattern in errors (e.g. `patterns[0]`).
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        match self {
            PatternSpec::Ring(r) => {
                let p = format!("{prefix}.ring");
                check_range(&format!("{p}.outer_diameter_nm"), r.outer_diameter_nm, 1.0, 1e6, "nm")?;
                if !(r.column_diameter_nm > 0.0 && r.column_diameter_nm < r.outer_diameter_nm) {
                    return Err(ConfigError::new(
                        format!("{p}.column_diameter_nm"),
                        r.column_diameter_nm,
                        format!("0 <.. < outer_diameter_nm = {} nm", r.outer_diameter_nm),
                    ));
                }
                let t = 0.5 * (r.outer_diameter_nm - r.column_diameter_nm);
                r.profile.validate(&format!("{p}.profile"), t, 0.5 * r.column_diameter_nm)
            }
            PatternSpec::Particle(q) => {
                let p = format!("{prefix}.particle");
                check_range(&format!("{p}.diameter_nm"), q.diameter_nm, 1.0, 1e6, "nm")?;
                let r0 = 0.5 * q.diameter_nm;
                check_range(&format!("{p}.deviation_nm"), q.deviation_nm, -0.5 * r0, r0, "nm (-R0/2 ..= R0)")?;
                check_range(&format!("{p}.deviation_direction_rad"), q.deviation_direction_rad, -1e3, 1e3, "rad")?;
                let w = q.deviation_half_width_rad;
                if !(w > 0.0 && w < std::f64::consts::PI) {
                    return Err(ConfigError::new(format!("{p}.deviation_half_width_rad"), w, "0 <..< pi rad".into()));
                }
                check_yield(&format!("{p}.yield_centre"), q.yield_centre)?;
                check_range(&format!("{p}.max_edge_gain"), q.max_edge_gain, 1.0, 100.0, "(dimensionless)")
            }
            PatternSpec::Cross(c) => {
                let p = format!("{prefix}.cross");
                check_range(&format!("{p}.arm_length_nm"), c.arm_length_nm, 1.0, 1e6, "nm")?;
                if !(c.arm_width_nm > 0.0 && c.arm_width_nm < c.arm_length_nm) {
                    return Err(ConfigError::new(
                        format!("{p}.arm_width_nm"),
                        c.arm_width_nm,
                        format!("0 <..< arm_length_nm = {} nm", c.arm_length_nm),
                    ));
                }
                check_range(&format!("{p}.trench_width_nm"), c.trench_width_nm, 1e-3, 1e6, "nm")?;
                c.profile.validate(&format!("{p}.profile"), c.trench_width_nm, 0.5 * c.arm_width_nm)
            }
        }
    }
}

/// A pattern with its initial pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacedPattern {
    /// Kind and geometry.
    pub spec: PatternSpec,
    /// Initial position and angle.
    pub pose: Pose,
}

/// The beam spot's line-spread function sampled on a grid: weights w_j, j = -J..=J, at offsets j * step,
/// proportional to exp(-(j step)^2 / (2 sigma^2)), truncated at 6 sigma and normalised to sum exactly one.
#[derive(Clone, Debug)]
pub struct SpotKernel {
    sigma_nm: f64,
    step_nm: f64,
    weights: Vec<f64>,
    raw_integral: f64,
}

impl SpotKernel {
    /// The kernel for spot sigma `sigma_nm` on grid step `step_nm` (both > 0).
    pub fn new(sigma_nm: f64, step_nm: f64) -> Self {
        let j_max = (6.0 * sigma_nm / step_nm).ceil() as i64;
        let norm = 1.0 / (sigma_nm * (2.0 * std::f64::consts::PI).sqrt());
        let mut weights: Vec<f64> = (-j_max..=j_max)
            .map(|j| {
                let x = j as f64 * step_nm / sigma_nm;
                (-0.5 * x * x).exp()
            })
            .collect();
        let sum: f64 = weights.iter().sum();
        let raw_integral = sum * norm * step_nm;
        for w in &mut weights {
            *w /= sum;
        }
        Self { sigma_nm, step_nm, weights, raw_integral }
    }

    /// The table grid step used for spot `sigma_nm`: min(0.5 nm, sigma/8).
    pub fn default_step(sigma_nm: f64) -> f64 {
        (sigma_nm / 8.0).min(0.5)
    }

    /// Spot standard deviation (nm).
    pub fn sigma_nm(&self) -> f64 {
        self.sigma_nm
    }

    /// Grid step (nm).
    pub fn step_nm(&self) -> f64 {
        self.step_nm
    }

    /// The normalised weights (sum one), index 0 at offset -J step.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Riemann sum of the analytic (unit-integral) Gaussian density over the grid before normalisation: how
    /// well the truncated, sampled kernel represents the continuous spot (1 up to ~1e-9).
    pub fn raw_integral(&self) -> f64 {
        self.raw_integral
    }

    /// The kernel's variance in nm^2 (sigma^2 up to the discretisation).
    pub fn variance_nm2(&self) -> f64 {
        let j_max = (self.weights.len() / 2) as f64;
        self.weights
            .iter()
            .enumerate()
            .map(|(i, w)| {
                let x = (i as f64 - j_max) * self.step_nm;
                w * x * x
            })
            .sum()
    }

    /// Blurs `raw` (a function of the signed distance) on [lo, hi] and tabulates it.
    pub(crate) fn blur(&self, raw: &dyn Fn(f64) -> f64, lo: f64, hi: f64, subtract: f64) -> ProfileTable {
        let step = self.step_nm;
        let n = ((hi - lo) / step).ceil() as usize + 2;
        let j_max = self.weights.len() / 2;
        // Cell averages of the raw profile for cells -J .. n+J, 8 sub-samples per cell.
        const SUB: usize = 8;
        let cells: Vec<f64> = (0..n + 2 * j_max)
            .map(|m| {
                let centre = lo + (m as f64 - j_max as f64) * step;
                let mut acc = 0.0;
                for s in 0..SUB {
                    acc += raw(centre + ((s as f64 + 0.5) / SUB as f64 - 0.5) * step);
                }
                acc / SUB as f64
            })
            .collect();
        let values: Vec<f32> = (0..n)
            .map(|i| {
                // value at lo + i step = sum_j w_j raw(lo + i step - j step): cells i + j_max - j
                let mut acc = 0.0;
                for (k, w) in self.weights.iter().enumerate() {
                    acc += w * cells[i + 2 * j_max - k];
                }
                (acc - subtract) as f32
            })
            .collect();
        ProfileTable { d0: lo, inv_step: 1.0 / step, last: (n - 2) as f64, values }
    }
}

/// A blurred yield profile over the signed distance, minus the background, with linear interpolation.
#[derive(Clone, Debug)]
pub(crate) struct ProfileTable {
    d0: f64,
    inv_step: f64,
    last: f64,
    values: Vec<f32>,
}

impl ProfileTable {
    #[inline(always)]
    pub(crate) fn lookup(&self, d: f64) -> f64 {
        // max then min (not clamp): a NaN d gives 0, not NaN.
        let t = ((d - self.d0) * self.inv_step).max(0.0).min(self.last);
        // SAFETY: 0 <= t <= last < 2^31 (the tables are far shorter), in u32's range; not NaN (max above).
        let i = unsafe { t.to_int_unchecked::<u32>() } as usize;
        let f = t - i as f64;
        // i + 1 <= last + 1 < len
        let v0 = self.values[i] as f64;
        let v1 = self.values[i + 1] as f64;
        v0 + f * (v1 - v0)
    }
}

impl ProfileTable {
    /// The same profile as a table over r^2 (step `s2`, from 0 to `r2_max`), for a ring of column radius `rc`
    /// (d = r - rc), values linearly interpolated from this table.
    fn resample_r2(&self, rc: f64, s2: f64, r2_max: f64) -> ProfileTable {
        let n = (r2_max / s2).ceil() as usize + 2;
        let values = (0..n).map(|k| self.lookup((k as f64 * s2).sqrt() - rc) as f32).collect();
        ProfileTable { d0: 0.0, inv_step: 1.0 / s2, last: (n - 2) as f64, values }
    }
}

#[derive(Clone, Debug)]
pub(crate) enum Shape {
    /// Ring whose table is indexed by r^2 (no square root).
    RingR2,
    Ring {
        rc: f64,
    },
    Particle {
        r0: f64,
        amp: f64,
        dir_u: f64,
        dir_v: f64,
        cos_w: f64,
        inv_one_minus_cos_w: f64,
    },
    Cross {
        half_len: f64,
        half_w: f64,
    },
}

/// A pattern ready for per-sample evaluation.
#[derive(Clone, Debug)]
pub(crate) struct PatternRt {
    pub(crate) spec: PatternSpec,
    pub(crate) pose: Pose,
    cos: f64,
    sin: f64,
    bound2: f64,
    shape: Shape,
    table: ProfileTable,
}

pub(crate) fn box_sdf(u: f64, v: f64, hx: f64, hy: f64) -> f64 {
    let qx = u.abs() - hx;
    let qy = v.abs() - hy;
    let ox = qx.max(0.0);
    let oy = qy.max(0.0);
    (ox * ox + oy * oy).sqrt() + qx.max(qy).min(0.0)
}

impl PatternRt {
    pub(crate) fn new(spec: PatternSpec, pose: Pose, kernel: &SpotKernel, background: f64) -> Self {
        let margin = 8.0 * kernel.sigma_nm() + 2.0;
        let (shape, table, bound) = match spec {
            PatternSpec::Ring(r) => {
                let rc = 0.5 * r.column_diameter_nm;
                let t = 0.5 * (r.outer_diameter_nm - r.column_diameter_nm);
                let prof = r.profile;
                let hi = t + 0.5 * prof.wall_width_nm + margin;
                let table = kernel.blur(&|d| prof.raw(d, t, background), -rc - margin, hi, background);
                let bound = rc + hi;
                // Inside r_lo the blurred profile is flat (column top), so a table over r^2 with step
                // 2 r_lo * step has a radial resolution of at most one d-table step wherever the profile has
                // structure, and saves the square root per sample.
                let r_lo = rc - margin;
                if r_lo >= 50.0 {
                    let s2 = 2.0 * r_lo * kernel.step_nm();
                    (Shape::RingR2, table.resample_r2(rc, s2, bound * bound), bound)
                } else {
                    (Shape::Ring { rc }, table, bound)
                }
            }
            PatternSpec::Particle(q) => {
                let r0 = 0.5 * q.diameter_nm;
                let amp = q.deviation_nm;
                let rmax = r0 + amp.max(0.0);
                let (yc, gmax) = (q.yield_centre, q.max_edge_gain);
                let raw = move |d: f64| {
                    if d >= 0.0 {
                        background
                    } else {
                        let r = (r0 + d).max(0.0) / r0; // normalised radius on the nominal dome
                        let cos_tilt = (1.0 - r * r).max(0.0).sqrt();
                        let gain = if cos_tilt * gmax > 1.0 { 1.0 / cos_tilt } else { gmax };
                        yc * gain
                    }
                };
                let table = kernel.blur(&raw, -rmax - margin, margin, background);
                let w = q.deviation_half_width_rad;
                let cos_w = w.cos();
                let shape = Shape::Particle {
                    r0,
                    amp,
                    dir_u: q.deviation_direction_rad.cos(),
                    dir_v: q.deviation_direction_rad.sin(),
                    cos_w,
                    inv_one_minus_cos_w: 1.0 / (1.0 - cos_w),
                };
                (shape, table, rmax + margin)
            }
            PatternSpec::Cross(c) => {
                let half_len = 0.5 * c.arm_length_nm;
                let half_w = 0.5 * c.arm_width_nm;
                let prof = c.profile;
                let t = c.trench_width_nm;
                let hi = t + 0.5 * prof.wall_width_nm + margin;
                let table = kernel.blur(&|d| prof.raw(d, t, background), -half_w - margin, hi, background);
                let bound = (half_len * half_len + half_w * half_w).sqrt() + hi;
                (Shape::Cross { half_len, half_w }, table, bound)
            }
        };
        let mut p = Self { spec, pose, cos: 1.0, sin: 0.0, bound2: bound * bound, shape, table };
        p.set_pose(pose);
        p
    }

    /// Radius of the pattern's support about its centre (nm): outside it the contrast is 0.
    pub(crate) fn bound(&self) -> f64 {
        self.bound2.sqrt()
    }

    pub(crate) fn set_pose(&mut self, pose: Pose) {
        self.pose = pose;
        self.cos = pose.angle_rad.cos();
        self.sin = pose.angle_rad.sin();
    }

    /// Blurred yield minus background at specimen point (x, y) (nm).
    #[inline(always)]
    pub(crate) fn contrast_at(&self, x: f64, y: f64) -> f64 {
        let dx = x - self.pose.x_nm;
        let dy = y - self.pose.y_nm;
        let r2 = dx * dx + dy * dy;
        if r2 >= self.bound2 {
            return 0.0;
        }
        let d = match self.shape {
            Shape::RingR2 => return self.table.lookup(r2),
            Shape::Ring { rc } => r2.sqrt() - rc,
            Shape::Particle { r0, amp, dir_u, dir_v, cos_w, inv_one_minus_cos_w } => {
                let r = r2.sqrt();
                if r < 1e-9 {
                    -r0
                } else {
                    let u = dx * self.cos + dy * self.sin;
                    let v = -dx * self.sin + dy * self.cos;
                    let cos_delta = (u * dir_u + v * dir_v) / r;
                    let q = ((cos_delta - cos_w) * inv_one_minus_cos_w).max(0.0);
                    r - (r0 + amp * q * q)
                }
            }
            Shape::Cross { half_len, half_w } => {
                let u = dx * self.cos + dy * self.sin;
                let v = -dx * self.sin + dy * self.cos;
                box_sdf(u, v, half_len, half_w).min(box_sdf(u, v, half_w, half_len))
            }
        };
        self.table.lookup(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_integrates_to_one() {
        for &sigma in &[0.1, 1.0, 3.0, 5.0, 8.0, 50.0] {
            let k = SpotKernel::new(sigma, SpotKernel::default_step(sigma));
            let sum: f64 = k.weights().iter().sum();
            assert!((sum - 1.0).abs() < 1e-12, "sigma {sigma}: sum {sum}");
            // The sampled, truncated Gaussian represents the unit-integral spot.
            assert!((k.raw_integral() - 1.0).abs() < 1e-8, "sigma {sigma}: integral {}", k.raw_integral());
            // And has the spot's width.
            let var = k.variance_nm2();
            assert!((var / (sigma * sigma) - 1.0).abs() < 1e-6, "sigma {sigma}: var {var}");
        }
    }

    #[test]
    fn blurred_step_is_erf() {
        // A unit step at d = 0.13 nm blurred by sigma = 5 nm: 0.5 at the edge, 10-90 % width 2.563 sigma.
        let sigma = 5.0;
        let k = SpotKernel::new(sigma, SpotKernel::default_step(sigma));
        let e = 0.13;
        let t = k.blur(&|d| if d < e { 1.0 } else { 0.0 }, -100.0, 100.0, 0.0);
        assert!((t.lookup(e) - 0.5).abs() < 2e-3, "{}", t.lookup(e));
        assert!((t.lookup(-100.0) - 1.0).abs() < 1e-9);
        assert!(t.lookup(100.0).abs() < 1e-9);
        // Phi(-1.2816) = 0.1
        let d90 = e - 1.2816 * sigma;
        let d10 = e + 1.2816 * sigma;
        assert!((t.lookup(d90) - 0.9).abs() < 2e-3, "{}", t.lookup(d90));
        assert!((t.lookup(d10) - 0.1).abs() < 2e-3, "{}", t.lookup(d10));
    }

    #[test]
    fn box_sdf_values() {
        assert_eq!(box_sdf(0.0, 0.0, 2.0, 1.0), -1.0);
        assert_eq!(box_sdf(3.0, 0.0, 2.0, 1.0), 1.0);
        assert!((box_sdf(5.0, 5.0, 2.0, 1.0) - 5.0).abs() < 1e-12);
    }
}
