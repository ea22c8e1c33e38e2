//! `scangen rotate`: the rotation-detecting cross turning through more than a full turn, tracked by four
//! connected line scans on a square that the core's beam transform rotates to follow; and a rate sweep.

use std::error::Error;
use std::path::PathBuf;

use clap::Args;
use plotters::coord::Shift;
use plotters::prelude::*;
use scan_experiments::rotate::{self, RotateConfig, RotateResult};

use crate::cmd_plot::{
    cell, finite_f64, legend, lockstep_exit, num, padded_range, positive_f64, positive_list, stats_json, stats_lines,
    write_csv, NumList, PresetArg,
};
use crate::fig::{self, CAPTION, LABEL, TEXT};
use crate::json_out::xy;

fn nonzero_f64(s: &str) -> Result<f64, String> {
    let v = finite_f64(s)?;
    if v == 0.0 {
        Err("0 is not a rotation rate (use a positive or negative deg/s)".into())
    } else {
        Ok(v)
    }
}

fn unit_alpha(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if (0.0..1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is not in 0 ..< 1"))
    }
}

#[derive(Args)]
pub struct RotateArgs {
    /// Seed of the simulated SEM's noise (sweep runs derive their seeds from it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// SEM conditions.
    #[arg(long, value_enum, default_value_t = PresetArg::Tungsten)]
    pub preset: PresetArg,
    /// SE detector model: et (the default), et-poor or ideal (contrast readjusted to keep the background level).
    #[arg(long, default_value = "et", value_parser = crate::cmd_plot::parse_detector)]
    pub detector: sem_sim::Detector,
    /// Run the golden model alone (faster) instead of the RTL in lockstep with it.
    #[arg(long)]
    pub golden_only: bool,
    /// Output folder for the CSVs and the PNG (default out/rotate/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Rotation rate of the main run (deg/s, either sign, not 0).
    #[arg(long, default_value_t = 360.0, value_parser = nonzero_f64, allow_negative_numbers = true)]
    pub rate_dps: f64,
    /// Full turns of the main run (its length is turns x 360 / |rate|, at most 100 s).
    #[arg(long, default_value_t = 1.25, value_parser = positive_f64, allow_negative_numbers = true)]
    pub turns: f64,
    /// Angle of the cross at t = 0 (degrees).
    #[arg(long, default_value_t = 20.0, value_parser = finite_f64, allow_negative_numbers = true)]
    pub start_angle_deg: f64,
    /// Drift of the cross's centre (um/s) during the rotation.
    #[arg(long, default_value_t = 0.0, value_parser = finite_f64, allow_negative_numbers = true)]
    pub velocity_um_s: f64,
    /// Direction of the drift (degrees from +x).
    #[arg(long, default_value_t = 0.0, value_parser = finite_f64, allow_negative_numbers = true)]
    pub direction_deg: f64,
    /// Rates of the sweep for the highest tracked rate (deg/s, ascending, comma-separated), or `none`.
    #[arg(long, default_value = "1000,2000,3000,4000,5000,6000,7000,8000,10000,12000", value_parser = positive_list)]
    pub sweep: NumList,
    /// Bisection steps between the last tracked and the first failed rate (0 ..= 20).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(0..=20))]
    pub refine: u32,
    /// Length of each sweep run (ms).
    #[arg(long, default_value_t = 40.0, value_parser = positive_f64)]
    pub sweep_ms: f64,
    /// Half-side a of the scanned square (nm; default 600).
    #[arg(long, value_parser = positive_f64)]
    pub half_side_nm: Option<f64>,
    /// Pixels per edge N (2 ..= 16384; default 128).
    #[arg(long, value_parser = clap::value_parser!(u32).range(2..=16384))]
    pub pixels: Option<u32>,
    /// Samples per pixel A (a power of two, 1 ..= 16384; default 32).
    #[arg(long)]
    pub avg: Option<u32>,
    /// Threshold rule T = pmin + alpha (pmax - pmin), alpha in 0 ..< 1 (default 0.5).
    #[arg(long, value_parser = unit_alpha)]
    pub alpha: Option<f64>,
    /// Lost beyond this rotation between the square and the pattern (degrees, 0 ..< 45; default 10).
    #[arg(long, value_parser = positive_f64)]
    pub rotation_range_deg: Option<f64>,
    /// Lost beyond this centre move per square axis (nm, up to the half-side; default 250).
    #[arg(long, value_parser = positive_f64)]
    pub tracking_range_nm: Option<f64>,
    /// Target period between squares (us; default 1000 = 1 kHz).
    #[arg(long, value_parser = positive_f64)]
    pub period_us: Option<f64>,
    /// Microcontroller compute time per square (us, >= 0; default 100).
    #[arg(long, value_parser = finite_f64)]
    pub compute_us: Option<f64>,
}

