//! Samples per second of the simulated SEM on one core, against baselines measured in the same run.
//!
//! `CARGO_TARGET_DIR=/tmp/target-sem cargo bench -p sem-sim --bench throughput [-- SAMPLES]`
//!
//! The workload is the paper's tracking scan on the default ring: alternating horizontal and vertical 3 um line
//! scans through the pattern centre, 12 500 samples each (a line pair per millisecond, as in the paper), each
//! preceded by a jump and 40 settle samples; the DAC code sequence of one pair is precomputed and replayed, so
//! every source sees the same codes at the cost of one memory read per sample. Sources:
//!
//! * `hash`: a trivial source that only hashes the DAC codes (the cost of the loop itself);
//! * `sem tungsten, noise off`: the default SEM with shot and amplifier noise disabled;
//! * `sem tungsten`: the default preset (the number that matters; the goal is >= 20 M samples/s) with the
//!   default cascade ET detector (two Poisson draws and a gamma draw per sample);
//! * `sem ideal detector`: the tungsten preset with the earlier ideal detector (one Poisson draw); the default's
//!   ratio to it is printed;
//! * `sem noisy`, `sem clean`: the other presets;
//! * `sem workcell`: the tungsten preset looking at the work-cell scene ([`sem_sim::SemConfig::workcell`]) at a
//!   20 um field centred on the tool's first ring, the same line pair through that ring: the cost of the scene
//!   (tool outline, rings on it, grid look-up, texture) for tracking; its ratio to the default is printed.
//!
//! Each row ends with `codes`, the wrapping sum of every code the source returned: a change that is meant to
//! make the simulator faster without changing its seeded output must leave it equal.

use std::hint::black_box;
use std::time::Instant;

use scan_iface::AdcSource;
use sem_sim::{Sem, SemConfig};

struct HashSource(u32);

impl AdcSource for HashSource {
    #[inline]
    fn sample(&mut self, dac_x: u16, dac_y: u16) -> u16 {
        self.0 = (self.0 ^ ((dac_x as u32) << 14 | dac_y as u32)).wrapping_mul(0x9E37_79B1);
        (self.0 >> 18) as u16
    }
}

fn line_pair_codes(sem: &Sem) -> Vec<(u16, u16)> {
    let c = sem.nm_to_dac(0.0);
    let half = 1500.0 / sem.nm_per_lsb();
    let n = 12_500usize;
    let settle = 40usize;
    let mut v = Vec::new();
    for axis in 0..2 {
        let start = c - half;
        let step = 2.0 * half / n as f64;
        for i in 0..settle + n {
            let k = i.saturating_sub(settle) as f64;
            let a = (start + k * step).floor() as u16;
            let b = c.floor() as u16;
            v.push(if axis == 0 { (a, b) } else { (b, a) });
        }
    }
    v
}

/// CPU time of this thread (s) from /proc/thread-self/schedstat (Linux), if readable.
fn thread_cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Runs `n` samples; returns (samples per wall second, samples per CPU second of this thread, checksum).
fn run<S: AdcSource>(src: &mut S, codes: &[(u16, u16)], n: usize) -> (f64, Option<f64>, u64) {
    let c0 = thread_cpu_s();
    let t0 = Instant::now();
    let mut sum = 0u64;
    let mut left = n;
    while left > 0 {
        let m = left.min(codes.len());
        for &(x, y) in &codes[..m] {
            sum = sum.wrapping_add(src.sample(black_box(x), black_box(y)) as u64);
        }
        left -= m;
    }
    let dt = t0.elapsed().as_secs_f64();
    let cpu = match (c0, thread_cpu_s()) {
        (Some(a), Some(b)) if b > a => Some(n as f64 / (b - a)),
        _ => None,
    };
    (n as f64 / dt, cpu, black_box(sum))
}

