//! What the experiment subcommands (`errmap`, `track`, `crlb`) share: common options, the output folder, CSV
//! writing, the bundled font for the PNG figures, and the run-statistics summary.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use plotters::style::FontStyle;
use scan_experiments::{Preset, RunStats};
use scan_firmware::TrackerConfig;

/// DejaVu Sans (assets/DejaVuSans-LICENSE.txt), compiled in so that figures render text on any machine.
const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Register the bundled font as plotters' "sans-serif" (once).
pub fn init_fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold, FontStyle::Italic, FontStyle::Oblique] {
            if plotters::style::register_font("sans-serif", style, FONT).is_err() {
                panic!("the bundled assets/DejaVuSans.ttf is not a valid font");
            }
        }
    });
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PresetArg {
    /// Tungsten-cathode SEM: 50 pA, 5 nm spot, 16 LSB amplifier noise (sem-sim default).
    Tungsten,
    /// 10 pA, 8 nm spot, 60 LSB amplifier noise.
    Noisy,
    /// 500 pA, 3 nm spot, 2 LSB amplifier noise.
    Clean,
}

impl From<PresetArg> for Preset {
    fn from(p: PresetArg) -> Preset {
        match p {
            PresetArg::Tungsten => Preset::Tungsten,
            PresetArg::Noisy => Preset::Noisy,
            PresetArg::Clean => Preset::Clean,
        }
    }
}

/// `--detector NAME`: one of [`sem_sim::DETECTOR_NAMES`].
pub fn parse_detector(s: &str) -> Result<sem_sim::Detector, String> {
    sem_sim::Detector::by_name(s)
}

fn parse_alpha(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if (0.0..1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is not in 0 ..< 1"))
    }
}

pub fn positive_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is not a positive finite number"))
    }
}

pub fn finite_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{v} is not finite"))
    }
}

/// A list of numbers given as one comma-separated option value.
#[derive(Clone, Debug, PartialEq)]
pub struct NumList(pub Vec<f64>);

/// A comma-separated list of positive numbers, ascending (or `none`).
pub fn positive_list(s: &str) -> Result<NumList, String> {
    if s.trim() == "none" {
        return Ok(NumList(Vec::new()));
    }
    let v: Vec<f64> = s.split(',').map(|x| positive_f64(x.trim())).collect::<Result<_, _>>()?;
    if v.windows(2).any(|w| w[1] <= w[0]) {
        return Err(format!("`{s}`: values must be ascending"));
    }
    Ok(NumList(v))
}

/// Options every experiment command has.
#[derive(Args, Clone, Debug)]
pub struct CommonArgs {
    /// Seed of the simulated SEM's noise (sweeps derive one seed per run from it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// SEM conditions.
    #[arg(long, value_enum, default_value_t = PresetArg::Tungsten)]
    pub preset: PresetArg,
    /// Run the golden model alone (about 3x faster) instead of the RTL in lockstep with it.
    #[arg(long)]
    pub golden_only: bool,
    /// SE detector model: et (cascade + Everhart-Thornley gain noise, the default), et-poor, or ideal (the
    /// earlier Poisson model); the contrast is readjusted so that the background keeps its level.
    #[arg(long, default_value = "et", value_parser = parse_detector)]
    pub detector: sem_sim::Detector,
    /// Output folder for the CSV, PNG and SVG files (default out/<command>/; existing files are refused unless
    /// --force).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Line length (nm; tracker default 3600).
    #[arg(long, value_parser = positive_f64)]
    pub line_nm: Option<f64>,
    /// Pixels per line N (2 ..= 16384; default 256).
    #[arg(long, value_parser = clap::value_parser!(u32).range(2..=16384))]
    pub pixels: Option<u32>,
    /// Samples per pixel A (a power of two, 1 ..= 16384; default 32).
    #[arg(long)]
    pub avg: Option<u32>,
    /// Threshold rule T = pmin + alpha (pmax - pmin), alpha in 0 ..< 1 (tracker default 0.25).
    #[arg(long, value_parser = parse_alpha)]
    pub alpha: Option<f64>,
    /// Target update period per line pair (us; default 1000 = 1 kHz).
    #[arg(long, value_parser = positive_f64)]
    pub period_us: Option<f64>,
    /// Microcontroller compute time per update (us, >= 0; default 100).
    #[arg(long, value_parser = finite_f64)]
    pub compute_us: Option<f64>,
}

