//! `scangen bench`: lockstep speed against the practical ceiling, a plain C++ Verilator main loop over the same
//! RTL and the same input trace, all measured in the same run.

use std::time::Instant;

use clap::Args;
use indicatif::ProgressBar;
use rtl_sim::RtlCore;
use scan_golden::Golden;
use scan_iface::{Inputs, Outputs, ScanCoreModel};
use scan_testbench::driver::Driver;
use scan_testbench::source::SyntheticSource;
use scan_testbench::stimulus::{RandomStream, StreamConfig};
use scan_testbench::{drive_random, Cosim, Lockstep, RunInfo};

#[derive(Args)]
pub struct BenchArgs {
    /// Cycles per measurement (1000 ..= 10^10).
    #[arg(long, default_value_t = 10_000_000, value_parser = clap::value_parser!(u64).range(1000..=10_000_000_000))]
    pub cycles: u64,
    /// Length of the recorded input trace that every loop replays (1000 ..= 10^7).
    #[arg(long, default_value_t = 1 << 20, value_parser = clap::value_parser!(u64).range(1000..=10_000_000))]
    pub trace: u64,
    /// Repetitions; the best of each is reported (1 ..= 100).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub reps: u32,
    /// Seed of the recorded random task stream and of the closed loop's stimulus.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the measurements as JSON (docs/schema/bench.schema.json).
    #[arg(long)]
    pub json: bool,
}

/// Record the inputs of a random run (driven against the golden model), starting with a reset edge so that
/// every wrap-around of the replay starts from the reset state.
fn record_trace(len: u64, seed: u64) -> Vec<Inputs> {
    let mut g = Golden::new();
    let mut drv = Driver::new(SyntheticSource::new(seed, 3), seed);
    let cfg = StreamConfig { resets_per_million: 0, ..StreamConfig::default() };
    drv.policy = cfg.policy;
    drv.keep_log = false;
    let mut stream = RandomStream::new(cfg, seed);
    drv.push_reset(0);
    let mut prev = Outputs::default();
    let mut trace = Vec::with_capacity(len as usize);
    for _ in 0..len {
        stream.feed(&mut drv); // resets_per_million = 0: never resets
        let i = drv.inputs(&prev);
        prev = g.step(&i);
        trace.push(i);
    }
    trace
}

fn best<F: FnMut() -> u64>(bar: &ProgressBar, reps: u32, mut f: F) -> (f64, u64) {
    let mut best = f64::INFINITY;
    let mut chk = 0;
    for _ in 0..reps {
        let t = Instant::now();
        chk = f();
        best = best.min(t.elapsed().as_secs_f64());
        bar.inc(1);
    }
    (best, chk)
}

pub fn run(a: BenchArgs) -> Result<i32, Box<dyn std::error::Error>> {
    // Progress in measured loops (5 loops x reps); no steady tick, so the bar is drawn only between
    // measurements and no drawing thread runs during the timed loops.
    let bar = crate::ui::bar("bench", 5 * a.reps as u64, "measurements");
    bar.disable_steady_tick();
    let trace = record_trace(a.trace, a.seed);
    let n = a.cycles;
    let replay = |k: u64| &trace[(k % trace.len() as u64) as usize];

    let (t_cpp, _) = best(&bar, a.reps, || {
        let mut r = RtlCore::new().unwrap();
        r.plain_cpp_loop(&trace, n)
    });
    let (t_rtl, _) = best(&bar, a.reps, || {
        let mut r = RtlCore::new().unwrap();
        let mut s = 0u64;
        for k in 0..n {
            s = s.wrapping_add(r.step(replay(k)).dac_x as u64);
        }
        s
    });
    let (t_gold, _) = best(&bar, a.reps, || {
        let mut g = Golden::new();
        let mut s = 0u64;
        for k in 0..n {
            s = s.wrapping_add(g.step(replay(k)).dac_x as u64);
        }
        s
    });
    let mut mism = 0;
    let (t_ls, _) = best(&bar, a.reps, || {
        let mut ls = Lockstep::new(RtlCore::new().unwrap(), Golden::new(), RunInfo::default());
        ls.set_vcd_dir(None);
        for k in 0..n {
            ls.step(replay(k));
        }
        mism = ls.mismatching_cycles();
        mism
    });
    let (t_full, _) = best(&bar, a.reps, || {
        let info = RunInfo { name: "bench".into(), seed: a.seed, replay: String::new() };
        let mut c = Cosim::rtl_vs_golden(SyntheticSource::new(a.seed, 3), info);
        c.ls.set_vcd_dir(None);
        let st = drive_random(&mut c, StreamConfig::default(), a.seed, n);
        mism += c.ls.mismatching_cycles();
        st.tasks
    });

    let rate = |t: f64| n as f64 / t;
    bar.finish_and_clear();
    let rows = [
        ("plain_cpp", "plain C++ Verilator loop (ceiling)", t_cpp),
        ("rtl", "RTL alone, one FFI call per cycle", t_rtl),
        ("golden", "golden model alone", t_gold),
        ("lockstep", "lockstep RTL + golden + compare", t_ls),
        ("closed_loop", "closed loop: stimulus + ADC source + lockstep", t_full),
    ];
    if a.json {
        let j = serde_json::json!({
            "cycles": n, "trace": a.trace, "reps": a.reps, "seed": a.seed, "mismatching_cycles": mism,
            "rows": rows.iter().map(|(id, k, t)| serde_json::json!({"id": id, "loop": k, "seconds": t, "cycles_per_second": rate(*t), "ratio_to_plain_cpp": t_cpp / t})).collect::<Vec<_>>(),
        });
        crate::json_out::print("bench", j)?;
    } else {
        println!("scangen bench: {n} cycles per loop, best of {}, trace {} cycles, seed {}", a.reps, a.trace, a.seed);
        println!("{:<48} {:>14} {:>10}", "loop", "cycles/s", "ratio");
        for (_, k, t) in rows {
            println!("{:<48} {:>14.0} {:>10.3}", k, rate(t), t_cpp / t);
        }
        println!("lockstep ratio to plain C++: {:.3} (target >= 0.5)", t_cpp / t_ls);
        if mism != 0 {
            println!("WARNING: {mism} mismatching cycles during the bench");
        }
    }
    Ok(if mism == 0 { 0 } else { 1 })
}
