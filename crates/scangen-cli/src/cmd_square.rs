//! `scangen square`: the paper's Fig. 9, closed-loop trajectory control of the robot along a 16 um square at
//! 320 um/s, positions from line-scan tracking at 1 kHz through the scan core, brightness/contrast tracking
//! against a drifting SEM (`scan_experiments::square`). Writes the figure, the time series and optionally an RTL
//! waveform.

use std::error::Error;
use std::path::{Path, PathBuf};

use clap::Args;
use clap::ValueEnum;
use indicatif::ProgressBar;
use plotters::coord::Shift;
use plotters::prelude::*;
use rtl_sim::RtlCore;
use scan_experiments::square::{self, Init, PathSpec, SquareConfig, SquareError, SquareObserver, SquareResult};
use scan_experiments::Preset;

use crate::cmd_plot::{
    cell, legend, lockstep_exit, num, padded_range, positive_f64, stats_json, stats_lines, write_csv, PresetArg,
};
use crate::fig::{self, CAPTION, LABEL, TEXT};
use crate::json_out::xy;
use crate::out::OutDir;

/// Size of the full RTL trace of `square` (MB per simulated ms), as --vcd's note says it. Measured:
/// `scangen square --side-um 2 --edge-ms 10 --vcd s.vcd --vcd-ms 0.5` wrote 9.92 MB (794 B per cycle).
const VCD_MB_PER_MS: u32 = 20;

/// Exit code when the pattern was lost for good or not found at the start (the run is incomplete).
pub const EXIT_LOST: i32 = 3;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum InitArg {
    /// Start from the truth: the ring alone on the specimen at the path's start (the paper's run).
    Truth,
    /// From an unknown start: the work cell, the firmware finds the tool at low magnification and zooms onto its
    /// ring (template matching on images the core acquires); recovers a lost pattern by images.
    Image,
}

fn parse_point(s: &str) -> Result<(f64, f64), String> {
    let (x, y) = s.split_once(',').ok_or_else(|| format!("`{s}`: expected X,Y (um)"))?;
    let p = |v: &str| v.trim().parse::<f64>().map_err(|e| format!("`{v}`: {e}"));
    let (x, y) = (p(x)?, p(y)?);
    if !(x.is_finite() && y.is_finite()) {
        return Err(format!("`{s}`: not finite"));
    }
    Ok((x, y))
}

#[derive(Args, Debug)]
pub struct SquareArgs {
    /// Scenario file (TOML; see scenarios/): path, preset, seed, drift, robot. Options given here override it.
    #[arg(long, value_name = "FILE.toml")]
    pub scenario: Option<PathBuf>,
    /// Side of the square (um; default 16, at most 16.2 so that the scan lines stay in the 20 um field).
    #[arg(long, value_parser = positive_f64, allow_negative_numbers = true)]
    pub side_um: Option<f64>,
    /// Duration of each edge (ms; default 50, i.e. 320 um/s for 16 um).
    #[arg(long, value_parser = positive_f64, allow_negative_numbers = true)]
    pub edge_ms: Option<f64>,
    /// SEM conditions (default tungsten).
    #[arg(long, value_enum)]
    pub preset: Option<PresetArg>,
    /// SE detector model (default: the preset's, et): et, et-poor or ideal (background level kept).
    #[arg(long, value_parser = crate::cmd_plot::parse_detector)]
    pub detector: Option<sem_sim::Detector>,
    /// Seed of the SEM's noise and of the robot's disturbances (default 1).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run the golden model alone (about 2x faster) instead of the RTL in lockstep with it.
    #[arg(long)]
    pub golden_only: bool,
    /// Position estimator: `refined` (template fit from the refinement unit's sums, SPEC section 14; the CoG for
    /// capture and fallback) or `cog` (the thresholded CoG alone).
    #[arg(long, default_value = "refined", value_parser = ["refined", "cog"])]
    pub estimator: String,
    /// Control law: `compensated` (default: latency compensation, corner-timed feedforward, amplitude step law;
    /// crate scan-control) or `paper` (the PID (10) on the measured error, mean-velocity feedforward,
    /// full-amplitude steps at f = Kf |d|)
    #[arg(long, default_value = "compensated", value_parser = ["compensated", "paper"])]
    pub control: String,
    /// No drift of the SEM's brightness, contrast and gain.
    #[arg(long)]
    pub no_drift: bool,
    /// No brightness/contrast tracking (the SEM drifts freely).
    #[arg(long)]
    pub no_bc_tracking: bool,
    /// Output folder for the CSVs, the PNG and the SVG (default out/square/; existing files are refused unless
    /// --force).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Trace every RTL signal (Verilator) to this VCD file for the first --vcd-ms of the run (refused if the
    /// file exists, unless --force). Large: about 20 MB per simulated millisecond.
    #[arg(long, value_name = "PATH")]
    pub vcd: Option<PathBuf>,
    /// How much of the run --vcd traces (ms of simulated time, from reset).
    #[arg(long, default_value_t = 2.0, value_parser = positive_f64, allow_negative_numbers = true)]
    pub vcd_ms: f64,
    /// Print the summary as JSON (docs/schema/square.schema.json).
    #[arg(long)]
    pub json: bool,
    /// Where the ring is at the start: the truth (default, the paper's run) or found by images from an unknown
    /// start (`make run`).
    #[arg(long, value_enum)]
    pub init: Option<InitArg>,
    /// --init image: the tool's reference point at the start (um, stage), instead of the random pose of --seed.
    #[arg(long, value_parser = parse_point, allow_negative_numbers = true, value_name = "X,Y")]
    pub start_um: Option<(f64, f64)>,
    /// --init image: a lost pattern ends the run instead of being recovered by images.
    #[arg(long)]
    pub no_recover: bool,
    /// How the positions reach the robot controller: `direct` (Rust values, the default) or `can` (a CAN 2.0A
    /// frame per position at 1 Mbit/s through the golden CAN node, the bus and the controller's receiver).
    #[arg(long, value_enum)]
    pub link: Option<LinkArg>,
    /// --link can: run the CAN node's RTL in lockstep with its golden model (slower) instead of the golden model.
    #[arg(long)]
    pub can_rtl: bool,
}

