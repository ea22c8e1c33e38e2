//! `scangen square` as a user meets it: a short run with its files, JSON and RTL waveform, and clear errors for
//! bad options and bad scenario files.

use std::path::PathBuf;
use std::process::{Command, Output};

fn scangen(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scangen")).args(args).output().expect("run scangen")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("scangen-square-{}-{name}", std::process::id()))
}

/// A 2 um square in 4 x 10 ms (200 um/s) through the RTL in lockstep, with JSON, CSVs, PNG and the first
/// 0.2 ms of the RTL as a VCD.
#[test]
fn short_square_writes_its_files_and_json() {
    let out = tmp("out");
    let vcd = tmp("rtl.vcd");
    let o = scangen(&[
        "square",
        "--side-um",
        "2",
        "--edge-ms",
        "10",
        "--seed",
        "4",
        "--json",
        "--out",
        out.to_str().unwrap(),
        "--vcd",
        vcd.to_str().unwrap(),
        "--vcd-ms",
        "0.2",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    assert_eq!(j["command"], "square");
    assert_eq!(j["seed"], 4);
    assert_eq!(j["edges"].as_array().unwrap().len(), 4);
    assert_eq!(j["stats"]["lockstep"], true);
    assert_eq!(j["stats"]["mismatching_cycles"], 0);
    assert_eq!(j["lost"].as_array().unwrap().len(), 0);
    assert!((j["achieved_rate_hz"].as_f64().unwrap() - 1000.0).abs() < 1.0);
    assert!(j["deviation_true"]["max_nm"].as_f64().unwrap() < 500.0);
    assert!(j["total_time_s"].as_f64().unwrap() > 0.039);
    let csv = std::fs::read_to_string(out.join("square.csv")).unwrap();
    assert!(csv.starts_with("t_ms,segment,set_x_nm"), "{}", &csv[..80]);
    assert!(csv.lines().count() > 60);
    assert!(std::fs::metadata(out.join("square.png")).unwrap().len() > 10_000);
    assert!(std::fs::read_to_string(out.join("square_trace.csv")).unwrap().lines().count() > 1000);
    assert!(std::fs::read_to_string(out.join("square.svg")).unwrap().contains("<svg"));
    let body = std::fs::read_to_string(&vcd).unwrap();
    assert!(body.contains("$enddefinitions") && body.contains("dac_x_o"));
    // --vcd-ms 0.2 traces 0.2 ms from reset: 5000 cycles of 40 ns, the last time stamp near 200 us (it used
    // to run on to the next whole millisecond).
    let last: u64 = body.lines().rev().find_map(|l| l.strip_prefix('#')?.trim().parse().ok()).expect("a time stamp");
    assert!((199_000..=201_000).contains(&last), "last VCD time stamp {last} ns, expected about 200000");
    // A second run into the same places is refused before it starts, naming the file; nothing is touched.
    let before = std::fs::metadata(out.join("square.png")).unwrap().modified().unwrap();
    let o = scangen(&["square", "--side-um", "2", "--edge-ms", "10", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("square.csv exists") && text(&o).contains("--force"), "{}", text(&o));
    assert_eq!(std::fs::metadata(out.join("square.png")).unwrap().modified().unwrap(), before);
    let out2 = tmp("out2");
    let o = scangen(&["square", "--side-um", "2", "--out", out2.to_str().unwrap(), "--vcd", vcd.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--vcd") && text(&o).contains("exists"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&out2);
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_file(&vcd);
}

#[test]
fn bad_options_and_scenarios_give_clear_errors() {
    let o = scangen(&["square", "--side-um", "-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("--side-um") && text(&o).contains("not a positive finite number"), "{}", text(&o));
    let o = scangen(&["square", "--side-um", "20"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("error: --side-um 20: allowed 0 < side ..= 16.2 um"), "{}", text(&o));
    let o = scangen(&["square", "--preset", "tungstn"]);
    assert!(text(&o).contains("invalid value 'tungstn' for '--preset"), "{}", text(&o));
    let bad = tmp("bad.toml");
    for (body, want) in [
        ("[square\nside_um = 4\n", "TOML parse error at line 1"),
        ("[square]\nside_um = 4\ncolour = \"red\"\n", "unknown field `colour`"),
        ("[square]\nside_um = 400\n", "`square.side_um` = 400: allowed 0 < v ..= 16.2"),
    ] {
        std::fs::write(&bad, body).unwrap();
        let o = scangen(&["square", "--scenario", bad.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        let t = text(&o);
        assert!(t.contains(&format!("error: scenario {}", bad.display())) && t.contains(want), "{t}");
    }
    let _ = std::fs::remove_file(&bad);
}
