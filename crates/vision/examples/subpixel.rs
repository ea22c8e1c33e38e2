//! Measures the sub-pixel accuracy of `match_template` (separable 3-point Gaussian fit on the NCC peak) on
//! synthetic objects placed at known fractional offsets, and compares it on the same NCC maps with two
//! alternatives computed here: the plain separable 3-point parabola and a 2-D quadratic least-squares fit on the
//! 3 x 3 neighbourhood.
//!
//! Run: `cargo run --release -p scan-vision --example subpixel` (seeds 5000.. for the noise, fixed).
//! Offsets: a 20 x 20 grid over the unit square (steps of 0.05 px). Prints max and rms error per axis-combined
//! (max over x and y) for each object, noise-free (the method's bias) and with noise.

#[path = "../tests/common/mod.rs"]
mod common;

use common::{render, Object, Shape};
use scan_vision::{match_template, ncc_map, MatchConfig, NccImage};

fn parabola3(l: f64, c: f64, r: f64) -> f64 {
    let curv = l - 2.0 * c + r;
    if curv >= 0.0 {
        0.0
    } else {
        (0.5 * (l - r) / curv).clamp(-0.5, 0.5)
    }
}

/// 2-D quadratic a + bx + cy + dx² + ey² + fxy fitted by least squares to the 3 x 3 values; its stationary
/// point (if a maximum within +-1 px), else 0.
fn quad2d(v: &[[f64; 3]; 3]) -> (f64, f64) {
    // Closed-form LS on the symmetric 3x3 grid (x, y in {-1, 0, 1}); v[j][i] = value at (i-1, j-1).
    let s = |f: &dyn Fn(f64, f64) -> f64| -> f64 {
        let mut t = 0.0;
        for (j, row) in v.iter().enumerate() {
            for (i, &z) in row.iter().enumerate() {
                t += z * f(i as f64 - 1.0, j as f64 - 1.0);
            }
        }
        t
    };
    let b = s(&|x, _| x) / 6.0;
    let c = s(&|_, y| y) / 6.0;
    let f = s(&|x, y| x * y) / 4.0;
    let sum = s(&|_, _| 1.0);
    let sxx = s(&|x, _| x * x);
    let syy = s(&|_, y| y * y);
    // On the grid x² - 2/3 and y² - 2/3 are orthogonal to 1 and to each other, with squared norm 2.
    let d = (sxx - 2.0 * sum / 3.0) / 2.0;
    let e = (syy - 2.0 * sum / 3.0) / 2.0;
    // Maximum: grad = 0 -> [2d f; f 2e] [x; y] = -[b; c]
    let det = 4.0 * d * e - f * f;
    if !(d < 0.0 && det > 0.0) {
        return (0.0, 0.0);
    }
    let x = (-b * 2.0 * e + c * f) / det;
    let y = (-c * 2.0 * d + b * f) / det;
    if x.abs() > 1.0 || y.abs() > 1.0 {
        (0.0, 0.0)
    } else {
        (x, y)
    }
}

struct Stats {
    max: f64,
    sq: f64,
    n: usize,
}

impl Stats {
    fn new() -> Self {
        Stats { max: 0.0, sq: 0.0, n: 0 }
    }
    fn add(&mut self, ex: f64, ey: f64) {
        self.max = self.max.max(ex.abs()).max(ey.abs());
        self.sq += ex * ex + ey * ey;
        self.n += 2;
    }
    fn show(&self) -> String {
        format!("max {:.4} rms {:.4}", self.max, (self.sq / self.n as f64).sqrt())
    }
}

fn main() {
    let cases: [(&str, Shape, u32, f64, f64); 3] = [
        ("ring pattern (3 rings r=6 w=1.5), 48 px tpl", Shape::Rings { r: 6.0, w: 1.5, count: 3 }, 48, 8000.0, 300.0),
        ("2 um particle (Gaussian sigma=3), 24 px tpl", Shape::Blob { sigma: 3.0 }, 24, 8000.0, 300.0),
        (
            "gripper outline (len 60, gap 14), 64 px tpl",
            Shape::Gripper { len: 60.0, gap: 14.0, thick: 12.0, edge: 1.2 },
            64,
            9000.0,
            600.0,
        ),
    ];
    println!("sub-pixel error of the template's top-left corner, 20 x 20 fractional offsets (step 0.05 px)");
    for (name, shape, t, amp, noise_std) in cases {
        let c = t as f64 / 2.0;
        let tpl = render(t, t, 10000.0, &[Object { shape, cx: c, cy: c, amplitude: amp }], 0.0, 0);
        for noise in [0.0, noise_std] {
            let (mut lib, mut par, mut q2) = (Stats::new(), Stats::new(), Stats::new());
            let mut seed = 5000u64;
            for i in 0..20 {
                for j in 0..20 {
                    let (x0, y0) = (20.0 + i as f64 * 0.05, 30.0 + j as f64 * 0.05);
                    let obj = Object { shape, cx: x0 + c, cy: y0 + c, amplitude: amp };
                    let img = render(t + 60, t + 70, 10000.0, &[obj], noise, seed);
                    seed += 1;
                    let r =
                        match_template(&img, &tpl, &MatchConfig { min_score: -1.0, min_ratio: 1.0, exclusion_px: 0 })
                            .unwrap();
                    lib.add(r.best.x - x0, r.best.y - y0);
                    let map: NccImage = ncc_map(&img, &tpl).unwrap();
                    let (bx, by) = (r.best.x.round() as u32, r.best.y.round() as u32);
                    let (bx, by) = nearest_max(&map, bx, by);
                    let g =
                        |dx: i32, dy: i32| map.get_pixel((bx as i32 + dx) as u32, (by as i32 + dy) as u32)[0] as f64;
                    let px = parabola3(g(-1, 0), g(0, 0), g(1, 0));
                    let py = parabola3(g(0, -1), g(0, 0), g(0, 1));
                    par.add(bx as f64 + px - x0, by as f64 + py - y0);
                    let mut v = [[0.0; 3]; 3];
                    for (jj, row) in v.iter_mut().enumerate() {
                        for (ii, z) in row.iter_mut().enumerate() {
                            *z = g(ii as i32 - 1, jj as i32 - 1);
                        }
                    }
                    let (qx, qy) = quad2d(&v);
                    q2.add(bx as f64 + qx - x0, by as f64 + qy - y0);
                }
            }
            println!(
                "  {name}, noise {noise:>4}: gaussian (library) {} | parabola {} | 2-D quadratic {}",
                lib.show(),
                par.show(),
                q2.show()
            );
        }
    }
}

/// The integer maximum of the map in the 3 x 3 around (x, y) (the library's rounding may land next to it).
fn nearest_max(map: &NccImage, x: u32, y: u32) -> (u32, u32) {
    let mut best = (x, y, f32::NEG_INFINITY);
    for yy in y.saturating_sub(1)..=(y + 1).min(map.height() - 1) {
        for xx in x.saturating_sub(1)..=(x + 1).min(map.width() - 1) {
            let v = map.get_pixel(xx, yy)[0];
            if v > best.2 {
                best = (xx, yy, v);
            }
        }
    }
    (best.0, best.1)
}
