//! Bad input: each a clear error naming the value and its range; template files round-trip.

mod common;

use common::{render, Object, Shape};
use scan_vision::image::{self, ImageBuffer, Luma, LumaA, Rgb};
use scan_vision::{load_template, match_template, ncc_map, peaks_from_map, Gray16, MatchConfig, NccImage, VisionError};

fn scene() -> (Gray16, Gray16) {
    let rings = Shape::Rings { r: 5.0, w: 1.2, count: 2 };
    let img = render(120, 100, 8000.0, &[Object { shape: rings, cx: 70.0, cy: 40.0, amplitude: 6000.0 }], 200.0, 1);
    let tpl = render(32, 32, 8000.0, &[Object { shape: rings, cx: 16.0, cy: 16.0, amplitude: 6000.0 }], 0.0, 0);
    (img, tpl)
}

#[test]
fn template_larger_than_image_names_both_sizes() {
    let (img, _) = scene();
    for (w, h) in [(121, 10), (10, 101), (200, 200)] {
        let tpl = Gray16::from_fn(w, h, |x, y| Luma([(x * 7 + y) as u16]));
        let e = match_template(&img, &tpl, &MatchConfig::default()).unwrap_err();
        assert!(
            matches!(e, VisionError::TemplateLargerThanImage { template_w, template_h, image_w: 120, image_h: 100 }
            if template_w == w && template_h == h)
        );
        let msg = e.to_string();
        assert!(msg.contains(&format!("{w} x {h}")) && msg.contains("<= 120") && msg.contains("<= 100"), "{msg}");
        assert!(ncc_map(&img, &tpl).is_err());
    }
}

#[test]
fn oversized_image_is_rejected_with_the_limit() {
    let tpl = Gray16::from_fn(4, 4, |x, y| Luma([(x + y) as u16]));
    let wide = Gray16::new(scan_vision::MAX_IMAGE_SIDE + 1, 4);
    let e = match_template(&wide, &tpl, &MatchConfig::default()).unwrap_err();
    assert!(matches!(e, VisionError::ImageTooLarge { width: 8193, height: 4, max: 8192 }), "{e}");
    assert!(e.to_string().contains("<= 8192"), "{e}");
}

#[test]
fn empty_inputs_are_rejected() {
    let (img, tpl) = scene();
    let empty = Gray16::new(0, 5);
    let e = match_template(&empty, &tpl, &MatchConfig::default()).unwrap_err();
    assert!(matches!(e, VisionError::Empty { what: "image", width: 0, height: 5 }), "{e}");
    let e = match_template(&img, &Gray16::new(4, 0), &MatchConfig::default()).unwrap_err();
    assert!(matches!(e, VisionError::Empty { what: "template", .. }), "{e}");
    assert!(e.to_string().contains(">= 1"));
}

#[test]
fn flat_template_is_rejected_with_its_value() {
    let (img, _) = scene();
    let tpl = Gray16::from_pixel(16, 12, Luma([1234]));
    let e = match_template(&img, &tpl, &MatchConfig::default()).unwrap_err();
    assert!(matches!(e, VisionError::FlatTemplate { width: 16, height: 12, value: 1234 }), "{e}");
    assert!(e.to_string().contains("zero variance"));
    assert!(ncc_map(&img, &tpl).is_err());
}

#[test]
fn config_out_of_range_names_the_field() {
    let (img, tpl) = scene();
    let bad = [
        (MatchConfig { min_score: 1.5, ..Default::default() }, "min_score"),
        (MatchConfig { min_score: f32::NAN, ..Default::default() }, "min_score"),
        (MatchConfig { min_ratio: 0.9, ..Default::default() }, "min_ratio"),
        (MatchConfig { min_ratio: f32::INFINITY, ..Default::default() }, "min_ratio"),
    ];
    for (cfg, name) in bad {
        let e = match_template(&img, &tpl, &cfg).unwrap_err();
        assert!(matches!(e, VisionError::InvalidConfig { field, .. } if field == name), "{e}");
        assert!(e.to_string().contains(name) && e.to_string().contains("allowed"), "{e}");
    }
}

