//! What every command shares at run time: the global options (`--quiet`, `--force`, `--mismatch-dir`), the
//! progress bars (indicatif, on stderr), and the bridge from `scan_experiments::progress` to a bar.
//!
//! A bar is drawn only when stderr is a terminal and `--quiet` is not given, so CI logs and pipes get none; a
//! hidden bar costs nothing. Bars never write to stdout, so `--json` output stays clean.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// The options every subcommand takes (parsed once in `main`).
#[derive(Clone, Debug, Default)]
pub struct Globals {
    pub quiet: bool,
    pub force: bool,
    pub mismatch_dir: Option<PathBuf>,
}

static GLOBALS: OnceLock<Globals> = OnceLock::new();

/// Set the global options (once, from `main`); also points the lockstep checker's mismatch waveforms at
/// `--mismatch-dir`.
pub fn init(g: Globals) {
    if let Some(d) = &g.mismatch_dir {
        scan_testbench::lockstep::set_default_vcd_dir(d.clone());
    }
    let _ = GLOBALS.set(g);
}

pub fn globals() -> &'static Globals {
    GLOBALS.get_or_init(Globals::default)
}

/// Whether progress is drawn: stderr is a terminal and no `--quiet`.
pub fn show_progress() -> bool {
    !globals().quiet && std::io::stderr().is_terminal()
}

fn styled(len: Option<u64>, template: &str) -> ProgressBar {
    let target = if show_progress() { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() };
    let b = ProgressBar::with_draw_target(len, target);
    b.set_style(ProgressStyle::with_template(template).expect("valid progress template"));
    b.enable_steady_tick(Duration::from_millis(200));
    b
}

/// A bar over `len` units named `unit`, labelled `what`.
pub fn bar(what: &str, len: u64, unit: &str) -> ProgressBar {
    styled(
        Some(len),
        &format!("{{spinner}} {what} {{bar:30}} {{pos}}/{{len}} {unit}  {{elapsed_precise}}  eta {{eta}}  {{msg}}"),
    )
}

/// A bar over clock cycles with the live rate (`cosim`).
pub fn cycles_bar(what: &str, cycles: u64) -> ProgressBar {
    styled(
        Some(cycles),
        &format!(
            "{{spinner}} {what} {{bar:30}} {{human_pos}}/{{human_len}} cycles  {{per_sec}}  {{elapsed_precise}}  eta {{eta}}  {{msg}}"
        ),
    )
}

/// Progress of a `scan_experiments` run: each phase the experiment begins becomes the bar's message and length
/// (a spinner with the count when the experiment does not know the length).
pub struct ExperimentBar {
    bar: ProgressBar,
    what: String,
}

impl ExperimentBar {
    pub fn new(what: &str) -> Self {
        ExperimentBar {
            bar: styled(Some(0), "{spinner} {prefix} {bar:30} {pos}/{len}  {elapsed_precise}"),
            what: what.into(),
        }
    }

    /// Run `f` with this bar receiving the experiment's progress; the bar is cleared afterwards.
    pub fn run<R>(what: &str, f: impl FnOnce() -> R) -> R {
        let b = ExperimentBar::new(what);
        let bar = b.bar.clone();
        let r = scan_experiments::progress::observed(Box::new(b), f);
        bar.finish_and_clear();
        r
    }
}

impl scan_experiments::progress::Progress for ExperimentBar {
    fn begin(&mut self, phase: &str, total: u64) {
        self.bar.set_prefix(format!("{}: {phase}", self.what));
        if total == 0 {
            self.bar.set_style(
                ProgressStyle::with_template("{spinner} {prefix} {pos}  {elapsed_precise}").expect("valid template"),
            );
            self.bar.set_length(0);
        } else {
            self.bar.set_style(
                ProgressStyle::with_template("{spinner} {prefix} {bar:30} {pos}/{len}  {elapsed_precise}  eta {eta}")
                    .expect("valid template"),
            );
            self.bar.set_length(total);
        }
        self.bar.set_position(0);
        self.bar.reset_eta();
    }

    fn advance(&mut self, done: u64) {
        self.bar.set_position(done);
    }
}
