//! Steps per second of the golden model on a representative line-scan stream: back-to-back tasks with N = 256,
//! A = 1..4 (random), TRACK|IMAGE, random settle 0..8, one in four a continue task, random ADC codes, both
//! consumers always ready, D = 3. The loop reads the returned outputs the way a lockstep comparison would.
//! With `xf` as the second argument the beam transform is programmed to a rotation by 0.3 rad with scale 0.9
//! about the centre of the field (the datapath costs the same for any coefficients; this shows it is not the
//! identity that is measured).
//!
//! `cargo run --release -p scan-golden --example step_rate [-- <cycles> [xf]]`

use std::hint::black_box;
use std::time::Instant;

use scan_golden::xf_reference::XfParams;
use scan_golden::Golden;
use scan_iface::{enc28, HwTask, Inputs, ScanCoreModel, MODE_IMAGE, MODE_TRACK, REG_DELAY};

/// xorshift64*: cheap and deterministic, so the stream is the same every run.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
}

fn main() {
    let cycles: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(50_000_000);
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    // A small pool of tasks, so that building them costs nothing inside the loop. Lines of 256 pixels inside the
    // DAC range: start 4000..12000, increment up to +-4 LSB per sample (at most 4096 LSB per line).
    let tasks: Vec<HwTask> = (0..64)
        .map(|i| {
            let avg = (rng.next() % 3) as u8; // A = 1, 2, 4
            let m = 256i64 << avg;
            let dx = (rng.next() % (1 << 16)) as i64 - (1 << 15);
            let dy = (rng.next() % (1 << 16)) as i64 - (1 << 15);
            let (dx, dy) = (dx * 16 / m.max(16), dy * 16 / m.max(16));
            HwTask {
                x: ((4000 + rng.next() % 8000) << 14) as u32,
                y: ((4000 + rng.next() % 8000) << 14) as u32,
                dx: enc28(dx),
                dy: enc28(dy),
                n: 256,
                avg,
                settle: (rng.next() % 8) as u16,
                thresh: 4000,
                id: i as u8,
                mode: MODE_TRACK | MODE_IMAGE,
                cont: i % 4 == 3,
            }
        })
        .collect();
    let adc: Vec<u16> = (0..4096).map(|_| (rng.next() % 16384) as u16).collect();

    let mut g = Golden::new();
    let mut inp = Inputs { reg_we: 1, reg_addr: REG_DELAY, reg_wdata: 3, ..Inputs::default() };
    g.step(&inp);
    let xf = std::env::args().nth(2).is_some_and(|a| a == "xf");
    if xf {
        let params = XfParams { scale: 0.9, theta: 0.3, centre: (8192.0, 8192.0), offset: (8192, 8192) };
        for (addr, data) in params.register_writes().expect("legal parameters") {
            g.step(&Inputs { reg_we: 1, reg_addr: addr, reg_wdata: data, ..Inputs::default() });
        }
    }
    inp.reg_we = 0;
    inp.res_ready = 1;
    inp.pix_ready = 1;

    let mut ready = true;
    let mut next_task = 0usize;
    let mut results = 0u64;
    let mut pixels = 0u64;
    let t0 = Instant::now();
    for c in 0..cycles {
        inp.adc = adc[(c & 4095) as usize];
        if ready {
            inp = inp.with_task(&tasks[next_task & 63]);
            next_task += 1;
        } else {
            inp.task_valid = 0;
        }
        // Read the ports the stimulus needs straight from the returned value, as a lockstep comparison would.
        let o = g.step(black_box(&inp));
        ready = o.task_ready != 0;
        results += o.res_valid as u64;
        pixels += o.pix_valid as u64;
    }
    let dt = t0.elapsed().as_secs_f64();
    let out = g.outputs();
    println!(
        "{cycles} steps in {dt:.3} s: {:.1} Msteps/s ({:.2} ns/step); {results} results, {pixels} pixels, {} errors{}",
        cycles as f64 / dt / 1e6,
        dt * 1e9 / cycles as f64,
        out.err,
        if xf { " (transform: rotation 0.3 rad, scale 0.9)" } else { "" }
    );
}