/// `--link`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LinkArg {
    Direct,
    Can,
}

/// The configuration the options (and the scenario) describe.
pub fn config_of(a: &SquareArgs) -> Result<SquareConfig, Box<dyn Error>> {
    let mut cfg = match &a.scenario {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("cannot read scenario {}: {e}", p.display()))?;
            SquareConfig::from_scenario(&text, &p.display().to_string())?.0
        }
        None => SquareConfig::new(Preset::Tungsten, 1),
    };
    if let Some(p) = a.preset {
        cfg.set_preset(p.into());
    }
    if let Some(d) = a.detector {
        cfg.sem = cfg.sem.clone().with_detector(d);
    }
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    cfg.golden_only |= a.golden_only;
    cfg.estimator = scan_experiments::refine::Estimator::parse(&a.estimator)?;
    cfg.control = if a.control == "paper" { square::ControlLaw::Paper } else { square::ControlLaw::Compensated };
    if a.no_drift {
        cfg.drift = square::Drift::none();
    }
    if a.no_bc_tracking {
        cfg.bc.enabled = false;
    }
    if a.side_um.is_some() || a.edge_ms.is_some() {
        match &mut cfg.path {
            PathSpec::Square { side_nm, edge_s, .. } => {
                if let Some(v) = a.side_um {
                    *side_nm = v * 1000.0;
                }
                if let Some(v) = a.edge_ms {
                    *edge_s = v * 1e-3;
                }
            }
            PathSpec::Waypoints { .. } => {
                return Err(
                    "--side-um and --edge-ms apply to a square; the scenario describes a [path] of waypoints".into()
                )
            }
        }
    }
    if let PathSpec::Square { side_nm, .. } = cfg.path {
        let max = 2.0 * cfg.vertex_limit_nm();
        if side_nm > max {
            return Err(format!(
                "--side-um {}: allowed 0 < side ..= {} um (the square plus half a {} um scan line on each side must fit the {} um field)",
                side_nm / 1000.0,
                max / 1000.0,
                cfg.tracker.line_length_nm / 1000.0,
                cfg.sem.field_of_view_nm / 1000.0
            )
            .into());
        }
    }
    match a.init {
        Some(InitArg::Truth) => cfg.init = Init::Truth,
        Some(InitArg::Image) if !matches!(cfg.init, Init::Image { .. }) => cfg.init = Init::image(),
        _ => {}
    }
    if let Some((x, y)) = a.start_um {
        let Init::Image { start_nm, .. } = &mut cfg.init else {
            return Err("--start-um places the tool of an image-initialised run: add --init image".into());
        };
        let half = sem_sim::SceneConfig::workcell().half_range_nm() / 1000.0;
        if !(x.abs() <= half && y.abs() <= half) {
            return Err(
                format!("--start-um {x},{y}: allowed each coordinate within +-{half} um (the working range)").into()
            );
        }
        *start_nm = Some((x * 1000.0, y * 1000.0));
    }
    if a.no_recover {
        cfg.recover = false;
    }
    match a.link {
        Some(LinkArg::Can) => cfg.link = square::Link::can(a.can_rtl),
        Some(LinkArg::Direct) => cfg.link = square::Link::Direct,
        None => {}
    }
    if a.can_rtl && !matches!(cfg.link, square::Link::Can { .. }) {
        return Err("--can-rtl runs the CAN node's RTL: add --link can".into());
    }
    if a.vcd.is_some() && cfg.golden_only {
        return Err("--vcd traces the Verilated RTL: drop --golden-only (and golden_only in the scenario)".into());
    }
    cfg.validate()?;
    Ok(cfg)
}

/// Progress bar and RTL tracing.
struct Watch {
    bar: ProgressBar,
    vcd: Option<(PathBuf, u64)>,
    tracing: bool,
    done: bool,
    error: Option<String>,
}

impl SquareObserver for Watch {
    fn progress(&mut self, done_s: f64, total_s: f64) {
        self.bar.set_length((total_s * 1000.0).round() as u64);
        self.bar.set_position((done_s * 1000.0).round() as u64);
    }

    fn rtl(&mut self, core: &mut RtlCore, cycle: u64, last: bool) {
        let Some((path, until)) = &self.vcd else { return };
        if !self.tracing && !self.done {
            match core.trace_to(path) {
                Ok(()) => self.tracing = true,
                Err(e) => {
                    self.error = Some(format!("--vcd {}: {e}", path.display()));
                    self.done = true;
                }
            }
        }
        if self.tracing && (cycle >= *until || last) {
            core.trace_close();
            self.tracing = false;
            self.done = true;
        }
    }

    fn wake_at(&self) -> Option<u64> {
        self.vcd.as_ref().filter(|_| self.tracing).map(|(_, until)| *until)
    }

    fn wants_rtl(&self) -> bool {
        self.vcd.is_some()
    }
}

