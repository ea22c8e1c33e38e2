//! `scangen bench`: lockstep speed against the practical ceiling, a plain C++ Verilator main loop over the same
//! RTL and the same input trace, all measured in the same run, plus the closed loop of the track experiment
//! (simulated SEM + firmware + lockstep) in each lockstep mode. Each row has a short `id` (the JSON key).

use std::time::Instant;

use clap::Args;
use rtl_sim::RtlCore;
use scan_experiments::rig::set_lockstep_mode;
use scan_experiments::track::{self, TrackConfig};
use scan_experiments::Preset;
use scan_golden::Golden;
use scan_iface::{Inputs, Outputs, ScanCoreModel};
use scan_testbench::driver::Driver;
use scan_testbench::source::SyntheticSource;
use scan_testbench::stimulus::{RandomStream, StreamConfig};
use scan_testbench::{drive_random, Cosim, LeadLockstep, Lockstep, Mode, OverlapLockstep, Piped, RunInfo};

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
    /// Cycles per hand-over of the overlapped lockstep (`lockstep_overlap`; 1 ..= 65536).
    #[arg(long, default_value_t = scan_testbench::lockstep::overlap::BATCH as u64,
          value_parser = clap::value_parser!(u64).range(1..=65536))]
    pub overlap_batch: u64,
    /// Write the recorded input trace (raw `scan_iface::Inputs` structs, native byte order, 40 bytes each) to this
    /// file and exit: the input of `tools/vl_speedlab.sh`.
    #[arg(long)]
    pub dump_trace: Option<std::path::PathBuf>,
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

/// CPU time of the calling thread (s): on this shared machine the wall clock also counts other builds' time
/// slices, this does not (and it leaves out the overlapped lockstep's second thread).
fn thread_cpu_s() -> f64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: valid clock id and a live timespec to write.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// One measured loop: a short id (the JSON key), what it is, its best times for `cycles` edges.
struct Row {
    id: &'static str,
    what: &'static str,
    cycles: u64,
    /// Best wall time of the reps.
    seconds: f64,
    /// Best calling-thread CPU time of the reps (taken on its own: the rep with the least wall time need not be
    /// the one with the least CPU time on a shared machine).
    cpu_seconds: f64,
    /// Wall time of each rep, in order.
    walls: Vec<f64>,
}

/// The median over reps of (this row's rate in rep r) / (the plain C++ loop's rate in rep r): each rep's loops run
/// one after the other, so a ratio within one rep sees nearly the same machine, and the median drops the reps a
/// load change split. (The best-of-reps ratio can pair a lucky rep of one loop with an unlucky one of another.)
fn median_rep_ratio(row: &Row, cpp: &Row) -> f64 {
    let mut r: Vec<f64> =
        row.walls.iter().zip(&cpp.walls).map(|(w, wc)| (row.cycles as f64 / w) / (cpp.cycles as f64 / wc)).collect();
    r.sort_by(f64::total_cmp);
    let k = r.len();
    if k % 2 == 1 {
        r[k / 2]
    } else {
        0.5 * (r[k / 2 - 1] + r[k / 2])
    }
}

/// What one rep of a loop measured: wall seconds, calling-thread CPU seconds, simulated edges, mismatching cycles.
type Rep = (f64, f64, u64, u64);
type Measure<'a> = Box<dyn FnMut() -> Result<Rep, Box<dyn std::error::Error>> + 'a>;

/// Time `f` (which returns (edges, mismatching cycles)) in wall clock and calling-thread CPU time.
fn timed(f: impl FnOnce() -> (u64, u64)) -> Result<Rep, Box<dyn std::error::Error>> {
    let (t, c) = (Instant::now(), thread_cpu_s());
    let (cycles, mism) = f();
    let w = t.elapsed().as_secs_f64();
    Ok((w, thread_cpu_s() - c, cycles, mism))
}

/// An overlapped lockstep (either direction) replaying `trace` for `n` edges; the time includes its `finish`, which
/// waits for the second thread.
fn piped(trace: &[Inputs], n: u64, mut ls: impl Piped) -> Result<Rep, Box<dyn std::error::Error>> {
    ls.set_vcd_dir(None);
    timed(|| {
        replay(trace, n, |i| {
            ls.step(i);
        });
        (n, ls.finish().mismatching_cycles)
    })
}

/// The closed loop of the track experiment (SEM + firmware + RTL/golden lockstep), `cycles` edges long, in the
/// given lockstep mode; the wall time is the experiment's own (the loop, not the set-up), the CPU time the
/// calling thread's for the whole run.
fn track_loop(cycles: u64, seed: u64, mode: Mode) -> Result<Rep, Box<dyn std::error::Error>> {
    let mut cfg = TrackConfig::new(Preset::Tungsten, seed);
    cfg.sweep_um_s.clear();
    cfg.duration_ms = (cycles as f64 / 25_000.0).max(1.0);
    let c0 = thread_cpu_s();
    set_lockstep_mode(Some(mode));
    let r = track::run(&cfg);
    set_lockstep_mode(None);
    let cpu = thread_cpu_s() - c0;
    let st = r?.stats;
    Ok((st.wall_s, cpu, st.cycles, st.mismatching_cycles))
}

