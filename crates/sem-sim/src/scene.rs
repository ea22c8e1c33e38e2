//! The work cell: a stage-sized scene with the robot's tool (a microgripper carrying FIB-milled rings), the 2 um
//! particle, clutter on the substrate (other particles, look-alike distractors, texture), for image-based
//! initialisation (paper Section III-C: template matching directly on the object or indirectly on the tool).
//!
//! # Frames and units
//! All positions are **stage coordinates** in nm: origin at the centre of the working range, x and y along
//! increasing DAC x and y (the frame of [`crate::Sem::dac_to_stage_nm`]). With the view centre at the origin
//! (the default) the stage frame is the SEM field frame of the existing experiments. Angles are radians,
//! counter-clockwise from +x.
//!
//! # The tool ([`ToolSpec`], default [`ToolSpec::microgripper`])
//! In its own frame (u, v), reference point at the origin (the midpoint between the jaw roots, the gripper's
//! tool centre line), angle 0 = jaws pointing along +x:
//!
//! ```text
//!            v
//!   +--------------------+            body: u in [-L_b, 0], |v| <= W_b/2          (50 x 40 um)
//!   |                    |=========== upper jaw: u in [-10 um, L_j], v in [g/2, g/2 + w_j]   (50 x 8 um)
//!   |        body        +  o   ----> u   (o: the reference point)
//!   |                    |=========== lower jaw: mirror image                      (gap g = 10 um)
//!   +--------------------+
//! ```
//!
//! The jaws reach 10 um into the body so that the outline's signed distance (the minimum of the boxes' signed
//! distances) has no seam inside the body. Yield over the signed distance d to the outline (negative inside):
//! `top_yield` on the flat top, `rim_yield` on the sidewall within `rim_width_nm` of the edge (topographic edge
//! contrast of a tens-of-um-thick gripper seen from above), and the tool **occludes** the substrate under it:
//! yield = T(d) + (1 - M(d)) * substrate, T the spot-blurred tool profile and M the blurred inside-indicator.
//! Rings ([`RingPattern`]) are milled into the top at `rings_nm` (tool frame); their profile is blurred against
//! the tool top, so a ring on the tool shows the same absolute yields as a ring on the substrate.
//!
//! Default ring offsets: (35 um, +9 um) and (35 um, -9 um), the middle of each jaw 15 um before its tip (the
//! paper's Fig. 5 has the patterns milled on the gripper; the exact place is our choice: the jaw is 8 um wide, so
//! a 3.6 um line scan through a ring, plus the +-0.6 um capture range, stays 1.1 um inside the jaw's rim).
//!
//! # Clutter ([`SceneConfig`])
//! * the 2 um particle ([`ParticlePattern::bulge_down`], default orientation: bulge towards -y), at
//!   `particle_pose` (default (120, 80) um);
//! * distractors ([`Distractor`]): by default a ring-like FIB pattern on the substrate (outer 2.4 um, column
//!   1.2 um: a ring matcher that ignores scale or context can lock on it) at (-250, 250) um, and a gripper-like
//!   decoy (the tool's body with only its upper jaw, no rings) at (300, -300) um turned by 1 rad;
//! * `clutter_count` (default 60) further particles, seeded (`clutter_seed`), diameters uniform in
//!   `clutter_diameter_nm` (0.5 .. 4 um), shape deviations uniform in -0.1 .. 0.3 R0 in a random direction,
//!   random orientation, uniform over the working range minus 20 um, at least `clutter_keepout_nm` (30 um) from
//!   the particle and from every distractor;
//! * texture: value noise on a `texture_cell_nm` (3 um) lattice, hash of (i, j, `texture_seed`) per node,
//!   smooth-step interpolated, amplitude +-`texture_amplitude` (0.02 SE/primary, 7 % of the background yield:
//!   grain and contamination of a real substrate, low next to the ring's 0.37 column-to-trench contrast). It lies
//!   on everything but the tool (which occludes it).
//!
//! All yields are assumptions in the spirit of [`crate::specimen`] (detected SE per primary electron).
//!
//! # Cost per sample
//! Static objects are binned once in a uniform grid of `GRID_CELL_NM` (20 um) cells over the working range plus
//! 50 um; a sample looks up its cell and evaluates only the objects whose bounding circles touch it (usually none
//! or one). The tool is checked against its bounding circle (one compare). The texture costs four hashes. Outside
//! the grid only the tool and the texture are evaluated.

