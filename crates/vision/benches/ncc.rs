//! Template matching benchmark: a 512 x 512 16-bit SEM-like scene (a microgripper outline carrying ring
//! patterns, a look-alike distractor, particles, shot-like noise; seed 7) and a 64 x 64 template (the gripper's
//! ring pattern cut from a noise-free render). Times, single-threaded and in the same run:
//!
//! * `scan_vision::match_template`: zero-mean NCC by FFT + summed-area tables on the 16-bit data, peaks and
//!   decision included;
//! * the library baseline, imageproc's `match_template` (`CrossCorrelationNormalized`, the only normalised
//!   correlation it has; 8-bit `GrayImage` input, so the 16-bit image is scaled by 1/257 first — the
//!   conversion is not timed).
//!
//! Times are the median thread-CPU time (the machine is shared) and the median wall time.
//!
//! It also reports where each puts the peak against the truth and the peak-to-second ratio under the same
//! decision rule ([`scan_vision::peaks_from_map`]).
//!
//! Run: `cargo bench -p scan-vision --features baseline` (the `baseline` feature pulls in imageproc).
//! `SCAN_BENCH_ITERS` sets the iterations of the FFT path (default 20; the baseline runs 3).

#[path = "../tests/common/mod.rs"]
mod common;

use common::{render, Object, Shape};
use imageproc::template_matching::{match_template as ip_match, MatchTemplateMethod};
use scan_vision::{match_template, ncc_map, peaks_from_map, Gray16, MatchConfig, MatchResult};
use std::time::Instant;

fn median_ms(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// CPU time of the calling thread, in ms (CLOCK_THREAD_CPUTIME_ID): what one core spends on the work,
/// independent of how many other processes share the machine.
fn thread_cpu_ms() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec into the valid, exclusively borrowed `ts`.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6
}

/// Median wall and median thread-CPU time of `iters` runs after one warm-up, in ms.
struct Timing {
    wall: f64,
    cpu: f64,
}

fn time<F: FnMut()>(iters: usize, mut f: F) -> Timing {
    f(); // warm-up (FFT plans, page faults)
    let (mut wall, mut cpu) = (Vec::with_capacity(iters), Vec::with_capacity(iters));
    for _ in 0..iters {
        let (s, c) = (Instant::now(), thread_cpu_ms());
        f();
        cpu.push(thread_cpu_ms() - c);
        wall.push(s.elapsed().as_secs_f64() * 1e3);
    }
    Timing { wall: median_ms(wall), cpu: median_ms(cpu) }
}

fn to8(img: &Gray16) -> image_ip::GrayImage {
    image_ip::GrayImage::from_fn(img.width(), img.height(), |x, y| {
        image_ip::Luma([((img.get_pixel(x, y)[0] as u32 + 128) / 257) as u8])
    })
}

// imageproc 0.27 re-exports the `image` it was built with.
use imageproc::image as image_ip;

fn report(name: &str, r: &MatchResult, tx: f64, ty: f64) {
    let second = r.second.map_or("none".to_string(), |s| format!("{:.3} at ({:.1}, {:.1})", s.score, s.x, s.y));
    println!(
        "  {name:<34} best {:.4} at ({:.3}, {:.3})  error ({:+.3}, {:+.3}) px  second {second}  ratio {:.3}  found {}",
        r.best.score,
        r.best.x,
        r.best.y,
        r.best.x - tx,
        r.best.y - ty,
        r.ratio,
        r.found
    );
}