/// Replays `trace` from its start, wrapping, for `n` edges: `f` gets each input. The wrap is a compare and a
/// reset of the index, as in the plain C++ loop (a `k % len` per edge would cost the Rust loops a division
/// that the ceiling does not pay).
#[inline(always)]
fn replay(trace: &[Inputs], n: u64, mut f: impl FnMut(&Inputs)) {
    let mut k = 0;
    for _ in 0..n {
        f(&trace[k]);
        k += 1;
        if k == trace.len() {
            k = 0;
        }
    }
}

pub fn run(a: BenchArgs) -> Result<i32, Box<dyn std::error::Error>> {
    let trace = record_trace(a.trace, a.seed);
    if let Some(p) = &a.dump_trace {
        let mut bytes = Vec::with_capacity(trace.len() * std::mem::size_of::<Inputs>());
        for i in &trace {
            // SAFETY: Inputs is repr(C) and Copy; its fields fill all 40 bytes (the 2 spare ones are the `_pad`
            // field), so every byte is initialised.
            bytes.extend_from_slice(unsafe {
                std::slice::from_raw_parts((i as *const Inputs).cast::<u8>(), std::mem::size_of::<Inputs>())
            });
        }
        std::fs::write(p, bytes).map_err(|e| format!("--dump-trace {}: {e}", p.display()))?;
        eprintln!("wrote {} cycles of inputs to {}", trace.len(), p.display());
        return Ok(0);
    }
    let n = a.cycles;
    let batch = a.overlap_batch as usize;
    // Evaluations per edge of the untraced model every loop but plain_cpp_two_eval uses (vl_bind::edge).
    let (evals, edge) = RtlCore::new()?.edge_evals();
    let tr = &trace[..];
    let seed = a.seed;
    // The loops, measured round-robin: rep r of every loop runs before rep r + 1 of any, so that a change of
    // the machine's load during the bench hits every loop alike and the ratios of one run stay comparable.
    let mut loops: Vec<(&'static str, &'static str, Measure)> = vec![
        (
            "plain_cpp",
            "plain C++ Verilator loop, the step's edge (ceiling)",
            Box::new(move || {
                let mut r = RtlCore::new()?;
                timed(|| {
                    std::hint::black_box(r.plain_cpp_loop(tr, n));
                    (n, 0)
                })
            }),
        ),
        (
            "plain_cpp_two_eval",
            "plain C++ loop, two evals per edge (the portable edge)",
            Box::new(move || {
                let mut r = RtlCore::new()?;
                timed(|| {
                    std::hint::black_box(r.plain_cpp_loop_evals(tr, n, 2));
                    (n, 0)
                })
            }),
        ),
        (
            "rtl",
            "RTL alone, one FFI call per cycle",
            Box::new(move || {
                let mut r = RtlCore::new()?;
                let mut s = 0u64;
                let rep = timed(|| {
                    replay(tr, n, |i| s = s.wrapping_add(r.step(i).dac_x as u64));
                    (n, 0)
                });
                std::hint::black_box(s);
                rep
            }),
        ),
        (
            "rtl_batch",
            "RTL alone, one FFI call per 1024 cycles (step_batch)",
            Box::new(move || {
                let mut r = RtlCore::new()?;
                let mut out = vec![Outputs::default(); 1024];
                let mut s = 0u64;
                let rep = timed(|| {
                    let mut left = n;
                    let mut k = 0;
                    while left > 0 {
                        let m = (left as usize).min(out.len()).min(tr.len() - k);
                        r.step_batch(&tr[k..k + m], &mut out[..m]);
                        s = s.wrapping_add(out[m - 1].dac_x as u64);
                        k = if k + m == tr.len() { 0 } else { k + m };
                        left -= m as u64;
                    }
                    (n, 0)
                });
                std::hint::black_box(s);
                rep
            }),
        ),
        (
            "golden",
            "golden model alone",
            Box::new(move || {
                let mut g = Golden::new();
                let mut s = 0u64;
                let rep = timed(|| {
                    replay(tr, n, |i| s = s.wrapping_add(g.step(i).dac_x as u64));
                    (n, 0)
                });
                std::hint::black_box(s);
                rep
            }),
        ),
        (
            "lockstep",
            "lockstep RTL + golden + compare, one thread",
            Box::new(move || {
                let mut ls = Lockstep::new(RtlCore::new()?, Golden::new(), RunInfo::default());
                ls.set_vcd_dir(None);
                timed(|| {
                    replay(tr, n, |i| {
                        ls.step(i);
                    });
                    (n, ls.mismatching_cycles())
                })
            }),
        ),
        (
            "lockstep_overlap",
            "lockstep, golden + compare on a second thread",
            Box::new(move || {
                piped(tr, n, OverlapLockstep::with_batch(RtlCore::new()?, Golden::new(), RunInfo::default(), batch)?)
            }),
        ),
        (
            "lockstep_lead",
            "lockstep, golden leads, RTL + compare on a second thread",
            Box::new(move || {
                piped(tr, n, LeadLockstep::with_batch(RtlCore::new()?, Golden::new(), RunInfo::default(), batch)?)
            }),
        ),
        (
            "stimulus_lockstep",
            "random stimulus + synthetic ADC + lockstep",
            Box::new(move || {
                let info = RunInfo { name: "bench".into(), seed, replay: String::new() };
                let mut c = Cosim::rtl_vs_golden(SyntheticSource::new(seed, 3), info);
                c.ls.set_vcd_dir(None);
                timed(|| {
                    drive_random(&mut c, StreamConfig::default(), seed, n);
                    (n, c.ls.mismatching_cycles())
                })
            }),
        ),
        (
            "closed_loop_single",
            "closed loop (track): SEM + firmware + lockstep, one thread",
            Box::new(move || track_loop(n, seed, Mode::Single)),
        ),
        (
            "closed_loop_overlap",
            "closed loop: SEM + firmware + RTL; golden on 2nd thread",
            Box::new(move || track_loop(n, seed, Mode::Overlap)),
        ),
        (
            "closed_loop",
            "closed loop: SEM + firmware + golden; RTL on 2nd thread",
            Box::new(move || track_loop(n, seed, Mode::Lead)),
        ),
    ];
    // Progress in measured loops; no steady tick, so the bar is drawn only between measurements and no drawing
    // thread runs during the timed loops.
    let bar = crate::ui::bar("bench", loops.len() as u64 * a.reps as u64, "measurements");
    bar.disable_steady_tick();
    let mut rows: Vec<Row> = loops
        .iter()
        .map(|(id, what, _)| Row {
            id,
            what,
            cycles: 0,
            seconds: f64::INFINITY,
            cpu_seconds: f64::INFINITY,
            walls: Vec::with_capacity(a.reps as usize),
        })
        .collect();
    let mut mism = 0;
    for _ in 0..a.reps {
        for (row, (_, _, measure)) in rows.iter_mut().zip(loops.iter_mut()) {
            let (w, c, cycles, m) = measure()?;
            mism += m;
            // Every rep of a loop runs the same edges (fixed trace, seed and length).
            row.cycles = cycles;
            row.seconds = row.seconds.min(w);
            row.walls.push(w);
            row.cpu_seconds = row.cpu_seconds.min(c);
            bar.inc(1);
        }
    }
    let (t_cpp, c_cpp) = (rows[0].seconds, rows[0].cpu_seconds);
    bar.finish_and_clear();
    let rate = |r: &Row| r.cycles as f64 / r.seconds;
    let cpu_rate = |r: &Row| r.cycles as f64 / r.cpu_seconds;
    let cpp_rate = rows[0].cycles as f64 / t_cpp;
    let cpp_cpu_rate = rows[0].cycles as f64 / c_cpp;
    if a.json {
        let j = serde_json::json!({
            "cycles": n, "trace": a.trace, "reps": a.reps, "seed": a.seed, "mismatching_cycles": mism,
            "overlap_batch": batch, "edge_evals": evals,
            "rows": rows.iter().map(|r| serde_json::json!({
                "id": r.id, "loop": r.what, "cycles": r.cycles, "seconds": r.seconds,
                "cycles_per_second": rate(r), "ratio_to_plain_cpp": rate(r) / cpp_rate,
                "cpu_seconds": r.cpu_seconds, "cycles_per_cpu_second": cpu_rate(r),
                "cpu_ratio_to_plain_cpp": cpu_rate(r) / cpp_cpu_rate,
                "median_rep_ratio_to_plain_cpp": median_rep_ratio(r, &rows[0]),
            })).collect::<Vec<_>>(),
        });
        crate::json_out::print("bench", j)?;
    } else {
        println!(
            "scangen bench: {n} cycles per loop, best of {} (round-robin), trace {} cycles, seed {}, overlap batch {batch}",
            a.reps, a.trace, a.seed
        );
        println!("model edge: {edge}");
        println!(
            "{:<19} {:<59} {:>11} {:>6} {:>6} {:>11} {:>6}",
            "id", "loop", "cycles/s", "ratio", "median", "/cpu-s", "ratio"
        );
        for r in &rows {
            println!(
                "{:<19} {:<59} {:>11.0} {:>6.3} {:>6.3} {:>11.0} {:>6.3}",
                r.id,
                r.what,
                rate(r),
                rate(r) / cpp_rate,
                median_rep_ratio(r, &rows[0]),
                cpu_rate(r),
                cpu_rate(r) / cpp_cpu_rate
            );
        }
        println!(
            "cycles/s: wall clock, best rep; ratio: best over best; median: median over reps of the ratio within one \
             rep; /cpu-s: per CPU second of the calling thread (overlap and lead: the second thread not counted, so \
             for lead rows, where the RTL runs there, only the wall clock is the loop's speed)"
        );
        if mism != 0 {
            println!("WARNING: {mism} mismatching cycles during the bench");
        }
    }
    Ok(if mism == 0 { 0 } else { 1 })
}