use crate::error::{check_range, check_yield, in_range, ConfigError};
use crate::rng::{RngCore, SeedableRng, Xoshiro256pp};
use crate::specimen::{ParticlePattern, PatternRt, PatternSpec, Pose, ProfileTable, RingPattern, SpotKernel};

/// Size of the static-object grid's cells (nm).
pub const GRID_CELL_NM: f64 = 20_000.0;
/// How far the grid reaches beyond the working range on each side (nm).
pub const GRID_MARGIN_NM: f64 = 50_000.0;
/// How far the jaws reach into the body (nm), so that the union's signed distance has no seam.
pub const JAW_OVERLAP_NM: f64 = 10_000.0;

/// A microgripper-like tool: a rectangular body and two parallel jaws, with rings milled on the jaws.
#[derive(Clone, Debug, PartialEq)]
pub struct ToolSpec {
    /// Body length L_b along u (nm). Default 50 000 (assumption: a tens-of-um microgripper, paper Fig. 5).
    pub body_length_nm: f64,
    /// Body width W_b along v (nm). Default 40 000.
    pub body_width_nm: f64,
    /// Jaw length L_j from the reference point to the tip (nm). Default 50 000.
    pub jaw_length_nm: f64,
    /// Width w_j of each jaw (nm). Default 8 000.
    pub jaw_width_nm: f64,
    /// Gap g between the jaws (nm). Default 10 000.
    pub jaw_gap_nm: f64,
    /// Whether the lower jaw exists (false: the gripper-like decoy with one jaw). Default true.
    pub lower_jaw: bool,
    /// Detected SE per primary on the tool's flat top. Default 0.40 (assumption: a metal-coated or Si tool,
    /// slightly brighter than the 0.30 substrate).
    pub top_yield: f64,
    /// Width of the bright rim inside the outline (nm). Default 1000 (sidewall of a ~20 um thick gripper seen
    /// from above, assumption).
    pub rim_width_nm: f64,
    /// Detected SE per primary on the sidewall rim. Default 0.90 (edge contrast of a thick tool, assumption).
    pub rim_yield: f64,
    /// Ring patterns milled on the top: offsets from the reference point in the tool frame (nm).
    /// Default (35 000, +9 000) and (35 000, -9 000).
    pub rings_nm: Vec<(f64, f64)>,
    /// Geometry of the milled rings. Default [`RingPattern::default`] (2 um, as tracked by the experiments).
    pub ring: RingPattern,
}

impl Default for ToolSpec {
    fn default() -> Self {
        Self::microgripper()
    }
}

impl ToolSpec {
    /// The default two-jaw microgripper with two rings (see the field docs for each value).
    pub fn microgripper() -> Self {
        Self {
            body_length_nm: 50_000.0,
            body_width_nm: 40_000.0,
            jaw_length_nm: 50_000.0,
            jaw_width_nm: 8_000.0,
            jaw_gap_nm: 10_000.0,
            lower_jaw: true,
            top_yield: 0.40,
            rim_width_nm: 1_000.0,
            rim_yield: 0.90,
            rings_nm: vec![(35_000.0, 9_000.0), (35_000.0, -9_000.0)],
            ring: RingPattern::default(),
        }
    }

    /// The gripper-like decoy: the same body and upper jaw, no lower jaw, no rings.
    pub fn decoy() -> Self {
        Self { lower_jaw: false, rings_nm: Vec::new(), ..Self::microgripper() }
    }

    /// The outline as boxes (centre u, centre v, half length, half width) in the tool frame.
    pub fn boxes(&self) -> Vec<[f64; 4]> {
        let mut b = vec![[-0.5 * self.body_length_nm, 0.0, 0.5 * self.body_length_nm, 0.5 * self.body_width_nm]];
        let overlap = JAW_OVERLAP_NM.min(self.body_length_nm);
        let jl = 0.5 * (self.jaw_length_nm + overlap);
        let ju = 0.5 * (self.jaw_length_nm - overlap);
        let jv = 0.5 * (self.jaw_gap_nm + self.jaw_width_nm);
        b.push([ju, jv, jl, 0.5 * self.jaw_width_nm]);
        if self.lower_jaw {
            b.push([ju, -jv, jl, 0.5 * self.jaw_width_nm]);
        }
        b
    }

