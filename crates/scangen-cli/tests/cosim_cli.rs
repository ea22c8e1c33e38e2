//! `scangen cosim` over seed ranges: coverage JSON keys, deterministic shards, and the merge of shard reports
//! (which must reject an incomplete or overlapping set).

use std::path::PathBuf;
use std::process::{Command, Output};

fn scangen(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scangen")).args(args).output().expect("run scangen")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("scangen-cosim-cli-{}-{name}.json", std::process::id()))
}

#[test]
fn coverage_json_has_the_summary_keys() {
    let o = scangen(&["cosim", "--cycles", "30000", "--seed", "2", "--coverage", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    let (points, hit) = (j["cover_points"].as_u64().unwrap(), j["hit"].as_u64().unwrap());
    let missed = j["missed"].as_array().unwrap();
    assert_eq!(points, scan_points());
    assert_eq!(hit + missed.len() as u64, points);
    assert!(hit > 50, "30 k cycles of the default stream reach more than 50 points: {hit}");
    assert!(missed.iter().any(|m| m == "cnt.sat.reached_65535"), "a short run cannot saturate a counter");
    assert_eq!(j["points"]["engine.step"].as_u64().map(|h| h > 0), Some(true));
    // The text output prints the summary too.
    let o = scangen(&["cosim", "--cycles", "30000", "--seed", "2", "--coverage"]);
    assert!(text(&o).contains("functional coverage:") && text(&o).contains("missed:"), "{}", text(&o));
}

fn scan_points() -> u64 {
    scan_testbench::coverage::POINTS.len() as u64
}

#[test]
fn shards_partition_the_seeds_and_merge_back() {
    let files: Vec<PathBuf> = (1..=3).map(|k| tmp(&format!("shard{k}"))).collect();
    let mut seen = Vec::new();
    for (k, f) in files.iter().enumerate() {
        let shard = format!("{}/3", k + 1);
        let o = scangen(&[
            "cosim",
            "--cycles",
            "5000",
            "--seeds",
            "20..=26",
            "--shard",
            &shard,
            "--jobs",
            "2",
            "--stream",
            "mix",
            "--coverage",
            "--report",
            f.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        // Progress (the bar and the per-seed lines) is for a terminal: none when stderr is a pipe, as in CI.
        assert!(!String::from_utf8_lossy(&o.stderr).contains("seed"), "progress in a pipe: {}", text(&o));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let seeds: Vec<u64> = j["runs"].as_array().unwrap().iter().map(|r| r["seed"].as_u64().unwrap()).collect();
        // Round robin over the range: the i-th seed (from 0) goes to shard i % 3 + 1.
        let want: Vec<u64> = (20..=26u64).filter(|s| (s - 20) % 3 == k as u64).collect();
        assert_eq!(seeds, want, "shard {shard}");
        seen.extend(seeds);
    }
    seen.sort_unstable();
    assert_eq!(seen, (20..=26).collect::<Vec<u64>>());
    let paths: Vec<&str> = files.iter().map(|f| f.to_str().unwrap()).collect();
    let mut args = vec!["cosim", "--json", "--merge"];
    args.extend(&paths);
    let o = scangen(&args);
    assert!(o.status.success(), "{}", text(&o));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(m["runs_count"], 7);
    assert_eq!(m["cycles"], 7 * 5000);
    assert_eq!(m["mismatching_cycles"], 0);
    // The merged coverage is the sum of the shards'.
    let sum: u64 = files
        .iter()
        .map(|f| {
            let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
            j["points"]["engine.step"].as_u64().unwrap()
        })
        .sum();
    assert_eq!(m["points"]["engine.step"].as_u64(), Some(sum));
    // Two of three shards: seeds missing; a shard twice: a seed in two reports.
    let o = scangen(&["cosim", "--merge", paths[0], paths[1]]);
    assert!(!o.status.success() && text(&o).contains("missing"), "{}", text(&o));
    let o = scangen(&["cosim", "--merge", paths[0], paths[1], paths[2], paths[2]]);
    assert!(!o.status.success() && text(&o).contains("more than one report"), "{}", text(&o));
    for f in files {
        let _ = std::fs::remove_file(f);
    }
}

#[test]
fn bad_seed_ranges_and_shards_are_named() {
    for (args, flag) in [
        (vec!["cosim", "--seeds", "5..5"], "--seeds"),
        (vec!["cosim", "--seeds", "x..3"], "--seeds"),
        (vec!["cosim", "--seeds", "1..4", "--shard", "0/2"], "--shard"),
        (vec!["cosim", "--seeds", "1..4", "--shard", "3/2"], "--shard"),
        (vec!["cosim", "--shard", "1/2"], "--seeds"),
        (vec!["cosim", "--stream", "nope"], "--stream"),
        (vec!["cosim", "--jobs", "0"], "--jobs"),
    ] {
        let o = scangen(&args);
        assert!(!o.status.success(), "{args:?} must fail");
        assert!(text(&o).contains(flag), "{args:?}: {}", text(&o));
    }
}
