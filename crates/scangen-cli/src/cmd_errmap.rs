//! `scangen errmap`: the paper's Fig. 4, CoG measurement error over scan offsets from an irregular particle.

use std::error::Error;

use clap::Args;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use scan_experiments::errmap::{self, ErrmapConfig, ErrmapResult};

use crate::cmd_plot::{cell, lockstep_exit, num, positive_f64, stats_json, stats_lines, write_csv, CommonArgs};
use crate::fig::{font, CAPTION, LABEL, ORANGE, TEXT, VERMILLION, WIDTH};
use crate::json_out::xy;

fn odd_grid(s: &str) -> Result<usize, String> {
    let v: usize = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if (1..=101).contains(&v) && v % 2 == 1 {
        Ok(v)
    } else {
        Err(format!("{v}: the grid needs an odd number of points per axis in 1 ..= 101 (so that it has a centre)"))
    }
}

fn non_negative_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{v}: must be >= 0 (finite)"))
    }
}

fn deviation(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if (-500.0..=1000.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} nm is outside -500 ..= 1000 nm (-R0/2 ..= R0 of the 2 um particle)"))
    }
}

fn angle_deg(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if (-180.0..=180.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} degrees is outside -180 ..= 180"))
    }
}

fn half_width_deg(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if (1.0..=179.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} degrees is outside 1 ..= 179"))
    }
}

#[derive(Args)]
pub struct ErrmapArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Grid points per axis (odd, 1 ..= 101).
    #[arg(long, default_value_t = 21, value_parser = odd_grid)]
    pub grid: usize,
    /// Grid step (nm, up to 1000).
    #[arg(long, default_value_t = 100.0, value_parser = positive_f64)]
    pub step_nm: f64,
    /// Measured pairs per offset, averaged (1 ..= 1000): the minimum with the adaptive count, else exactly.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub repeats: u32,
    /// Adaptive count: measure each offset until the standard error of its mean is at most this on both axes
    /// (nm; 0 = exactly --repeats pairs).
    #[arg(long, default_value_t = errmap::DEFAULT_TARGET_STDERR_NM, value_parser = non_negative_f64)]
    pub target_stderr_nm: f64,
    /// Largest pair count per offset with the adaptive count (--repeats ..= 10000).
    #[arg(long, default_value_t = errmap::DEFAULT_MAX_REPEATS as u32, value_parser = clap::value_parser!(u32).range(1..=10000))]
    pub max_repeats: u32,
    /// Position estimator: `cog` (default: the paper's thresholded CoG, whose systematic error Fig. 4 shows) or
    /// `refined` (the refinement stage with the particle's template; the CoG for capture and fallback).
    #[arg(long, default_value = "cog", value_parser = ["cog", "refined"])]
    pub estimator: String,
    /// Worker threads, each running whole offsets on its own core (0 = one per hardware thread); the map does
    /// not depend on it.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=256))]
    pub threads: u32,
    /// Half-width of the square the maximum error is taken over (nm).
    #[arg(long, default_value_t = 600.0, value_parser = positive_f64)]
    pub box_nm: f64,
    /// The particle: fig4 (the default: 35 nm bulge at -155 degrees, the shape the paper's Fig. 4 implies) or
    /// bulge-down (the earlier default: 200 nm straight down); the --deviation-* options change it further.
    #[arg(long, default_value = "fig4", value_parser = sem_sim::ParticlePattern::by_name)]
    pub particle: sem_sim::ParticlePattern,
    /// Height of the particle's shape deviation (nm, -500 ..= 1000; default: the chosen particle's).
    #[arg(long, value_parser = deviation, allow_hyphen_values = true)]
    pub deviation_nm: Option<f64>,
    /// Direction of the shape deviation in the particle frame (degrees, -180 ..= 180; 0 = +x, -90 = -y).
    #[arg(long, value_parser = angle_deg, allow_hyphen_values = true)]
    pub deviation_deg: Option<f64>,
    /// Angular half-width of the shape deviation (degrees, 1 ..= 179).
    #[arg(long, value_parser = half_width_deg)]
    pub deviation_width_deg: Option<f64>,
    /// Top of the colour scale (nm); larger errors saturate.
    #[arg(long, default_value_t = 200.0, value_parser = positive_f64)]
    pub vmax_nm: f64,
}