    /// Radius of a circle about the reference point that holds the whole outline (nm).
    pub fn extent_nm(&self) -> f64 {
        self.boxes().iter().map(|b| (b[0].abs() + b[2]).hypot(b[1].abs() + b[3])).fold(0.0, f64::max)
    }

    fn validate(&self, p: &str) -> Result<(), ConfigError> {
        check_range(&format!("{p}.body_length_nm"), self.body_length_nm, 1000.0, 500_000.0, "nm")?;
        check_range(&format!("{p}.body_width_nm"), self.body_width_nm, 1000.0, 500_000.0, "nm")?;
        check_range(&format!("{p}.jaw_length_nm"), self.jaw_length_nm, 1000.0, 500_000.0, "nm")?;
        check_range(&format!("{p}.jaw_width_nm"), self.jaw_width_nm, 500.0, 100_000.0, "nm")?;
        check_range(&format!("{p}.jaw_gap_nm"), self.jaw_gap_nm, 0.0, 100_000.0, "nm")?;
        let reach = self.jaw_gap_nm + 2.0 * self.jaw_width_nm;
        if reach > self.body_width_nm {
            return Err(ConfigError::new(
                format!("{p}.jaw_gap_nm"),
                self.jaw_gap_nm,
                format!("0 ..= body_width_nm - 2 jaw_width_nm = {} nm", self.body_width_nm - 2.0 * self.jaw_width_nm),
            ));
        }
        check_yield(&format!("{p}.top_yield"), self.top_yield)?;
        check_yield(&format!("{p}.rim_yield"), self.rim_yield)?;
        let rim_max = 0.5 * self.jaw_width_nm;
        check_range(&format!("{p}.rim_width_nm"), self.rim_width_nm, 0.0, rim_max, "nm (at most half a jaw width)")?;
        PatternSpec::Ring(self.ring).validate(&format!("{p}.ring"))?;
        let e = self.extent_nm();
        for (i, &(u, v)) in self.rings_nm.iter().enumerate() {
            check_range(&format!("{p}.rings_nm[{i}].u"), u, -e, e, "nm (inside the tool's extent)")?;
            check_range(&format!("{p}.rings_nm[{i}].v"), v, -e, e, "nm (inside the tool's extent)")?;
        }
        if self.rings_nm.len() > 16 {
            return Err(ConfigError::new(format!("{p}.rings_nm"), self.rings_nm.len() as f64, "0 ..= 16 rings".into()));
        }
        Ok(())
    }
}

/// A look-alike object on the substrate.
#[derive(Clone, Debug, PartialEq)]
pub enum Distractor {
    /// A ring-like FIB pattern (different size from the tool's rings by default).
    Ring {
        /// Its geometry.
        ring: RingPattern,
        /// Its centre (stage nm) and angle.
        pose: Pose,
    },
    /// A gripper-like outline ([`ToolSpec::decoy`] by default); its rings, if any, are milled too.
    Gripper {
        /// Its outline.
        tool: ToolSpec,
        /// Its reference point (stage nm) and angle.
        pose: Pose,
    },
}

impl Distractor {
    /// The distractor's reference position (stage nm).
    pub fn pose(&self) -> Pose {
        match self {
            Distractor::Ring { pose, .. } | Distractor::Gripper { pose, .. } => *pose,
        }
    }
}