pub fn run(a: SquareArgs) -> Result<i32, Box<dyn Error>> {
    let cfg = config_of(&a)?;
    let dir =
        OutDir::prepare(a.out.as_deref(), "square", &["square.csv", "square_trace.csv", "square.png", "square.svg"])?;
    if let Some(v) = &a.vcd {
        crate::out::fresh_file(v, "--vcd")?;
        eprintln!(
            "note: --vcd traces every RTL signal for the first {} ms to {}: about {} MB per ms",
            a.vcd_ms,
            v.display(),
            VCD_MB_PER_MS
        );
    }
    let bar = crate::ui::bar("square", (cfg.run_s() * 1000.0).round() as u64, "ms simulated");
    let mut watch = Watch {
        bar,
        vcd: a.vcd.clone().map(|p| (p, (a.vcd_ms * 1e-3 * 25e6).round() as u64)),
        tracing: false,
        done: false,
        error: None,
    };
    let r = match square::run_observed(&cfg, &mut watch) {
        Ok(r) => r,
        Err(SquareError::NotFound(why)) => {
            watch.bar.finish_and_clear();
            if a.json {
                crate::json_out::print(
                    "square",
                    serde_json::json!({
                        "seed": cfg.seed,
                        "init": {"method": cfg.init.name(), "found": false, "reason": why},
                        "recoveries": [],
                    }),
                )?;
            } else {
                println!("scangen square: initialisation by images did not find the ring (seed {}): {why}", cfg.seed);
            }
            return Ok(EXIT_LOST);
        }
        Err(e) => return Err(e.into()),
    };
    watch.bar.finish_and_clear();
    if let Some(e) = watch.error {
        return Err(e.into());
    }
    let csv = dir.path("square.csv");
    let csv_trace = dir.path("square_trace.csv");
    let png = dir.path("square.png");
    write_series(&csv, &r)?;
    write_trace(&csv_trace, &r)?;
    let title = format!(
        "Trajectory control, seed {}{}",
        cfg.seed,
        if r.stats.lockstep { ", RTL in lockstep" } else { ", golden model" }
    );
    crate::figure!(&png, (fig::WIDTH, 2700), |root| plot(&root, &r, &cfg, &title));
    if a.json {
        crate::json_out::print("square", json(&cfg, &r, &csv, &csv_trace, &png, a.vcd.as_deref()))?;
    } else {
        print_summary(&cfg, &r);
        println!(
            "  wrote {}, {}, {} and {}{}",
            csv.display(),
            csv_trace.display(),
            png.display(),
            png.with_extension("svg").display(),
            a.vcd.as_ref().map(|v| format!(" and {}", v.display())).unwrap_or_default()
        );
    }
    let code = lockstep_exit(&r.stats);
    Ok(if code != 0 {
        code
    } else if r.lost.len() > r.recoveries.len() {
        EXIT_LOST
    } else {
        0
    })
}

fn describe_short(cfg: &SquareConfig) -> String {
    match &cfg.path {
        PathSpec::Square { side_nm, edge_s, .. } => {
            format!("{} µm square at {:.0} µm/s", side_nm / 1000.0, side_nm / edge_s / 1000.0)
        }
        PathSpec::Waypoints { waypoints, .. } => format!("{} waypoints", waypoints.len()),
    }
}

fn opt_ms(v: Option<f64>) -> String {
    v.map(|t| format!("{:.2} ms", t * 1000.0)).unwrap_or_else(|| "never".into())
}

/// Whether the run is the paper's square (16 um, 50 ms per edge), so that its figures apply.
fn is_papers(cfg: &SquareConfig) -> bool {
    matches!(cfg.path, PathSpec::Square { side_nm, edge_s, .. } if side_nm == 16_000.0 && edge_s == 0.05)
}

