//! `scangen image`: a raster image of the work cell acquired through the scan core (RTL in lockstep with the
//! golden model by default) at a chosen field of view and resolution, written as a 16-bit greyscale PNG.
//!
//! The PNG holds the core's 14-bit pixel codes shifted left by two (code * 4, lossless; 0 ..= 65532), so that
//! a viewer shows the ADC's full range as the full grey range. Every input is checked before anything runs,
//! and the PNG is written to a temporary file in the target folder and renamed at the end, so a failed run
//! leaves nothing half-written.

use std::error::Error;
use std::path::PathBuf;

use clap::Args;
use scan_experiments::imaging::{acquire_image_with, AcquireOptions, AcquiredImage};
use scan_experiments::rig::with_core;
use scan_experiments::Preset;
use scan_firmware::imaging::{DacRect, ImagePlan};
use scan_testbench::RunInfo;
use sem_sim::{Sem, SemConfig};

use crate::cmd_plot::{finite_f64, num, PresetArg};
use crate::json_out::xy;
use scan_experiments::progress;

#[derive(Args)]
pub struct ImageArgs {
    /// Field of view of the SEM (um, 1 ..= 2000): the width the full DAC range spans.
    #[arg(long, default_value_t = 1000.0, value_parser = finite_f64)]
    pub fov_um: f64,
    /// Stage position of the field's centre, `x,y` (um, each within +-1000).
    #[arg(long, default_value = "0,0")]
    pub centre_um: String,
    /// Region of interest in DAC codes, `x0,y0,x1,y1` (0 <= x0 < x1 <= 16383.99993896, likewise y). The default
    /// leaves 512 codes at each edge, room for the rows' run-in and run-out at the default size and averaging.
    #[arg(long, default_value = "512,512,15872,15872")]
    pub roi: String,
    /// Pixels per row W (1 ..= 16384).
    #[arg(long, default_value_t = 512)]
    pub width: u32,
    /// Rows H (1 ..= 16384; default = width).
    #[arg(long)]
    pub height: Option<u32>,
    /// Samples per pixel A (a power of two, 1 ..= 16384).
    #[arg(long, default_value_t = 4)]
    pub avg: u32,
    /// Line averaging L (1 ..= 64): scanned rows per image row, averaged.
    #[arg(long, default_value_t = 1)]
    pub line_avg: u32,
    /// Rotate the raster about the ROI's centre by this angle (degrees) through the beam transform.
    #[arg(long, value_parser = finite_f64)]
    pub rotation_deg: Option<f64>,
    /// Pose of the tool's reference point, `x,y,angle` (um, um, degrees; within the 1 x 1 mm working range).
    #[arg(long, default_value = "0,0,0")]
    pub tool_pose: String,
    /// Pixel consumer readiness (per mille per cycle, 1 ..= 1000; 1000 = the board's always-ready FIFO).
    #[arg(long, default_value_t = 1000)]
    pub pix_ready_per_mille: u32,
    /// Seed of the simulated SEM's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// SEM conditions.
    #[arg(long, value_enum, default_value_t = PresetArg::Tungsten)]
    pub preset: PresetArg,
    /// Shot and amplifier noise off (the noise-free signal, as the templates are rendered).
    #[arg(long)]
    pub noise_free: bool,
    /// Run the golden model alone instead of the RTL in lockstep with it.
    #[arg(long)]
    pub golden_only: bool,
    /// Output folder for image.png (default out/image/; an existing image.png is refused unless --force).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

fn floats(what: &'static str, s: &str, n: usize, shape: &str) -> Result<Vec<f64>, String> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|t| t.trim().parse::<f64>()).collect();
    match v {
        Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => Err(format!("--{what} `{s}`: expected {shape} ({n} finite comma-separated numbers)")),
    }
}

pub fn run(a: ImageArgs) -> Result<i32, Box<dyn Error>> {
    // Everything is checked before the co-simulation starts.
    let c = floats("centre-um", &a.centre_um, 2, "x,y in um")?;
    let r = floats("roi", &a.roi, 4, "x0,y0,x1,y1 in DAC codes")?;
    let t = floats("tool-pose", &a.tool_pose, 3, "x,y,angle in um, um, degrees")?;
    let plan = ImagePlan {
        rotation_rad: a.rotation_deg.map(f64::to_radians),
        line_avg: a.line_avg,
        ..ImagePlan::new(DacRect::new(r[0], r[1], r[2], r[3]), a.width, a.height.unwrap_or(a.width), a.avg)
    };
    plan.plan()?;
    if !(1..=1000).contains(&a.pix_ready_per_mille) {
        return Err(format!("--pix-ready-per-mille {}: allowed 1 ..= 1000", a.pix_ready_per_mille).into());
    }
    let preset: Preset = a.preset.into();
    let mut cfg = preset.config().with_scene(sem_sim::SceneConfig::workcell());
    if a.noise_free {
        cfg = SemConfig { shot_noise: false, amplifier_noise_lsb: 0.0, ..cfg };
    }
    let mut sem = Sem::new(cfg, a.seed)?;
    sem.set_field_of_view_um(a.fov_um)?;
    sem.set_view_centre_nm(c[0] * 1000.0, c[1] * 1000.0)?;
    sem.set_tool_pose(t[0] * 1000.0, t[1] * 1000.0, t[2].to_radians())?;
    let outdir = crate::out::OutDir::prepare(a.out.as_deref(), "image", &["image.png"])?;
    let out = outdir.path("image.png");
    let dir = outdir.dir().to_path_buf();
    let pixel_nm = plan.pitch().0 * sem.nm_per_lsb();
    let rings = sem.pattern_positions_nm();
    let particle = sem.particle_pose().expect("work cell");

    let info = RunInfo { name: "image".into(), seed: a.seed, replay: format!("scangen image --seed {}", a.seed) };
    let opts = AcquireOptions { pix_ready_per_mille: a.pix_ready_per_mille, ..AcquireOptions::default() };
    let wall = std::time::Instant::now();
    let img: AcquiredImage = crate::ui::ExperimentBar::run("image", || {
        progress::begin("simulated ms", 0);
        with_core(sem, a.golden_only, info, |core| {
            acquire_image_with(core, &plan, &opts, &mut |_, now| {
                if now % 25_000 == 0 {
                    progress::advance(now / 25_000);
                }
            })
        })
    })?;
    let wall_s = wall.elapsed().as_secs_f64();

    // Write: 14-bit codes scaled to 16 bits, to a temporary file renamed at the end.
    let scaled: Vec<u16> = img.image.as_raw().iter().map(|&v| v << 2).collect();
    let png = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(img.image.width(), img.image.height(), scaled)
        .expect("same size");
    let tmp = dir.join(format!(".{}.tmp.png", std::process::id()));
    if let Err(e) = png.save_with_format(&tmp, image::ImageFormat::Png) {
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("writing {}: {e}", tmp.display()).into());
    }
    std::fs::rename(&tmp, &out).map_err(crate::out::io_at(&out))?;