/// Everything in the work cell. [`SceneConfig::workcell`] is the documented default.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneConfig {
    /// Side of the square working range, centred on the stage origin (nm): where the tool's reference point may
    /// be and where clutter is scattered. Default 1 000 000 (1 x 1 mm). Range 10 000 ..= 2 000 000.
    pub working_range_nm: f64,
    /// The robot's tool.
    pub tool: ToolSpec,
    /// Initial pose of the tool's reference point (stage nm, rad). Default (0, 0, 0).
    pub tool_pose: Pose,
    /// The 2 um particle for direct initialisation. Default [`ParticlePattern::bulge_down`] (the scene was built
    /// with it; the Fig. 4 default of the free pattern changed later).
    pub particle: ParticlePattern,
    /// Its pose. Default (120 000, 80 000) nm, angle 0 (the bulge at -y as in the existing experiments).
    pub particle_pose: Pose,
    /// Look-alike objects (see the module documentation for the defaults).
    pub distractors: Vec<Distractor>,
    /// Number of clutter particles. Default 60. Range 0 ..= 5000.
    pub clutter_count: u32,
    /// Range of the clutter particles' diameters (nm). Default (500, 4000).
    pub clutter_diameter_nm: (f64, f64),
    /// Minimum distance of clutter from the particle and from each distractor (nm). Default 30 000.
    pub clutter_keepout_nm: f64,
    /// Seed of the clutter's positions and shapes. Default 7.
    pub clutter_seed: u64,
    /// Texture amplitude (+-, detected SE per primary). Default 0.02. Range 0 ..= 1.
    pub texture_amplitude: f64,
    /// Texture lattice spacing (nm). Default 3000. Range 10 ..= 1e6.
    pub texture_cell_nm: f64,
    /// Texture seed. Default 11.
    pub texture_seed: u64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self::workcell()
    }
}

impl SceneConfig {
    /// The default work cell (see the module documentation).
    pub fn workcell() -> Self {
        Self {
            working_range_nm: 1_000_000.0,
            tool: ToolSpec::microgripper(),
            tool_pose: Pose::default(),
            particle: ParticlePattern::bulge_down(),
            particle_pose: Pose::new(120_000.0, 80_000.0, 0.0),
            distractors: vec![
                Distractor::Ring {
                    ring: RingPattern {
                        outer_diameter_nm: 2400.0,
                        column_diameter_nm: 1200.0,
                        ..RingPattern::default()
                    },
                    pose: Pose::new(-250_000.0, 250_000.0, 0.0),
                },
                Distractor::Gripper { tool: ToolSpec::decoy(), pose: Pose::new(300_000.0, -300_000.0, 1.0) },
            ],
            clutter_count: 60,
            clutter_diameter_nm: (500.0, 4000.0),
            clutter_keepout_nm: 30_000.0,
            clutter_seed: 7,
            texture_amplitude: 0.02,
            texture_cell_nm: 3000.0,
            texture_seed: 11,
        }
    }

    /// Only the tool (no particle, distractors, clutter or texture): what templates are rendered from.
    pub fn tool_only() -> Self {
        Self {
            distractors: Vec::new(),
            clutter_count: 0,
            texture_amplitude: 0.0,
            particle_pose: Pose::new(1e9, 1e9, 0.0),
            ..Self::workcell()
        }
    }

    /// Half the working range (nm): the reference point of the tool must satisfy |x|, |y| <= this.
    pub fn half_range_nm(&self) -> f64 {
        0.5 * self.working_range_nm
    }

