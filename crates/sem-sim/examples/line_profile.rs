//! Prints the noise-free expected ADC value and one noisy sweep along a horizontal line through the default
//! pattern (or the one named by the first argument: ring, particle, cross), for a quick look at the levels.
//!
//! `cargo run -p sem-sim --release --example line_profile -- ring [tungsten|noisy|clean]`

use sem_sim::{CrossPattern, ParticlePattern, PatternSpec, PlacedPattern, Pose, RingPattern, Sem, SemConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let kind = args.get(1).map(String::as_str).unwrap_or("ring");
    let preset = args.get(2).map(String::as_str).unwrap_or("tungsten");
    let mut cfg = match preset {
        "noisy" => SemConfig::noisy(),
        "clean" => SemConfig::clean(),
        _ => SemConfig::tungsten(),
    };
    let spec = match kind {
        "particle" => PatternSpec::Particle(ParticlePattern::default()),
        "cross" => PatternSpec::Cross(CrossPattern::default()),
        _ => PatternSpec::Ring(RingPattern::default()),
    };
    cfg.patterns = vec![PlacedPattern { spec, pose: Pose::default() }];
    let mut sem = Sem::new(cfg, 1).expect("valid config");
    // Sweep x from -1500 nm to +1500 nm at y = 0, 1 nm per 4 samples, after settling at the start.
    let x0 = -1500.0;
    let x1 = 1500.0;
    let per_nm = 4usize;
    let lsb = sem.nm_per_lsb();
    let cy = sem.nm_to_dac(0.0).round() as u16;
    let start = sem.nm_to_dac(x0);
    sem.settle_beam(start.floor() as u16, cy);
    let n = ((x1 - x0) as usize) * per_nm;
    let lag = sem.total_lag_samples() as usize;
    let mut codes = Vec::with_capacity(n + lag);
    for i in 0..n + lag {
        let x = start + (i.min(n) as f64) / (per_nm as f64 * lsb);
        codes.push(sem.step(x.floor() as u16, cy));
    }
    println!("# x_nm expected_lsb sample_lsb (lag {lag} samples removed); clipped {}", sem.clipped_samples());
    for i in (0..n).step_by(per_nm * 10) {
        let x = x0 + i as f64 / per_nm as f64;
        println!("{x:8.1} {:8.1} {:6}", sem.expected_signal_at(x, 0.0), codes[i + lag]);
    }
}
