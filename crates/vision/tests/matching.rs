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
    let mut img = Gray16::from_fn(40, 31, |_, _| scan_vision::image::Luma([rng.random::<u16>()]));
    for y in 10..25 {
        for x in 5..30 {
            img.put_pixel(x, y, scan_vision::image::Luma([40000]));
        }
    }
    let tpl = Gray16::from_fn(9, 7, |_, _| scan_vision::image::Luma([rng.random::<u16>()]));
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

/// Rings template rendered with its centre at (24, 24) in a 48 x 48 frame.
fn rings_template() -> Gray16 {
    render(48, 48, 10000.0, &[Object { shape: RINGS, cx: 24.0, cy: 24.0, amplitude: 8000.0 }], 0.0, 0)
}

/// Worst sub-pixel error (max over x and y) of `match_template` for `shape` rendered at the given fractional
/// offsets, with noise of std `noise` (seeded from `seed0`).
fn worst_subpixel_error(shape: Shape, t: u32, amplitude: f64, noise: f64, offsets: &[(f64, f64)], seed0: u64) -> f64 {
    let c = t as f64 / 2.0;
    let tpl = render(t, t, 10000.0, &[Object { shape, cx: c, cy: c, amplitude }], 0.0, 0);
    let mut worst = 0.0f64;
    for (k, &(fx, fy)) in offsets.iter().enumerate() {
        let (x0, y0) = (60.0 + fx, 75.0 + fy);
        let obj = Object { shape, cx: x0 + c, cy: y0 + c, amplitude };
        let img = render(t + 130, t + 140, 10000.0, &[obj], noise, seed0 + k as u64);
        let r = match_template(&img, &tpl, &MatchConfig::default()).unwrap();
        assert!(r.found, "offset ({fx}, {fy}): {:?}", r.reason);
        worst = worst.max((r.best.x - x0).abs().max((r.best.y - y0).abs()));
    }
    worst
}

/// A 10 x 10 grid of fractional offsets over the unit square (0.5, where the integer peak is a tie, included).
fn grid10() -> Vec<(f64, f64)> {
    (0..100).map(|k| ((k % 10) as f64 / 10.0, (k / 10) as f64 / 10.0)).collect()
}

// Bounds. `cargo run --release -p scan-vision --example subpixel` measures the method on the same objects and
// noise levels over 400 offsets (20 x 20, other seeds): the bias (noise-free) and the spread (noisy). Each bound
// below is that 400-offset maximum with margin; integer-only localisation would err by up to 0.5 px, so every
// test fails if the refinement is lost. The ring test's noise-free bound (0.01 px) lies between the measured
// bias of the Gaussian fit (0.003 px) and that of a plain 3-point parabola on the same peaks (0.013 px).

#[test]
fn sub_pixel_shifts_of_the_ring_pattern_within_0_05_px() {
    // Measured: bias <= 0.003 px, with noise 300 max 0.016 px, rms 0.005 px.
    let worst = worst_subpixel_error(RINGS, 48, 8000.0, 300.0, &grid10(), 1000);
    assert!(worst <= 0.05, "worst sub-pixel error {worst:.4} px > 0.05 px");
    let clean = worst_subpixel_error(RINGS, 48, 8000.0, 0.0, &grid10(), 0);
    assert!(clean <= 0.01, "noise-free (bias) error {clean:.4} px > 0.01 px");
}

#[test]
fn sub_pixel_shifts_of_the_particle_within_0_15_px() {
    // Direct mode: a 2 um particle as a Gaussian blob (sigma 3 px), 24 px template. Measured: bias <= 0.001 px,
    // with noise 300 max 0.10 px, rms 0.03 px (few pixels carry the signal).
    let worst = worst_subpixel_error(Shape::Blob { sigma: 3.0 }, 24, 8000.0, 300.0, &grid10(), 3000);
    assert!(worst <= 0.15, "worst sub-pixel error {worst:.4} px > 0.15 px");
}