#[test]
fn foreign_map_with_nan_is_rejected() {
    let mut map = NccImage::from_pixel(10, 10, Luma([0.1]));
    map.put_pixel(3, 4, Luma([f32::NAN]));
    let e = peaks_from_map(&map, 8, 8, &MatchConfig::default()).unwrap_err();
    assert!(matches!(e, VisionError::NonFiniteScore { x: 3, y: 4, .. }), "{e}");
}

#[test]
fn template_file_round_trips_png_16_and_8_bit_and_tiff() {
    let (img, tpl) = scene();
    let dir = tempfile::tempdir().unwrap();
    // 16-bit PNG: identical pixels; the loaded template finds the object.
    let p16 = dir.path().join("tpl16.png");
    tpl.save(&p16).unwrap();
    let back = load_template(&p16).unwrap();
    assert_eq!(back, tpl);
    let r = match_template(&img, &back, &MatchConfig::default()).unwrap();
    assert!(r.found, "{:?}", r.reason);
    assert!((r.best.x - 54.0).abs() < 0.15 && (r.best.y - 24.0).abs() < 0.15, "{:?}", r.best);
    // 16-bit TIFF.
    let pt = dir.path().join("tpl.tif");
    tpl.save(&pt).unwrap();
    assert_eq!(load_template(&pt).unwrap(), tpl);
    // 8-bit PNG: scaled by 257 (0 -> 0, 255 -> 65535).
    let g8 = image::GrayImage::from_fn(5, 3, |x, y| Luma([(x * 60 + y) as u8]));
    let g8 = image::GrayImage::from_fn(5, 3, |x, y| if (x, y) == (4, 2) { Luma([255]) } else { *g8.get_pixel(x, y) });
    let p8 = dir.path().join("tpl8.png");
    g8.save(&p8).unwrap();
    let back8 = load_template(&p8).unwrap();
    for (x, y, p) in g8.enumerate_pixels() {
        assert_eq!(back8.get_pixel(x, y)[0], p[0] as u16 * 257);
    }
    assert_eq!(back8.get_pixel(4, 2)[0], 65535);
    // A name without the right extension still loads (the format is guessed from the content).
    let odd = dir.path().join("template.dat");
    std::fs::copy(&p16, &odd).unwrap();
    assert_eq!(load_template(&odd).unwrap(), tpl);
}

#[test]
fn colour_and_alpha_files_are_not_greyscale() {
    let dir = tempfile::tempdir().unwrap();
    let rgb = dir.path().join("rgb.png");
    ImageBuffer::<Rgb<u8>, Vec<u8>>::from_pixel(8, 8, Rgb([10, 20, 30])).save(&rgb).unwrap();
    let e = load_template(&rgb).unwrap_err();
    assert!(
        matches!(&e, VisionError::NotGreyscale { path, color_type } if path == &rgb && color_type == "Rgb8"),
        "{e}"
    );
    assert!(e.to_string().contains("rgb.png") && e.to_string().contains("L16"), "{e}");
    let la = dir.path().join("la.png");
    ImageBuffer::<LumaA<u16>, Vec<u16>>::from_pixel(8, 8, LumaA([1000, 65535])).save(&la).unwrap();
    assert!(
        matches!(load_template(&la).unwrap_err(), VisionError::NotGreyscale { color_type, .. } if color_type == "La16")
    );
}

#[test]
fn missing_and_garbage_files_are_unreadable_with_their_path() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no_such_template.png");
    let e = load_template(&missing).unwrap_err();
    assert!(matches!(&e, VisionError::Unreadable { path, .. } if path == &missing), "{e}");
    assert!(e.to_string().contains("no_such_template.png"), "{e}");
    let junk = dir.path().join("junk.png");
    std::fs::write(&junk, b"this is not an image at all").unwrap();
    assert!(matches!(load_template(&junk).unwrap_err(), VisionError::Unreadable { .. }));
    // A PNG cut short.
    let (_, tpl) = scene();
    let full = dir.path().join("full.png");
    tpl.save(&full).unwrap();
    let bytes = std::fs::read(&full).unwrap();
    let cut = dir.path().join("cut.png");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert!(matches!(load_template(&cut).unwrap_err(), VisionError::Unreadable { .. }));
}
