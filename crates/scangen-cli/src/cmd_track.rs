//! `scangen track`: a stationary and a constant-velocity ring tracked alternately at 1 kHz, and a velocity sweep.

use std::error::Error;

use clap::Args;
use plotters::coord::Shift;
use plotters::prelude::*;
use scan_experiments::track::{self, TrackConfig, TrackResult};

use crate::cmd_plot::{
    cell, finite_f64, legend, lockstep_exit, num, padded_range, positive_f64, positive_list, stats_json, stats_lines,
    write_csv, CommonArgs, NumList,
};
use crate::fig::{font, BLUE, CAPTION, GREY, LABEL, ORANGE, TEXT, VERMILLION, WIDTH};
use crate::json_out::xy;

#[derive(Args)]
pub struct TrackArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Length of the main run (ms, up to 100000).
    #[arg(long, default_value_t = 400.0, value_parser = positive_f64)]
    pub duration_ms: f64,
    /// Speed of the moving ring in the main run (um/s).
    #[arg(long, default_value_t = 25.0, value_parser = finite_f64)]
    pub velocity_um_s: f64,
    /// Direction of motion (degrees from +x).
    #[arg(long, default_value_t = 30.0, value_parser = finite_f64)]
    pub direction_deg: f64,
    /// Velocities of the sweep (um/s, ascending, comma-separated), or `none`.
    #[arg(long, default_value = "100,200,300,400,500,600,700,800,1000,1200", value_parser = positive_list)]
    pub sweep: NumList,
    /// Bisection steps between the last tracked and the first failed velocity (0 ..= 20).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(0..=20))]
    pub refine: u32,
    /// Position estimator: `refined` (the template fit from the refinement unit's sums, SPEC section 14, the CoG
    /// for capture and fallback) or `cog` (the thresholded CoG alone, the paper's).
    #[arg(long, default_value = "refined", value_parser = ["refined", "cog"])]
    pub estimator: String,
}