impl RotateArgs {
    fn config(&self) -> Result<RotateConfig, String> {
        let mut cfg = RotateConfig::new(self.preset.into(), self.seed);
        cfg.sem = cfg.sem.clone().with_detector(self.detector);
        cfg.golden_only = self.golden_only;
        cfg.rate_dps = self.rate_dps;
        cfg.turns = self.turns;
        cfg.start_angle_deg = self.start_angle_deg;
        cfg.velocity_um_s = self.velocity_um_s;
        cfg.direction_deg = self.direction_deg;
        cfg.sweep_dps = self.sweep.0.clone();
        cfg.sweep_refine_steps = self.refine;
        cfg.sweep_ms = self.sweep_ms;
        let t = &mut cfg.tracker;
        if let Some(v) = self.half_side_nm {
            t.half_side_nm = v;
        }
        if let Some(v) = self.pixels {
            t.pixels = v;
        }
        if let Some(v) = self.avg {
            t.avg = v;
        }
        if let Some(v) = self.alpha {
            t.alpha = v;
        }
        if let Some(v) = self.rotation_range_deg {
            t.rotation_range_deg = v;
        }
        if let Some(v) = self.tracking_range_nm {
            t.tracking_range_nm = v;
        }
        if let Some(v) = self.period_us {
            t.update_period_cycles = (v * 25.0).round().max(1.0) as u64;
        }
        if let Some(v) = self.compute_us {
            if v < 0.0 {
                return Err(format!("--compute-us {v}: must be >= 0"));
            }
            t.compute_cycles = (v * 25.0).round() as u64;
        }
        Ok(cfg)
    }

    fn out_dir(&self) -> Result<crate::out::OutDir, String> {
        crate::out::OutDir::prepare(
            self.out.as_deref(),
            "rotate",
            &["rotate.csv", "rotate_sweep.csv", "rotate.png", "rotate.svg"],
        )
    }
}

