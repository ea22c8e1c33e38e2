//! `scangen crlb`: the Cramer-Rao bound of one line scan against the measured noise, over probe currents.

use std::error::Error;

use clap::Args;
use plotters::coord::Shift;
use plotters::prelude::*;
use scan_experiments::crlb::{self, CrlbConfig, CrlbResult};

use crate::cmd_plot::{
    cell, legend, lockstep_exit, positive_list, stats_json, stats_lines, write_csv, CommonArgs, NumList,
};
use crate::fig::{font, BLACK, BLUE, BLUISH_GREEN, CAPTION, GREY, LABEL, ORANGE, REDDISH_PURPLE, TEXT, WIDTH};

#[derive(Args)]
pub struct CrlbArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Probe currents (pA, ascending, comma-separated).
    #[arg(long, default_value = "5,10,20,50,100,200,500", value_parser = positive_list)]
    pub currents: NumList,
    /// Position updates per current, open loop and again in closed loop (2 ..= 100000).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(2..=100_000))]
    pub updates: u32,
    /// Line pairs with the pixel stream for the oracle ML estimate per current (0 ..= 100000; 0 skips).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(0..=100_000))]
    pub oracle_pairs: u32,
    /// Draws of the CoG Monte Carlo per current and axis (0 ..= 1000000; 0 skips).
    #[arg(long, default_value_t = 4000, value_parser = clap::value_parser!(u32).range(0..=1_000_000))]
    pub mc_draws: u32,
    /// Keep the preset's contrast at every current (default: readjust it so the mean levels stay).
    #[arg(long)]
    pub fixed_contrast: bool,
}