fn print_summary(cfg: &SquareConfig, r: &SquareResult) {
    let paper = |s: &str| if is_papers(cfg) { format!(" (paper: {s})") } else { String::new() };
    println!("scangen square: {}, {} preset, seed {}", cfg.path.describe(), cfg.preset.name(), cfg.seed);
    let t = &cfg.tracker;
    println!(
        "  tracking: {} nm lines, {} pixels x {} samples, compute {} us, period {} us; robot latency {} us; lead-in {} ms, settle {} ms",
        t.line_length_nm,
        t.pixels,
        t.avg,
        t.compute_cycles as f64 / 25.0,
        t.update_period_cycles as f64 / 25.0,
        cfg.robot.latency_s * 1e6,
        cfg.lead_in_ms,
        cfg.settle_ms
    );
    println!(
        "  per-edge duration (from the edge's start until within {} nm of its end; planned):",
        cfg.corner_tolerance_nm
    );
    for e in &r.edges {
        println!(
            "    edge {}: {:>9} (planned {:.2} ms), closest {:.1} nm, deviation max {:.1} nm, RMS {:.1} nm",
            e.index,
            opt_ms(e.duration_s),
            e.planned_s * 1000.0,
            e.closest_nm,
            e.deviation.max_nm,
            e.deviation.rms_nm
        );
    }
    let d = &r.deviation_true;
    let m = &r.deviation_mid_edge;
    let k = &r.deviation_tracked;
    println!(
        "  deviation from the path (true position): max {:.1} nm, RMS {:.1} nm; mid-edge (corners +-{} ms excluded): max {:.1} nm, RMS {:.1} nm{}",
        d.max_nm,
        d.rms_nm,
        cfg.corner_window_ms,
        m.max_nm,
        m.rms_nm,
        paper("< 120 nm from the edge")
    );
    println!(
        "  deviation from the path (tracked positions): max {:.1} nm, RMS {:.1} nm over {} updates",
        k.max_nm, k.rms_nm, k.samples
    );
    println!(
        "  following error |p(t) - position|: max {:.1} nm, RMS {:.1} nm",
        r.following_error.max_nm, r.following_error.rms_nm
    );
    let stays = match (r.total_time_s, r.settled_time_s) {
        (Some(_), Some(t)) => format!("stays within it from {:.2} ms", t * 1000.0),
        (Some(_), None) => format!(
            "does not stay within it (the loop follows the tracking noise, 1 sigma {:.0} nm at rest, beyond the {} nm dead band)",
            r.rest_noise_nm.0.max(r.rest_noise_nm.1),
            cfg.controller_config().dead_band_nm
        ),
        _ => String::new(),
    };
    println!(
        "  total time: {} until within {} nm of the end point{}; {stays}",
        opt_ms(r.total_time_s),
        cfg.final_tolerance_nm,
        paper("a little over 200 ms"),
    );
    println!(
        "  update rate: {:.1} Hz (target {:.0} Hz), {} updates, {} overruns, {} saturated; tracking noise (1 sigma) in motion x {:.1} nm, y {:.1} nm, at rest x {:.1} nm, y {:.1} nm",
        r.achieved_rate_hz,
        r.target_rate_hz,
        r.updates,
        r.overruns,
        r.saturated_updates,
        r.tracking_noise_nm.0,
        r.tracking_noise_nm.1,
        r.rest_noise_nm.0,
        r.rest_noise_nm.1
    );
    println!(
        "  robot: {} steps, {} slips; line placements clamped to the DAC range: {}",
        r.robot_steps, r.robot_slips, r.placements_clamped
    );
    if let Some(c) = &r.can {
        println!(
            "  CAN link (1 Mbit/s{}): {} position frames, {} lost, {} duplicated, {} CRC errors, {} error frames; position age (ready -> accepted) median {:.3} ms, max {:.3} ms",
            if c.lockstep_cycles > 0 { ", RTL node in lockstep" } else { ", golden node" },
            c.frames, c.lost, c.duplicated, c.crc_errors, c.rejected, c.position_age_ms.median, c.position_age_ms.max
        );
    }
    match &r.init {
        None => println!("  initialisation: from the truth (ring placed at the path's start)"),
        Some(i) => println!(
            "  initialisation by images: tool from ({:.1}, {:.1}) um; locked {} after the start (imaging {:.1}, matching {:.1} budget, zoom {:.1}, priming {:.1} ms), hand-over {:.0} nm and first position {} from the ring",
            i.tool_start_nm.0 / 1000.0,
            i.tool_start_nm.1 / 1000.0,
            i.lock_time_ms().map_or("never".into(), |t| format!("{t:.1} ms")),
            i.imaging_ms,
            i.matching_ms,
            i.zoom_ms,
            i.priming_ms,
            i.handover_error_nm,
            i.lock_error_nm.map_or("-".into(), |e| format!("{e:.1} nm"))
        ),
    }
    if let Some((t, (dx, dy))) = r.slip {
        println!("  forced slip at {:.2} ms path time: ({:.2}, {:.2}) um", t * 1000.0, dx / 1000.0, dy / 1000.0);
    }
    for v in &r.recoveries {
        println!(
            "  recovered: lost at {:.2} ms path time ({}), re-locked {:.2} ms later after {} image(s), window {:.1} um",
            v.lost_at_s * 1000.0,
            v.reason,
            v.recovered_after_s * 1000.0,
            v.images,
            v.window_nm / 1000.0
        );
    }
    if r.lost.is_empty() {
        println!("  lost events: 0");
    }
    for l in &r.lost {
        println!(
            "  LOST at {:.2} ms (last known ({:.1}, {:.1}) nm): {}; robot stopped",
            l.t_s * 1000.0,
            l.last_known_nm.0,
            l.last_known_nm.1,
            l.reason
        );
    }
    let bc = &r.bc;
    let (db, dc, gf) = bc.drift_at_end;
    println!("  SEM drift at the end: brightness {db:+.4}, contrast {dc:+.4}, detector gain x{gf:.3}");
    match bc.set_points {
        Some((d_b, d_d)) if bc.enabled => {
            println!(
                "  brightness/contrast tracking: set points p_max {d_b:.0}, p_min {d_d:.0} LSB; final p_max {:.0} ({:+.1} %), p_min {:.0} ({:+.1} %); without tracking {}",
                bc.final_pmax,
                bc.final_rel_err.0 * 100.0,
                bc.final_pmin,
                bc.final_rel_err.1 * 100.0,
                bc.untracked_final
                    .map(|(b, d)| format!("{b:.0} ({:+.1} %) / {d:.0} ({:+.1} %)", (b / d_b - 1.0) * 100.0, (d / d_d - 1.0) * 100.0))
                    .unwrap_or_default()
            );
            println!(
                "    {} lines fed, {} skipped (extreme on an ADC rail); firmware settings b {:.4}, c {:.4}",
                bc.lines_fed, bc.lines_skipped, bc.fw_final.0, bc.fw_final.1
            );
        }
        _ => println!("  brightness/contrast tracking: off"),
    }
    println!("{}", stats_lines(&r.stats));
}