pub fn run(a: ErrmapArgs) -> Result<i32, Box<dyn Error>> {
    let c = &a.common;
    let mut cfg = ErrmapConfig::new(c.preset(), c.seed);
    cfg.sem = cfg.sem.clone().with_detector(c.detector);
    cfg.particle = a.particle;
    cfg.golden_only = c.golden_only;
    cfg.tracker = c.tracker(cfg.tracker)?;
    cfg.tracker.tracking_range_nm = cfg.tracker.line_length_nm / 2.0;
    if c.period_us.is_none() {
        // Pairs back to back for the lines as given (the period only adds idle time).
        cfg.tracker.update_period_cycles = cfg.tracker.min_update_cycles();
    }
    cfg.grid = a.grid;
    cfg.step_nm = a.step_nm;
    cfg.repeats = a.repeats as usize;
    cfg.target_stderr_nm = (a.target_stderr_nm > 0.0).then_some(a.target_stderr_nm);
    cfg.max_repeats = a.max_repeats as usize;
    cfg.estimator = scan_experiments::refine::Estimator::parse(&a.estimator)?;
    cfg.threads = a.threads as usize;
    cfg.box_nm = a.box_nm;
    if let Some(d) = a.deviation_nm {
        cfg.particle.deviation_nm = d;
    }
    if let Some(d) = a.deviation_deg {
        cfg.particle.deviation_direction_rad = d.to_radians();
    }
    if let Some(w) = a.deviation_width_deg {
        cfg.particle.deviation_half_width_rad = w.to_radians();
    }
    let dir = c.out_dir("errmap", &["errmap.csv", "errmap.png", "errmap.svg"])?;
    let r = crate::ui::ExperimentBar::run("errmap", || errmap::run(&cfg))?;
    let csv = dir.path("errmap.csv");
    let png = dir.path("errmap.png");
    write_csv(
        &csv,
        &[
            "off_x_nm",
            "off_y_nm",
            "meas_x_nm",
            "meas_y_nm",
            "err_x_nm",
            "err_y_nm",
            "err_nm",
            "err_centroid_nm",
            "noise_x_nm",
            "noise_y_nm",
            "stderr_x_nm",
            "stderr_y_nm",
            "pairs",
            "capped",
            "lost",
        ],
        r.points.iter().map(|p| {
            let (mx, my) = p.measured_nm.unwrap_or((f64::NAN, f64::NAN));
            vec![
                cell(p.off_x_nm),
                cell(p.off_y_nm),
                cell(mx),
                cell(my),
                cell(p.err_x_nm),
                cell(p.err_y_nm),
                cell(p.err_nm),
                cell(p.err_centroid_nm),
                cell(p.noise_nm.0),
                cell(p.noise_nm.1),
                cell(p.stderr_nm.0),
                cell(p.stderr_nm.1),
                p.pairs.to_string(),
                (p.capped as u8).to_string(),
                p.lost.clone().unwrap_or_default(),
            ]
        }),
    )?;
    let est = if cfg.estimator == scan_experiments::refine::Estimator::Cog { "CoG" } else { "refined" };
    let title = format!("{est} error over offsets (Fig. 4), seed {}", c.seed);
    crate::figure!(&png, (WIDTH, 1000), |root| plot(&root, &r, &cfg, &title, a.vmax_nm));
    let (ex, ey, e0) = r.err_at_centre_nm;
    if c.json {
        let j = serde_json::json!({
            "seed": c.seed, "preset": c.preset().name(), "detector": c.detector.name(), "grid": cfg.grid, "step_nm": cfg.step_nm,
            "repeats": cfg.repeats, "box_nm": cfg.box_nm, "deviation_nm": cfg.particle.deviation_nm,
            "max_err_inside_nm": num(r.max_err_inside_nm), "worst_inside_offset_nm": xy(r.worst_inside.0, r.worst_inside.1),
            "max_err_centroid_inside_nm": num(r.max_err_centroid_inside_nm), "centroid_nm": xy(r.centroid_nm.0, r.centroid_nm.1),
            "rms_err_inside_nm": num(r.rms_err_inside_nm), "err_at_centre_nm": {"x": num(ex), "y": num(ey), "abs": num(e0)},
            "noise_inside_nm": xy(r.noise_inside_nm.0, r.noise_inside_nm.1),
            "lost_inside": r.lost_inside, "lost_total": r.lost_total, "max_err_nm": num(r.max_err_nm),
            "line_length_nm": r.line_length_nm, "pixel_nm": r.pixel_nm,
            "estimator": a.estimator, "alpha": cfg.tracker.alpha,
            "target_stderr_nm": cfg.target_stderr_nm, "max_repeats": cfg.max_repeats,
            "max_stderr_inside_nm": xy(r.max_stderr_inside_nm.0, r.max_stderr_inside_nm.1),
            "pairs_total": r.pairs_total, "capped_points": r.capped_points,
            "threads": r.threads, "elapsed_s": r.elapsed_s,
            "points": r.points.iter().map(|p| serde_json::json!({
                "offset_nm": xy(p.off_x_nm, p.off_y_nm),
                "err_nm": xy(p.err_x_nm, p.err_y_nm), "abs_err_nm": num(p.err_nm),
                "stderr_nm": xy(p.stderr_nm.0, p.stderr_nm.1), "noise_nm": xy(p.noise_nm.0, p.noise_nm.1),
                "pairs": p.pairs, "capped": p.capped, "lost": p.lost,
            })).collect::<Vec<_>>(),
            "csv": csv, "png": png, "svg": png.with_extension("svg"), "stats": stats_json(&r.stats),
        });
        crate::json_out::print("errmap", j)?;
    } else {
        println!(
            "scangen errmap: {} preset, seed {}, particle deviation {} nm",
            c.preset().name(),
            c.seed,
            cfg.particle.deviation_nm
        );
        println!(
            "  grid {} x {} offsets, step {} nm (+-{} nm), {} measured pairs per offset (after a priming pair), line {} nm / {} pixels ({:.2} nm)",
            cfg.grid,
            cfg.grid,
            cfg.step_nm,
            cfg.step_nm * (cfg.grid / 2) as f64,
            cfg.repeats,
            r.line_length_nm,
            cfg.tracker.pixels,
            r.pixel_nm
        );
        println!(
            "  max |error| inside +-{} nm: {:.1} nm at offset ({}, {}) nm  (paper: < 50 nm)",
            cfg.box_nm, r.max_err_inside_nm, r.worst_inside.0, r.worst_inside.1
        );
        println!(
            "  against the particle's area centroid ({:.1}, {:.1}) nm instead of its pose: {:.1} nm",
            r.centroid_nm.0, r.centroid_nm.1, r.max_err_centroid_inside_nm
        );
        println!(
            "  RMS |error| inside: {:.1} nm; error at zero offset ({ex:.1}, {ey:.1}) nm, |{e0:.1}| nm",
            r.rms_err_inside_nm
        );
        println!(
            "  noise of one pair (RMS over the offsets inside): x {:.1} nm, y {:.1} nm; lost inside {} / total {}",
            r.noise_inside_nm.0, r.noise_inside_nm.1, r.lost_inside, r.lost_total
        );
        let rule = match cfg.target_stderr_nm {
            Some(b) => format!(
                "until the standard error is <= {b} nm per axis ({} ..= {} pairs)",
                cfg.repeats, cfg.max_repeats
            ),
            None => format!("{} pairs each", cfg.repeats),
        };
        println!(
            "  {est}, alpha {}: {} pairs in all, {rule}; largest standard error inside x {:.1} nm, y {:.1} nm; {} points capped",
            cfg.tracker.alpha, r.pairs_total, r.max_stderr_inside_nm.0, r.max_stderr_inside_nm.1, r.capped_points
        );
        println!("  {} worker threads, {:.1} s elapsed", r.threads, r.elapsed_s);
        println!("{}", stats_lines(&r.stats));
        println!("  wrote {}, {} and {}", csv.display(), png.display(), png.with_extension("svg").display());
    }
    Ok(lockstep_exit(&r.stats))
}