pub fn run(a: CrlbArgs) -> Result<i32, Box<dyn Error>> {
    let c = &a.common;
    if a.currents.0.is_empty() {
        return Err("--currents: give at least one current".into());
    }
    let mut cfg = CrlbConfig::new(c.preset(), c.seed);
    // The chosen detector, then the ideal one for comparison (unless it is the chosen one).
    cfg.sem = cfg.sem.clone().with_detector(c.detector);
    cfg.detectors = if c.detector == sem_sim::Detector::Ideal {
        vec![c.detector]
    } else {
        vec![c.detector, sem_sim::Detector::Ideal]
    };
    cfg.golden_only = c.golden_only;
    cfg.tracker = c.tracker(cfg.tracker)?;
    cfg.currents_pa = a.currents.0.clone();
    cfg.updates = a.updates as usize;
    cfg.oracle_pairs = a.oracle_pairs as usize;
    cfg.mc_draws = a.mc_draws as usize;
    cfg.keep_levels = !a.fixed_contrast;
    let dir = c.out_dir("crlb", &["crlb.csv", "crlb.png", "crlb.svg"])?;
    let r = crate::ui::ExperimentBar::run("crlb", || crlb::run(&cfg))?;
    let csv = dir.path("crlb.csv");
    let png = dir.path("crlb.png");
    write_csv(
        &csv,
        &[
            "detector",
            "current_pa",
            "primaries_per_sample",
            "contrast",
            "crlb_x_nm",
            "crlb_y_nm",
            "crlb_diag_x_nm",
            "oracle_x_nm",
            "oracle_y_nm",
            "oracle_gain_x",
            "oracle_gain_y",
            "cog_mc_x_nm",
            "cog_mc_y_nm",
            "cog_linearised_x_nm",
            "cog_linearised_y_nm",
            "measured_x_nm",
            "measured_y_nm",
            "bias_x_nm",
            "bias_y_nm",
            "efficiency_x",
            "efficiency_y",
            "closed_loop_x_nm",
            "closed_loop_y_nm",
            "efficiency_closed_x",
            "efficiency_closed_y",
            "threshold_x",
            "threshold_y",
            "updates",
            "lost",
            "ml_x_nm",
            "ml_y_nm",
            "efficiency_ml_x",
            "efficiency_ml_y",
        ],
        r.points.iter().map(|p| {
            let ml = est(p, "ml");
            vec![
                p.detector.clone(),
                cell(p.current_pa),
                cell(p.primaries_per_sample),
                cell(p.contrast),
                cell(p.crlb_nm[0]),
                cell(p.crlb_nm[1]),
                cell(p.crlb_diag_nm[0]),
                cell(p.oracle_nm[0]),
                cell(p.oracle_nm[1]),
                cell(p.oracle_gain[0]),
                cell(p.oracle_gain[1]),
                cell(p.cog_mc_nm[0]),
                cell(p.cog_mc_nm[1]),
                cell(p.cog_linearised_nm[0]),
                cell(p.cog_linearised_nm[1]),
                cell(p.measured_nm[0]),
                cell(p.measured_nm[1]),
                cell(p.bias_nm[0]),
                cell(p.bias_nm[1]),
                format!("{:.4e}", p.efficiency[0]),
                format!("{:.4e}", p.efficiency[1]),
                cell(p.closed_loop_nm[0]),
                cell(p.closed_loop_nm[1]),
                format!("{:.4e}", p.efficiency_closed_loop[0]),
                format!("{:.4e}", p.efficiency_closed_loop[1]),
                cell(p.mean_threshold[0]),
                cell(p.mean_threshold[1]),
                p.updates.to_string(),
                p.lost.to_string(),
                cell(ml.0[0]),
                cell(ml.0[1]),
                format!("{:.4e}", ml.1[0]),
                format!("{:.4e}", ml.1[1]),
            ]
        }),
    )?;
    let title = format!(
        "CRLB vs measured noise, {} preset, {} detector, seed {}",
        c.preset().name(),
        c.detector.name(),
        c.seed
    );
    crate::figure!(&png, (WIDTH, 1600), |root| plot(&root, &r, &cfg, &title));
    if c.json {
        let pts: Vec<_> = r
            .points
            .iter()
            .map(|p| {
                let v = |a: [f64; 2]| crate::json_out::xy(a[0], a[1]);
                let est: serde_json::Map<String, serde_json::Value> = p
                    .estimators
                    .iter()
                    .map(|e| {
                        (e.name.clone(), serde_json::json!({"sigma_nm": v(e.sigma_nm), "bias_nm": v(e.bias_nm),
                            "efficiency": v(e.efficiency), "failed": {"x": e.failed[0], "y": e.failed[1]}, "lines": e.lines}))
                    })
                    .collect();
                serde_json::json!({"detector": p.detector, "current_pa": p.current_pa, "estimators": est, "primaries_per_sample": p.primaries_per_sample,
                    "contrast": p.contrast, "crlb_nm": v(p.crlb_nm), "crlb_diag_nm": v(p.crlb_diag_nm), "oracle_nm": v(p.oracle_nm), "oracle_gain": v(p.oracle_gain),
                    "cog_mc_nm": v(p.cog_mc_nm), "cog_linearised_nm": v(p.cog_linearised_nm), "measured_nm": v(p.measured_nm),
                    "bias_nm": v(p.bias_nm), "efficiency": v(p.efficiency), "closed_loop_nm": v(p.closed_loop_nm),
                    "efficiency_closed_loop": v(p.efficiency_closed_loop), "mean_threshold": v(p.mean_threshold),
                    "updates": p.updates, "lost": p.lost,
                    "refined_nm": v(p.refined_nm), "refined_bias_nm": v(p.refined_bias_nm),
                    "efficiency_refined": v(p.efficiency_refined), "refined_closed_loop_nm": v(p.refined_closed_loop_nm),
                    "efficiency_refined_closed_loop": v(p.efficiency_refined_closed_loop),
                    "refined_fallbacks": p.refined_fallbacks})
            })
            .collect();
        let j = serde_json::json!({"seed": c.seed, "preset": c.preset().name(), "detectors": cfg.detectors.iter().map(|d| d.name()).collect::<Vec<_>>(), "pixel_nm": r.pixel_nm,
            "samples_per_pixel": r.samples_per_pixel, "points": pts, "csv": csv, "png": png, "svg": png.with_extension("svg"), "stats": stats_json(&r.stats)});
        crate::json_out::print("crlb", j)?;
    } else {
        println!(
            "scangen crlb: {} preset, seed {}, ring at the field centre, lines {} pixels of {:.2} nm x {} samples, {} updates per current",
            c.preset().name(),
            c.seed,
            cfg.tracker.pixels,
            r.pixel_nm,
            r.samples_per_pixel,
            cfg.updates
        );
        println!("  (x line; y in the CSV)  sigma in nm; efficiency = CRLB / measured variance");
        println!(
            "  {:>8} {:>7} {:>6} {:>8} {:>8} {:>6} {:>8} {:>9} {:>9} {:>10} {:>9} {:>10} {:>5} {:>8} {:>7}",
            "detector",
            "I (pA)",
            "e/smp",
            "CRLB",
            "oracle",
            "gain",
            "CoG MC",
            "measured",
            "bias",
            "efficiency",
            "closed",
            "eff closed",
            "lost",
            "ML fit",
            "eff ML"
        );
        for p in &r.points {
            println!(
                "  {:>8} {:>7.1} {:>6.2} {:>8.3} {:>8.3} {:>6.3} {:>8.2} {:>9.2} {:>+9.2} {:>10.2e} {:>9.2} {:>10.2e} {:>5} {:>8.3} {:>7.3}",
                p.detector,
                p.current_pa,
                p.primaries_per_sample,
                p.crlb_nm[0],
                p.oracle_nm[0],
                p.oracle_gain[0],
                p.cog_mc_nm[0],
                p.measured_nm[0],
                p.bias_nm[0],
                p.efficiency[0],
                p.closed_loop_nm[0],
                p.efficiency_closed_loop[0],
                p.lost,
                est(p, "ml").0[0],
                est(p, "ml").1[0]
            );
        }
        println!("  refined estimator (SPEC section 14 unit + template fit), same scans, x and y:");
        println!(
            "  {:>7} {:>9} {:>9} {:>10} {:>10} {:>9} {:>9} {:>9}",
            "I (pA)", "sigma x", "sigma y", "eff x", "eff y", "closed x", "closed y", "fallback"
        );
        for p in &r.points {
            println!(
                "  {:>7.1} {:>9.3} {:>9.3} {:>10.3} {:>10.3} {:>9.3} {:>9.3} {:>9}",
                p.current_pa,
                p.refined_nm[0],
                p.refined_nm[1],
                p.efficiency_refined[0],
                p.efficiency_refined[1],
                p.refined_closed_loop_nm[0],
                p.refined_closed_loop_nm[1],
                p.refined_fallbacks
            );
        }
        println!(
            "  CRLB: bound from the SEM's noise-free model; oracle: linearised ML from the co-simulated pixel stream"
        );
        println!(
            "  (attains the bound if the model describes the data; gain: its response to a 2 nm move, 1 if the model's"
        );
        println!(
            "  slope is right); CoG MC: the thresholded CoG on the Gaussian model; ML fit: Gauss-Newton fit of the"
        );
        println!("  known profile from the CoG on the oracle run's lines (efficiency ~ 1 checks the bound);");
        println!(
            "  measured: repeated scans centred on the truth; closed: tracking (lines follow the last measurement)."
        );
        println!("{}", stats_lines(&r.stats));
        println!("  wrote {}, {} and {}", csv.display(), png.display(), png.with_extension("svg").display());
    }
    Ok(lockstep_exit(&r.stats))
}