impl CommonArgs {
    /// `base` with the given overrides (validated later by the tracker, which names the field).
    pub fn tracker(&self, base: TrackerConfig) -> Result<TrackerConfig, String> {
        let mut t = base;
        if let Some(v) = self.line_nm {
            t.line_length_nm = v;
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
        if let Some(v) = self.period_us {
            t.update_period_cycles = (v * 25.0).round().max(1.0) as u64;
        }
        if let Some(v) = self.compute_us {
            if v < 0.0 {
                return Err(format!("--compute-us {v}: must be >= 0"));
            }
            t.compute_cycles = (v * 25.0).round() as u64;
        }
        Ok(t)
    }

    /// The output folder (`--out`, default `out/<command>/`), created, with none of `files` in it yet (unless
    /// `--force`).
    pub fn out_dir(&self, command: &str, files: &[&str]) -> Result<crate::out::OutDir, String> {
        crate::out::OutDir::prepare(self.out.as_deref(), command, files)
    }

    pub fn preset(&self) -> Preset {
        self.preset.into()
    }
}

/// A number for a CSV cell (empty for NaN).
/// The legend box every figure uses: white, translucent, black border, at `pos`.
pub fn legend<'a, DB, CT>(
    ch: &mut plotters::chart::ChartContext<'a, DB, CT>,
    pos: plotters::chart::SeriesLabelPosition,
    font: (&str, u32),
) -> Result<(), Box<dyn std::error::Error>>
where
    DB: plotters::prelude::DrawingBackend + 'a,
    DB::ErrorType: 'static,
    CT: plotters::coord::CoordTranslate,
{
    use plotters::style::{Color, BLACK, WHITE};
    ch.configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(font)
        .draw()?;
    Ok(())
}

/// The range of the finite values of `v`, padded by `pad_frac` of its width on both sides (at least 1e-6), or
/// `empty` when there is no finite value: the axis range of a plot.
pub fn padded_range(v: impl Iterator<Item = f64>, pad_frac: f64, empty: (f64, f64)) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return empty;
    }
    let pad = ((hi - lo) * pad_frac).max(1e-6);
    (lo - pad, hi + pad)
}

pub fn cell(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else {
        format!("{v:.4}")
    }
}

/// Write a CSV file: header and rows (the `csv` crate quotes free-text cells as needed). Errors name the path.
pub fn write_csv(path: &Path, header: &[&str], rows: impl IntoIterator<Item = Vec<String>>) -> Result<(), String> {
    let at = |e: csv::Error| format!("{}: {e}", path.display());
    let mut w = csv::Writer::from_path(path).map_err(at)?;
    w.write_record(header).map_err(at)?;
    for r in rows {
        w.write_record(&r).map_err(at)?;
    }
    w.flush().map_err(|e| format!("{}: {e}", path.display()))
}

/// The run statistics as lines for the human summary.
pub fn stats_lines(s: &RunStats) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "  core: {} ({} runs), {} cycles ({:.3} s simulated) in {:.2} s wall: {:.2} M cycles/s",
        if s.lockstep { "RTL in lockstep with the golden model" } else { "golden model only" },
        s.runs,
        s.cycles,
        s.cycles as f64 / 25e6,
        s.wall_s,
        s.cycles_per_s / 1e6
    );
    let _ = writeln!(
        o,
        "  lockstep mismatching cycles: {}{}",
        s.mismatching_cycles,
        if s.lockstep { "" } else { " (not compared: --golden-only)" }
    );
    let _ = write!(o, "  ADC samples clipped by the SEM: {}", s.clipped_samples);
    o
}

pub fn stats_json(s: &RunStats) -> serde_json::Value {
    serde_json::json!({
        "lockstep": s.lockstep, "runs": s.runs, "cycles": s.cycles, "wall_s": s.wall_s,
        "cycles_per_s": s.cycles_per_s, "mismatching_cycles": s.mismatching_cycles,
        "clipped_samples": s.clipped_samples,
    })
}

/// NaN-safe JSON number.
pub fn num(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// Exit code and message for the lockstep result: 1 if RTL and golden model diverged.
pub fn lockstep_exit(s: &RunStats) -> i32 {
    if s.mismatching_cycles == 0 {
        0
    } else {
        if let Some(r) = &s.first_mismatch {
            eprintln!("{r}");
        }
        1
    }
}
