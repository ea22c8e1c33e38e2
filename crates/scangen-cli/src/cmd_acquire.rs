//! `scangen acquire`: automated initialisation from an unknown start (paper Section III-C,
//! `scan_experiments::acquire`): random start poses of the tool in the 1 x 1 mm working range, low-mag find, zoom,
//! lock; a single run (RTL in lockstep by default) with its figures, or a sweep over seeds.

use std::error::Error;
use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use plotters::coord::Shift;
use plotters::prelude::*;
use scan_experiments::acquire::{self, AcquireRun, AcquireSettings, AcquireSweep, KeptImage, MedMax};
use scan_firmware::acquire::{AcquireConfig, Mode, Outcome};
use sem_sim::Gray16;

use crate::cmd_plot::{lockstep_exit, num, positive_f64, stats_json, stats_lines, PresetArg};
use crate::fig;
use crate::json_out::xy;
use crate::out::OutDir;

/// The figures of a single run (file stems in the output folder; each written as PNG and SVG).
const FIGURES: [&str; 3] = ["acquire_coarse", "acquire_ncc", "acquire_fine"];

/// Exit code of a single run that did not lock on the target (not found, false lock, lost at priming).
pub const EXIT_NOT_LOCKED: i32 = 3;

/// How tasks and images travel between the firmware and the core.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LinkArg {
    /// The firmware on the core's ports (RTL in lockstep with the golden model).
    Direct,
    /// Through the host library and the FX2 packet protocol of a co-simulated board top; the single run is
    /// repeated on the direct path with the same seed and the two are compared.
    Usb,
}

/// The co-simulated board behind `--link usb`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BoardArg {
    /// The Verilated board top xem3010_top with the FX2 slave-FIFO model (board-sim).
    Rtl,
    /// The golden core behind the Rust model of the board's host path (scan_host::GoldenBoard).
    Golden,
}