pub fn run(a: TrackArgs) -> Result<i32, Box<dyn Error>> {
    let c = &a.common;
    let mut cfg = TrackConfig::new(c.preset(), c.seed);
    cfg.sem = cfg.sem.clone().with_detector(c.detector);
    cfg.golden_only = c.golden_only;
    cfg.tracker = c.tracker(cfg.tracker)?;
    cfg.duration_ms = a.duration_ms;
    cfg.velocity_um_s = a.velocity_um_s;
    cfg.direction_deg = a.direction_deg;
    cfg.sweep_um_s = a.sweep.0.clone();
    cfg.sweep_refine_steps = a.refine;
    cfg.estimator = scan_experiments::refine::Estimator::parse(&a.estimator)?;
    let dir = c.out_dir("track", &["track.csv", "track_sweep.csv", "track.png", "track.svg"])?;
    let r = crate::ui::ExperimentBar::run("track", || track::run(&cfg))?;
    let csv = dir.path("track.csv");
    let csv_sweep = dir.path("track_sweep.csv");
    let png = dir.path("track.png");
    write_csv(
        &csv,
        &[
            "t_s",
            "pattern",
            "meas_x_nm",
            "meas_y_nm",
            "true_x_nm",
            "true_y_nm",
            "err_x_nm",
            "err_y_nm",
            "latency_err_x_nm",
            "latency_err_y_nm",
        ],
        r.trace.iter().map(|p| {
            vec![
                format!("{:.6}", p.t_s),
                if p.pattern == 0 { "stationary".into() } else { "moving".into() },
                cell(p.measured_nm.0),
                cell(p.measured_nm.1),
                cell(p.truth_nm.0),
                cell(p.truth_nm.1),
                cell(p.err_nm.0),
                cell(p.err_nm.1),
                cell(p.latency_err_nm.0),
                cell(p.latency_err_nm.1),
            ]
        }),
    )?;
    write_csv(
        &csv_sweep,
        &["velocity_um_s", "tracked", "updates", "max_err_nm", "rms_err_x_nm", "rms_err_y_nm", "lost"],
        r.sweep.iter().map(|s| {
            vec![
                cell(s.velocity_um_s),
                s.tracked.to_string(),
                s.updates.to_string(),
                cell(s.max_err_nm),
                cell(s.rms_err_nm.0),
                cell(s.rms_err_nm.1),
                s.lost.clone().unwrap_or_default(),
            ]
        }),
    )?;
    let title = format!("Line-scan tracking at 1 kHz, seed {}", c.seed);
    crate::figure!(&png, (WIDTH, 2100), |root| plot(&root, &r, &cfg, &title));
    let (s, m) = (&r.stationary, &r.moving);
    if c.json {
        let j = serde_json::json!({
            "seed": c.seed, "preset": c.preset().name(),
            "achieved_rate_hz": num(r.achieved_rate_hz), "target_rate_hz": r.target_rate_hz, "overruns": r.overruns,
            "stationary": {"updates": s.updates, "rate_hz": num(s.rate_hz), "noise_nm": xy(s.noise_nm.0, s.noise_nm.1),
                "bias_nm": xy(s.bias_nm.0, s.bias_nm.1), "max_abs_err_nm": num(s.max_abs_nm)},
            "moving": {"velocity_um_s": cfg.velocity_um_s, "direction_deg": cfg.direction_deg, "updates": m.updates,
                "rate_hz": num(m.rate_hz), "rms_err_nm": xy(m.rms_nm.0, m.rms_nm.1),
                "bias_nm": xy(m.bias_nm.0, m.bias_nm.1), "max_abs_err_nm": num(m.max_abs_nm)},
            "lost": r.lost.iter().map(|(p, t, why)| serde_json::json!({"pattern": p, "t_s": t, "reason": why})).collect::<Vec<_>>(),
            "sweep": r.sweep.iter().map(|s| serde_json::json!({"velocity_um_s": s.velocity_um_s, "tracked": s.tracked,
                "updates": s.updates, "max_err_nm": num(s.max_err_nm), "lost": s.lost})).collect::<Vec<_>>(),
            "max_tracked_um_s": r.max_tracked_um_s, "min_failed_um_s": r.min_failed_um_s,
            "csv": csv, "csv_sweep": csv_sweep, "png": png, "svg": png.with_extension("svg"),
            "stats": stats_json(&r.stats),
        });
        crate::json_out::print("track", j)?;
    } else {
        let t = &cfg.tracker;
        println!("scangen track: {} preset, seed {}, {} ms", c.preset().name(), c.seed, cfg.duration_ms);
        println!(
            "  lines {} nm, {} pixels x {} samples, alpha {}, compute {} us, target period {} us ({} Hz)",
            t.line_length_nm,
            t.pixels,
            t.avg,
            t.alpha,
            t.compute_cycles as f64 / 25.0,
            t.update_period_cycles as f64 / 25.0,
            r.target_rate_hz
        );
        println!(
            "  achieved update rate: {:.1} Hz (two patterns alternately: {:.1} / {:.1} Hz each), {} overruns",
            r.achieved_rate_hz, s.rate_hz, m.rate_hz, r.overruns
        );
        println!(
            "  stationary ring: {} updates, noise (1 sigma) x {:.1} nm, y {:.1} nm; bias x {:+.1} nm, y {:+.1} nm",
            s.updates, s.noise_nm.0, s.noise_nm.1, s.bias_nm.0, s.bias_nm.1
        );
        println!(
            "  moving ring ({} um/s at {} deg): {} updates, RMS error x {:.1} nm, y {:.1} nm, max {:.1} nm",
            cfg.velocity_um_s, cfg.direction_deg, m.updates, m.rms_nm.0, m.rms_nm.1, m.max_abs_nm
        );
        for (p, t, why) in &r.lost {
            println!("  LOST pattern {p} at {t:.4} s: {why}");
        }
        if !r.sweep.is_empty() {
            println!("  velocity sweep (one ring, 1 kHz, direction {} deg):", cfg.direction_deg);
            for s in &r.sweep {
                println!(
                    "    {:7.1} um/s: {:<8} {:4} updates, max |error| {:6.1} nm{}",
                    s.velocity_um_s,
                    if s.tracked { "tracked" } else { "FAILED" },
                    s.updates,
                    s.max_err_nm,
                    s.lost.as_ref().map(|l| format!(", lost: {l}")).unwrap_or_default()
                );
            }
            match (r.max_tracked_um_s, r.min_failed_um_s) {
                (Some(v), Some(f)) => println!("  highest tracked velocity: {v:.1} um/s (lost at {f:.1} um/s)"),
                (Some(v), None) => {
                    println!("  highest tracked velocity: >= {v:.1} um/s (every sweep velocity tracked)")
                }
                (None, _) => println!("  no sweep velocity was tracked"),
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
    padded_range(v, 0.05, (0.0, 1.0))
}

/// (a) the moving ring's position over time, (b) the error of both rings, (c) the velocity sweep.
fn plot<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &TrackResult,
    cfg: &TrackConfig,
    title: &str,
) -> Result<(), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let (top, rest) = root.split_vertically(60);
    top.draw(&Text::new(title.to_string(), (20, 10), font(CAPTION).into_font()))?;
    let panels = rest.split_evenly((3, 1));
    let t_end = r.trace.last().map(|p| p.t_s).unwrap_or(1.0).max(1e-3);

    // (a) Position of the moving ring vs time.
    let mv: Vec<_> = r.trace.iter().filter(|p| p.pattern == 1).collect();
    let (lo, hi) = range_of(
        mv.iter().flat_map(|p| [p.measured_nm.0, p.measured_nm.1, p.truth_nm.0, p.truth_nm.1]).map(|v| v / 1000.0),
    );
    let mut ch = ChartBuilder::on(&panels[0])
        .caption(format!("(a) moving ring, {} µm/s at {}°", cfg.velocity_um_s, cfg.direction_deg), font(CAPTION))
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..t_end * 1000.0, lo..hi)?;
    ch.configure_mesh()
        .x_desc("time (ms)")
        .y_desc("position (µm)")
        .x_labels(6)
        .y_labels(5)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(font(TEXT))
        .axis_desc_style(font(LABEL))
        .draw()?;
    for (is_y, col, name) in [(false, BLUE, "x"), (true, VERMILLION, "y")] {
        let pick = move |v: (f64, f64)| if is_y { v.1 } else { v.0 };
        ch.draw_series(LineSeries::new(
            mv.iter().map(|p| (p.t_s * 1000.0, pick(p.truth_nm) / 1000.0)),
            col.stroke_width(2),
        ))?
        .label(format!("{name} true"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], col.stroke_width(2)));
        if is_y {
            ch.draw_series(
                mv.iter().map(|p| TriangleMarker::new((p.t_s * 1000.0, pick(p.measured_nm) / 1000.0), 5, col.filled())),
            )?
            .label(format!("{name} measured"))
            .legend(move |(x, y)| TriangleMarker::new((x + 15, y), 7, col.filled()));
        } else {
            ch.draw_series(
                mv.iter().map(|p| Circle::new((p.t_s * 1000.0, pick(p.measured_nm) / 1000.0), 4, col.filled())),
            )?
            .label(format!("{name} measured"))
            .legend(move |(x, y)| Circle::new((x + 15, y), 6, col.filled()));
        }
    }
    legend(&mut ch, SeriesLabelPosition::UpperLeft, font(TEXT))?;

    // (b) Error vs time, both rings: x blue, y orange; stationary circles, moving triangles.
    let (elo, ehi) = range_of(r.trace.iter().flat_map(|p| [p.err_nm.0, p.err_nm.1]));
    let e = elo.abs().max(ehi.abs());
    let s = &r.stationary;
    let mut ch = ChartBuilder::on(&panels[1])
        .caption(format!("(b) error; stationary σ x {:.1}, y {:.1} nm", s.noise_nm.0, s.noise_nm.1), font(CAPTION))
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..t_end * 1000.0, -e..e)?;
    ch.configure_mesh()
        .x_desc("time (ms)")
        .y_desc("error (nm)")
        .x_labels(6)
        .y_labels(5)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{:.0}", v.round() + 0.0))
        .label_style(font(TEXT))
        .axis_desc_style(font(LABEL))
        .draw()?;
    for (pat, is_y, col, name) in [
        (0, false, BLUE, "stationary x"),
        (0, true, ORANGE, "stationary y"),
        (1, false, BLUE, "moving x"),
        (1, true, ORANGE, "moving y"),
    ] {
        let pts = r.trace.iter().filter(|p| p.pattern == pat);
        let at =
            move |p: &scan_experiments::track::TracePoint| (p.t_s * 1000.0, if is_y { p.err_nm.1 } else { p.err_nm.0 });
        if pat == 0 {
            ch.draw_series(pts.map(|p| Circle::new(at(p), 4, col.filled())))?
                .label(name)
                .legend(move |(x, y)| Circle::new((x + 15, y), 6, col.filled()));
        } else {
            ch.draw_series(pts.map(|p| TriangleMarker::new(at(p), 5, col.stroke_width(2))))?
                .label(name)
                .legend(move |(x, y)| TriangleMarker::new((x + 15, y), 7, col.stroke_width(2)));
        }
    }
    legend(&mut ch, SeriesLabelPosition::UpperRight, font(TEXT))?;

    // (c) Velocity sweep: the largest error of each tracked run; a lost run has no error to show, so it is a
    // vertical line at its velocity, not a point.
    let range = cfg.tracker.tracking_range_nm;
    let vmax = r.sweep.iter().map(|s| s.velocity_um_s).fold(100.0, f64::max) * 1.08;
    let caption = match (r.max_tracked_um_s, r.min_failed_um_s) {
        (Some(v), Some(f)) => format!("(c) sweep: tracked to {v:.0} µm/s, lost at {f:.0}"),
        (Some(v), None) => format!("(c) sweep: all tracked up to {v:.0} µm/s"),
        (None, _) => "(c) sweep: none tracked".to_string(),
    };
    let mut ch = ChartBuilder::on(&panels[2])
        .caption(caption, font(CAPTION))
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..vmax, 0.0..range * 1.15)?;
    ch.configure_mesh()
        .x_desc("velocity (µm/s)")
        .y_desc("max |error| (nm)")
        .x_labels(6)
        .y_labels(5)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(font(TEXT))
        .axis_desc_style(font(LABEL))
        .draw()?;
    ch.draw_series(LineSeries::new([(0.0, range), (vmax, range)], GREY.stroke_width(3)))?
        .label(format!("tracking range {range} nm"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], GREY.stroke_width(3)));
    ch.draw_series(
        r.sweep.iter().filter(|s| s.tracked).map(|s| Circle::new((s.velocity_um_s, s.max_err_nm), 8, BLUE.filled())),
    )?
    .label("tracked: max |error|")
    .legend(move |(x, y)| Circle::new((x + 15, y), 7, BLUE.filled()));
    let lost: Vec<f64> = r.sweep.iter().filter(|s| !s.tracked).map(|s| s.velocity_um_s).collect();
    if !lost.is_empty() {
        ch.draw_series(
            lost.iter().map(|&v| PathElement::new(vec![(v, 0.0), (v, range * 1.15)], VERMILLION.stroke_width(3))),
        )?
        .label("lost (no error value)")
        .legend(|(x, y)| PathElement::new(vec![(x + 15, y - 12), (x + 15, y + 12)], VERMILLION.stroke_width(3)));
    }
    legend(&mut ch, SeriesLabelPosition::UpperLeft, font(TEXT))?;
    Ok(())
}
