//! `scangen acquire` and `scangen square --init image` as a user meets them: a golden-only run with its JSON keys
//! and figures, and bad input (template files, fields of view, regions) as exit code 2 with a message naming the
//! value and its range, and nothing written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use scan_vision::image;

fn scangen(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scangen")).args(args).output().expect("run scangen")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("scangen-acquire-{}-{name}", std::process::id()))
}

/// Exit code 2, the message contains every `needle`, and the output folder was not created.
fn rejected(args: &[&str], out: &Path, needles: &[&str]) {
    let mut a: Vec<&str> = args.to_vec();
    a.extend(["--out", out.to_str().unwrap()]);
    let o = scangen(&a);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let t = text(&o);
    for n in needles {
        assert!(t.contains(n), "`{n}` not in: {t}");
    }
    assert!(!out.exists(), "{} was written for a rejected run", out.display());
}

#[test]
fn golden_run_prints_the_keys_and_writes_the_figures() {
    let out = tmp("run");
    let o = scangen(&["acquire", "--golden-only", "--seed", "2", "--json", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    for k in ["seeds", "success_rate", "false_locks", "lock_time_ms", "lock_error_nm", "stats"] {
        assert!(j.get(k).is_some(), "key {k} missing: {j}");
    }
    assert_eq!(j["seeds"], serde_json::json!({"start": 2, "end": 3}));
    assert_eq!(j["success_rate"], 1.0);
    assert_eq!(j["false_locks"], 0);
    let lt = j["lock_time_ms"]["median"].as_f64().unwrap();
    assert!(lt > 40.0 && lt <= 300.0, "{lt}");
    assert_eq!(j["lock_time_ms"]["max"], j["lock_time_ms"]["median"]);
    // The default detector is et; there the tracker's first position scatters by about 100 nm (README), so the
    // bound is the 600 nm capture range; the acquisition's own hand-over is within a quarter of a 62.5 nm pixel.
    assert_eq!(j["detector"], "et");
    assert!(j["lock_error_nm"]["max"].as_f64().unwrap() < 600.0);
    assert!(j["run"]["handover_error_nm"].as_f64().unwrap() < 62.5 / 4.0 * std::f64::consts::SQRT_2, "{j}");
    // Every match reports the derived threshold it was decided with, at or above its noise floor.
    for m in j["run"]["matches"].as_array().unwrap() {
        let t = &m["threshold"];
        assert!(t["min_score"].as_f64().unwrap() >= t["floor"].as_f64().unwrap(), "{m}");
        assert_eq!(m["avg"], 8, "{m}");
    }
    let bd = &j["run"]["breakdown_ms"];
    let sum: f64 = ["imaging", "matching", "zoom", "priming", "other"].iter().map(|k| bd[k].as_f64().unwrap()).sum();
    assert!((sum - lt).abs() < 1e-6, "{bd} vs {lt}");
    assert_eq!(j["stats"]["lockstep"], false);
    for f in ["acquire_coarse.png", "acquire_fine.png", "acquire_ncc.png"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 10_000, "{f}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_missing_or_unreadable_template_file_is_rejected() {
    let out = tmp("missing");
    rejected(
        &["acquire", "--golden-only", "--template", "/nonexistent/tool.png"],
        &out,
        &["--template", "/nonexistent/tool.png"],
    );
    let junk = tmp("junk.png");
    std::fs::write(&junk, b"not a png at all").unwrap();
    rejected(
        &["acquire", "--golden-only", "--fine-template", junk.to_str().unwrap()],
        &out,
        &["--fine-template", "junk.png"],
    );
    let _ = std::fs::remove_file(&junk);
}

#[test]
fn a_colour_template_is_rejected_as_not_greyscale() {
    let out = tmp("colour");
    let p = tmp("rgb.png");
    image::RgbImage::from_pixel(20, 10, image::Rgb([200, 10, 10])).save(&p).unwrap();
    rejected(
        &["acquire", "--golden-only", "--template", p.to_str().unwrap()],
        &out,
        &["--template", "rgb.png", "grey"],
    );
    let _ = std::fs::remove_file(&p);
}

#[test]
fn a_template_larger_than_its_image_is_rejected() {
    let out = tmp("large");
    let p = tmp("big.png");
    image::GrayImage::from_pixel(200, 200, image::Luma([100])).save(&p).unwrap();
    // The window is 160 x 160 pixels by default.
    rejected(
        &["acquire", "--golden-only", "--fine-template", p.to_str().unwrap()],
        &out,
        &["200 x 200", "larger than the 160 x 160 image", "1 ..= 160"],
    );
    let _ = std::fs::remove_file(&p);
}

#[test]
fn fields_of_view_and_regions_out_of_range_name_the_value_and_the_range() {
    let out = tmp("range");
    rejected(&["acquire", "--coarse-fov-um", "150"], &out, &["--coarse-fov-um 150", "200 ..= 2000 um"]);
    rejected(&["acquire", "--coarse-fov-um", "2500"], &out, &["--coarse-fov-um 2500", "200 ..= 2000 um"]);
    rejected(&["acquire", "--window-um", "30"], &out, &["--window-um 30", "..= 20 um"]);
    rejected(&["acquire", "--start-um", "600,0"], &out, &["--start-um 600,0", "+-500 um"]);
    rejected(&["acquire", "--coarse-pixels", "8"], &out, &["--coarse-pixels 8", "16 ..= 4096"]);
    rejected(&["acquire", "--seeds", "5..5"], &out, &["5..5", "A < B"]);
    rejected(&["acquire", "--coarse-avg", "3"], &out, &["--coarse-avg 3", "a power of two in 1 ..= 1024"]);
    rejected(&["acquire", "--window-avg", "2048"], &out, &["--window-avg 2048", "a power of two in 1 ..= 1024"]);
    rejected(&["acquire", "--detector", "foo"], &out, &["unknown detector `foo`", "et, et-poor, ideal"]);
    rejected(&["square", "--start-um", "1,2"], &out, &["--init image"]);
    rejected(&["square", "--init", "image", "--start-um=-501,0"], &out, &["--start-um -501,0", "+-500 um"]);
}

#[test]
fn a_scenario_with_a_bad_init_or_slip_names_the_key() {
    let out = tmp("scenario");
    let p = tmp("bad.toml");
    std::fs::write(&p, "[init]\nmethod = \"magic\"\n").unwrap();
    rejected(&["square", "--scenario", p.to_str().unwrap()], &out, &["init.method", "\"truth\" or \"image\""]);
    std::fs::write(&p, "[init]\nmethod = \"image\"\n[slip]\nat_ms = 10.0\ndx_um = 40.0\n").unwrap();
    rejected(&["square", "--scenario", p.to_str().unwrap()], &out, &["slip.dx_um", "-20 <= v ..= 20"]);
    let _ = std::fs::remove_file(&p);
}

#[test]
fn link_usb_runs_through_the_board_and_compares_with_the_direct_path() {
    let out = tmp("usb");
    let o = scangen(&[
        "acquire",
        "--link",
        "usb",
        "--golden-only",
        "--seed",
        "1",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    let l = &j["link"];
    for k in ["kind", "board", "images", "images_identical", "pixels_differing", "same_outcome", "wall_s"] {
        assert!(l.get(k).is_some(), "link key {k} missing: {l}");
    }
    assert_eq!((l["kind"].as_str(), l["board"].as_str()), (Some("usb"), Some("rtl")));
    assert!(l["pixels_compared"].as_u64().unwrap() > 0);
    assert!(l["wall_s"]["usb"].as_f64().unwrap() > 0.0);
    // Images at A >= 8 lose nothing on the link.
    assert_eq!(j["run"]["pixdrop"], 0);
    let _ = std::fs::remove_dir_all(&out);
}