impl From<BoardArg> for acquire::UsbBoard {
    fn from(b: BoardArg) -> Self {
        match b {
            BoardArg::Rtl => acquire::UsbBoard::Rtl,
            BoardArg::Golden => acquire::UsbBoard::Golden,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// Find the microgripper at low magnification, zoom onto its ring through the known offset.
    Indirect,
    /// Find the 2 um particle itself in a 40 um view centred on its nominal position.
    Direct,
}

/// A range of seeds `A..B` (B exclusive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seeds(pub u64, pub u64);

fn parse_seeds(s: &str) -> Result<Seeds, String> {
    let (a, b) = s.split_once("..").ok_or_else(|| format!("`{s}`: expected A..B (B exclusive), e.g. 0..200"))?;
    let a: u64 = a.trim().parse().map_err(|e| format!("`{a}`: {e}"))?;
    let b: u64 = b.trim().parse().map_err(|e| format!("`{b}`: {e}"))?;
    if b <= a || b - a > 100_000 {
        return Err(format!("`{s}`: allowed A < B with at most 100000 seeds"));
    }
    Ok(Seeds(a, b))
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
pub struct AcquireArgs {
    /// Seed of the SEM's noise and of the random start pose (single run).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sweep over seeds A..B (B exclusive), one run each; prints the success rate and the false locks.
    #[arg(long, value_parser = parse_seeds)]
    pub seeds: Option<Seeds>,
    /// SEM conditions.
    #[arg(long, value_enum, default_value_t = PresetArg::Tungsten)]
    pub preset: PresetArg,
    /// Run the golden model alone instead of the RTL in lockstep with it (allowed for sweeps and single runs).
    #[arg(long)]
    pub golden_only: bool,
    /// SE detector model: et (cascade + Everhart-Thornley gain noise, the default), et-poor, or ideal (contrast
    /// readjusted to keep the background level); the templates are rendered with the same detector's model.
    #[arg(long, default_value = "et", value_parser = crate::cmd_plot::parse_detector)]
    pub detector: sem_sim::Detector,
    /// Samples per coarse pixel (a power of two 1 ..= 1024; default: the firmware's, 8).
    #[arg(long)]
    pub coarse_avg: Option<u32>,
    /// Samples per window pixel (a power of two 1 ..= 1024; default: the firmware's, 8).
    #[arg(long)]
    pub window_avg: Option<u32>,
    #[arg(long, value_enum, default_value_t = ModeArg::Indirect)]
    pub mode: ModeArg,
    /// Start of the tool's reference point (um, stage frame; negative: --start-um=-100,50), instead of the
    /// random pose of --seed.
    #[arg(long, value_parser = parse_point, allow_negative_numbers = true, value_name = "X,Y")]
    pub start_um: Option<(f64, f64)>,
    /// Field of view of the coarse image (um; indirect 200 ..= 2000, default 1200).
    #[arg(long, allow_negative_numbers = true)]
    pub coarse_fov_um: Option<f64>,
    /// Pixels per side of the coarse image (16 ..= 4096; default 512).
    #[arg(long)]
    pub coarse_pixels: Option<u32>,
    /// Side of the first window in the tracking field (um; > 0 ..= 20, default 10).
    #[arg(long, allow_negative_numbers = true)]
    pub window_um: Option<f64>,
    /// Coarse template from a greyscale image file (PNG/TIFF, 8 or 16 bit), drawn at the coarse image's pixel
    /// size, reference point at its centre; default: rendered from the specimen model.
    #[arg(long, value_name = "FILE")]
    pub template: Option<PathBuf>,
    /// Fine template from a greyscale image file (at the window's pixel size, 62.5 nm by default).
    #[arg(long, value_name = "FILE")]
    pub fine_template: Option<PathBuf>,
    /// Output folder for the figures (single run; default out/acquire/; existing files are refused unless
    /// --force).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Direct (default) or through the host library over a co-simulated board (`usb`). `usb` raises the images'
    /// averaging to at least 8 samples per pixel (the link's lossless pixel rate, rtl/board/README.md) and repeats
    /// the run on the direct path with the same settings and seed for the comparison (--golden-only applies to
    /// that direct run).
    #[arg(long, value_enum, default_value_t = LinkArg::Direct)]
    pub link: LinkArg,
    /// The board behind `--link usb`.
    #[arg(long, value_enum, default_value_t = BoardArg::Rtl)]
    pub board: BoardArg,
    /// Figures' ring template: scale of the fine image in the figure.
    #[arg(long, default_value_t = 3.0, value_parser = positive_f64, hide = true)]
    pub fine_zoom: f64,
}

/// The settings the options describe (every input checked before anything runs or is written).
pub fn settings_of(a: &AcquireArgs) -> Result<AcquireSettings, Box<dyn Error>> {
    let mut s = AcquireSettings::new(a.preset.into(), a.seed).with_detector(a.detector);
    s.golden_only = a.golden_only;
    if a.link == LinkArg::Usb {
        s.link = acquire::Link::Usb(a.board.into());
        // The link's lossless pixel rate (3 words per pixel, one word per two cycles): A >= 8.
        s.acq.coarse_avg = s.acq.coarse_avg.max(acquire::USB_MIN_AVG);
        s.acq.window_avg = s.acq.window_avg.max(acquire::USB_MIN_AVG);
    }
    if a.mode == ModeArg::Direct {
        let pp = s.sem.scene.as_ref().map(|sc| (sc.particle_pose.x_nm, sc.particle_pose.y_nm)).unwrap_or_default();
        s.acq = AcquireConfig { track_fov_um: s.acq.track_fov_um, ..AcquireConfig::direct(pp) };
    }
    let acq = &mut s.acq;
    if let Some(v) = a.coarse_fov_um {
        let lo = if matches!(acq.mode, Mode::Indirect { .. }) { 200.0 } else { 1.0 };
        if !(v.is_finite() && (lo..=2000.0).contains(&v)) {
            return Err(format!("--coarse-fov-um {v}: allowed {lo} ..= 2000 um").into());
        }
        acq.coarse_view.fov_um = v;
    }
    for (opt, v, field) in
        [("--coarse-avg", a.coarse_avg, &mut acq.coarse_avg), ("--window-avg", a.window_avg, &mut acq.window_avg)]
    {
        if let Some(v) = v {
            let lo = if a.link == LinkArg::Usb { acquire::USB_MIN_AVG } else { 1 };
            if !(v.is_power_of_two() && (lo..=1024).contains(&v)) {
                return Err(format!("{opt} {v}: allowed a power of two in {lo} ..= 1024").into());
            }
            *field = v;
        }
    }
    if let Some(n) = a.coarse_pixels {
        if !(16..=4096).contains(&n) {
            return Err(format!("--coarse-pixels {n}: allowed 16 ..= 4096").into());
        }
        acq.coarse_pixels = n;
    }
    if let Some(w) = a.window_um {
        let field = acq.track_fov_um;
        if !(w.is_finite() && w > 0.0 && w <= field && w * 1000.0 / acq.window_pixel_nm >= 16.0) {
            return Err(format!(
                "--window-um {w}: allowed {} ..= {field} um (16 pixels of {} nm up to the tracking field)",
                16.0 * acq.window_pixel_nm / 1000.0,
                acq.window_pixel_nm
            )
            .into());
        }
        acq.window_nm = w * 1000.0;
    }
    if let Some((x, y)) = a.start_um {
        let half = s.start_range_nm / 1000.0;
        if x.abs() > half || y.abs() > half {
            return Err(
                format!("--start-um {x},{y}: allowed each coordinate within +-{half} um (the working range)").into()
            );
        }
        s.start_nm = Some((x * 1000.0, y * 1000.0));
    }
    s.acq.validate().map_err(|e| format!("{e}"))?;
    if a.template.is_some() || a.fine_template.is_some() {
        let (mut c, mut f) = acquire::templates_for(&s.sem, &s.acq)?;
        let window_px = (s.acq.window_nm / s.acq.window_pixel_nm).round() as u32;
        if let Some(p) = &a.template {
            c = load(p, "--template", s.acq.coarse_pixels, s.acq.coarse_pixels)?;
        }
        if let Some(p) = &a.fine_template {
            f = load(p, "--fine-template", window_px, window_px)?;
        }
        s.templates = Some((c, f));
    }
    if a.seeds.is_some() && (a.start_um.is_some() || a.out.is_some()) {
        return Err("--seeds draws a start per seed and writes no figures: drop --start-um and --out".into());
    }
    Ok(s)
}

/// A template file: readable, greyscale, no larger than the image it is matched in.
fn load(p: &Path, opt: &str, w: u32, h: u32) -> Result<Gray16, Box<dyn Error>> {
    let t = scan_vision::load_template(p).map_err(|e| format!("{opt} {}: {e}", p.display()))?;
    if t.width() > w || t.height() > h {
        return Err(format!(
            "{opt} {}: template of {} x {} pixels is larger than the {w} x {h} image it is matched in (allowed 1 ..= {w} x 1 ..= {h})",
            p.display(),
            t.width(),
            t.height()
        )
        .into());
    }
    Ok(t)
}

pub fn run(a: AcquireArgs) -> Result<i32, Box<dyn Error>> {
    let mut s = settings_of(&a)?;
    if let Some(Seeds(lo, hi)) = a.seeds {
        let bar = crate::ui::bar("acquire sweep", hi - lo, "seeds");
        let sw = acquire::sweep(&s, lo, hi, &mut |k, _| bar.set_position(k as u64));
        bar.finish_and_clear();
        let sw = sw?;
        if a.json {
            crate::json_out::print("acquire", sweep_json(&s, &sw))?;
        } else {
            print_sweep(&s, &sw);
        }
        return Ok(lockstep_exit(&sw.stats));
    }
    s.keep_images = true;
    let names: Vec<String> = FIGURES.iter().flat_map(|f| [format!("{f}.png"), format!("{f}.svg")]).collect();
    let dir = OutDir::prepare(a.out.as_deref(), "acquire", &names.iter().map(String::as_str).collect::<Vec<_>>())?;
    let r = crate::ui::ExperimentBar::run("acquire", || acquire::run(&s))?;
    // --link usb: the same run on the direct path, for the comparison.
    let versus = match s.link {
        acquire::Link::Direct => None,
        acquire::Link::Usb(_) => {
            let d = crate::ui::ExperimentBar::run("acquire (direct, for comparison)", || {
                acquire::run(&AcquireSettings { link: acquire::Link::Direct, ..s.clone() })
            })?;
            Some(compare_links(&r, &d))
        }
    };
    let figs = figures(dir.dir(), &s, &r, a.fine_zoom)?;
    if a.json {
        let mut j = run_json(&s, &r);
        j["figures"] = serde_json::json!(figs);
        if let Some(v) = &versus {
            j["link"] = v.json(&s);
        }
        crate::json_out::print("acquire", j)?;
    } else {
        print_run(&s, &r);
        if let Some(v) = &versus {
            v.print(&s);
        }
        for f in &figs {
            println!("  wrote {}", f.display());
        }
    }
    let code = match &versus {
        Some(v) => lockstep_exit(&r.stats).max(lockstep_exit(&v.direct_stats)),
        None => lockstep_exit(&r.stats),
    };
    Ok(if code != 0 {
        code
    } else if r.success {
        0
    } else {
        EXIT_NOT_LOCKED
    })
}

/// The `--link usb` run against the direct run of the same seed.
struct LinkComparison {
    images: usize,
    /// Images of equal size compared pixel by pixel, and how many of them are identical.
    images_compared: usize,
    images_identical: usize,
    pixels_compared: u64,
    pixels_differing: u64,
    /// Mean |usb - direct| over the compared pixels (ADC codes).
    mean_abs_diff: f64,
    same_outcome: bool,
    /// Distance between the two hand-over positions (nm), both locked.
    handover_distance_nm: Option<f64>,
    lock_time_ms: (Option<f64>, Option<f64>),
    lock_error_nm: (Option<f64>, Option<f64>),
    wall_s: (f64, f64),
    direct_stats: scan_experiments::RunStats,
}

fn compare_links(usb: &AcquireRun, direct: &AcquireRun) -> LinkComparison {
    let (mut compared, mut identical, mut px, mut diff, mut sum) = (0, 0, 0u64, 0u64, 0f64);
    for (a, b) in usb.driven.images.iter().zip(&direct.driven.images) {
        if a.dimensions() != b.dimensions() {
            continue;
        }
        compared += 1;
        let d = a.as_raw().iter().zip(b.as_raw()).filter(|(x, y)| x != y).count() as u64;
        identical += (d == 0) as usize;
        px += a.as_raw().len() as u64;
        diff += d;
        sum += a.as_raw().iter().zip(b.as_raw()).map(|(&x, &y)| (x as f64 - y as f64).abs()).sum::<f64>();
    }
    let outcome = |r: &AcquireRun| match &r.driven.outcome {
        Outcome::NotFound { .. } => None,
        Outcome::Locked(l) => Some(l.stage_nm),
    };
    let (ou, od) = (outcome(usb), outcome(direct));
    LinkComparison {
        images: usb.driven.images.len().max(direct.driven.images.len()),
        images_compared: compared,
        images_identical: identical,
        pixels_compared: px,
        pixels_differing: diff,
        mean_abs_diff: if px > 0 { sum / px as f64 } else { f64::NAN },
        same_outcome: usb.success == direct.success && ou.is_some() == od.is_some(),
        handover_distance_nm: ou.zip(od).map(|(a, b)| (a.0 - b.0).hypot(a.1 - b.1)),
        lock_time_ms: (usb.lock_time_ms, direct.lock_time_ms),
        lock_error_nm: (usb.lock_error_nm, direct.lock_error_nm),
        wall_s: (usb.stats.wall_s, direct.stats.wall_s),
        direct_stats: direct.stats.clone(),
    }
}

impl LinkComparison {
    fn json(&self, s: &AcquireSettings) -> serde_json::Value {
        let board = match s.link {
            acquire::Link::Usb(b) => b.name(),
            acquire::Link::Direct => "none",
        };
        let o = |v: Option<f64>| v.map(num);
        serde_json::json!({
            "kind": "usb", "board": board, "images": self.images, "images_compared": self.images_compared,
            "images_identical": self.images_identical, "pixels_compared": self.pixels_compared,
            "pixels_differing": self.pixels_differing, "mean_abs_diff": num(self.mean_abs_diff),
            "same_outcome": self.same_outcome, "handover_distance_nm": o(self.handover_distance_nm),
            "lock_time_ms": {"usb": o(self.lock_time_ms.0), "direct": o(self.lock_time_ms.1)},
            "lock_error_nm": {"usb": o(self.lock_error_nm.0), "direct": o(self.lock_error_nm.1)},
            "wall_s": {"usb": self.wall_s.0, "direct": self.wall_s.1,
                "ratio": num(self.wall_s.0 / self.wall_s.1)},
            "direct_stats": stats_json(&self.direct_stats),
        })
    }

    fn print(&self, s: &AcquireSettings) {
        let board = match s.link {
            acquire::Link::Usb(b) => b.name(),
            acquire::Link::Direct => "none",
        };
        let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
        println!(
            "  link usb ({board} board) against direct, same seed: {} of {} images identical ({} compared), {} of {} pixels differ (mean |diff| {:.2} codes)",
            self.images_identical, self.images, self.images_compared, self.pixels_differing, self.pixels_compared, self.mean_abs_diff
        );
        println!(
            "    (the SEM's shot noise is drawn per cycle and the link shifts every row's start, so noisy images differ \
             pixel by pixel; noise-free images are identical: crates/experiments/tests/usb_link.rs)"
        );
        println!(
            "    outcome {}; hand-over positions {} nm apart; lock time {} / {} ms, error at lock {} / {} nm (usb / direct)",
            if self.same_outcome { "the same" } else { "DIFFERS" },
            f(self.handover_distance_nm),
            f(self.lock_time_ms.0),
            f(self.lock_time_ms.1),
            f(self.lock_error_nm.0),
            f(self.lock_error_nm.1)
        );
        println!(
            "    wall time usb {:.1} s, direct {:.1} s ({:.2}x)",
            self.wall_s.0,
            self.wall_s.1,
            self.wall_s.0 / self.wall_s.1
        );
    }
}

fn mode_name(s: &AcquireSettings) -> &'static str {
    match s.acq.mode {
        Mode::Indirect { .. } => "indirect",
        Mode::Direct => "direct",
    }
}

fn medmax(m: &MedMax) -> serde_json::Value {
    serde_json::json!({"median": num(m.median), "max": num(m.max), "n": m.n})
}

/// A derived threshold's numbers (`scan_vision::snr`).
fn threshold_json(t: scan_vision::Threshold) -> serde_json::Value {
    serde_json::json!({"noise_lsb": num(t.noise.sigma), "rho": num(t.noise.rho), "snr": num(t.snr),
        "expected": num(t.expected), "expected_low": num(t.expected_low), "floor": num(t.floor), "n_eff": num(t.n_eff),
        "min_score": num(t.min_score), "decidable": t.decidable})
}

fn run_detail(r: &AcquireRun) -> serde_json::Value {
    let t = &r.times;
    serde_json::json!({
        "seed": r.seed, "start_um": xy(r.start_nm.0 / 1000.0, r.start_nm.1 / 1000.0),
        "truth_um": xy(r.truth_nm.0 / 1000.0, r.truth_nm.1 / 1000.0),
        "success": r.success, "false_lock": r.false_lock, "locked_on": r.locked_on.map(|l| l.name()),
        "lock_time_ms": r.lock_time_ms.map(num), "lock_error_nm": r.lock_error_nm.map(num),
        "handover_error_nm": r.handover_error_nm.map(num),
        "breakdown_ms": {"imaging": num(t.imaging_ms), "matching": num(t.matching_ms), "zoom": num(t.zoom_ms),
            "priming": num(t.priming_ms), "other": num(t.other_ms)},
        "images": r.driven.breakdown.images, "matches": r.driven.matches.iter().map(|m| serde_json::json!({
            "stage": format!("{:?}", m.stage).to_lowercase(), "found": m.result.found,
            "score": m.result.best.score, "ratio": m.result.ratio, "reason": m.result.reason,
            "at_um": xy(m.best_stage_nm.0 / 1000.0, m.best_stage_nm.1 / 1000.0),
            "pixels": {"width": m.request.plan.width, "height": m.request.plan.height}, "pixel_nm": m.request.pixel_nm(),
            "avg": m.request.plan.avg, "threshold": m.threshold.map(threshold_json)})).collect::<Vec<_>>(),
        "matching_wall_ms": r.driven.matching_wall_ms, "pixdrop": r.driven.pixdrop, "failure": r.failure,
    })
}

fn run_json(s: &AcquireSettings, r: &AcquireRun) -> serde_json::Value {
    let one = |v: Option<f64>| serde_json::json!({"median": v.map(num), "max": v.map(num)});
    serde_json::json!({
        "mode": mode_name(s), "preset": s.preset.name(), "detector": s.sem.detector.name(),
        "seeds": {"start": r.seed, "end": r.seed + 1}, "success_rate": if r.success { 1.0 } else { 0.0 },
        "false_locks": r.false_lock as u32, "lock_time_ms": one(r.lock_time_ms), "lock_error_nm": one(r.lock_error_nm),
        "run": run_detail(r), "stats": stats_json(&r.stats),
    })
}

fn sweep_json(s: &AcquireSettings, sw: &AcquireSweep) -> serde_json::Value {
    serde_json::json!({
        "mode": mode_name(s), "preset": s.preset.name(), "detector": s.sem.detector.name(),
        "seeds": {"start": sw.seeds.0, "end": sw.seeds.1}, "runs": sw.runs.len(), "success_rate": sw.success_rate,
        "false_locks": sw.false_locks, "not_found": sw.not_found,
        "lock_time_ms": medmax(&sw.lock_time_ms), "lock_error_nm": medmax(&sw.lock_error_nm),
        "breakdown_ms": {"imaging": medmax(&sw.imaging_ms), "matching": medmax(&sw.matching_ms),
            "zoom": medmax(&sw.zoom_ms), "priming": medmax(&sw.priming_ms)},
        "matching_wall_ms": medmax(&sw.matching_wall_ms),
        "failures": sw.runs.iter().filter(|r| !r.success).map(run_detail).collect::<Vec<_>>(),
        "stats": stats_json(&sw.stats),
    })
}

fn print_run(s: &AcquireSettings, r: &AcquireRun) {
    println!(
        "scangen acquire: {} initialisation, {} preset, seed {}; tool at ({:.1}, {:.1}) um, ring at ({:.1}, {:.1}) um",
        mode_name(s),
        s.preset.name(),
        r.seed,
        r.start_nm.0 / 1000.0,
        r.start_nm.1 / 1000.0,
        r.truth_nm.0 / 1000.0,
        r.truth_nm.1 / 1000.0
    );
    for m in &r.driven.matches {
        let thr = match m.threshold {
            Some(t) => format!(
                " (derived min {:.3}{}: expected {:.3}, floor {:.3}, s {:.2})",
                t.min_score,
                if t.decidable { "" } else { ", SNR low" },
                t.expected,
                t.floor,
                t.snr
            ),
            None => String::new(),
        };
        println!(
            "  {:?} image {} x {} x {} at {:.1} nm/pixel: peak NCC {:.3}{thr}, ratio {:.2} -> {} at ({:.2}, {:.2}) um",
            m.stage,
            m.request.plan.width,
            m.request.plan.height,
            m.request.plan.avg,
            m.request.pixel_nm(),
            m.result.best.score,
            m.result.ratio,
            if m.result.found { "found" } else { "not found" },
            m.best_stage_nm.0 / 1000.0,
            m.best_stage_nm.1 / 1000.0
        );
    }
    match &r.driven.outcome {
        Outcome::NotFound { reasons } => println!("  NOT FOUND: {}", reasons.join("; ")),
        Outcome::Locked(l) => println!(
            "  hand-over at field ({:.1}, {:.1}) nm of the {} um view at ({:.2}, {:.2}) um: {:.0} nm from the ring ({})",
            l.field_nm.0,
            l.field_nm.1,
            l.view.fov_um,
            l.view.centre_nm.0 / 1000.0,
            l.view.centre_nm.1 / 1000.0,
            r.handover_error_nm.unwrap_or(f64::NAN),
            r.locked_on.map_or("?", |o| o.name())
        ),
    }
    let t = &r.times;
    match (r.lock_time_ms, r.lock_error_nm) {
        (Some(lt), Some(e)) => println!(
            "  {}: time to lock {lt:.1} ms simulated (imaging {:.1}, matching {:.1} budget, zoom {:.1}, priming {:.1}, other {:.1}); error at lock {e:.1} nm",
            if r.success { "LOCKED" } else { "FAILED" },
            t.imaging_ms,
            t.matching_ms,
            t.zoom_ms,
            t.priming_ms,
            t.other_ms
        ),
        _ => println!("  not locked: {}", r.failure.clone().unwrap_or_default()),
    }
    println!(
        "  matching wall time on this machine {:.1} ms (charged {:.1} ms simulated); pixels dropped {}",
        r.driven.matching_wall_ms, t.matching_ms, r.driven.pixdrop
    );
    match s.link {
        acquire::Link::Direct => println!("{}", stats_lines(&r.stats)),
        acquire::Link::Usb(b) => println!(
            "  core: inside the {} board over the USB link, {} cycles ({:.3} s simulated) in {:.2} s wall; {}",
            b.name(),
            r.stats.cycles,
            r.stats.cycles as f64 * 40e-9,
            r.stats.wall_s,
            if r.stats.lockstep {
                format!(
                    "the board's core in lockstep with the golden model on every clock: {} mismatching cycles",
                    r.stats.mismatching_cycles
                )
            } else {
                "not compared cycle by cycle (this board's binding does not show the core's ports)".to_string()
            }
        ),
    }
}

fn print_sweep(s: &AcquireSettings, sw: &AcquireSweep) {
    println!(
        "scangen acquire: {} initialisation, {} preset, seeds {}..{} ({} runs)",
        mode_name(s),
        s.preset.name(),
        sw.seeds.0,
        sw.seeds.1,
        sw.runs.len()
    );
    println!(
        "  success rate {:.1} % ({} of {}), false locks {}, not found {}",
        sw.success_rate * 100.0,
        sw.runs.iter().filter(|r| r.success).count(),
        sw.runs.len(),
        sw.false_locks,
        sw.not_found
    );
    println!(
        "  time to lock (simulated): median {:.1} ms, max {:.1} ms; error at lock: median {:.1} nm, max {:.1} nm",
        sw.lock_time_ms.median, sw.lock_time_ms.max, sw.lock_error_nm.median, sw.lock_error_nm.max
    );
    println!(
        "  medians: imaging {:.1} ms, matching {:.1} ms (budget; wall {:.1} ms median, {:.1} ms max), zoom {:.1} ms, priming {:.1} ms",
        sw.imaging_ms.median,
        sw.matching_ms.median,
        sw.matching_wall_ms.median,
        sw.matching_wall_ms.max,
        sw.zoom_ms.median,
        sw.priming_ms.median
    );
    for r in sw.runs.iter().filter(|r| !r.success) {
        println!("  seed {} failed: {}", r.seed, r.failure.clone().unwrap_or_default());
    }
    println!("{}", stats_lines(&sw.stats));
}

// ----- figures -------------------------------------------------------------------------------------------------

/// Grey levels of an image stretched between its 0.5 and 99.5 percentiles.
fn stretch(img: &Gray16) -> impl Fn(u16) -> u8 {
    let mut v: Vec<u16> = img.as_raw().clone();
    v.sort_unstable();
    let lo = v[v.len() / 200] as f64;
    let hi = (v[v.len() - 1 - v.len() / 200] as f64).max(lo + 1.0);
    move |p| (((p as f64 - lo) / (hi - lo)).clamp(0.0, 1.0) * 255.0) as u8
}

/// Draws `img` (contrast-stretched grey) at `scale` screen pixels per image pixel with its top-left at `at`, as
/// one bitmap (embedded as a PNG in the SVG).
fn blit<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    img: &Gray16,
    at: (i32, i32),
    scale: f64,
) -> Result<(), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let g = stretch(img);
    rgb_blit(area, (img.width(), img.height()), at, scale, |x, y| {
        let v = g(img.get_pixel(x, y).0[0]);
        (v, v, v)
    })
}