    /// Checks every field; errors name it (prefixed `scene.`) and its range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_range("scene.working_range_nm", self.working_range_nm, 10_000.0, 2_000_000.0, "nm")?;
        self.tool.validate("scene.tool")?;
        let h = self.half_range_nm();
        check_in_range("scene.tool_pose", self.tool_pose, h)?;
        PatternSpec::Particle(self.particle).validate("scene.particle")?;
        check_finite_pose("scene.particle_pose", self.particle_pose)?;
        for (i, d) in self.distractors.iter().enumerate() {
            let p = format!("scene.distractors[{i}]");
            match d {
                Distractor::Ring { ring, .. } => PatternSpec::Ring(*ring).validate(&p)?,
                Distractor::Gripper { tool, .. } => tool.validate(&p)?,
            }
            check_in_range(&format!("{p}.pose"), d.pose(), h)?;
        }
        if self.clutter_count > 5000 {
            return Err(ConfigError::new("scene.clutter_count".into(), self.clutter_count as f64, "0 ..= 5000".into()));
        }
        let (dmin, dmax) = self.clutter_diameter_nm;
        check_range("scene.clutter_diameter_nm.0", dmin, 10.0, 100_000.0, "nm")?;
        check_range("scene.clutter_diameter_nm.1", dmax, dmin, 100_000.0, "nm (>= the minimum)")?;
        check_range("scene.clutter_keepout_nm", self.clutter_keepout_nm, 0.0, 1e6, "nm")?;
        check_range("scene.texture_amplitude", self.texture_amplitude, 0.0, 1.0, "SE per primary")?;
        check_range("scene.texture_cell_nm", self.texture_cell_nm, 10.0, 1e6, "nm")?;
        Ok(())
    }

    /// The clutter particles' poses and shapes, as generated from `clutter_seed` (deterministic).
    pub fn clutter(&self) -> Vec<(ParticlePattern, Pose)> {
        let mut rng = Xoshiro256pp::seed_from_u64(self.clutter_seed ^ 0xC1u64.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut u = move || (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        let h = self.half_range_nm() - 20_000.0_f64.min(0.25 * self.working_range_nm);
        let mut avoid: Vec<(f64, f64)> = vec![(self.particle_pose.x_nm, self.particle_pose.y_nm)];
        avoid.extend(self.distractors.iter().map(|d| (d.pose().x_nm, d.pose().y_nm)));
        let (dmin, dmax) = self.clutter_diameter_nm;
        let mut out = Vec::with_capacity(self.clutter_count as usize);
        let mut attempts = 0u32;
        while out.len() < self.clutter_count as usize && attempts < 100 * self.clutter_count.max(1) {
            attempts += 1;
            let x = (2.0 * u() - 1.0) * h;
            let y = (2.0 * u() - 1.0) * h;
            let d = dmin + (dmax - dmin) * u();
            let dev = (-0.1 + 0.4 * u()) * 0.5 * d;
            let dir = (2.0 * u() - 1.0) * std::f64::consts::PI;
            let angle = (2.0 * u() - 1.0) * std::f64::consts::PI;
            if avoid.iter().any(|&(ax, ay)| (x - ax).hypot(y - ay) < self.clutter_keepout_nm) {
                continue;
            }
            let p = ParticlePattern {
                diameter_nm: d,
                deviation_nm: dev,
                deviation_direction_rad: dir,
                ..ParticlePattern::bulge_down()
            };
            out.push((p, Pose::new(x, y, angle)));
        }
        out
    }
}

fn check_finite_pose(field: &str, p: Pose) -> Result<(), ConfigError> {
    check_range(&format!("{field}.x_nm"), p.x_nm, -1e10, 1e10, "nm")?;
    check_range(&format!("{field}.y_nm"), p.y_nm, -1e10, 1e10, "nm")?;
    check_range(&format!("{field}.angle_rad"), p.angle_rad, -1e6, 1e6, "rad")
}

pub(crate) fn check_in_range(field: &str, p: Pose, half: f64) -> Result<(), ConfigError> {
    // The field names are formatted only for an error: the robot's motion calls this for every pose it sets.
    if in_range(p.x_nm, -half, half) && in_range(p.y_nm, -half, half) && in_range(p.angle_rad, -1e6, 1e6) {
        return Ok(());
    }
    check_range(&format!("{field}.x_nm"), p.x_nm, -half, half, "nm (inside the working range)")?;
    check_range(&format!("{field}.y_nm"), p.y_nm, -half, half, "nm (inside the working range)")?;
    check_range(&format!("{field}.angle_rad"), p.angle_rad, -1e6, 1e6, "rad")
}

/// Which template [`crate::render_template`] draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TemplateKind {
    /// The whole tool at angle 0, centred on its reference point, on plain substrate.
    Tool,
    /// One of the tool's rings, centred, on the tool's top surface (as it appears inside a jaw).
    ToolRing,
    /// The 2 um particle at its default orientation, centred, on plain substrate.
    Particle,
}

// ----- runtime -----------------------------------------------------------------------------------------------

/// A union-of-boxes outline with rim, top and occlusion mask, ready for per-sample evaluation.
#[derive(Clone, Debug)]
pub(crate) struct OutlineRt {
    pose: Pose,
    cos: f64,
    sin: f64,
    bound2: f64,
    boxes: Vec<[f64; 4]>,
    /// Signed distance below which the blurred profile is the flat top and the mask exactly 1.
    deep: f64,
    top_yield: f64,
    /// Blurred absolute yield of the tool (0 outside).
    top: ProfileTable,
    /// Blurred inside indicator.
    mask: ProfileTable,
    /// Rings milled on the top: tool-frame offset and runtime pattern (blurred against the tool top).
    rings: Vec<((f64, f64), PatternRt)>,
}