fn main() {
    let iters: usize = std::env::var("SCAN_BENCH_ITERS").ok().and_then(|s| s.parse().ok()).unwrap_or(20);
    let gripper = Shape::Gripper { len: 150.0, gap: 30.0, thick: 80.0, edge: 1.5 };
    let rings = Shape::Rings { r: 6.0, w: 1.5, count: 3 };
    // Truth: template top-left corner in the image.
    let (tx, ty) = (250.3, 113.6);
    let (gx, gy) = (260.0, 200.0);
    let bg = 9000.0;
    let objects = [
        Object { shape: gripper, cx: gx, cy: gy, amplitude: 9000.0 },
        // Ring pattern milled into the upper jaw (centre = template centre + truth offset).
        Object { shape: rings, cx: tx + 32.0, cy: ty + 32.0, amplitude: -6000.0 },
        // Look-alike distractor on the substrate: two rings instead of three, a bit larger.
        Object { shape: Shape::Rings { r: 6.6, w: 1.7, count: 2 }, cx: 90.0, cy: 420.0, amplitude: -5000.0 },
        Object { shape: Shape::Blob { sigma: 5.0 }, cx: 420.0, cy: 430.0, amplitude: 12000.0 },
        Object { shape: Shape::Blob { sigma: 3.0 }, cx: 60.0, cy: 80.0, amplitude: 10000.0 },
    ];
    let img = render(512, 512, bg, &objects, 1500.0, 7);
    // Template: the pattern on the jaw, from a noise-free render, cut at the truth (integer part) and the
    // fractional part rendered in.
    let tpl_scene = render(
        64,
        64,
        bg,
        &[
            Object { shape: gripper, cx: gx - tx, cy: gy - ty, amplitude: 9000.0 },
            Object { shape: rings, cx: 32.0, cy: 32.0, amplitude: -6000.0 },
        ],
        0.0,
        0,
    );
    let cfg = MatchConfig::default();

    println!("template matching, image 512 x 512 (u16), template 64 x 64, single thread, seed 7");
    let ours = time(iters, || {
        std::hint::black_box(match_template(&img, &tpl_scene, &cfg).unwrap());
    });
    let map = time(iters, || {
        std::hint::black_box(ncc_map(&img, &tpl_scene).unwrap());
    });
    let img8 = to8(&img);
    let tpl8 = to8(&tpl_scene);
    let ip = time(3, || {
        std::hint::black_box(ip_match(&img8, &tpl8, MatchTemplateMethod::CrossCorrelationNormalized));
    });
    println!(
        "  scan_vision::match_template (FFT NCC, f64, 16-bit): cpu {:8.2} ms  wall {:8.2} ms  (median of {iters}; \
         ncc_map alone cpu {:.2} ms)",
        ours.cpu, ours.wall, map.cpu
    );
    println!(
        "  imageproc 0.27 match_template (CCorrNormed, 8-bit): cpu {:8.2} ms  wall {:8.2} ms  (median of 3)",
        ip.cpu, ip.wall
    );
    println!("  ratio baseline / ours (median thread-CPU time): {:.1}x", ip.cpu / ours.cpu);
    println!(
        "  target <= 50 ms on one core: {} ({:.2} ms thread-CPU time)",
        if ours.cpu <= 50.0 { "met" } else { "NOT met" },
        ours.cpu
    );
    println!("accuracy on the same scene (truth: template top-left at ({tx}, {ty})):");
    let ours = match_template(&img, &tpl_scene, &cfg).unwrap();
    report("scan_vision, 16-bit", &ours, tx, ty);
    let img8_16 = Gray16::from_fn(512, 512, |x, y| scan_vision::image::Luma([img8.get_pixel(x, y)[0] as u16 * 257]));
    let tpl8_16 = Gray16::from_fn(64, 64, |x, y| scan_vision::image::Luma([tpl8.get_pixel(x, y)[0] as u16 * 257]));
    report("scan_vision on the 8-bit image", &match_template(&img8_16, &tpl8_16, &cfg).unwrap(), tx, ty);
    let ip_map = ip_match(&img8, &tpl8, MatchTemplateMethod::CrossCorrelationNormalized);
    let ip_map = scan_vision::NccImage::from_raw(ip_map.width(), ip_map.height(), ip_map.into_raw()).unwrap();
    report("imageproc CCorrNormed, 8-bit", &peaks_from_map(&ip_map, 64, 64, &cfg).unwrap(), tx, ty);
}