/// A `w` x `h` picture given by `colour(x, y)` scaled by `scale` (nearest neighbour) at `at`.
fn rgb_blit<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (w, h): (u32, u32),
    at: (i32, i32),
    scale: f64,
    colour: impl Fn(u32, u32) -> (u8, u8, u8),
) -> Result<(), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let (sw, sh) = (((w as f64 * scale) as u32).max(1), ((h as f64 * scale) as u32).max(1));
    let mut buf = Vec::with_capacity((sw * sh * 3) as usize);
    for y in 0..sh {
        for x in 0..sw {
            let (r, g, b) = colour(((x as f64 / scale) as u32).min(w - 1), ((y as f64 / scale) as u32).min(h - 1));
            buf.extend([r, g, b]);
        }
    }
    let el = BitMapElement::<_>::with_owned_buffer(at, (sw, sh), buf).expect("buffer of the element's size");
    area.draw(&el)?;
    Ok(())
}

/// Pixels per image pixel so that an image `w` x `h` fits `room` pixels, at most `max`.
fn fit(w: u32, h: u32, room: f64, max: f64) -> f64 {
    (room / w.max(h) as f64).min(max)
}

fn figures(dir: &Path, s: &AcquireSettings, r: &AcquireRun, zoom: f64) -> Result<Vec<PathBuf>, Box<dyn Error>> {
    let mut out = Vec::new();
    let room = (fig::WIDTH - 40) as f64;
    if let Some(k) = &r.driven.coarse_image {
        let p = dir.join("acquire_coarse.png");
        let (w, h) = (k.image.width(), k.image.height());
        let sc = fit(w, h, room, 2.0);
        let size = (fig::WIDTH, (h as f64 * sc) as u32 + 190);
        let svg = crate::figure!(&p, size, |root| coarse_figure(&root, k, r, sc));
        out.extend([p, svg]);
        let p = dir.join("acquire_ncc.png");
        let map = scan_vision::ncc_map(&k.image, &k.template)?;
        let sc = fit(map.width(), map.height(), room, 2.0);
        let size = (fig::WIDTH, (map.height() as f64 * sc) as u32 + 150);
        let svg = crate::figure!(&p, size, |root| ncc_figure(&root, &map, k, sc));
        out.extend([p, svg]);
    }
    if let Some(k) = &r.driven.fine_image {
        let p = dir.join("acquire_fine.png");
        let (w, h) = (k.image.width(), k.image.height());
        let sc = fit(w, h, room, zoom);
        let size = (fig::WIDTH, (h as f64 * sc) as u32 + 190);
        let svg = crate::figure!(&p, size, |root| fine_figure(&root, k, s, r, sc));
        out.extend([p, svg]);
    }
    Ok(out)
}

