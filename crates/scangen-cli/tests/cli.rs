//! The command line as a user meets it: summaries, JSON, and clear errors for bad flags and bad task fields.

use std::process::{Command, Output};

fn scangen(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scangen")).args(args).output().expect("run scangen")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn cosim_prints_a_summary_and_json() {
    let o = scangen(&["cosim", "--cycles", "20000", "--seed", "3"]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("mismatching cycles") && t.contains("cycles/s"), "{t}");
    let o = scangen(&["cosim", "--cycles", "20000", "--seed", "3", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    assert_eq!(j["cycles"], 20000);
    assert_eq!(j["seed"], 3);
    assert_eq!(j["mismatching_cycles"], 0);
    assert!(j["tasks"].as_u64().unwrap() > 10);
}

#[test]
fn cosim_writes_an_rtl_waveform() {
    let path = std::env::temp_dir().join(format!("scangen-cli-{}.vcd", std::process::id()));
    let o = scangen(&["cosim", "--cycles", "500", "--vcd", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let body = std::fs::read_to_string(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert!(body.contains("$enddefinitions") && body.contains("dac_x_o"));
}

#[test]
fn bad_flags_name_the_flag_and_range() {
    let o = scangen(&["cosim", "--cycles", "0"]);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(t.contains("--cycles") && t.contains("1..="), "{t}");
    let o = scangen(&["cosim", "--max-avg-log2", "15"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--max-avg-log2"), "{}", text(&o));
    let o = scangen(&["cosim", "--no-such-flag"]);
    assert!(!o.status.success());
}

#[test]
fn bad_task_fields_are_rejected_before_the_hardware() {
    for (args, field) in [
        (vec!["scan", "--n", "0"], "`n`"),
        (vec!["scan", "--n", "16385"], "`n`"),
        (vec!["scan", "--avg", "3"], "`avg`"),
        (vec!["scan", "--thresh", "16384"], "`thresh`"),
        (vec!["scan", "--settle", "70000"], "`settle`"),
        (vec!["scan", "--to", "16390,100"], "`to.x`"),
    ] {
        let o = scangen(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        let t = text(&o);
        assert!(t.contains(field) && t.contains("allowed"), "{args:?}: {t}");
    }
    let o = scangen(&["scan", "--from", "100"]);
    assert!(!o.status.success() && text(&o).contains("expected X,Y"), "{}", text(&o));
}

#[test]
fn a_valid_scan_reports_its_record_and_cog() {
    let o = scangen(&["scan", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["mismatching_cycles"], 0);
    assert_eq!(j["record"]["count"], 256);
    // The synthetic disc is centred at DAC 8192 on a line from 7600 to 8784 (256 pixels): pixel ~128.
    let cog = j["record"]["cog_pixels"].as_f64().unwrap();
    assert!((cog - 128.0).abs() < 3.0, "CoG {cog}");
}
