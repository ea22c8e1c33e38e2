//! The build-side effect of the two default models, in one run on one input trace: the plain C++ loop and the
//! RTL stepped from Rust, each on the untraced model (`scan_core_fast`) and on the traced one
//! (`scan_core_traced`, the only model before vl-bind). Figures are thread CPU time (from
//! /proc/thread-self/schedstat, so that a loaded machine distorts them less than wall time), best of `reps`.
//!
//! `cargo run --release -p rtl-sim --example model_bench -- [cycles] [reps] [seed]` (defaults 5 000 000, 5, 1).

use rtl_sim::{Options, RtlCore};
use scan_iface::{Inputs, ScanCoreModel, MODE_IMAGE, MODE_TRACK};

fn cpu_ns() -> u64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").expect("/proc/thread-self/schedstat");
    s.split_whitespace().next().and_then(|t| t.parse().ok()).expect("schedstat format")
}

/// xorshift64*: a seeded stimulus without a dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
}

/// A replayable trace: reset, then a task offered every few hundred edges (random position, 16..255 pixels,
/// averaging 1..8, TRACK and/or IMAGE), ADC codes from the seed, both ready lines mostly high.
fn trace(len: usize, seed: u64) -> Vec<Inputs> {
    let mut r = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut v = Vec::with_capacity(len);
    v.push(Inputs { rst: 1, ..Inputs::default() });
    while v.len() < len {
        let k = v.len();
        let mut i = Inputs {
            adc: (r.next() % 16384) as u16,
            res_ready: !r.next().is_multiple_of(8) as u8,
            pix_ready: !r.next().is_multiple_of(8) as u8,
            ..Inputs::default()
        };
        if k % 64 < 8 {
            i.task_valid = 1;
            i.task_x = ((r.next() % 12000) as u32) << 14;
            i.task_y = ((r.next() % 12000) as u32) << 14;
            i.task_dx = (r.next() % (1 << 15)) as u32;
            i.task_n = 16 + (r.next() % 240) as u16;
            i.task_avg = (r.next() % 4) as u8;
            i.task_settle = (r.next() % 8) as u16;
            i.task_thresh = (r.next() % 16384) as u16;
            i.task_id = k as u8;
            i.task_mode = [MODE_TRACK, MODE_IMAGE, MODE_TRACK | MODE_IMAGE][(r.next() % 3) as usize];
        }
        v.push(i);
    }
    v
}

fn best(reps: u32, mut f: impl FnMut() -> u64) -> f64 {
    let mut b = u64::MAX;
    for _ in 0..reps {
        let t = cpu_ns();
        std::hint::black_box(f());
        b = b.min(cpu_ns() - t);
    }
    b as f64 * 1e-9
}

fn main() {
    let a: Vec<u64> = std::env::args().skip(1).map(|s| s.parse().expect("numeric arguments")).collect();
    let cycles = a.first().copied().unwrap_or(5_000_000);
    let reps = a.get(1).copied().unwrap_or(5) as u32;
    let seed = a.get(2).copied().unwrap_or(1);
    let tr = trace(1 << 20, seed);
    let plain = |traced: bool| {
        best(reps, || {
            let o = Options::default();
            let mut c = if traced { RtlCore::with_options_traced(o) } else { RtlCore::with_options(o) }.unwrap();
            assert_eq!(c.is_traced(), traced || RtlCore::coverage_built());
            c.plain_cpp_loop(&tr, cycles)
        })
    };
    let rust = |traced: bool| {
        best(reps, || {
            let o = Options::default();
            let mut c = if traced { RtlCore::with_options_traced(o) } else { RtlCore::with_options(o) }.unwrap();
            let mut s = 0u64;
            for k in 0..cycles as usize {
                s = s.wrapping_add(c.step(&tr[k % tr.len()]).dac_x as u64);
            }
            s
        })
    };
    // Interleaved, so that a change of machine load hits every row alike.
    let (mut pu, mut pt, mut ru, mut rt) = (f64::MAX, f64::MAX, f64::MAX, f64::MAX);
    for _ in 0..2 {
        pu = pu.min(plain(false));
        pt = pt.min(plain(true));
        ru = ru.min(rust(false));
        rt = rt.min(rust(true));
    }
    println!(
        "model_bench: {cycles} cycles, best of {} (thread CPU time), trace seed {seed}, Verilator {}",
        2 * reps,
        rtl_sim::VERILATOR_VERSION
    );
    println!("| loop | model | cycles/s (CPU) | ratio to plain C++ untraced |");
    println!("|---|---|---|---|");
    for (name, model, t) in [
        ("plain C++ loop", "untraced", pu),
        ("plain C++ loop", "traced", pt),
        ("RTL from Rust", "untraced", ru),
        ("RTL from Rust", "traced", rt),
    ] {
        println!("| {name} | {model} | {:.2} M | {:.3} |", cycles as f64 / t / 1e6, pu / t);
    }
}
