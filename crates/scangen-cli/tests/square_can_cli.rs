//! `scangen square --link can`: the JSON `can` object with the names, and the flag errors.

use std::process::{Command, Output};

fn scangen(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scangen")).args(args).output().expect("run scangen")
}

#[test]
fn square_link_can_json_has_the_can_object() {
    let dir = std::env::temp_dir().join(format!("scangen_can_{}", std::process::id()));
    let out = scangen(&[
        "square",
        "--golden-only",
        "--link",
        "can",
        "--side-um",
        "2",
        "--edge-ms",
        "6.25",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["link"], "can");
    let c = &j["can"];
    let frames = c["frames"].as_u64().unwrap();
    assert_eq!(frames, j["updates"].as_u64().unwrap());
    assert_eq!((c["lost"].as_u64(), c["duplicated"].as_u64(), c["crc_errors"].as_u64()), (Some(0), Some(0), Some(0)));
    let (med, max) = (c["position_age_ms"]["median"].as_f64().unwrap(), c["position_age_ms"]["max"].as_f64().unwrap());
    assert!(0.107 <= med && med <= max && max <= 0.2, "{med} {max}");
    let _ = std::fs::remove_dir_all(&dir);
    // Without --link can there is no CAN object.
    let out = scangen(&[
        "square",
        "--golden-only",
        "--side-um",
        "2",
        "--edge-ms",
        "6.25",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((j["link"].as_str(), j["can"].is_null()), (Some("direct"), true));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn can_flags_are_checked() {
    let out = scangen(&["square", "--can-rtl"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--link can"));
    let out = scangen(&["square", "--link", "usb"]);
    assert_eq!(out.status.code(), Some(2));
}