fn json(
    cfg: &SquareConfig,
    r: &SquareResult,
    csv: &Path,
    csv_trace: &Path,
    png: &Path,
    vcd: Option<&Path>,
) -> serde_json::Value {
    let dev = |d: &square::Deviation| serde_json::json!({"max_nm": num(d.max_nm), "rms_nm": num(d.rms_nm), "samples": d.samples});
    let init_j = match &r.init {
        None => serde_json::json!({"method": "truth", "lock_time_ms": null, "lock_error_nm": null}),
        Some(i) => serde_json::json!({
                "method": i.method, "found": true, "lock_time_ms": i.lock_time_ms().map(num),
                "lock_error_nm": i.lock_error_nm.map(num), "handover_error_nm": num(i.handover_error_nm),
                "tool_start_um": xy(i.tool_start_nm.0 / 1000.0, i.tool_start_nm.1 / 1000.0),
                "view_centre_um": xy(i.view_centre_nm.0 / 1000.0, i.view_centre_nm.1 / 1000.0),
                "coarse_score": i.coarse_score, "fine_score": i.fine_score,
                "breakdown_ms": {"imaging": num(i.imaging_ms), "matching": num(i.matching_ms), "zoom": num(i.zoom_ms),
                    "priming": num(i.priming_ms)},
                "matching_wall_ms": i.matching_wall_ms}),
    };
    let slip_j = r.slip.map(|(t, (dx, dy))| serde_json::json!({"at_ms": t * 1000.0, "dx_nm": dx, "dy_nm": dy}));
    let rec_j = r
        .recoveries
        .iter()
        .map(|v| {
            serde_json::json!({
            "lost_at_ms": v.lost_at_s * 1000.0, "recovered_after_ms": v.recovered_after_s * 1000.0,
            "reason": v.reason, "images": v.images, "window_um": v.window_nm / 1000.0,
            "relocked_at_nm": xy(v.relocked_at_nm.0, v.relocked_at_nm.1)})
        })
        .collect::<Vec<_>>();
    let bc = &r.bc;
    // --link can: the issue-13 names (frames, lost, duplicated, crc_errors, position_age_ms) and more.
    let can_j = r.can.map(|c| {
        serde_json::json!({
            "frames": c.frames, "lost": c.lost, "duplicated": c.duplicated, "crc_errors": c.crc_errors,
            "position_age_ms": {"median": c.position_age_ms.median, "max": c.position_age_ms.max},
            "rejected": c.rejected, "repeats_dropped": c.repeats_dropped, "in_flight": c.in_flight,
            "tec": c.tec, "overflows": c.overflows, "rtl_lockstep_cycles": c.lockstep_cycles})
    });
    serde_json::json!({
        "seed": cfg.seed, "preset": cfg.preset.name(), "path": cfg.path.describe(),
        "edges": r.edges.iter().map(|e| serde_json::json!({
            "index": e.index, "start_nm": xy(e.start_nm.0, e.start_nm.1), "end_nm": xy(e.end_nm.0, e.end_nm.1),
            "planned_s": e.planned_s, "duration_s": e.duration_s, "closest_nm": num(e.closest_nm),
            "deviation": dev(&e.deviation)})).collect::<Vec<_>>(),
        "corner_tolerance_nm": cfg.corner_tolerance_nm,
        "deviation_true": dev(&r.deviation_true), "deviation_mid_edge": dev(&r.deviation_mid_edge),
        "deviation_tracked": dev(&r.deviation_tracked), "following_error": dev(&r.following_error),
        "total_time_s": r.total_time_s, "settled_time_s": r.settled_time_s, "final_tolerance_nm": cfg.final_tolerance_nm,
        "updates": r.updates, "achieved_rate_hz": num(r.achieved_rate_hz), "target_rate_hz": r.target_rate_hz,
        "overruns": r.overruns, "saturated_updates": r.saturated_updates,
        "tracking_noise_nm": xy(r.tracking_noise_nm.0, r.tracking_noise_nm.1),
        "tracking_bias_nm": xy(r.tracking_bias_nm.0, r.tracking_bias_nm.1),
        "rest_noise_nm": xy(r.rest_noise_nm.0, r.rest_noise_nm.1),
        "robot": {"steps": r.robot_steps, "slips": r.robot_slips},
        "placements_clamped": r.placements_clamped, "placements_refused": r.placements_refused,
        "lost": r.lost.iter().map(|l| serde_json::json!({"t_s": l.t_s, "reason": l.reason,
            "last_known_nm": xy(l.last_known_nm.0, l.last_known_nm.1)})).collect::<Vec<_>>(),
        "brightness_contrast": {
            "enabled": bc.enabled, "set_points": bc.set_points.map(|(b, d)| serde_json::json!({"pmax": b, "pmin": d})),
            "final_pmax": num(bc.final_pmax), "final_pmin": num(bc.final_pmin),
            "final_rel_err": {"pmax": num(bc.final_rel_err.0), "pmin": num(bc.final_rel_err.1)},
            "max_rel_err": {"pmax": num(bc.max_rel_err.0), "pmin": num(bc.max_rel_err.1)},
            "untracked_final": bc.untracked_final.map(|(b, d)| serde_json::json!({"pmax": num(b), "pmin": num(d)})),
            "lines_fed": bc.lines_fed, "lines_skipped": bc.lines_skipped,
            "drift_at_end": {"brightness": num(bc.drift_at_end.0), "contrast": num(bc.drift_at_end.1),
                "detector_gain_factor": num(bc.drift_at_end.2)},
            "firmware_final": {"brightness": num(bc.fw_final.0), "contrast": num(bc.fw_final.1)},
        },
        "init": init_j, "slip": slip_j, "recoveries": rec_j,
        "link": cfg.link.name(), "control": cfg.control.name(), "can": can_j,
        "csv": csv, "csv_trace": csv_trace, "png": png, "svg": png.with_extension("svg"), "vcd": vcd,
        "stats": stats_json(&r.stats),
    })
}