pub fn run(a: RotateArgs) -> Result<i32, Box<dyn Error>> {
    let cfg = a.config()?;
    let preset: scan_experiments::Preset = a.preset.into();
    let dir = a.out_dir()?;
    let r = crate::ui::ExperimentBar::run("rotate", || rotate::run(&cfg))?;
    let csv = dir.path("rotate.csv");
    let csv_sweep = dir.path("rotate_sweep.csv");
    let png = dir.path("rotate.png");
    write_csv(
        &csv,
        &[
            "t_s",
            "available_s",
            "true_angle_deg",
            "angle_deg",
            "angle_err_mrad",
            "angle_err_h_mrad",
            "angle_err_v_mrad",
            "meas_x_nm",
            "meas_y_nm",
            "true_x_nm",
            "true_y_nm",
            "err_x_nm",
            "err_y_nm",
            "square_lag_deg",
            "rate_est_dps",
        ],
        r.trace.iter().map(|p| {
            vec![
                format!("{:.6}", p.t_s),
                format!("{:.6}", p.available_s),
                cell(p.true_angle_deg),
                cell(p.angle_deg),
                cell(p.angle_err_mrad),
                cell(p.angle_err_h_mrad),
                cell(p.angle_err_v_mrad),
                cell(p.measured_nm.0),
                cell(p.measured_nm.1),
                cell(p.truth_nm.0),
                cell(p.truth_nm.1),
                cell(p.err_nm.0),
                cell(p.err_nm.1),
                cell(p.square_lag_deg),
                cell(p.rate_est_dps),
            ]
        }),
    )?;
    write_csv(
        &csv_sweep,
        &[
            "rate_dps",
            "tracked",
            "updates",
            "angle_max_abs_mrad",
            "angle_rms_mrad",
            "pos_max_nm",
            "max_square_lag_deg",
            "lost",
        ],
        r.sweep.iter().map(|s| {
            vec![
                cell(s.rate_dps),
                s.tracked.to_string(),
                s.updates.to_string(),
                cell(s.angle_max_abs_mrad),
                cell(s.angle_rms_mrad),
                cell(s.pos_max_nm),
                cell(s.max_square_lag_deg),
                s.lost.clone().unwrap_or_default(),
            ]
        }),
    )?;
    let title = format!("Rotation tracking at {} °/s, seed {}", cfg.rate_dps, cfg.seed);
    crate::figure!(&png, (fig::WIDTH, 2600), |root| plot(&root, &r, &cfg, &title));
    let s = &r.summary;
    let deg = |mrad: f64| mrad * 1e-3_f64.to_degrees();
    if a.json {
        let j = serde_json::json!({
            "seed": cfg.seed, "preset": preset.name(),
            "rate_dps": cfg.rate_dps, "turns": cfg.turns, "duration_s": cfg.duration_s(),
            "half_side_nm": cfg.tracker.half_side_nm, "pixels": cfg.tracker.pixels, "avg": cfg.tracker.avg,
            "achieved_rate_hz": num(r.achieved_rate_hz), "target_rate_hz": r.target_rate_hz, "overruns": r.overruns,
            "commits": r.commits, "core_err": r.core_err, "core_xfsat": r.core_xfsat,
            "updates": s.updates, "true_turn_deg": num(s.true_turn_deg), "tracked_turn_deg": num(s.tracked_turn_deg),
            "angle_rms_mrad": num(s.angle_rms_mrad), "angle_rms_deg": num(deg(s.angle_rms_mrad)),
            "angle_max_abs_mrad": num(s.angle_max_abs_mrad), "angle_max_abs_deg": num(deg(s.angle_max_abs_mrad)),
            "angle_bias_mrad": num(s.angle_bias_mrad), "angle_noise_mrad": num(s.angle_noise_mrad),
            "predicted_angle_noise_mrad": num(s.predicted_angle_noise_mrad),
            "pos_rms_nm": xy(s.pos_rms_nm.0, s.pos_rms_nm.1), "pos_max_nm": num(s.pos_max_nm),
            "pos_bias_nm": xy(s.pos_bias_nm.0, s.pos_bias_nm.1), "pos_noise_nm": xy(s.pos_noise_nm.0, s.pos_noise_nm.1),
            "max_square_lag_deg": num(s.max_square_lag_deg),
            "lost": r.lost.iter().map(|(t, why)| serde_json::json!({"t_s": t, "reason": why})).collect::<Vec<_>>(),
            "sweep": r.sweep.iter().map(|p| serde_json::json!({"rate_dps": p.rate_dps, "tracked": p.tracked, "updates": p.updates,
                "angle_max_abs_mrad": num(p.angle_max_abs_mrad), "pos_max_nm": num(p.pos_max_nm),
                "max_square_lag_deg": num(p.max_square_lag_deg), "lost": p.lost})).collect::<Vec<_>>(),
            "max_tracked_dps": r.max_tracked_dps, "min_failed_dps": r.min_failed_dps,
            "csv": csv, "csv_sweep": csv_sweep, "png": png, "svg": png.with_extension("svg"),
            "stats": stats_json(&r.stats),
        });
        crate::json_out::print("rotate", j)?;
    } else {
        let t = &cfg.tracker;
        println!(
            "scangen rotate: {} preset, seed {}, {} deg/s for {} turns ({:.3} s), start {} deg",
            preset.name(),
            cfg.seed,
            cfg.rate_dps,
            cfg.turns,
            cfg.duration_s(),
            cfg.start_angle_deg
        );
        println!(
            "  square: half-side {} nm, 4 edges of {} pixels x {} samples (1 jump + 3 continue tasks), rotated by the beam transform; alpha {}, compute {} us, target period {} us",
            t.half_side_nm,
            t.pixels,
            t.avg,
            t.alpha,
            t.compute_cycles as f64 / 25.0,
            t.update_period_cycles as f64 / 25.0
        );
        println!(
            "  achieved update rate: {:.1} Hz (target {:.0} Hz), {} overruns, {} transform commits; core err flags {:#x}, XFSAT count {}",
            r.achieved_rate_hz, r.target_rate_hz, r.overruns, r.commits, r.core_err, r.core_xfsat
        );
        println!(
            "  {} poses; turned {:.1} deg (truth), {:.1} deg (tracked, continuous)",
            s.updates, s.true_turn_deg, s.tracked_turn_deg
        );
        println!(
            "  angle error: RMS {:.2} mrad ({:.3} deg), max {:.2} mrad ({:.3} deg), bias {:+.2} mrad, 1 sigma {:.2} mrad (predicted from the position noise: {:.2} mrad)",
            s.angle_rms_mrad,
            deg(s.angle_rms_mrad),
            s.angle_max_abs_mrad,
            deg(s.angle_max_abs_mrad),
            s.angle_bias_mrad,
            s.angle_noise_mrad,
            s.predicted_angle_noise_mrad
        );
        println!(
            "  position error: RMS x {:.2} nm, y {:.2} nm; max {:.2} nm; bias {:+.2}/{:+.2} nm; 1 sigma {:.2}/{:.2} nm",
            s.pos_rms_nm.0,
            s.pos_rms_nm.1,
            s.pos_max_nm,
            s.pos_bias_nm.0,
            s.pos_bias_nm.1,
            s.pos_noise_nm.0,
            s.pos_noise_nm.1
        );
        println!("  square lags the pattern by at most {:.2} deg", s.max_square_lag_deg);
        for (t, why) in &r.lost {
            println!("  LOST at {t:.4} s: {why}");
        }
        if !r.sweep.is_empty() {
            println!(
                "  rate sweep ({} ms per rate, range {} deg / {} nm):",
                cfg.sweep_ms, t.rotation_range_deg, t.tracking_range_nm
            );
            for p in &r.sweep {
                println!(
                    "    {:8.1} deg/s: {:<8} {:4} poses, max |angle error| {:7.2} mrad, max position error {:6.1} nm, square lag {:5.2} deg{}",
                    p.rate_dps,
                    if p.tracked { "tracked" } else { "FAILED" },
                    p.updates,
                    p.angle_max_abs_mrad,
                    p.pos_max_nm,
                    p.max_square_lag_deg,
                    p.lost.as_ref().map(|l| format!(", lost: {l}")).unwrap_or_default()
                );
            }
            match (r.max_tracked_dps, r.min_failed_dps) {
                (Some(v), Some(f)) => println!("  highest tracked rate: {v:.0} deg/s (lost at {f:.0} deg/s)"),
                (Some(v), None) => println!("  highest tracked rate: >= {v:.0} deg/s (every sweep rate tracked)"),
                (None, _) => println!("  no sweep rate was tracked"),
            }
        }
        println!("{}", stats_lines(&r.stats));
        println!(
            "  wrote {}, {}, {} and {}",
            csv.display(),
            csv_sweep.display(),
            png.display(),
            png.with_extension("svg").display()
        );
    }
    Ok(lockstep_exit(&r.stats))
}