    let roi = plan.roi;
    if a.json {
        let j = serde_json::json!({
            "png": out.display().to_string(),
            "width": plan.width, "height": plan.height, "avg": plan.avg, "line_avg": plan.line_avg,
            "fov_um": num(img.fov_um),
            "view_centre_um": xy(img.view_centre_nm.0 / 1000.0, img.view_centre_nm.1 / 1000.0),
            "roi": {"x0": num(roi.x0), "y0": num(roi.y0), "x1": num(roi.x1), "y1": num(roi.y1)},
            "rotation_deg": a.rotation_deg.map(num),
            "pixel_nm": num(pixel_nm),
            "acquisition_ms": num(img.sim_time_ms),
            "settle_wait_ms": num(img.settle_wait_ms),
            "total_ms": num(img.total_time_ms),
            "pixdrop": img.pixdrop,
            "hw_pixdrop": img.hw_pixdrop,
            "missing_pixels": img.missing,
            "run_in_pixels": img.planned.preroll_pixels,
            "lockstep": img.lockstep,
            "mismatching_cycles": img.mismatching_cycles,
            "wall_s": num(wall_s),
            "truth": {
                "tool_pose": {"x_um": num(t[0]), "y_um": num(t[1]), "angle_deg": num(t[2])},
                "rings_um": rings.iter().map(|r| xy(r.0 / 1000.0, r.1 / 1000.0)).collect::<Vec<_>>(),
                "particle_um": xy(particle.x_nm / 1000.0, particle.y_nm / 1000.0),
            },
        });
        crate::json_out::print("image", j)?;
    } else {
        println!(
            "scangen image: {} x {} pixels, A = {}, written to {}",
            plan.width,
            plan.height,
            plan.avg,
            out.display()
        );
        println!(
            "  field of view {} um centred at ({}, {}) um; ROI ({}, {}) .. ({}, {}) codes{}; {:.1} nm per pixel",
            img.fov_um,
            img.view_centre_nm.0 / 1000.0,
            img.view_centre_nm.1 / 1000.0,
            roi.x0,
            roi.y0,
            roi.x1,
            roi.y1,
            a.rotation_deg.map(|d| format!(", rotated {d} deg")).unwrap_or_default(),
            pixel_nm
        );
        println!(
            "  acquisition {:.3} ms simulated at 25 MSps (plus {:.3} ms waiting for the SEM to settle); {} run-in \
             pixels per row",
            img.sim_time_ms, img.settle_wait_ms, img.planned.preroll_pixels
        );
        println!("  PIXDROP {} (core counter {}), missing image pixels {}", img.pixdrop, img.hw_pixdrop, img.missing);
        println!(
            "  lockstep mismatching cycles: {}{}; wall {:.2} s",
            img.mismatching_cycles,
            if img.lockstep { "" } else { " (not compared: --golden-only)" },
            wall_s
        );
    }
    Ok(if img.mismatching_cycles == 0 { 0 } else { 1 })
}