fn write_series(path: &Path, r: &SquareResult) -> Result<(), String> {
    write_csv(
        path,
        &[
            "t_ms",
            "segment",
            "set_x_nm",
            "set_y_nm",
            "true_x_nm",
            "true_y_nm",
            "tracked_x_nm",
            "tracked_y_nm",
            "x_line_t_ms",
            "y_line_t_ms",
            "deviation_nm",
            "tracked_deviation_nm",
            "error_x_nm",
            "error_y_nm",
            "tracking_err_x_nm",
            "tracking_err_y_nm",
            "frequency_hz",
            "saturated",
            "brightness",
            "contrast",
            "detector_gain",
            "fw_brightness",
            "fw_contrast",
            "pmin",
            "pmax",
        ],
        r.series.iter().map(|p| {
            vec![
                format!("{:.4}", p.t_s * 1000.0),
                p.segment.to_string(),
                cell(p.set_point_nm.0),
                cell(p.set_point_nm.1),
                cell(p.true_nm.0),
                cell(p.true_nm.1),
                cell(p.tracked_nm.0),
                cell(p.tracked_nm.1),
                format!("{:.4}", p.line_t_s.0 * 1000.0),
                format!("{:.4}", p.line_t_s.1 * 1000.0),
                cell(p.deviation_nm),
                cell(p.tracked_deviation_nm),
                cell(p.error_nm.0),
                cell(p.error_nm.1),
                cell(p.tracking_error_nm.0),
                cell(p.tracking_error_nm.1),
                cell(p.frequency_hz),
                (p.saturated as u8).to_string(),
                format!("{:.6}", p.brightness),
                format!("{:.6}", p.contrast),
                format!("{:.6}", p.detector_gain),
                format!("{:.6}", p.fw_brightness),
                format!("{:.6}", p.fw_contrast),
                cell(p.pmin),
                cell(p.pmax),
            ]
        }),
    )
}

/// The true motion every 20 us (every tenth trace sample at the default 2 us).
fn write_trace(path: &Path, r: &SquareResult) -> Result<(), String> {
    let step = (20e-6 / trace_dt(r)).round().max(1.0) as usize;
    write_csv(
        path,
        &["t_ms", "true_x_nm", "true_y_nm", "set_x_nm", "set_y_nm", "deviation_nm"],
        r.trace.iter().step_by(step).map(|p| {
            let s = r.set_point(p.t_s);
            vec![
                format!("{:.4}", p.t_s * 1000.0),
                cell(p.x_nm),
                cell(p.y_nm),
                cell(s.0),
                cell(s.1),
                cell(r.path.distance_to_polyline_nm((p.x_nm, p.y_nm))),
            ]
        }),
    )
}

fn trace_dt(r: &SquareResult) -> f64 {
    if r.trace.len() >= 2 {
        r.trace[1].t_s - r.trace[0].t_s
    } else {
        1.0
    }
}

fn range_of(v: impl Iterator<Item = f64>, pad_frac: f64) -> (f64, f64) {
    padded_range(v, pad_frac, (0.0, 1.0))
}

