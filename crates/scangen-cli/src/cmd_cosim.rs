//! `scangen cosim`: seeded random task streams in lockstep, optionally with functional coverage, over one seed or
//! a range of seeds on several cores, split into deterministic shards whose JSON reports merge (`--merge`).
//!
//! Shards: the seeds of `--seeds A..B` in increasing order, the i-th (from 0) belongs to shard `i % n + 1` of
//! `--shard k/n`. A shard's report lists every seed it ran; `--merge` checks that the reports agree on the run
//! parameters and together cover each seed of the range exactly once.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use clap::Args;
use indicatif::ProgressBar;
use scan_iface::AdcSource;
use scan_testbench::coverage::Coverage;
use scan_testbench::regression::streams;
use scan_testbench::stimulus::StreamConfig;
use scan_testbench::{drive_random, drive_random_covered, random_source, Cosim, RandomRunStats, RunInfo};
use serde_json::{json, Value};

#[derive(Args)]
pub struct CosimArgs {
    /// Clock cycles to simulate per seed (1 ..= 10^11).
    #[arg(long, default_value_t = 2_000_000, value_parser = clap::value_parser!(u64).range(1..=100_000_000_000))]
    pub cycles: u64,
    /// Seed of the task stream and the synthetic detector signal (one run).
    #[arg(long, default_value_t = 1, conflicts_with = "seeds")]
    pub seed: u64,
    /// A range of seeds, `A..B` (B excluded) or `A..=B`: one run per seed, spread over `--jobs` threads.
    #[arg(long, value_parser = parse_seeds)]
    pub seeds: Option<(u64, u64)>,
    /// Run only shard k of n (1 <= k <= n <= 10000) of the seed range: the i-th seed goes to shard i % n + 1.
    #[arg(long, value_parser = parse_shard, requires = "seeds")]
    pub shard: Option<(u32, u32)>,
    /// Worker threads (1 ..= 256; each runs one seed at a time). Default: the number of cores.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub jobs: Option<u32>,
    /// Stream shape: `default` (the default random stream, with --max-n / --max-avg-log2), `mix` (seed s runs
    /// regression stream s % 6) or the name of a regression stream (`random_mixed_stream`, ...).
    #[arg(long, default_value = "default")]
    pub stream: String,
    /// Measure functional coverage (117 cover points; slower) and report it.
    #[arg(long)]
    pub coverage: bool,
    /// Trace every RTL signal (internals included) to this file (one seed only; refused if it exists, unless
    /// --force): `.vcd`, or `.fst` in a build with `--features trace-fst`. Large: about 1.4 kB per cycle (VCD;
    /// `cosim --cycles 10000 --seed 1 --vcd run.vcd` writes 13.7 MB), 34 MB per simulated ms.
    #[arg(long, conflicts_with = "seeds")]
    pub vcd: Option<PathBuf>,
    /// Print the summary as JSON (docs/schema/cosim.schema.json).
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON report to this file (a shard's report, for `--merge`; refused if it exists, unless
    /// --force).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Merge shard reports written with `--report` (no simulation): check they cover the seed range exactly
    /// once and print the merged summary.
    #[arg(long, num_args = 1.., conflicts_with_all = ["seeds", "vcd", "shard"])]
    pub merge: Vec<PathBuf>,
    /// Largest pixel count of a random task (1 ..= 16384; `--stream default` only).
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub max_n: u32,
    /// Largest log2 averaging of a random task (0 ..= 14; `--stream default` only).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(0..=14))]
    pub max_avg_log2: u8,
}

fn parse_seeds(s: &str) -> Result<(u64, u64), String> {
    let bad =
        || format!("`{s}`: expected A..B (B excluded) or A..=B with 0 <= A < B, seeds as unsigned 64-bit integers");
    let (a, b, incl) = if let Some((a, b)) = s.split_once("..=") {
        (a, b, true)
    } else if let Some((a, b)) = s.split_once("..") {
        (a, b, false)
    } else {
        return Err(bad());
    };
    let a: u64 = a.trim().parse().map_err(|_| bad())?;
    let b: u64 = b.trim().parse().map_err(|_| bad())?;
    let end = if incl { b.checked_add(1).ok_or_else(bad)? } else { b };
    if end <= a {
        return Err(bad());
    }
    Ok((a, end))
}

fn parse_shard(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("`{s}`: expected k/n with 1 <= k <= n <= 10000");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let k: u32 = k.trim().parse().map_err(|_| bad())?;
    let n: u32 = n.trim().parse().map_err(|_| bad())?;
    if k == 0 || k > n || n > 10_000 {
        return Err(bad());
    }
    Ok((k, n))
}

/// The seeds of shard `k` of `n` over `start..end`, in increasing order.
pub fn shard_seeds(start: u64, end: u64, k: u32, n: u32) -> impl Iterator<Item = u64> {
    (start..end).filter(move |s| ((s - start) % n as u64) as u32 == k - 1)
}

/// The stream of one seed: its name and configuration.
fn stream_for(a: &CosimArgs, seed: u64) -> Result<(String, StreamConfig), String> {
    let all = streams();
    match a.stream.as_str() {
        "default" => Ok((
            "default".into(),
            StreamConfig { max_n: a.max_n, max_avg_log2: a.max_avg_log2, ..StreamConfig::default() },
        )),
        "mix" => {
            let s = &all[(seed % all.len() as u64) as usize];
            Ok((s.name.to_string(), s.cfg.clone()))
        }
        name => all.iter().find(|s| s.name == name).map(|s| (s.name.to_string(), s.cfg.clone())).ok_or_else(|| {
            let names: Vec<_> = all.iter().map(|s| s.name).collect();
            format!("--stream `{name}`: allowed default, mix, {}", names.join(", "))
        }),
    }
}

/// One seed's run.
struct SeedRun {
    seed: u64,
    core_counters: Value,
    waveform: Value,
    stream: String,
    stats: RandomRunStats,
    mismatching_cycles: u64,
    mismatching_ports: u64,
    first: Option<Value>,
    seconds: f64,
    report_text: Option<String>,
    coverage: Option<Coverage>,
}

/// The run's ADC source, counting the cycles into the progress bar (the driver samples it once per cycle).
struct Counted<S> {
    inner: S,
    n: u64,
    bar: ProgressBar,
}

impl<S: AdcSource> AdcSource for Counted<S> {
    #[inline]
    fn sample(&mut self, dac_x: u16, dac_y: u16) -> u16 {
        self.n += 1;
        if self.n.is_multiple_of(4096) {
            self.bar.inc(4096);
        }
        self.inner.sample(dac_x, dac_y)
    }
}

fn run_seed(a: &CosimArgs, seed: u64, bar: &ProgressBar) -> Result<SeedRun, Box<dyn std::error::Error + Send + Sync>> {
    let (stream, cfg) = stream_for(a, seed)?;
    let replay = format!(
        "cargo run --release -p scangen -- cosim --cycles {} --seed {seed} --stream {} --max-n {} --max-avg-log2 {}",
        a.cycles, a.stream, a.max_n, a.max_avg_log2
    );
    let info = RunInfo { name: "cosim".into(), seed, replay };
    let src = Counted { inner: random_source(&cfg, seed), n: 0, bar: bar.clone() };
    let mut c = Cosim::rtl_vs_golden(src, info);
    if let Some(p) = &a.vcd {
        c.ls.dut.trace_to(p).map_err(|e| format!("--vcd {}: {e}", p.display()))?;
    }
    let t0 = Instant::now();
    let (stats, coverage) = if a.coverage {
        let mut cov = Coverage::new();
        let st = drive_random_covered(&mut c, cfg, seed, a.cycles, &mut cov);
        (st, Some(cov))
    } else {
        (drive_random(&mut c, cfg, seed, a.cycles), None)
    };
    let seconds = t0.elapsed().as_secs_f64();
    c.ls.dut.trace_close();
    bar.inc(c.drv.source.n % 4096);
    let report = c.finish();
    let o = &stats.final_outputs;
    let core_counters = json!({"sat": o.cnt_sat, "pixdrop": o.cnt_pixdrop, "badtask": o.cnt_badtask,
        "cfgerr": o.cnt_cfgerr, "xfsat": o.cnt_xfsat, "err": o.err});
    let waveform = match &report.vcd {
        None => Value::Null,
        Some(Ok(p)) => {
            json!({"path": p, "windows": report.windows, "uncaptured_mismatches": report.uncaptured_mismatches})
        }
        Some(Err(e)) => json!({"path": null, "error": e, "windows": report.windows,
            "uncaptured_mismatches": report.uncaptured_mismatches}),
    };
    Ok(SeedRun {
        seed,
        core_counters,
        waveform,
        stream,
        stats,
        mismatching_cycles: report.mismatching_cycles,
        mismatching_ports: report.mismatching_ports,
        first: report.first().map(|m| json!({"cycle": m.cycle, "port": m.port, "rtl": m.dut, "golden": m.reference})),
        seconds,
        report_text: (!report.passed()).then(|| report.to_string()),
        coverage,
    })
}

fn coverage_json(cov: &Coverage) -> Value {
    let s = cov.summary();
    let points: serde_json::Map<String, Value> = cov.counts().map(|(p, h)| (p.name.to_string(), json!(h))).collect();
    json!({"cover_points": s.cover_points, "hit": s.hit, "missed": s.missed, "points": points})
}

fn run_json(r: &SeedRun) -> Value {
    let s = &r.stats;
    json!({
        "seed": r.seed, "stream": r.stream, "cycles": s.cycles, "tasks": s.tasks, "results": s.results,
        "pixels": s.pixels, "invalid_tasks": s.invalid_tasks, "overflow_tasks": s.overflow_tasks, "resets": s.resets,
        "idle_gaps": s.gaps, "mismatching_cycles": r.mismatching_cycles, "mismatching_ports": r.mismatching_ports,
        "seconds": r.seconds, "first_mismatch": r.first, "final_core_counters": r.core_counters,
        "mismatch_waveform": r.waveform,
    })
}

/// The report: totals at the top level, one entry per seed under `runs`, the coverage keys (`cover_points`,
/// `hit`, `missed`, `points`) at the top level when measured.
fn report_json(a: &CosimArgs, range: Option<(u64, u64)>, runs: &[Value], cov: Option<&Coverage>, wall: f64) -> Value {
    let sum = |k: &str| runs.iter().map(|r| r[k].as_u64().unwrap_or(0)).sum::<u64>();
    let cycles = sum("cycles");
    let mut j = json!({
        "kind": "scangen-cosim-report", "version": 1, "vcd": a.vcd,
        "stream": a.stream, "cycles_per_seed": a.cycles, "max_n": a.max_n, "max_avg_log2": a.max_avg_log2,
        "coverage_measured": cov.is_some(),
        "seeds": range.map(|(s, e)| json!({"start": s, "end": e})),
        "shard": a.shard.map(|(k, n)| json!({"k": k, "n": n})),
        "runs_count": runs.len(), "cycles": cycles, "tasks": sum("tasks"), "results": sum("results"),
        "pixels": sum("pixels"), "invalid_tasks": sum("invalid_tasks"), "overflow_tasks": sum("overflow_tasks"),
        "resets": sum("resets"), "mismatching_cycles": sum("mismatching_cycles"),
        "mismatching_ports": sum("mismatching_ports"),
        "cpu_seconds": runs.iter().map(|r| r["seconds"].as_f64().unwrap_or(0.0)).sum::<f64>(),
        "seconds": wall, "cycles_per_second": cycles as f64 / wall.max(1e-9),
        "first_mismatch": runs.iter().find(|r| !r["first_mismatch"].is_null()).map(|r| json!({"seed": r["seed"], "mismatch": r["first_mismatch"]})),
        "runs": runs,
    });
    if runs.len() == 1 {
        j["seed"] = runs[0]["seed"].clone();
    }
    if let Some(c) = cov {
        let cj = coverage_json(c);
        for k in ["cover_points", "hit", "missed", "points"] {
            j[k] = cj[k].clone();
        }
    }
    crate::json_out::document("cosim", j)
}

fn print_text(j: &Value, cov: Option<&Coverage>) {
    let cycles = j["cycles"].as_u64().unwrap_or(0);
    let runs = j["runs_count"].as_u64().unwrap_or(0);
    if runs == 1 {
        println!(
            "scangen cosim: seed {}, {} cycles ({:.3} ms of hardware time at 25 MHz), stream {}",
            j["runs"][0]["seed"],
            cycles,
            cycles as f64 / 25e3,
            j["runs"][0]["stream"].as_str().unwrap_or("?")
        );
    } else {
        println!(
            "scangen cosim: {runs} seeds{}{}, {cycles} cycles in all ({:.1} s of hardware time at 25 MHz)",
            j["seeds"].get("start").map(|s| format!(" of {}..{}", s, j["seeds"]["end"])).unwrap_or_default(),
            j["shard"].get("k").map(|k| format!(" (shard {k}/{})", j["shard"]["n"])).unwrap_or_default(),
            cycles as f64 / 25e6
        );
    }
    println!(
        "  tasks accepted     {:>12}  (invalid {}, forced overflow {})",
        j["tasks"], j["invalid_tasks"], j["overflow_tasks"]
    );
    println!("  results popped     {:>12}", j["results"]);
    println!("  pixels popped      {:>12}", j["pixels"]);
    println!("  resets             {:>12}", j["resets"]);
    println!("  mismatching cycles {:>12}", j["mismatching_cycles"]);
    if runs == 1 {
        let c = &j["runs"][0]["final_core_counters"];
        println!(
            "  core counters      SAT {}, PIXDROP {}, BADTASK {}, CFGERR {}, XFSAT {} at the end (reset by resets)",
            c["sat"], c["pixdrop"], c["badtask"], c["cfgerr"], c["xfsat"]
        );
    }
    println!(
        "  speed              {:>12.0} cycles/s wall ({:.1} s wall, {:.1} s in runs; RTL + golden + compare + stimulus{})",
        j["cycles_per_second"].as_f64().unwrap_or(0.0),
        j["seconds"].as_f64().unwrap_or(0.0),
        j["cpu_seconds"].as_f64().unwrap_or(0.0),
        if j["coverage_measured"] == true { " + coverage" } else { "" }
    );
    if let Some(c) = cov {
        print!("{}", c.report());
    }
}

pub fn run(a: CosimArgs) -> Result<i32, Box<dyn std::error::Error>> {
    if !a.merge.is_empty() {
        return merge(&a);
    }
    stream_for(&a, 0)?;
    let t0 = Instant::now();
    let (range, seeds): (Option<(u64, u64)>, Vec<u64>) = match a.seeds {
        None => (None, vec![a.seed]),
        Some((s, e)) => {
            let (k, n) = a.shard.unwrap_or((1, 1));
            (Some((s, e)), shard_seeds(s, e, k, n).collect())
        }
    };
    if seeds.is_empty() {
        return Err("this shard has no seeds: the range has fewer seeds than shards".into());
    }
    if let Some(p) = &a.vcd {
        crate::out::fresh_file(p, "--vcd")?;
    }
    if let Some(p) = &a.report {
        crate::out::fresh_file(p, "--report")?;
    }
    let bar = crate::ui::cycles_bar("cosim", a.cycles * seeds.len() as u64);
    let jobs = a
        .jobs
        .map(|j| j as usize)
        .unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1))
        .min(seeds.len());
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<SeedRun>> = Mutex::new(Vec::new());
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let per_seed_lines = seeds.len() > 1;
    std::thread::scope(|sc| {
        for _ in 0..jobs {
            sc.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(&seed) = seeds.get(k) else { break };
                match run_seed(&a, seed, &bar) {
                    Ok(r) => {
                        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                        if per_seed_lines {
                            let el = t0.elapsed().as_secs_f64();
                            let eta = el / d as f64 * (seeds.len() - d) as f64;
                            // Above the bar on a terminal; nothing without one (the report has every seed).
                            bar.println(format!(
                                "[{d}/{}] seed {seed} ({}): {} cycles, {} mismatching, {:.2} M cycles/s; elapsed {:.0} s, eta {:.0} s",
                                seeds.len(),
                                r.stream,
                                r.stats.cycles,
                                r.mismatching_cycles,
                                r.stats.cycles as f64 / r.seconds / 1e6,
                                el,
                                eta
                            ));
                        }
                        results.lock().unwrap().push(r);
                    }
                    Err(e) => errors.lock().unwrap().push(format!("seed {seed}: {e}")),
                }
            });
        }
    });
    bar.finish_and_clear();
    let errors = errors.into_inner().unwrap();
    if !errors.is_empty() {
        return Err(errors.join("; ").into());
    }
    let mut runs = results.into_inner().unwrap();
    runs.sort_by_key(|r| r.seed);
    let wall = t0.elapsed().as_secs_f64();
    let mut cov = a.coverage.then(Coverage::new);
    if let Some(c) = cov.as_mut() {
        for r in &runs {
            c.merge(r.coverage.as_ref().expect("coverage measured"));
        }
    }
    let rj: Vec<Value> = runs.iter().map(run_json).collect();
    let j = report_json(&a, range, &rj, cov.as_ref(), wall);
    if let Some(p) = &a.report {
        std::fs::write(p, serde_json::to_string_pretty(&j)?).map_err(|e| format!("--report {}: {e}", p.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        print_text(&j, cov.as_ref());
        if let Some(p) = &a.vcd {
            println!("  RTL waveform       {}", p.display());
        }
    }
    let mut failed = false;
    for r in &runs {
        if let Some(t) = &r.report_text {
            eprintln!("{t}");
            failed = true;
        }
    }
    Ok(failed as i32)
}

/// `--merge`: the union of shard reports.
fn merge(a: &CosimArgs) -> Result<i32, Box<dyn std::error::Error>> {
    if let Some(p) = &a.report {
        crate::out::fresh_file(p, "--report")?;
    }
    let mut reports = Vec::new();
    for p in &a.merge {
        let text = std::fs::read_to_string(p).map_err(|e| format!("--merge {}: {e}", p.display()))?;
        let j: Value = serde_json::from_str(&text).map_err(|e| format!("--merge {}: not JSON: {e}", p.display()))?;
        if j["kind"] != "scangen-cosim-report" {
            return Err(format!("--merge {}: not a scangen cosim report (kind `{}`)", p.display(), j["kind"]).into());
        }
        reports.push((p.clone(), j));
    }
    let first = &reports[0].1;
    for (p, j) in &reports[1..] {
        for k in ["stream", "cycles_per_seed", "max_n", "max_avg_log2", "seeds", "coverage_measured"] {
            if j[k] != first[k] {
                return Err(format!(
                    "--merge {}: `{k}` = {} differs from {} in {}",
                    p.display(),
                    j[k],
                    first[k],
                    reports[0].0.display()
                )
                .into());
            }
        }
    }
    let mut runs: Vec<Value> =
        reports.iter().flat_map(|(_, j)| j["runs"].as_array().cloned().unwrap_or_default()).collect();
    runs.sort_by_key(|r| r["seed"].as_u64().unwrap_or(0));
    for w in runs.windows(2) {
        if w[0]["seed"] == w[1]["seed"] {
            return Err(format!("--merge: seed {} appears in more than one report", w[0]["seed"]).into());
        }
    }
    let range = first["seeds"].get("start").and_then(|s| Some((s.as_u64()?, first["seeds"]["end"].as_u64()?)));
    if let Some((s, e)) = range {
        let missing: Vec<u64> =
            (s..e).filter(|x| !runs.iter().any(|r| r["seed"].as_u64() == Some(*x))).take(10).collect();
        if !missing.is_empty() {
            return Err(format!("--merge: seeds of {s}..{e} missing from the reports (first ones): {missing:?}").into());
        }
    }
    let mut cov = None;
    if first["coverage_measured"] == true {
        let mut c = Coverage::new();
        for (p, j) in &reports {
            let mut one = Coverage::new();
            for (name, h) in j["points"].as_object().ok_or_else(|| format!("--merge {}: no `points`", p.display()))? {
                one.set_count(name, h.as_u64().unwrap_or(0)).map_err(|e| format!("--merge {}: {e}", p.display()))?;
            }
            c.merge(&one);
        }
        cov = Some(c);
    }
    // Wall time of the merged run: the longest shard (shards run side by side).
    let wall = reports.iter().map(|(_, j)| j["seconds"].as_f64().unwrap_or(0.0)).fold(0.0, f64::max);
    let merged_args = CosimArgs {
        stream: first["stream"].as_str().unwrap_or("default").to_string(),
        cycles: first["cycles_per_seed"].as_u64().unwrap_or(0),
        max_n: first["max_n"].as_u64().unwrap_or(0) as u32,
        max_avg_log2: first["max_avg_log2"].as_u64().unwrap_or(0) as u8,
        shard: None,
        seeds: range,
        merge: Vec::new(),
        report: None,
        vcd: None,
        json: a.json,
        jobs: None,
        coverage: cov.is_some(),
        seed: 0,
    };
    let mut j = report_json(&merged_args, range, &runs, cov.as_ref(), wall);
    j["merged_reports"] = json!(reports.len());
    j["cpu_seconds"] = json!(reports.iter().map(|(_, r)| r["cpu_seconds"].as_f64().unwrap_or(0.0)).sum::<f64>());
    if let Some(p) = &a.report {
        std::fs::write(p, serde_json::to_string_pretty(&j)?).map_err(|e| format!("--report {}: {e}", p.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        println!("merged {} shard reports", reports.len());
        print_text(&j, cov.as_ref());
    }
    Ok((j["mismatching_cycles"].as_u64().unwrap_or(0) != 0) as i32)
}
