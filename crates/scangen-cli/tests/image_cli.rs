//! `scangen image` as a user meets it: a small image through the RTL in lockstep, its PNG and JSON, and the
//! errors for bad input (exit code 2, named value and range, nothing written).

use std::path::PathBuf;
use std::process::{Command, Output};

fn scangen(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scangen")).args(args).output().expect("run scangen")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("scangen-image-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn small_image_in_lockstep_writes_a_16_bit_png_and_json() {
    let dir = tmp("small");
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("image.png");
    let o = scangen(&[
        "image",
        "--fov-um",
        "200",
        "--roi",
        "4096,4096,12288,12288",
        "--width",
        "48",
        "--height",
        "24",
        "--avg",
        "2",
        "--tool-pose",
        "300,300,0",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(j["width"], 48);
    assert_eq!(j["height"], 24);
    assert_eq!(j["avg"], 2);
    assert_eq!(j["fov_um"], 200.0);
    assert_eq!(j["roi"]["x0"], 4096.0);
    assert_eq!(j["pixdrop"], 0);
    assert_eq!(j["lockstep"], true);
    assert_eq!(j["mismatching_cycles"], 0);
    // 24 rows of settle 64 + (P + 48 + Q) 2 samples, P = 24, Q = 8: 24 * 224 cycles = 0.215 ms (+ pipeline).
    let ms = j["acquisition_ms"].as_f64().unwrap();
    assert!((0.215..0.217).contains(&ms), "acquisition {ms} ms");
    let img = image::open(&out).expect("PNG").into_luma16();
    assert_eq!(img.dimensions(), (48, 24));
    // Codes * 4: every value is a multiple of 4, and the substrate is around 4 * 3177 (yield 0.30).
    assert!(img.as_raw().iter().all(|v| v % 4 == 0));
    let mean = img.as_raw().iter().map(|&v| v as f64).sum::<f64>() / (48.0 * 24.0);
    assert!((mean / 4.0 - 3177.0).abs() < 300.0, "mean code {}", mean / 4.0);
}

#[test]
fn bad_input_is_named_with_its_range_and_nothing_is_written() {
    for (args, want) in [
        (vec!["--fov-um", "5000"], vec!["`field_of_view_um` = 5000", "1 ..= 2000 um"]),
        (vec!["--fov-um", "0.5"], vec!["`field_of_view_um`"]),
        (vec!["--roi", "0,0,20000,100"], vec!["`roi.x1` = 20000", "16383.99993896"]),
        (vec!["--roi", "100,0,50,100"], vec!["`roi.x1` = 50", "> roi.x0"]),
        (vec!["--roi", "1,2,3"], vec!["--roi", "x0,y0,x1,y1"]),
        (vec!["--width", "0"], vec!["`width` = 0", "1 ..= 16384"]),
        (vec!["--height", "20000"], vec!["`height` = 20000"]),
        (vec!["--avg", "3"], vec!["`avg` = 3", "power of two"]),
        (vec!["--tool-pose", "700,0,0"], vec!["`tool_pose.x_nm` = 700000"]),
        (vec!["--centre-um", "5000,0"], vec!["`view_centre.x_nm`"]),
        (vec!["--rotation-deg", "30", "--roi", "0,0,16383,16383"], vec!["beam transform"]),
        (vec!["--pix-ready-per-mille", "0"], vec!["--pix-ready-per-mille 0", "1 ..= 1000"]),
    ] {
        let dir = tmp("bad");
        let _ = std::fs::remove_dir_all(&dir);
        let out = dir.join("image.png");
        let mut a = vec!["image", "--out", dir.to_str().unwrap()];
        a.extend(args.iter());
        for (flag, v) in [("--width", "8"), ("--height", "8")] {
            if !args.contains(&flag) {
                a.extend([flag, v]);
            }
        }
        let o = scangen(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        let err = String::from_utf8_lossy(&o.stderr);
        for w in &want {
            assert!(err.contains(w), "{args:?}: `{w}` not in {err}");
        }
        assert!(!out.exists(), "{args:?}: wrote {}", out.display());
    }
}