fn range_of(v: impl Iterator<Item = f64>) -> (f64, f64) {
    padded_range(v, 0.05, (-1.0, 1.0))
}

fn sym(v: impl Iterator<Item = f64>) -> f64 {
    let (lo, hi) = range_of(v);
    lo.abs().max(hi.abs())
}

/// (a) angle over time, (b) angle error, (c) centre error, (d) the rate sweep.
fn plot<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &RotateResult,
    cfg: &RotateConfig,
    title: &str,
) -> Result<(), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let (top, rest) = root.split_vertically(60);
    top.draw(&Text::new(title.to_string(), (20, 10), fig::font(CAPTION).into_font()))?;
    let panels = rest.split_evenly((4, 1));
    let font = fig::font(TEXT);
    let desc = fig::font(LABEL);
    let cap = fig::font(CAPTION);
    let blue = fig::BLUE;
    let orange = fig::ORANGE;
    let t_end = r.trace.last().map(|p| p.t_s * 1000.0).unwrap_or(1.0).max(1.0) * 1.01;
    let s = &r.summary;

    // (a) Angle vs time: truth (line) and tracked (dots), continuous.
    let (lo, hi) = range_of(r.trace.iter().flat_map(|p| [p.true_angle_deg, p.angle_deg]));
    let mut ch = ChartBuilder::on(&panels[0])
        .caption(format!("(a) angle: turned {:.0}° in {} poses", s.true_turn_deg, s.updates), cap)
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..t_end, lo..hi)?;
    ch.configure_mesh()
        .x_desc("time (ms)")
        .y_desc("angle (°)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{:.0}", v.round() + 0.0))
        .label_style(font)
        .axis_desc_style(desc)
        .draw()?;
    ch.draw_series(LineSeries::new(r.trace.iter().map(|p| (p.t_s * 1000.0, p.true_angle_deg)), blue.stroke_width(2)))?
        .label("true")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], blue.stroke_width(2)));
    let every = (r.trace.len() / 150).max(1);
    ch.draw_series(
        r.trace.iter().step_by(every).map(|p| Circle::new((p.t_s * 1000.0, p.angle_deg), 5, orange.filled())),
    )?
    .label(if every > 1 { format!("tracked (every {every}th pose)") } else { "tracked".into() })
    .legend(move |(x, y)| Circle::new((x + 10, y), 5, orange.filled()));
    legend(&mut ch, SeriesLabelPosition::UpperLeft, font)?;

    // (b) Angle error.
    let e = sym(r.trace.iter().map(|p| p.angle_err_mrad)).max(1.0);
    let mut ch = ChartBuilder::on(&panels[1])
        .caption(format!("(b) angle error: RMS {:.2}, max {:.2} mrad", s.angle_rms_mrad, s.angle_max_abs_mrad), cap)
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..t_end, -e..e)?;
    ch.configure_mesh()
        .x_desc("time (ms)")
        .y_desc("angle error (mrad)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{:.1}", (v * 10.0).round() / 10.0 + 0.0))
        .label_style(font)
        .axis_desc_style(desc)
        .draw()?;
    ch.draw_series(r.trace.iter().map(|p| Circle::new((p.t_s * 1000.0, p.angle_err_mrad), 4, blue.filled())))?
        .label("angle error")
        .legend(move |(x, y)| Circle::new((x + 15, y), 6, blue.filled()));
    legend(&mut ch, SeriesLabelPosition::UpperRight, font)?;

    // (c) Position error.
    let e = sym(r.trace.iter().flat_map(|p| [p.err_nm.0, p.err_nm.1])).max(1.0);
    let mut ch = ChartBuilder::on(&panels[2])
        .caption(format!("(c) centre error: RMS x {:.1}, y {:.1} nm", s.pos_rms_nm.0, s.pos_rms_nm.1), cap)
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..t_end, -e..e)?;
    ch.configure_mesh()
        .x_desc("time (ms)")
        .y_desc("error (nm)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{:.0}", v.round() + 0.0))
        .label_style(font)
        .axis_desc_style(desc)
        .draw()?;
    ch.draw_series(r.trace.iter().map(|p| Circle::new((p.t_s * 1000.0, p.err_nm.0), 4, blue.filled())))?
        .label("x")
        .legend(move |(x, y)| Circle::new((x + 15, y), 6, blue.filled()));
    ch.draw_series(r.trace.iter().map(|p| TriangleMarker::new((p.t_s * 1000.0, p.err_nm.1), 5, orange.filled())))?
        .label("y")
        .legend(move |(x, y)| TriangleMarker::new((x + 15, y), 7, orange.filled()));
    legend(&mut ch, SeriesLabelPosition::UpperRight, font)?;

    // (d) Rate sweep: how far the square lagged the pattern, and the largest angle error, per rate, against the
    // rotation range (the square follows the last measured angle, so the lag grows with the rate).
    let range = cfg.tracker.rotation_range_deg;
    let rmax = r.sweep.iter().map(|p| p.rate_dps).fold(1000.0, f64::max) * 1.08;
    let caption = match (r.max_tracked_dps, r.min_failed_dps) {
        (Some(v), Some(f)) => {
            format!("(d) sweep: tracked to {v:.0} °/s, lost at {f:.0}")
        }
        (Some(v), None) => format!("(d) sweep: all tracked up to {v:.0} °/s"),
        (None, _) if r.sweep.is_empty() => "(d) rate sweep: not run".to_string(),
        (None, _) => "(d) rate sweep: none tracked".to_string(),
    };
    let mut ch = ChartBuilder::on(&panels[3])
        .caption(caption, cap)
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..rmax, 0.0..range * 1.3)?;
    ch.configure_mesh()
        .x_desc("rotation rate (°/s)")
        .y_desc("degrees")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(font)
        .axis_desc_style(desc)
        .draw()?;
    ch.draw_series(LineSeries::new([(0.0, range), (rmax, range)], fig::GREY.stroke_width(3)))?
        .label(format!("rotation range {range}°"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], fig::GREY.stroke_width(3)));
    let tracked: Vec<_> = r.sweep.iter().filter(|p| p.tracked).collect();
    ch.draw_series(tracked.iter().map(|p| Circle::new((p.rate_dps, p.max_square_lag_deg), 5, orange.filled())))?
        .label("max square lag")
        .legend(move |(x, y)| Circle::new((x + 15, y), 7, orange.filled()));
    ch.draw_series(
        tracked
            .iter()
            .map(|p| Circle::new((p.rate_dps, p.angle_max_abs_mrad * 1e-3_f64.to_degrees()), 8, blue.filled())),
    )?
    .label("max |angle error|")
    .legend(move |(x, y)| Circle::new((x + 15, y), 7, blue.filled()));
    // A lost rate has no error to show: a vertical line at that rate, not a point at a made-up height.
    let lost: Vec<f64> = r.sweep.iter().filter(|p| !p.tracked).map(|p| p.rate_dps).collect();
    if !lost.is_empty() {
        ch.draw_series(
            lost.iter().map(|&v| PathElement::new(vec![(v, 0.0), (v, range * 1.3)], fig::VERMILLION.stroke_width(3))),
        )?
        .label("lost (no error value)")
        .legend(|(x, y)| PathElement::new(vec![(x + 15, y - 12), (x + 15, y + 12)], fig::VERMILLION.stroke_width(3)));
    }
    legend(&mut ch, SeriesLabelPosition::UpperLeft, font)?;
    Ok(())
}