impl OutlineRt {
    fn new(spec: &ToolSpec, pose: Pose, kernel: &SpotKernel) -> Self {
        let margin = 8.0 * kernel.sigma_nm() + 2.0;
        let (rim, top_y, rim_y) = (spec.rim_width_nm, spec.top_yield, spec.rim_yield);
        let lo = -rim - margin;
        let top = kernel.blur(
            &|d| {
                if d < -rim {
                    top_y
                } else if d < 0.0 {
                    rim_y
                } else {
                    0.0
                }
            },
            lo,
            margin,
            0.0,
        );
        let mask = kernel.blur(&|d| if d < 0.0 { 1.0 } else { 0.0 }, lo, margin, 0.0);
        let rings = spec
            .rings_nm
            .iter()
            .map(|&off| (off, PatternRt::new(PatternSpec::Ring(spec.ring), Pose::default(), kernel, top_y)))
            .collect();
        let bound = spec.extent_nm() + margin;
        let mut o = Self {
            pose,
            cos: 1.0,
            sin: 0.0,
            bound2: bound * bound,
            boxes: spec.boxes(),
            deep: lo,
            top_yield: top_y,
            top,
            mask,
            rings,
        };
        o.set_pose(pose);
        o
    }

    fn set_pose(&mut self, pose: Pose) {
        self.pose = pose;
        let (s, c) = pose.angle_rad.sin_cos();
        self.cos = c;
        self.sin = s;
        for (off, r) in &mut self.rings {
            let x = pose.x_nm + c * off.0 - s * off.1;
            let y = pose.y_nm + s * off.0 + c * off.1;
            r.set_pose(Pose::new(x, y, pose.angle_rad));
        }
    }

    fn ring_positions(&self) -> Vec<(f64, f64)> {
        self.rings.iter().map(|(_, r)| (r.pose.x_nm, r.pose.y_nm)).collect()
    }

    /// (absolute tool yield incl. rings, mask) at (x, y), or None outside the bounding circle.
    #[inline(always)]
    fn eval(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let dx = x - self.pose.x_nm;
        let dy = y - self.pose.y_nm;
        if dx * dx + dy * dy >= self.bound2 {
            return None;
        }
        let u = dx * self.cos + dy * self.sin;
        let v = -dx * self.sin + dy * self.cos;
        let mut d = f64::INFINITY;
        for b in &self.boxes {
            d = d.min(box_sdf_fast(u - b[0], v - b[1], b[2], b[3]));
        }
        // Deeper inside than the blur reaches, the tables are constant (flat top, mask 1): skip them.
        let (mut t, m) = if d <= self.deep { (self.top_yield, 1.0) } else { (self.top.lookup(d), self.mask.lookup(d)) };
        for (_, r) in &self.rings {
            t += r.contrast_at(x, y);
        }
        Some((t, m))
    }
}

#[derive(Clone, Debug)]
enum StaticObj {
    Pattern(PatternRt),
    Outline(OutlineRt),
}

impl StaticObj {
    #[inline(always)]
    fn contrast_at(&self, x: f64, y: f64, background: f64) -> f64 {
        match self {
            StaticObj::Pattern(p) => p.contrast_at(x, y),
            StaticObj::Outline(o) => match o.eval(x, y) {
                Some((t, m)) => t - m * background,
                None => 0.0,
            },
        }
    }
}

/// The scene ready for per-sample evaluation.
#[derive(Clone, Debug)]
pub(crate) struct SceneRt {
    pub(crate) cfg: SceneConfig,
    tool: OutlineRt,
    statics: Vec<StaticObj>,
    background: f64,
    // grid (CSR): cell (i, j) holds items[starts[k] .. starts[k + 1]], k = j * n + i
    grid_x0: f64,
    inv_cell: f64,
    grid_n: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
    // texture
    tex_amp: f64,
    tex_inv_cell: f64,
    tex_seed: u64,
}