fn coarse_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    k: &KeptImage,
    r: &AcquireRun,
    scale: f64,
) -> Result<(), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let (w, h) = (k.image.width(), k.image.height());
    let at = (20, 170);
    blit(root, &k.image, at, scale)?;
    let m = &k.record;
    let (tw, th) = (k.template.width() as f64, k.template.height() as f64);
    let sx = |x: f64| at.0 + (x * scale) as i32;
    let sy = |y: f64| at.1 + (y * scale) as i32;
    let colour = if m.result.found { fig::ORANGE } else { fig::VERMILLION };
    root.draw(&Rectangle::new(
        [(sx(m.result.best.x), sy(m.result.best.y)), (sx(m.result.best.x + tw), sy(m.result.best.y + th))],
        colour.stroke_width(4),
    ))?;
    if let Some(s2) = m.result.second {
        root.draw(&Rectangle::new(
            [(sx(s2.x), sy(s2.y)), (sx(s2.x + tw), sy(s2.y + th))],
            fig::SKY_BLUE.stroke_width(3),
        ))?;
    }
    let (tx, ty) = m.request.stage_to_pixel(r.truth_nm);
    root.draw(&Circle::new((sx(tx), sy(ty)), 9, fig::YELLOW.stroke_width(4)))?;
    let f = fig::font(fig::TEXT).into_font();
    root.draw(&Text::new(
        format!("Low-mag image, {w} x {h} px, {:.0} µm field (seed {})", m.request.view.fov_um, r.seed),
        (20, 8),
        fig::font(fig::CAPTION).into_font(),
    ))?;
    root.draw(&Text::new(
        format!(
            "tool {}: NCC {:.3}, peak/second {:.2}",
            if m.result.found { "found" } else { "NOT found" },
            m.result.best.score,
            m.result.ratio
        ),
        (20, 60),
        f.clone(),
    ))?;
    root.draw(&Text::new("box: best, blue: 2nd peak, yellow: true ring", (20, 110), f))?;
    Ok(())
}

