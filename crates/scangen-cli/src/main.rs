//! `scangen`: the command-line front end. The only crate that parses arguments and writes files (besides the
//! mismatch waveform of the lockstep checker).

mod bench;
mod cmd_acquire;
mod cmd_cosim;
mod cmd_crlb;
mod cmd_errmap;
mod cmd_image;
mod cmd_plot;
mod cmd_rotate;
mod cmd_scan;
mod cmd_square;
mod cmd_track;
mod fig;
mod json_out;
mod out;
mod ui;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// `scangen --version`: the crate version, the git revision it was built from and the Verilator release the RTL
/// models were built with (rtl-sim reads it from the runtime's verilated_config.h).
fn version() -> &'static str {
    static V: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    V.get_or_init(|| {
        format!(
            "{} (git {}; RTL model built with Verilator {})",
            env!("CARGO_PKG_VERSION"),
            env!("SCANGEN_GIT_REV"),
            rtl_sim::VERILATOR_VERSION
        )
    })
}

/// Exit status of every command (also in the README).
const EXIT_CODES: &str = "Exit status (every command):
  0  done (and RTL and golden model agreed on every cycle)
  1  RTL and golden model diverged (the mismatch waveform is written to --mismatch-dir)
  2  bad options, bad input files, or a file that cannot be written
  3  the experiment did not reach its goal: the pattern was lost for good or not found (square, acquire)

Every command that runs longer than about a second draws a progress bar on stderr when stderr is a terminal
(none with --quiet or in a pipe). --json prints one document to stdout; its layout is docs/schema/<command>.schema.json.";

#[derive(Parser)]
#[command(
    name = "scangen",
    version = version(),
    about = "Cycle-accurate co-simulation of the SEM scan generator: RTL (Verilator) in lockstep with the Rust golden model",
    after_help = EXIT_CODES
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
    /// No progress bars (they are drawn on stderr only when it is a terminal anyway).
    #[arg(long, global = true)]
    quiet: bool,
    /// Overwrite existing output files (otherwise a command refuses to start when one of its outputs exists).
    #[arg(long, global = true)]
    force: bool,
    /// Folder for the lockstep checker's mismatch waveforms (VCD + GTKWave save file) [default:
    /// <checkout>/target/lockstep].
    #[arg(long, global = true, value_name = "DIR")]
    mismatch_dir: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run seeded random task streams through RTL and golden model in lockstep and print a summary.
    Cosim(cmd_cosim::CosimArgs),
    /// Execute one line scan (validated through the task API) in lockstep and print its result record.
    Scan(cmd_scan::ScanArgs),
    /// Measure lockstep cycles/s against a plain C++ Verilator main loop over the same RTL and stimulus.
    Bench(bench::BenchArgs),
    /// Paper Fig. 4: CoG error of line-scan pairs over scan offsets from an irregular particle (CSV + PNG).
    Errmap(cmd_errmap::ErrmapArgs),
    /// Track a stationary and a moving ring at 1 kHz; noise, bias, update rate, highest tracked velocity.
    Track(cmd_track::TrackArgs),
    /// Cramer-Rao bound of one line scan vs measured noise over probe currents, and the efficiency.
    Crlb(cmd_crlb::CrlbArgs),
    /// Paper Fig. 9: closed-loop trajectory control of the robot along a 16 um square at 320 um/s (PNG + CSV).
    Square(cmd_square::SquareArgs),
    /// Track the rotation-detecting cross through more than a full turn (square scan rotated by the beam
    /// transform); angle and position error, highest tracked rotation rate (CSV + PNG).
    Rotate(cmd_rotate::RotateArgs),
    /// Automated initialisation from an unknown start: find the tool at low magnification, zoom onto its ring,
    /// lock (template matching on images the core acquires); single run with figures, or a sweep over seeds.
    Acquire(cmd_acquire::AcquireArgs),
    /// Acquire a raster image of the work cell through the core at a chosen field of view (16-bit PNG).
    Image(cmd_image::ImageArgs),
}

fn main() {
    let cli = Cli::parse();
    ui::init(ui::Globals { quiet: cli.quiet, force: cli.force, mismatch_dir: cli.mismatch_dir.clone() });
    let r = match cli.cmd {
        Cmd::Cosim(a) => cmd_cosim::run(a),
        Cmd::Scan(a) => cmd_scan::run(a),
        Cmd::Bench(a) => bench::run(a),
        Cmd::Errmap(a) => cmd_errmap::run(a),
        Cmd::Track(a) => cmd_track::run(a),
        Cmd::Crlb(a) => cmd_crlb::run(a),
        Cmd::Square(a) => cmd_square::run(a),
        Cmd::Rotate(a) => cmd_rotate::run(a),
        Cmd::Acquire(a) => cmd_acquire::run(a),
        Cmd::Image(a) => cmd_image::run(a),
    };
    match r {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    }
}
