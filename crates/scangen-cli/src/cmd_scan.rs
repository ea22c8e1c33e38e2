//! `scangen scan`: one validated line scan over the synthetic detector signal, in lockstep.

use clap::{Args, ValueEnum};
use scan_iface::{BeamPlanner, ResultRecord, ScanTask, MODE_IMAGE, MODE_TRACK, REG_DELAY};
use scan_testbench::driver::RegWrite;
use scan_testbench::source::SyntheticSource;
use scan_testbench::{Cosim, RunInfo};

#[derive(Clone, Copy, ValueEnum)]
pub enum Mode {
    /// Result record only (the CoG tracking line).
    Track,
    /// Pixel stream only.
    Image,
    /// Result record and pixel stream.
    Both,
}

/// A task field given as an integer. Values that fit an unsigned 32-bit integer go on to the task's own check
/// (which names the field and its range); anything else (negative, too large, not a number) is refused here with
/// the field's real range, not the integer type's.
fn task_field(field: &'static str, allowed: &'static str) -> impl Fn(&str) -> Result<u32, String> + Clone {
    move |s: &str| {
        let v: i128 = s.trim().parse().map_err(|_| format!("`{field}` = `{s}`: not an integer; allowed {allowed}"))?;
        u32::try_from(v).map_err(|_| format!("`{field}` = {v}: allowed {allowed}"))
    }
}

fn parse_point(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s.split_once(',').ok_or_else(|| format!("`{s}`: expected X,Y in DAC LSB, e.g. 7800,8192"))?;
    let p = |v: &str| v.trim().parse::<f64>().map_err(|e| format!("`{v}`: {e}"));
    Ok((p(a)?, p(b)?))
}

#[derive(Args)]
pub struct ScanArgs {
    /// Start point X,Y in DAC LSB (0 ..= 16383.99993896 each, in steps of 1/16384).
    #[arg(long, value_parser = parse_point, default_value = "7600,8192", allow_hyphen_values = true)]
    pub from: (f64, f64),
    /// End point X,Y in DAC LSB (0 ..= 16383.99993896 each, in steps of 1/16384).
    #[arg(long, value_parser = parse_point, default_value = "8784,8192", allow_hyphen_values = true)]
    pub to: (f64, f64),
    /// Pixel count N (1 ..= 16384).
    #[arg(long, default_value_t = 256, value_parser = task_field("n", "1 ..= 16384"), allow_hyphen_values = true)]
    pub n: u32,
    /// Samples per pixel A (a power of two, 1 ..= 16384).
    #[arg(long, default_value_t = 1, value_parser = task_field("avg", "a power of two in 1 ..= 16384"), allow_hyphen_values = true)]
    pub avg: u32,
    /// Settle cycles after the jump (0 ..= 65535).
    #[arg(long, default_value_t = 25, value_parser = task_field("settle", "0 ..= 65535"), allow_hyphen_values = true)]
    pub settle: u32,
    /// CoG threshold T (0 ..= 16383).
    #[arg(long, default_value_t = 4000, value_parser = task_field("thresh", "0 ..= 16383"), allow_hyphen_values = true)]
    pub thresh: u32,
    /// What the core produces for the line: the result record (track), the pixel stream (image), or both.
    #[arg(long, value_enum, default_value_t = Mode::Track)]
    pub mode: Mode,
    /// Detector lag of the synthetic signal = beam-delay register (0 ..= 63).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(0..=63))]
    pub delay: u8,
    /// Seed of the synthetic detector signal's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the result as JSON (docs/schema/scan.schema.json).
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: ScanArgs) -> Result<i32, Box<dyn std::error::Error>> {
    let mode = match a.mode {
        Mode::Track => MODE_TRACK,
        Mode::Image => MODE_IMAGE,
        Mode::Both => MODE_TRACK | MODE_IMAGE,
    };
    let task = ScanTask::line(a.from, a.to, a.n, a.avg, a.settle, a.thresh, 1, mode)?;
    let hw = BeamPlanner::new().plan(&task)?;
    let info = RunInfo {
        name: "scan".into(),
        seed: a.seed,
        replay: format!("cargo run --release -p scangen -- scan (same flags) --seed {}", a.seed),
    };
    let mut c = Cosim::rtl_vs_golden(SyntheticSource::new(a.seed, a.delay as usize), info);
    c.drv.push_reg(RegWrite { at_cycle: 0, addr: REG_DELAY, data: a.delay as u32 });
    c.run(2);
    c.drv.push_task(hw);
    let limit = task.samples() + a.settle as u64 + 1000;
    c.run_until_idle(limit);
    let report = c.finish();
    let rec: Option<ResultRecord> = c.drv.log.results.first().map(|r| r.1);
    let pixels: Vec<u16> = c.drv.log.pixels.iter().map(|p| p.1.value).collect();
    if a.json {
        let j = serde_json::json!({
            "seed": a.seed,
            "record": rec.map(|r| serde_json::json!({"id": r.id, "sw": r.sw, "sv": r.sv, "pmin": r.pmin, "pmax": r.pmax,
                "count": r.count, "nabove": r.nabove, "flags": r.flags, "cog_pixels": r.cog()})),
            "pixels": pixels, "cycles": report.cycles, "mismatching_cycles": report.mismatching_cycles,
        });
        crate::json_out::print("scan", j)?;
    } else {
        if let Some(r) = rec {
            println!(
                "result: id {} sv {} sw {} pmin {} pmax {} count {} nabove {} flags {:03b}",
                r.id, r.sv, r.sw, r.pmin, r.pmax, r.count, r.nabove, r.flags
            );
            match r.cog() {
                Some(c) => {
                    let dx = (a.to.0 - a.from.0) / a.n as f64;
                    let dy = (a.to.1 - a.from.1) / a.n as f64;
                    println!("cog: pixel {:.3} -> DAC ({:.2}, {:.2})", c, a.from.0 + c * dx, a.from.1 + c * dy);
                }
                None => println!("cog: none (no pixel above the threshold: pattern lost)"),
            }
        }
        if !pixels.is_empty() {
            println!("pixels: {} streamed", pixels.len());
        }
        println!("{report}");
    }
    Ok(if report.passed() { 0 } else { 1 })
}
