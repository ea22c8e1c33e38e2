//! Template matching on synthetic scenes with known truth: the NCC map against the definition, integer and
//! sub-pixel shifts, no-target scenes, distractors and duplicates.

mod common;

use common::{crop, ncc_direct, render, Object, Shape};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use scan_vision::{match_template, ncc_map, Gray16, MatchConfig};

const RINGS: Shape = Shape::Rings { r: 6.0, w: 1.5, count: 3 };

#[test]
fn ncc_map_equals_the_definition() {
    // Random 16-bit image (full range) with a flat patch, random template: every map entry against the direct
    // f64 sum. The flat patch must score exactly 0.
    let mut rng = StdRng::seed_from_u64(11);
    let mut img = Gray16::from_fn(40, 31, |_, _| scan_vision::image::Luma([rng.gen::<u16>()]));
    for y in 10..25 {
        for x in 5..30 {
            img.put_pixel(x, y, scan_vision::image::Luma([40000]));
        }
    }
    let tpl = Gray16::from_fn(9, 7, |_, _| scan_vision::image::Luma([rng.gen::<u16>()]));
    let map = ncc_map(&img, &tpl).unwrap();
    assert_eq!(map.dimensions(), (40 - 9 + 1, 31 - 7 + 1));
    let mut worst = 0.0f64;
    for v in 0..map.height() {
        for u in 0..map.width() {
            let got = map.get_pixel(u, v)[0] as f64;
            assert!(got.is_finite());
            worst = worst.max((got - ncc_direct(&img, &tpl, u, v)).abs());
        }
    }
    assert!(worst < 1e-5, "max |FFT NCC - direct NCC| = {worst}");
    // A window wholly inside the flat patch.
    assert_eq!(map.get_pixel(10, 12)[0], 0.0);
}

#[test]
fn integer_shifts_are_recovered_exactly() {
    let obj = |cx, cy| Object { shape: RINGS, cx, cy, amplitude: 8000.0 };
    let tpl = render(48, 48, 10000.0, &[obj(24.0, 24.0)], 0.0, 0);
    for (i, &(x0, y0)) in [(0u32, 0u32), (17, 3), (150, 91), (208, 208), (5, 200)].iter().enumerate() {
        let img = render(256, 256, 10000.0, &[obj(x0 as f64 + 24.0, y0 as f64 + 24.0)], 300.0, 100 + i as u64);
        let r = match_template(&img, &tpl, &MatchConfig::default()).unwrap();
        assert!(r.found, "{:?}", r.reason);
        assert_eq!((r.best.x.round() as u32, r.best.y.round() as u32), (x0, y0));
        assert!((r.best.x - x0 as f64).abs() < 0.05 && (r.best.y - y0 as f64).abs() < 0.05, "{:?}", r.best);
    }
}
