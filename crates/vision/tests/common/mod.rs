//! Synthetic SEM-like scenes for the tests, the accuracy example and the benchmark: objects are analytic
//! intensity functions sampled at pixel centres, so an object can be placed at any fractional position and the
//! true template offset is known exactly.
#![allow(dead_code)]

use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use scan_vision::Gray16;

/// A smooth object centred at the origin: intensity in [0, 1] at (dx, dy) from its centre.
#[derive(Clone, Copy, Debug)]
pub enum Shape {
    /// Gaussian blob (a particle), standard deviation in px.
    Blob { sigma: f64 },
    /// Concentric Gaussian rings (the FIB-milled pattern): radii r, 2r, ..., `count` rings of width `w`.
    Rings { r: f64, w: f64, count: u32 },
    /// A microgripper-like outline: two jaws (bars) joined by a base, soft edges of width `edge` px.
    Gripper { len: f64, gap: f64, thick: f64, edge: f64 },
}

fn soft_box(dx: f64, dy: f64, hx: f64, hy: f64, edge: f64) -> f64 {
    let s = |t: f64| 1.0 / (1.0 + (-t / edge).exp());
    s(hx - dx.abs()) * s(hy - dy.abs())
}

impl Shape {
    pub fn value(&self, dx: f64, dy: f64) -> f64 {
        match *self {
            Shape::Blob { sigma } => (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp(),
            Shape::Rings { r, w, count } => {
                let d = (dx * dx + dy * dy).sqrt();
                (1..=count).map(|k| (-(d - k as f64 * r).powi(2) / (2.0 * w * w)).exp()).fold(0.0, f64::max)
            }
            Shape::Gripper { len, gap, thick, edge } => {
                // Jaws along x, opening to +x; base at x = -len/2.
                let jaw_y = gap / 2.0 + thick / 2.0;
                let jaw1 = soft_box(dx, dy - jaw_y, len / 2.0, thick / 2.0, edge);
                let jaw2 = soft_box(dx, dy + jaw_y, len / 2.0, thick / 2.0, edge);
                let base = soft_box(dx + len / 2.0, dy, thick / 2.0, jaw_y + thick / 2.0, edge);
                jaw1.max(jaw2).max(base)
            }
        }
    }
}

/// An object placed at a (fractional) centre with an amplitude (in ADC counts above the background).
#[derive(Clone, Copy, Debug)]
pub struct Object {
    pub shape: Shape,
    pub cx: f64,
    pub cy: f64,
    pub amplitude: f64,
}

/// Renders `objects` over a background level, adds Gaussian noise (std `noise`, seeded), rounds and clamps
/// to u16 (the test scenes stay well inside the range, so the clamp never acts).
pub fn render(w: u32, h: u32, background: f64, objects: &[Object], noise: f64, seed: u64) -> Gray16 {
    let mut rng = StdRng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise.max(1e-12)).unwrap();
    Gray16::from_fn(w, h, |x, y| {
        let mut v = background;
        for o in objects {
            v += o.amplitude * o.shape.value(x as f64 - o.cx, y as f64 - o.cy);
        }
        if noise > 0.0 {
            v += normal.sample(&mut rng);
        }
        scan_vision::image::Luma([v.round().clamp(0.0, 65535.0) as u16])
    })
}

/// Pixel-exact crop (the template cut out of an image).
pub fn crop(img: &Gray16, x: u32, y: u32, w: u32, h: u32) -> Gray16 {
    Gray16::from_fn(w, h, |i, j| *img.get_pixel(x + i, y + j))
}

/// Reference zero-mean NCC by the definition, directly in f64 (independent of the FFT implementation).
pub fn ncc_direct(img: &Gray16, tpl: &Gray16, u: u32, v: u32) -> f64 {
    let n = (tpl.width() * tpl.height()) as f64;
    let tm = tpl.pixels().map(|p| p[0] as f64).sum::<f64>() / n;
    let mut im = 0.0;
    for y in 0..tpl.height() {
        for x in 0..tpl.width() {
            im += img.get_pixel(u + x, v + y)[0] as f64;
        }
    }
    im /= n;
    let (mut num, mut ii, mut tt) = (0.0, 0.0, 0.0);
    for y in 0..tpl.height() {
        for x in 0..tpl.width() {
            let a = img.get_pixel(u + x, v + y)[0] as f64 - im;
            let b = tpl.get_pixel(x, y)[0] as f64 - tm;
            num += a * b;
            ii += a * a;
            tt += b * b;
        }
    }
    if ii == 0.0 {
        0.0
    } else {
        num / (ii * tt).sqrt()
    }
}