#[test]
fn sub_pixel_gripper_outline_within_0_15_px() {
    // The low-magnification case: a gripper-like outline, 64 px template. Measured: bias <= 0.022 px, with
    // noise 600 max 0.124 px, rms 0.035 px.
    let g = Shape::Gripper { len: 60.0, gap: 14.0, thick: 12.0, edge: 1.2 };
    let offsets: Vec<(f64, f64)> = grid10().into_iter().step_by(3).collect();
    let worst = worst_subpixel_error(g, 64, 9000.0, 600.0, &offsets, 2000);
    assert!(worst <= 0.15, "worst sub-pixel error {worst:.4} px > 0.15 px");
}

#[test]
fn noise_only_image_is_not_found() {
    let tpl = rings_template();
    for seed in 0..4 {
        let img = render(200, 200, 10000.0, &[], 300.0, 300 + seed);
        let r = match_template(&img, &tpl, &MatchConfig::default()).unwrap();
        assert!(!r.found, "seed {seed}: locked on noise: {:?}", r.best);
        let reason = r.reason.unwrap();
        assert!(reason.contains("below min_score"), "{reason}");
        assert!(r.best.score < 0.3, "noise NCC {}", r.best.score);
    }
}

#[test]
fn scene_without_the_object_is_not_found() {
    // Particles and a gripper outline, but no ring pattern.
    let objects = [
        Object { shape: Shape::Blob { sigma: 4.0 }, cx: 50.0, cy: 60.0, amplitude: 8000.0 },
        Object { shape: Shape::Blob { sigma: 8.0 }, cx: 150.0, cy: 140.0, amplitude: 6000.0 },
        Object {
            shape: Shape::Gripper { len: 80.0, gap: 20.0, thick: 14.0, edge: 1.0 },
            cx: 120.0,
            cy: 60.0,
            amplitude: 9000.0,
        },
    ];
    let img = render(220, 200, 10000.0, &objects, 300.0, 77);
    let r = match_template(&img, &rings_template(), &MatchConfig::default()).unwrap();
    assert!(!r.found, "locked on clutter: {:?}", r.best);
    assert!(r.reason.unwrap().contains("below min_score"));
}

#[test]
fn flat_image_scores_zero_everywhere_and_is_not_found() {
    let img = Gray16::from_pixel(100, 80, scan_vision::image::Luma([20000]));
    let tpl = rings_template();
    let map = ncc_map(&img, &tpl).unwrap();
    assert!(map.as_raw().iter().all(|&v| v == 0.0));
    let r = match_template(&img, &tpl, &MatchConfig::default()).unwrap();
    assert!(!r.found);
    assert_eq!(r.best.score, 0.0);
}

#[test]
fn object_next_to_a_flat_saturated_region_is_found() {
    // Left half saturated (65535, zero variance), object in the right half.
    let mut img = render(
        200,
        120,
        10000.0,
        &[Object { shape: RINGS, cx: 150.0 + 24.0, cy: 30.0 + 24.0, amplitude: 8000.0 }],
        300.0,
        5,
    );
    for y in 0..120 {
        for x in 0..90 {
            img.put_pixel(x, y, scan_vision::image::Luma([65535]));
        }
    }
    let r = match_template(&img, &rings_template(), &MatchConfig::default()).unwrap();
    assert!(r.found, "{:?}", r.reason);
    assert!((r.best.x - 150.0).abs() < 0.15 && (r.best.y - 30.0).abs() < 0.15, "{:?}", r.best);
    assert!(r.ratio.is_finite());
}