impl SceneRt {
    pub(crate) fn new(cfg: &SceneConfig, kernel: &SpotKernel, background: f64) -> Self {
        let tool = OutlineRt::new(&cfg.tool, cfg.tool_pose, kernel);
        let mut statics = Vec::new();
        let mut bounds: Vec<(f64, f64, f64)> = Vec::new();
        let margin = 8.0 * kernel.sigma_nm() + 2.0;
        let mut push_pattern = |spec: PatternSpec, pose: Pose, statics: &mut Vec<StaticObj>| {
            let p = PatternRt::new(spec, pose, kernel, background);
            bounds.push((pose.x_nm, pose.y_nm, p.bound()));
            statics.push(StaticObj::Pattern(p));
        };
        push_pattern(PatternSpec::Particle(cfg.particle), cfg.particle_pose, &mut statics);
        for d in &cfg.distractors {
            if let Distractor::Ring { ring, pose } = d {
                push_pattern(PatternSpec::Ring(*ring), *pose, &mut statics);
            }
        }
        for (p, pose) in cfg.clutter() {
            push_pattern(PatternSpec::Particle(p), pose, &mut statics);
        }
        for d in &cfg.distractors {
            if let Distractor::Gripper { tool, pose } = d {
                let o = OutlineRt::new(tool, *pose, kernel);
                bounds.push((pose.x_nm, pose.y_nm, tool.extent_nm() + margin));
                statics.push(StaticObj::Outline(o));
            }
        }
        let grid_x0 = -cfg.half_range_nm() - GRID_MARGIN_NM;
        let span = cfg.working_range_nm + 2.0 * GRID_MARGIN_NM;
        let grid_n = (span / GRID_CELL_NM).ceil() as usize;
        let inv_cell = 1.0 / GRID_CELL_NM;
        let mut cells: Vec<Vec<u32>> = vec![Vec::new(); grid_n * grid_n];
        let cell_of = |v: f64| ((v - grid_x0) * inv_cell).floor();
        for (k, &(x, y, r)) in bounds.iter().enumerate() {
            let (i0, i1) = (cell_of(x - r).max(0.0), cell_of(x + r).min(grid_n as f64 - 1.0));
            let (j0, j1) = (cell_of(y - r).max(0.0), cell_of(y + r).min(grid_n as f64 - 1.0));
            if i1 < i0 || j1 < j0 {
                continue;
            }
            for j in j0 as usize..=j1 as usize {
                for i in i0 as usize..=i1 as usize {
                    cells[j * grid_n + i].push(k as u32);
                }
            }
        }
        let mut starts = Vec::with_capacity(cells.len() + 1);
        let mut items = Vec::new();
        starts.push(0u32);
        for c in &cells {
            items.extend_from_slice(c);
            starts.push(items.len() as u32);
        }
        Self {
            cfg: cfg.clone(),
            tool,
            statics,
            background,
            grid_x0,
            inv_cell,
            grid_n,
            starts,
            items,
            tex_amp: cfg.texture_amplitude,
            tex_inv_cell: 1.0 / cfg.texture_cell_nm,
            tex_seed: cfg.texture_seed,
        }
    }

    pub(crate) fn set_tool_pose(&mut self, pose: Pose) {
        self.tool.set_pose(pose);
        self.cfg.tool_pose = pose;
    }

    pub(crate) fn tool_pose(&self) -> Pose {
        self.tool.pose
    }

    pub(crate) fn ring_positions(&self) -> Vec<(f64, f64)> {
        self.tool.ring_positions()
    }