/// Fig. 9 and more: (a) x and y over time with the set points, (b) the path in the plane, (c) the deviation
/// from the path over time, (d) brightness/contrast tracking.
fn plot<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &SquareResult,
    cfg: &SquareConfig,
    title: &str,
) -> Result<(), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let (top, rest) = root.split_vertically(60);
    top.draw(&Text::new(title.to_string(), (20, 10), fig::font(CAPTION).into_font()))?;
    let panels = rest.split_evenly((4, 1));
    let (pa, pb, pc, pd) = (&panels[0], &panels[1], &panels[2], &panels[3]);
    let font = fig::font(TEXT);
    let desc = fig::font(LABEL);
    let cap = fig::font(CAPTION);
    let blue = fig::BLUE;
    let orange = fig::ORANGE;
    let grey = fig::GREY;
    let ms = |t: f64| t * 1000.0;
    let t_lo = ms(r.trace.first().map_or(0.0, |p| p.t_s));
    let t_hi = ms(r.trace.last().map_or(1.0, |p| p.t_s)).max(t_lo + 1e-3);
    let step = ((r.trace.len() / 4000).max(1)).min(r.trace.len().max(1));
    let tr: Vec<_> = r.trace.iter().step_by(step).collect();

    // (a) x and y over time.
    let (lo, hi) = range_of(tr.iter().flat_map(|p| [p.x_nm, p.y_nm]).map(|v| v / 1000.0), 0.06);
    let total = r.total_time_s.map(|t| format!("{:.1} ms", t * 1000.0)).unwrap_or_else(|| "not reached".into());
    let mut ch = ChartBuilder::on(pa)
        .caption(format!("(a) position; total time {total}"), cap)
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(t_lo..t_hi, lo..hi)?;
    ch.configure_mesh()
        .x_desc("path time (ms)")
        .y_desc("position (µm)")
        .y_labels(6)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| {
            if hi - lo < 8.0 {
                format!("{:.1}", (v * 10.0).round() / 10.0 + 0.0)
            } else {
                format!("{:.0}", v.round() + 0.0)
            }
        })
        .label_style(font)
        .axis_desc_style(desc)
        .draw()?;
    // Robot: thick light lines; set points: dashed dark lines of the same hue on top, so both stay visible.
    for (is_y, robot, set, name) in [(false, fig::SKY_BLUE, blue, "x"), (true, orange, fig::VERMILLION, "y")] {
        let pick = move |p: (f64, f64)| if is_y { p.1 } else { p.0 };
        ch.draw_series(LineSeries::new(
            tr.iter().map(|p| (ms(p.t_s), pick((p.x_nm, p.y_nm)) / 1000.0)),
            robot.stroke_width(7),
        ))?
        .label(format!("{name} robot"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], robot.stroke_width(7)));
        ch.draw_series(DashedLineSeries::new(
            tr.iter().map(|p| (ms(p.t_s), pick(r.set_point(p.t_s)) / 1000.0)),
            14,
            8,
            set.stroke_width(3),
        ))?
        .label(format!("{name} set point"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], set.stroke_width(3)));
    }
    legend(&mut ch, SeriesLabelPosition::UpperRight, font)?;

    // (b) the path in the plane.
    let verts = cfg.path.vertices();
    let (xlo, xhi) = range_of(verts.iter().map(|v| v.0 / 1000.0).chain(tr.iter().map(|p| p.x_nm / 1000.0)), 0.08);
    let (ylo, yhi) = range_of(verts.iter().map(|v| v.1 / 1000.0).chain(tr.iter().map(|p| p.y_nm / 1000.0)), 0.08);
    let (cx, cy, half) = ((xlo + xhi) / 2.0, (ylo + yhi) / 2.0, ((xhi - xlo).max(yhi - ylo)) / 2.0);
    let mut ch = ChartBuilder::on(pb)
        .caption(format!("(b) in the plane: {}", describe_short(cfg)), cap)
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)?;
    ch.configure_mesh().x_desc("x (µm)").y_desc("y (µm)").label_style(font).axis_desc_style(desc).draw()?;
    ch.draw_series(LineSeries::new(verts.iter().map(|v| (v.0 / 1000.0, v.1 / 1000.0)), BLACK.stroke_width(2)))?
        .label("path")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], BLACK.stroke_width(2)));
    ch.draw_series(LineSeries::new(tr.iter().map(|p| (p.x_nm / 1000.0, p.y_nm / 1000.0)), blue.stroke_width(3)))?
        .label("robot")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], blue.stroke_width(3)));
    ch.draw_series(
        r.series.iter().map(|p| Circle::new((p.tracked_nm.0 / 1000.0, p.tracked_nm.1 / 1000.0), 4, orange.filled())),
    )?
    .label("tracked")
    .legend(move |(x, y)| Circle::new((x + 15, y), 6, orange.filled()));
    if !r.lost.is_empty() {
        ch.draw_series(r.lost.iter().map(|l| {
            Cross::new((l.last_known_nm.0 / 1000.0, l.last_known_nm.1 / 1000.0), 12, fig::VERMILLION.stroke_width(4))
        }))?
        .label("lost (last known)")
        .legend(|(x, y)| Cross::new((x + 15, y), 9, fig::VERMILLION.stroke_width(4)));
    }
    legend(&mut ch, SeriesLabelPosition::UpperRight, font)?;

    // (c) deviation over time.
    let dmax = r.deviation_true.max_nm.max(r.deviation_tracked.max_nm).max(130.0) * 1.1;
    let mut ch = ChartBuilder::on(pc)
        .caption(
            format!("(c) deviation: max {:.0} nm, RMS {:.0} nm", r.deviation_true.max_nm, r.deviation_true.rms_nm),
            cap,
        )
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(t_lo..t_hi, 0.0..dmax)?;
    ch.configure_mesh()
        .x_desc("path time (ms)")
        .y_desc("distance to the path (nm)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(font)
        .axis_desc_style(desc)
        .draw()?;
    for i in 1..r.path.segments().len() {
        let t = ms(r.path.segment_start_s(i));
        ch.draw_series(LineSeries::new([(t, 0.0), (t, dmax)], grey.mix(0.5).stroke_width(1)))?;
    }
    if is_papers(cfg) {
        ch.draw_series(DashedLineSeries::new([(t_lo, 120.0), (t_hi, 120.0)], 14, 8, BLACK.stroke_width(3)))?
            .label("paper: < 120 nm")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], BLACK.stroke_width(3)));
    }
    ch.draw_series(LineSeries::new(
        tr.iter().map(|p| (ms(p.t_s), r.path.distance_to_polyline_nm((p.x_nm, p.y_nm)))),
        blue.stroke_width(2),
    ))?
    .label("robot (true)")
    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], blue.stroke_width(3)));
    ch.draw_series(r.series.iter().map(|p| Circle::new((ms(p.t_s), p.tracked_deviation_nm), 4, orange.filled())))?
        .label("tracked")
        .legend(move |(x, y)| Circle::new((x + 15, y), 6, orange.filled()));
    legend(&mut ch, SeriesLabelPosition::UpperRight, font)?;

    // (d) brightness/contrast: p_max and p_min relative to the set points.
    let bc = &r.bc;
    let caption = match (bc.enabled, bc.set_points) {
        (true, Some(_)) => format!(
            "(d) extremes: final p_max {:+.1} %, p_min {:+.1} %",
            bc.final_rel_err.0 * 100.0,
            bc.final_rel_err.1 * 100.0
        ),
        _ => "(d) line extremes (B/C tracking off)".to_string(),
    };
    let refs = bc.set_points.unwrap_or_else(|| {
        let n = r.series.len().clamp(1, 10);
        let m = |f: fn(&square::SeriesPoint) -> f64| r.series.iter().take(n).map(f).sum::<f64>() / n as f64;
        (m(|p| p.pmax), m(|p| p.pmin))
    });
    let rel = |v: f64, d: f64| (v / d - 1.0) * 100.0;
    let (b0, c0) = (cfg.sem.brightness, cfg.sem.contrast);
    let untracked = |t: f64, d: f64| {
        let (db, dc, gf) = cfg.drift.at(t);
        let off0 = scan_control::law4::pixel(0.0, b0, c0);
        let off = scan_control::law4::pixel(0.0, (b0 + db).clamp(0.0, 1.0), c0);
        (d - off0) * gf * (scan_control::law4::K1 * ((c0 + dc).clamp(0.0, 1.0) - c0)).exp() + off
    };
    let (elo, ehi) = range_of(
        r.series.iter().flat_map(|p| [rel(p.pmax, refs.0), rel(p.pmin, refs.1)]).chain(
            tr.iter().flat_map(|p| [rel(untracked(p.t_s, refs.0), refs.0), rel(untracked(p.t_s, refs.1), refs.1)]),
        ),
        0.08,
    );
    let mut ch = ChartBuilder::on(pd)
        .caption(caption, cap)
        .margin(15)
        .x_label_area_size(80)
        .y_label_area_size(110)
        .build_cartesian_2d(t_lo..t_hi, elo.min(-5.0)..ehi.max(5.0))?;
    ch.configure_mesh()
        .x_desc("path time (ms)")
        .y_desc("vs set point (%)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{:.0}", v.round() + 0.0))
        .label_style(font)
        .axis_desc_style(desc)
        .draw()?;
    ch.draw_series(r.series.iter().map(|p| Circle::new((ms(p.t_s), rel(p.pmax, refs.0)), 4, blue.filled())))?
        .label("p_max")
        .legend(move |(x, y)| Circle::new((x + 15, y), 6, blue.filled()));
    ch.draw_series(r.series.iter().map(|p| TriangleMarker::new((ms(p.t_s), rel(p.pmin, refs.1)), 5, orange.filled())))?
        .label("p_min")
        .legend(move |(x, y)| TriangleMarker::new((x + 15, y), 7, orange.filled()));
    ch.draw_series(LineSeries::new(
        tr.iter().map(|p| (ms(p.t_s), rel(untracked(p.t_s, refs.0), refs.0))),
        blue.stroke_width(2),
    ))?
    .label("p_max, untracked")
    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], blue.stroke_width(2)));
    ch.draw_series(DashedLineSeries::new(
        tr.iter().map(|p| (ms(p.t_s), rel(untracked(p.t_s, refs.1), refs.1))),
        14,
        8,
        orange.stroke_width(2),
    ))?
    .label("p_min, untracked")
    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], orange.stroke_width(2)));
    legend(&mut ch, SeriesLabelPosition::LowerLeft, font)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct T {
        #[command(flatten)]
        a: SquareArgs,
    }

    fn parse(args: &[&str]) -> Result<SquareArgs, String> {
        T::try_parse_from(std::iter::once("square").chain(args.iter().copied())).map(|t| t.a).map_err(|e| e.to_string())
    }

    #[test]
    fn defaults_are_the_papers_square() {
        let a = parse(&[]).unwrap();
        let cfg = config_of(&a).unwrap();
        assert_eq!(cfg, SquareConfig::new(Preset::Tungsten, 1));
        assert!(!cfg.golden_only);
        let a = parse(&["--side-um", "4", "--edge-ms", "12.5", "--seed", "7", "--preset", "clean", "--golden-only"])
            .unwrap();
        let cfg = config_of(&a).unwrap();
        assert_eq!(cfg.path, PathSpec::Square { origin_nm: None, side_nm: 4000.0, edge_s: 0.0125 });
        assert_eq!((cfg.seed, cfg.preset, cfg.golden_only), (7, Preset::Clean, true));
    }

    #[test]
    fn bad_options_say_what_is_allowed() {
        let e = parse(&["--side-um", "-3"]).unwrap_err();
        assert!(e.contains("--side-um") && e.contains("is not a positive finite number"), "{e}");
        let e = parse(&["--edge-ms", "0"]).unwrap_err();
        assert!(e.contains("--edge-ms") && e.contains("positive"), "{e}");
        let e = parse(&["--preset", "bogus"]).unwrap_err();
        assert!(e.contains("invalid value 'bogus'") && e.contains("tungsten"), "{e}");
        let e = parse(&["--seed", "x"]).unwrap_err();
        assert!(e.contains("--seed"), "{e}");
        let e = parse(&["--sidee-um", "3"]).unwrap_err();
        assert!(e.contains("unexpected argument '--sidee-um'"), "{e}");
        // Values clap cannot judge alone.
        let e = config_of(&parse(&["--side-um", "17"]).unwrap()).unwrap_err().to_string();
        assert!(e.contains("--side-um 17: allowed 0 < side ..= 16.2 um"), "{e}");
        let e = config_of(&parse(&["--golden-only", "--vcd", "x.vcd"]).unwrap()).unwrap_err().to_string();
        assert!(e.contains("--vcd traces the Verilated RTL"), "{e}");
        let e = config_of(&parse(&["--scenario", "/nonexistent/s.toml"]).unwrap()).unwrap_err().to_string();
        assert!(e.contains("cannot read scenario /nonexistent/s.toml"), "{e}");
    }

    #[test]
    fn scenario_files_of_the_repository_parse_and_options_override_them() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
        let sq = dir.join("square.toml");
        let a = parse(&["--scenario", sq.to_str().unwrap(), "--seed", "5"]).unwrap();
        let cfg = config_of(&a).unwrap();
        assert_eq!(cfg.seed, 5);
        assert!(matches!(cfg.path, PathSpec::Square { side_nm, .. } if side_nm == 16_000.0));
        let zz = dir.join("zigzag.toml");
        let cfg = config_of(&parse(&["--scenario", zz.to_str().unwrap()]).unwrap()).unwrap();
        assert!(matches!(cfg.path, PathSpec::Waypoints { .. }));
        let e = config_of(&parse(&["--scenario", zz.to_str().unwrap(), "--side-um", "4"]).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--side-um and --edge-ms apply to a square"), "{e}");
    }
}
