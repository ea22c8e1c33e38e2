//! `scangen cosim`: random tasks in lockstep.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use scan_testbench::source::SyntheticSource;
use scan_testbench::stimulus::StreamConfig;
use scan_testbench::{drive_random, Cosim, RunInfo};

#[derive(Args)]
pub struct CosimArgs {
    /// Clock cycles to simulate (1 ..= 10^11).
    #[arg(long, default_value_t = 2_000_000, value_parser = clap::value_parser!(u64).range(1..=100_000_000_000))]
    pub cycles: u64,
    /// Seed of the task stream and the synthetic detector signal.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Trace every RTL signal (internals included) to this VCD file (large: ~100 bytes per cycle).
    #[arg(long)]
    pub vcd: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Largest pixel count of a random task (1 ..= 16384).
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub max_n: u32,
    /// Largest log2 averaging of a random task (0 ..= 14).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(0..=14))]
    pub max_avg_log2: u8,
}

pub fn run(a: CosimArgs) -> Result<i32, Box<dyn std::error::Error>> {
    let replay = format!(
        "cargo run --release -p scangen -- cosim --cycles {} --seed {} --max-n {} --max-avg-log2 {}",
        a.cycles, a.seed, a.max_n, a.max_avg_log2
    );
    let info = RunInfo { name: "cosim".into(), seed: a.seed, replay };
    let src = SyntheticSource::new(a.seed, (a.seed % 8) as usize);
    let mut c = Cosim::rtl_vs_golden(src, info);
    if let Some(p) = &a.vcd {
        c.ls.dut.trace_to(p)?;
    }
    let cfg = StreamConfig { max_n: a.max_n, max_avg_log2: a.max_avg_log2, ..StreamConfig::default() };
    let t0 = Instant::now();
    let stats = drive_random(&mut c, cfg, a.seed, a.cycles);
    let secs = t0.elapsed().as_secs_f64();
    c.ls.dut.trace_close();
    let report = c.finish();
    let rate = stats.cycles as f64 / secs;
    if a.json {
        let j = serde_json::json!({
            "cycles": stats.cycles, "seed": a.seed, "tasks": stats.tasks, "results": stats.results,
            "pixels": stats.pixels, "invalid_tasks": stats.invalid_tasks, "overflow_tasks": stats.overflow_tasks,
            "resets": stats.resets, "mismatching_cycles": report.mismatching_cycles,
            "mismatching_ports": report.mismatching_ports, "seconds": secs, "cycles_per_second": rate,
            "first_mismatch": report.first().map(|m| serde_json::json!({"cycle": m.cycle, "port": m.port, "rtl": m.dut, "golden": m.reference})),
        });
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        println!(
            "scangen cosim: seed {}, {} cycles ({:.3} ms of hardware time at 25 MHz)",
            a.seed,
            stats.cycles,
            stats.cycles as f64 / 25e3
        );
        println!(
            "  tasks accepted     {:>12}  (invalid {}, forced overflow {})",
            stats.tasks, stats.invalid_tasks, stats.overflow_tasks
        );
        println!("  results popped     {:>12}", stats.results);
        println!("  pixels popped      {:>12}", stats.pixels);
        println!("  resets             {:>12}", stats.resets);
        let o = stats.final_outputs;
        println!(
            "  final err flags    {:>12}  (sat {}, pixdrop {}, badtask {}, cfgerr {})",
            format!("{:04b}", o.err),
            o.cnt_sat,
            o.cnt_pixdrop,
            o.cnt_badtask,
            o.cnt_cfgerr
        );
        println!("  mismatching cycles {:>12}", report.mismatching_cycles);
        println!("  speed              {:>12.0} cycles/s (RTL + golden + compare + stimulus)", rate);
        if let Some(p) = &a.vcd {
            println!("  RTL waveform       {}", p.display());
        }
    }
    if !report.passed() {
        eprintln!("{report}");
        return Ok(1);
    }
    Ok(0)
}