fn ncc_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    map: &scan_vision::NccImage,
    k: &KeptImage,
    scale: f64,
) -> Result<(), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let (w, h) = (map.width(), map.height());
    let at = (20, 130);
    rgb_blit(root, (w, h), at, scale, |x, y| {
        let c = ViridisRGB::get_color_normalized(map.get_pixel(x, y).0[0].clamp(-0.2, 1.0) as f64, -0.2, 1.0);
        (c.0, c.1, c.2)
    })?;
    let b = k.record.result.best;
    root.draw(&Circle::new(
        (at.0 + (b.x * scale) as i32, at.1 + (b.y * scale) as i32),
        14,
        fig::VERMILLION.stroke_width(4),
    ))?;
    root.draw(&Text::new(
        format!("NCC of the tool template ({w} x {h})"),
        (20, 8),
        fig::font(fig::CAPTION).into_font(),
    ))?;
    root.draw(&Text::new(
        format!(
            "-0.2 (dark) .. 1 (yellow); peak {:.3}, 2nd {}",
            b.score,
            k.record.result.second.map_or("none".into(), |s| format!("{:.3}", s.score))
        ),
        (20, 62),
        fig::font(fig::TEXT).into_font(),
    ))?;
    Ok(())
}

fn fine_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    k: &KeptImage,
    s: &AcquireSettings,
    r: &AcquireRun,
    scale: f64,
) -> Result<(), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let (w, h) = (k.image.width(), k.image.height());
    let at = (20, 170);
    blit(root, &k.image, at, scale)?;
    let m = &k.record;
    let req = &m.request;
    let sp = |p: (f64, f64)| {
        let (u, v) = req.stage_to_pixel(p);
        (at.0 + ((u + 0.5) * scale) as i32, at.1 + ((v + 0.5) * scale) as i32)
    };
    // The first line pair, centred on the hand-over position.
    let c = m.best_stage_nm;
    let half = s.tracker.line_length_nm / 2.0;
    let line = fig::ORANGE.stroke_width(4);
    root.draw(&PathElement::new(vec![sp((c.0 - half, c.1)), sp((c.0 + half, c.1))], line))?;
    root.draw(&PathElement::new(vec![sp((c.0, c.1 - half)), sp((c.0, c.1 + half))], line))?;
    let (tw, th) = (k.template.width() as f64, k.template.height() as f64);
    let b = m.result.best;
    root.draw(&Rectangle::new(
        [
            (at.0 + (b.x * scale) as i32, at.1 + (b.y * scale) as i32),
            (at.0 + ((b.x + tw) * scale) as i32, at.1 + ((b.y + th) * scale) as i32),
        ],
        fig::SKY_BLUE.stroke_width(3),
    ))?;
    root.draw(&Circle::new(sp(r.truth_nm), 9, fig::YELLOW.stroke_width(4)))?;
    let f = fig::font(fig::TEXT).into_font();
    root.draw(&Text::new(
        format!("High-mag window, {w} x {h} px at {:.1} nm/px", req.pixel_nm()),
        (20, 8),
        fig::font(fig::CAPTION).into_font(),
    ))?;
    root.draw(&Text::new(
        format!(
            "ring NCC {:.3}, ratio {:.2}; lock error {}",
            b.score,
            m.result.ratio,
            r.lock_error_nm.map_or("-".into(), |e| format!("{e:.1} nm"))
        ),
        (20, 60),
        f.clone(),
    ))?;
    root.draw(&Text::new("orange: first lines, blue: match, yellow: ring", (20, 110), f))?;
    Ok(())
}