    #[inline(always)]
    fn texture(&self, x: f64, y: f64) -> f64 {
        if self.tex_amp == 0.0 {
            return 0.0;
        }
        let fx = x * self.tex_inv_cell;
        let fy = y * self.tex_inv_cell;
        let (ix, iy) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - ix, fy - iy);
        let (i, j) = (ix as i64, iy as i64);
        let s = self.tex_seed;
        let h00 = lattice(i, j, s);
        let h10 = lattice(i + 1, j, s);
        let h01 = lattice(i, j + 1, s);
        let h11 = lattice(i + 1, j + 1, s);
        let sx = tx * tx * (3.0 - 2.0 * tx);
        let sy = ty * ty * (3.0 - 2.0 * ty);
        let a = h00 + sx * (h10 - h00);
        let b = h01 + sx * (h11 - h01);
        self.tex_amp * (a + sy * (b - a))
    }

    /// Yield contrast against the background at specimen point (x, y) (stage nm).
    #[inline(always)]
    pub(crate) fn contrast_at(&self, x: f64, y: f64) -> f64 {
        let bg = self.background;
        let tool = self.tool.eval(x, y);
        if let Some((t, m)) = tool {
            if m == 1.0 {
                return t - bg; // the tool hides the substrate completely here
            }
        }
        let mut sub = self.texture(x, y);
        let ci = (x - self.grid_x0) * self.inv_cell;
        let cj = (y - self.grid_x0) * self.inv_cell;
        let n = self.grid_n as f64;
        if ci >= 0.0 && cj >= 0.0 && ci < n && cj < n {
            let k = cj as usize * self.grid_n + ci as usize;
            let (a, b) = (self.starts[k] as usize, self.starts[k + 1] as usize);
            for &o in &self.items[a..b] {
                sub += self.statics[o as usize].contrast_at(x, y, bg);
            }
        }
        match tool {
            // yield = T + (1 - M) (bg + sub); minus bg
            Some((t, m)) => t + (1.0 - m) * (bg + sub) - bg,
            None => sub,
        }
    }
}

/// [`box_sdf`] without the square root where the point is inside the box (the common case on the tool).
#[inline(always)]
fn box_sdf_fast(u: f64, v: f64, hx: f64, hy: f64) -> f64 {
    let qx = u.abs() - hx;
    let qy = v.abs() - hy;
    if qx <= 0.0 && qy <= 0.0 {
        qx.max(qy)
    } else {
        let ox = qx.max(0.0);
        let oy = qy.max(0.0);
        (ox * ox + oy * oy).sqrt()
    }
}

/// Texture lattice value in [-1, 1) for node (i, j) (SplitMix64 finaliser of a mixed key).
#[inline(always)]
fn lattice(i: i64, j: i64, seed: u64) -> f64 {
    let mut z = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::specimen::box_sdf;

    #[test]
    fn lattice_is_bounded_and_deterministic() {
        let mut sum = 0.0;
        for i in -50..50 {
            for j in -50..50 {
                let v = lattice(i, j, 11);
                assert!((-1.0..1.0).contains(&v));
                assert_eq!(v, lattice(i, j, 11));
                sum += v;
            }
        }
        // 10^4 uniform values: mean within 5 standard errors (1/sqrt(3)/100) of 0.
        assert!((sum / 1e4).abs() < 5.0 * 0.5774 / 100.0, "mean {}", sum / 1e4);
        assert_ne!(lattice(3, 4, 11), lattice(3, 4, 12));
    }

    #[test]
    fn fast_box_sdf_equals_the_exact_one() {
        for &(u, v) in &[(0.0, 0.0), (1.5, 0.2), (-3.0, 0.9), (2.5, 2.5), (-0.5, -1.7), (7.0, -0.3), (0.1, -4.0)] {
            assert!((box_sdf_fast(u, v, 2.0, 1.0) - box_sdf(u, v, 2.0, 1.0)).abs() < 1e-12, "({u}, {v})");
        }
    }

    #[test]
    fn tool_boxes_match_the_drawing() {
        let t = ToolSpec::microgripper();
        let b = t.boxes();
        assert_eq!(b.len(), 3);
        // body u in [-50, 0] um, |v| <= 20 um
        assert_eq!(b[0], [-25_000.0, 0.0, 25_000.0, 20_000.0]);
        // upper jaw u in [-10, 50] um, v in [5, 13] um
        assert_eq!(b[1], [20_000.0, 9_000.0, 30_000.0, 4_000.0]);
        assert_eq!(b[2], [20_000.0, -9_000.0, 30_000.0, 4_000.0]);
        assert_eq!(ToolSpec::decoy().boxes().len(), 2);
        // farthest corner: body corner (-50, +-20) um
        assert!((t.extent_nm() - 50_000f64.hypot(20_000.0)).abs() < 1e-6, "{}", t.extent_nm());
    }
}