fn main() {
    let n: usize = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .map(|a| a.parse().expect("SAMPLES must be an integer"))
        .unwrap_or(50_000_000);
    let tungsten = Sem::new(SemConfig::tungsten(), 1).expect("preset valid");
    let codes = line_pair_codes(&tungsten);
    println!("workload: {n} samples of alternating x/y 3 um line scans over the default ring (12 500 samples/line)");
    println!("rates in M samples/s per wall second and per CPU second of the benchmark thread (the CPU-time figure");
    println!("is the one-core speed when the machine is shared); ratios use the CPU-time rates where available");

    let mut results: Vec<(&str, f64, Option<f64>, u64, u64)> = Vec::new();
    let (w, c, h) = run(&mut HashSource(1), &codes, n);
    results.push(("hash (baseline)", w, c, 0, h));
    let quiet_cfg = SemConfig { shot_noise: false, amplifier_noise_lsb: 0.0, ..SemConfig::tungsten() };
    let mut quiet = Sem::new(quiet_cfg, 1).expect("valid");
    let (w, c, h) = run(&mut quiet, &codes, n);
    results.push(("sem tungsten, noise off", w, c, quiet.clipped_samples(), h));
    let mut sem = tungsten;
    let (w, c, h) = run(&mut sem, &codes, n);
    results.push(("sem tungsten (default)", w, c, sem.clipped_samples(), h));
    let mut ideal = Sem::new(SemConfig::ideal(), 1).expect("valid");
    let (w, c, h) = run(&mut ideal, &codes, n);
    results.push(("sem ideal detector", w, c, ideal.clipped_samples(), h));
    let mut noisy = Sem::new(SemConfig::noisy(), 1).expect("valid");
    let (w, c, h) = run(&mut noisy, &codes, n);
    results.push(("sem noisy", w, c, noisy.clipped_samples(), h));
    let mut clean = Sem::new(SemConfig::clean(), 1).expect("valid");
    let (w, c, h) = run(&mut clean, &codes, n);
    results.push(("sem clean", w, c, clean.clipped_samples(), h));
    let mut cell = Sem::new(SemConfig { fov_settle_ms: 0.0, ..SemConfig::workcell() }, 1).expect("valid");
    let ring = cell.pattern_positions_nm()[0];
    cell.set_field_of_view_um(20.0).expect("valid");
    cell.set_view_centre_nm(ring.0, ring.1).expect("valid");
    let (w, c, h) = run(&mut cell, &codes, n);
    results.push(("sem workcell (tool ring)", w, c, cell.clipped_samples(), h));

    let best = |r: &(&str, f64, Option<f64>, u64, u64)| r.2.unwrap_or(r.1);
    let hash = best(&results[0]);
    let quiet_rate = best(&results[1]);
    for r in &results {
        let cpu = r.2.map(|c| format!("{:8.2}", c / 1e6)).unwrap_or_else(|| "     n/a".into());
        println!(
            "{:<26} wall {:8.2}  cpu {}   ratio to hash {:.4}  to noise-off {:.3}  clipped {:<6} codes {:016x}",
            r.0,
            r.1 / 1e6,
            cpu,
            best(r) / hash,
            best(r) / quiet_rate,
            r.3,
            r.4
        );
    }
    let t = &results[2];
    println!(
        "RESULT sem_tungsten_samples_per_s_cpu={:.0} sem_tungsten_samples_per_s_wall={:.0} hash_samples_per_s={:.0} \
         ratio_to_hash={:.4} ratio_to_noise_off={:.4} (real time 25e6)",
        best(t),
        t.1,
        hash,
        best(t) / hash,
        best(t) / quiet_rate
    );
    println!("RESULT sem_workcell_ratio_to_default={:.4}", best(&results[6]) / best(t));
    println!(
        "RESULT sem_default_detector_ratio_to_ideal={:.4} (default {:.2} M/s, ideal {:.2} M/s per CPU second)",
        best(t) / best(&results[3]),
        best(t) / 1e6,
        best(&results[3]) / 1e6
    );
}