/// (sigma, efficiency) of the estimator `name` at `p` (NaN if it did not run).
fn est(p: &crlb::CrlbPoint, name: &str) -> ([f64; 2], [f64; 2]) {
    p.estimators.iter().find(|e| e.name == name).map_or(([f64::NAN; 2], [f64::NAN; 2]), |e| (e.sigma_nm, e.efficiency))
}

/// (a) position noise of one x line against the probe current, (b) the efficiency. The figure shows the first
/// detector model (the chosen one); the CSV and JSON have all.
fn plot<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &CrlbResult,
    cfg: &CrlbConfig,
    title: &str,
) -> Result<(), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let first = r.points.first().map(|p| p.detector.clone()).unwrap_or_default();
    let r = &CrlbResult { points: r.points.iter().filter(|p| p.detector == first).cloned().collect(), ..r.clone() };
    let (top, rest) = root.split_vertically(105);
    top.draw(&Text::new(title.to_string(), (20, 8), font(CAPTION).into_font()))?;
    top.draw(&Text::new(
        format!(
            "{} px of {:.1} nm × {} samples, α {}",
            cfg.tracker.pixels, r.pixel_nm, r.samples_per_pixel, cfg.tracker.alpha
        ),
        (20, 56),
        font(TEXT).into_font(),
    ))?;
    let (upper, lower) = rest.split_vertically(860);
    let (imin, imax) =
        r.points.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.current_pa), b.max(p.current_pa)));
    let xr = (imin / 1.4)..(imax * 1.4);
    let ys: Vec<f64> = r
        .points
        .iter()
        .flat_map(|p| [p.crlb_nm[0], p.oracle_nm[0], p.cog_mc_nm[0], p.measured_nm[0], p.closed_loop_nm[0]])
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let ylo = ys.iter().cloned().fold(f64::INFINITY, f64::min) / 1.6;
    // Room above the data for the legend.
    let yhi = ys.iter().cloned().fold(0.0, f64::max) * 30.0;
    let mut ch = ChartBuilder::on(&upper)
        .caption("(a) position noise of one x line, 1σ", font(CAPTION))
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(xr.clone().log_scale(), (ylo..yhi).log_scale())?;
    ch.configure_mesh()
        .x_desc("probe current (pA)")
        .y_desc("σ (nm)")
        .x_label_formatter(&|v| format!("{v}"))
        .label_style(font(TEXT))
        .axis_desc_style(font(LABEL))
        .draw()?;
    let x = |p: &crlb::CrlbPoint| p.current_pa;
    ch.draw_series(LineSeries::new(r.points.iter().map(|p| (x(p), p.crlb_nm[0])), BLACK.stroke_width(4)))?
        .label("Cramér-Rao bound")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], BLACK.stroke_width(4)));
    ch.draw_series(
        r.points
            .iter()
            .filter(|p| p.oracle_nm[0].is_finite())
            .map(|p| TriangleMarker::new((x(p), p.oracle_nm[0]), 11, BLUE.filled())),
    )?
    .label("oracle ML, co-simulated")
    .legend(move |(x, y)| TriangleMarker::new((x + 15, y), 9, BLUE.filled()));
    ch.draw_series(LineSeries::new(
        r.points.iter().filter(|p| p.cog_mc_nm[0].is_finite()).map(|p| (x(p), p.cog_mc_nm[0])),
        BLUISH_GREEN.stroke_width(3),
    ))?
    .label("CoG, Monte Carlo")
    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], BLUISH_GREEN.stroke_width(3)));
    ch.draw_series(r.points.iter().map(|p| Circle::new((x(p), p.measured_nm[0]), 9, ORANGE.filled())))?
        .label("CoG, repeated scans")
        .legend(move |(x, y)| Circle::new((x + 15, y), 8, ORANGE.filled()));
    ch.draw_series(
        r.points.iter().map(|p| Cross::new((x(p), p.closed_loop_nm[0]), 9, REDDISH_PURPLE.stroke_width(4))),
    )?
    .label("CoG, closed loop")
    .legend(move |(x, y)| Cross::new((x + 15, y), 8, REDDISH_PURPLE.stroke_width(4)));
    legend(&mut ch, SeriesLabelPosition::UpperRight, font(TEXT))?;

    let es: Vec<f64> = r
        .points
        .iter()
        .flat_map(|p| [p.efficiency[0], p.efficiency_closed_loop[0], (p.crlb_nm[0] / p.oracle_nm[0]).powi(2)])
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let elo = es.iter().cloned().fold(f64::INFINITY, f64::min).min(1.0) / 2.0;
    let ehi = es.iter().cloned().fold(0.0, f64::max).max(1.0) * 2.0;
    let mut ch = ChartBuilder::on(&lower)
        .caption("(b) efficiency = CRLB / variance", font(CAPTION))
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(xr.log_scale(), (elo..ehi).log_scale())?;
    ch.configure_mesh()
        .x_desc("probe current (pA)")
        .y_desc("efficiency")
        .x_label_formatter(&|v| format!("{v}"))
        .label_style(font(TEXT))
        .axis_desc_style(font(LABEL))
        .draw()?;
    ch.draw_series(LineSeries::new([(imin / 1.4, 1.0), (imax * 1.4, 1.0)], GREY.stroke_width(2)))?;
    ch.draw_series(
        r.points
            .iter()
            .filter(|p| p.oracle_nm[0].is_finite())
            .map(|p| TriangleMarker::new((x(p), (p.crlb_nm[0] / p.oracle_nm[0]).powi(2)), 11, BLUE.filled())),
    )?
    .label("oracle ML")
    .legend(move |(x, y)| TriangleMarker::new((x + 15, y), 9, BLUE.filled()));
    ch.draw_series(r.points.iter().map(|p| Circle::new((x(p), p.efficiency[0]), 9, ORANGE.filled())))?
        .label("CoG, repeated")
        .legend(move |(x, y)| Circle::new((x + 15, y), 8, ORANGE.filled()));
    ch.draw_series(
        r.points.iter().map(|p| Cross::new((x(p), p.efficiency_closed_loop[0]), 9, REDDISH_PURPLE.stroke_width(4))),
    )?
    .label("CoG, closed loop")
    .legend(move |(x, y)| Cross::new((x + 15, y), 8, REDDISH_PURPLE.stroke_width(4)));
    legend(&mut ch, SeriesLabelPosition::MiddleRight, font(TEXT))?;
    Ok(())
}
