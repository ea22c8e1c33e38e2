//! `scangen rotate` as a user meets it: JSON summary, the CSV and PNG it writes, clear errors for bad options.

use std::process::{Command, Output};

fn scangen(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scangen")).args(args).output().expect("run scangen")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn a_short_rotation_writes_json_csv_and_png() {
    let dir = std::env::temp_dir().join(format!("scangen-rotate-{}", std::process::id()));
    let d = dir.to_str().unwrap();
    // 0.2 turns at 1440 deg/s (50 ms), golden model only, a two-rate sweep.
    let o = scangen(&[
        "rotate",
        "--golden-only",
        "--rate-dps",
        "1440",
        "--turns",
        "0.2",
        "--sweep",
        "2000,30000",
        "--refine",
        "0",
        "--sweep-ms",
        "10",
        "--out",
        d,
        "--json",
        // The rotation tracker's figures below were set on the ideal detector.
        "--detector",
        "ideal",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    assert_eq!(j["command"], "rotate");
    assert_eq!(j["lost"].as_array().unwrap().len(), 0, "{j}");
    assert!(j["updates"].as_u64().unwrap() >= 45, "{j}");
    assert!(j["angle_rms_mrad"].as_f64().unwrap() < 20.0, "{j}");
    assert_eq!(j["core_xfsat"], 0);
    assert_eq!(j["max_tracked_dps"], 2000.0);
    assert_eq!(j["min_failed_dps"], 30000.0);
    let csv = std::fs::read_to_string(dir.join("rotate.csv")).unwrap();
    assert!(csv.starts_with("t_s,available_s,true_angle_deg,angle_deg,angle_err_mrad"), "{}", &csv[..80]);
    assert!(csv.lines().count() >= 46);
    assert!(std::fs::read_to_string(dir.join("rotate_sweep.csv")).unwrap().lines().count() == 3);
    let png = std::fs::read(dir.join("rotate.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_options_name_the_option_or_field() {
    for (args, want) in [
        (vec!["rotate", "--rate-dps", "0"], "--rate-dps"),
        (vec!["rotate", "--turns", "-1"], "--turns"),
        (vec!["rotate", "--sweep", "2000,1000"], "ascending"),
        (vec!["rotate", "--alpha", "1"], "--alpha"),
        (vec!["rotate", "--pixels", "1"], "--pixels"),
    ] {
        let o = scangen(&args);
        assert!(!o.status.success(), "{args:?}");
        let t = text(&o);
        assert!(t.contains(want), "{args:?}: {t}");
    }
    // Values clap accepts but the firmware or the experiment refuses: exit 2, the field and its range named.
    for (args, field) in [
        (vec!["rotate", "--golden-only", "--sweep", "none", "--avg", "3"], "`avg`"),
        (vec!["rotate", "--golden-only", "--sweep", "none", "--rotation-range-deg", "50"], "`rotation_range_deg`"),
        (vec!["rotate", "--golden-only", "--sweep", "none", "--tracking-range-nm", "900"], "`tracking_range_nm`"),
        (vec!["rotate", "--golden-only", "--sweep", "none", "--turns", "500"], "`turns`"),
    ] {
        let o = scangen(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        let t = text(&o);
        assert!(t.contains(field) && t.contains("allowed"), "{args:?}: {t}");
    }
}