#[test]
fn distractor_loses_to_the_real_object_with_the_ratio_of_their_ncc() {
    // Real: 3 rings r = 6. Look-alike: 2 rings r = 7, wider. Both at integer positions, noise-free, so the
    // expected scores are the definition evaluated at the two positions.
    let tpl = rings_template();
    let (rx, ry) = (30u32, 120u32);
    let (dx, dy) = (140u32, 40u32);
    let objects = [
        Object { shape: RINGS, cx: rx as f64 + 24.0, cy: ry as f64 + 24.0, amplitude: 8000.0 },
        Object {
            shape: Shape::Rings { r: 7.0, w: 1.8, count: 2 },
            cx: dx as f64 + 24.0,
            cy: dy as f64 + 24.0,
            amplitude: 8000.0,
        },
    ];
    let img = render(220, 200, 10000.0, &objects, 0.0, 0);
    let r = match_template(&img, &tpl, &MatchConfig::default()).unwrap();
    assert!(r.found, "{:?}", r.reason);
    assert!((r.best.x - rx as f64).abs() < 0.05 && (r.best.y - ry as f64).abs() < 0.05, "{:?}", r.best);
    let second = r.second.expect("distractor is a second peak");
    // The look-alike's rings (7, 14 px) do not match the template's (6, 12, 18 px), so its best alignment is
    // not necessarily concentric: one template ring laid over one distractor ring. The second peak must lie on
    // the distractor (within its inner ring radius, 7 px), not elsewhere.
    let off = ((second.x - dx as f64).powi(2) + (second.y - dy as f64).powi(2)).sqrt();
    assert!(off <= 7.0, "second peak {second:?} is {off:.1} px from the distractor");
    let real = ncc_direct(&img, &tpl, rx, ry);
    let look = ncc_direct(&img, &tpl, second.x.round() as u32, second.y.round() as u32);
    assert!(look < real);
    let expected = (real / look) as f32;
    assert!((r.ratio - expected).abs() < 1e-3 * expected, "ratio {} vs definition {expected}", r.ratio);
    assert!(r.ratio > 1.1 && r.ratio < 3.0, "ratio {}", r.ratio);
}

#[test]
fn exact_duplicate_is_ambiguous() {
    let tpl = rings_template();
    let objects = [
        Object { shape: RINGS, cx: 40.0 + 24.0, cy: 50.0 + 24.0, amplitude: 8000.0 },
        Object { shape: RINGS, cx: 150.0 + 24.0, cy: 110.0 + 24.0, amplitude: 8000.0 },
    ];
    // Noise-free: the two peaks are identical, ratio exactly 1.
    let img = render(230, 200, 10000.0, &objects, 0.0, 0);
    let r = match_template(&img, &tpl, &MatchConfig::default()).unwrap();
    assert!(!r.found);
    assert!((r.ratio - 1.0).abs() < 1e-5, "ratio {}", r.ratio);
    assert!(r.reason.as_deref().unwrap().starts_with("ambiguous"), "{:?}", r.reason);
    // With noise: the duplicate still must not be taken for a unique match.
    for seed in 0..3 {
        let img = render(230, 200, 10000.0, &objects, 300.0, 40 + seed);
        let r = match_template(&img, &tpl, &MatchConfig::default()).unwrap();
        assert!(!r.found, "seed {seed}: ratio {}", r.ratio);
        assert!(r.ratio < 1.05, "seed {seed}: ratio {}", r.ratio);
        let s = r.second.unwrap();
        let positions = [(r.best.x.round(), r.best.y.round()), (s.x.round(), s.y.round())];
        assert!(positions.contains(&(40.0, 50.0)) && positions.contains(&(150.0, 110.0)), "{positions:?}");
    }
}

#[test]
fn template_cut_from_the_image_is_found_at_its_origin() {
    let img = render(160, 140, 10000.0, &[Object { shape: RINGS, cx: 90.0, cy: 70.0, amplitude: 8000.0 }], 300.0, 9);
    let tpl = crop(&img, 62, 41, 56, 56);
    let r = match_template(&img, &tpl, &MatchConfig::default()).unwrap();
    assert!(r.found);
    assert_eq!(r.best.score, 1.0);
    // The integer peak is exact; the parabola moves it only by the asymmetry of the noisy neighbours.
    assert!((r.best.x - 62.0).abs() < 0.01 && (r.best.y - 41.0).abs() < 0.01, "{:?}", r.best);
}

#[test]
fn template_as_large_as_the_image_gives_one_score_and_no_second_peak() {
    let img = render(48, 48, 10000.0, &[Object { shape: RINGS, cx: 24.0, cy: 24.0, amplitude: 8000.0 }], 300.0, 3);
    let map = ncc_map(&img, &rings_template()).unwrap();
    assert_eq!(map.dimensions(), (1, 1));
    let r = match_template(&img, &rings_template(), &MatchConfig::default()).unwrap();
    assert!(r.second.is_none());
    assert!(r.found, "{:?}", r.reason);
    assert_eq!((r.best.x, r.best.y), (0.0, 0.0));
}