/// The error map: one cell per offset coloured by |error| (viridis), lost offsets grey with a cross, the inner
/// box, the pose centre (x) and the area centroid (o); a colour bar on the right.
fn plot<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &ErrmapResult,
    cfg: &ErrmapConfig,
    title: &str,
    vmax: f64,
) -> Result<(), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let (top, body) = root.split_vertically(100);
    top.draw(&Text::new(title.to_string(), (20, 8), font(CAPTION).into_font()))?;
    top.draw(&Text::new(
        format!(
            "max |error| in ±{:.1} µm: {:.0} nm (× pose), {:.0} nm (o centroid)",
            cfg.box_nm / 1000.0,
            r.max_err_inside_nm,
            r.max_err_centroid_inside_nm,
        ),
        (20, 54),
        font(TEXT).into_font(),
    ))?;
    let (main, bar) = body.split_horizontally(WIDTH - 190);
    let h = cfg.step_nm / 2000.0; // half a cell, um
    let lim = r.offsets_nm.last().copied().unwrap_or(0.0) / 1000.0 + h;
    let mut chart = ChartBuilder::on(&main)
        .margin(20)
        .x_label_area_size(80)
        .y_label_area_size(100)
        .build_cartesian_2d(-lim..lim, -lim..lim)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x offset of the line pair (µm)")
        .y_desc("y offset (µm)")
        .x_labels(5)
        .y_labels(5)
        .x_label_formatter(&|v| format!("{:.1}", (v * 10.0).round() / 10.0 + 0.0))
        .y_label_formatter(&|v| format!("{:.1}", (v * 10.0).round() / 10.0 + 0.0))
        .label_style(font(TEXT))
        .axis_desc_style(font(LABEL))
        .draw()?;
    for p in &r.points {
        let (x, y) = (p.off_x_nm / 1000.0, p.off_y_nm / 1000.0);
        let rect = [(x - h, y - h), (x + h, y + h)];
        if p.lost.is_some() {
            chart.draw_series(std::iter::once(Rectangle::new(rect, RGBColor(160, 160, 160).filled())))?;
            chart.draw_series(std::iter::once(Cross::new((x, y), 8, BLACK.stroke_width(3))))?;
        } else {
            let col = ViridisRGB.get_color_normalized(p.err_nm.min(vmax) as f32, 0.0, vmax as f32);
            chart.draw_series(std::iter::once(Rectangle::new(rect, col.filled())))?;
        }
    }
    let b = cfg.box_nm / 1000.0;
    chart.draw_series(std::iter::once(Rectangle::new([(-b, -b), (b, b)], WHITE.stroke_width(5))))?;
    chart.draw_series(std::iter::once(Rectangle::new([(-b, -b), (b, b)], BLACK.stroke_width(2))))?;
    chart.draw_series(std::iter::once(Cross::new((0.0, 0.0), 14, VERMILLION.stroke_width(5))))?;
    let (cx, cy) = ((r.centroid_nm.0 - cfg.centre_nm.0) / 1000.0, (r.centroid_nm.1 - cfg.centre_nm.1) / 1000.0);
    chart.draw_series(std::iter::once(Circle::new((cx, cy), 12, ORANGE.stroke_width(4))))?;
    if r.lost_total > 0 {
        chart.draw_series(std::iter::once(Text::new(
            "grey ×: lost",
            (-lim + 0.03, -lim + 0.1),
            font(TEXT).into_font().color(&WHITE),
        )))?;
    }
    // Colour bar.
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(20)
        .margin_bottom(100)
        .margin_right(10)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..1.0, 0.0..vmax)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc("|error| (nm)")
        .y_labels(5)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(font(TEXT))
        .axis_desc_style(font(LABEL))
        .draw()?;
    let steps = 200;
    cb.draw_series((0..steps).map(|k| {
        let v0 = vmax * k as f64 / steps as f64;
        let v1 = vmax * (k + 1) as f64 / steps as f64;
        Rectangle::new([(0.0, v0), (1.0, v1)], ViridisRGB.get_color_normalized(v0 as f32, 0.0, vmax as f32).filled())
    }))?;
    Ok(())
}
