//! `scangen bench --json` as the issue asks for it: one row per loop keyed by a short id, each with its rate and
//! its ratio to the plain C++ loop of the same run; `--dump-trace` writes the replayed trace.

use std::process::Command;

fn scangen(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_scangen")).args(args).output().expect("run scangen")
}

#[test]
fn bench_json_has_every_row_with_rate_and_ratio() {
    let o = scangen(&["bench", "--json", "--cycles", "3000", "--trace", "1000", "--reps", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("bench --json prints JSON");
    assert_eq!(j["mismatching_cycles"], 0);
    assert_eq!(j["overlap_batch"], 1024, "the default hand-over size is echoed");
    // scan_core is triggered by its clock's rising edge alone: the untraced model evaluates once per edge.
    assert_eq!(j["edge_evals"], 1);
    let rows = j["rows"].as_array().expect("rows");
    let ids: Vec<&str> = rows.iter().map(|r| r["id"].as_str().expect("id")).collect();
    assert_eq!(
        ids,
        [
            "plain_cpp",
            "plain_cpp_two_eval",
            "rtl",
            "rtl_batch",
            "golden",
            "lockstep",
            "lockstep_overlap",
            "lockstep_lead",
            "stimulus_lockstep",
            "closed_loop_single",
            "closed_loop_overlap",
            "closed_loop"
        ]
    );
    let cpp = rows[0]["cycles_per_second"].as_f64().unwrap();
    for r in rows {
        let rate = r["cycles_per_second"].as_f64().unwrap();
        assert!(rate.is_finite() && rate > 0.0, "{r}");
        let want = rate / cpp;
        let got = r["ratio_to_plain_cpp"].as_f64().unwrap();
        assert!((got - want).abs() <= 1e-9 * want, "{}: ratio {got}, rate / plain_cpp {want}", r["id"]);
        // One rep: the median of the per-rep ratios is that rep's ratio, i.e. the best-over-best one.
        let med = r["median_rep_ratio_to_plain_cpp"].as_f64().unwrap();
        assert!((med - want).abs() <= 1e-9 * want, "{}: median rep ratio {med}, rate / plain_cpp {want}", r["id"]);
        let cycles = r["cycles"].as_u64().unwrap();
        assert!((rate - cycles as f64 / r["seconds"].as_f64().unwrap()).abs() <= 1e-6 * rate, "{r}");
    }
    // The closed loops run the track experiment: at least 1 ms (25 000 cycles) of simulated time.
    for r in &rows[9..] {
        assert!(r["cycles"].as_u64().unwrap() >= 25_000, "{r}");
    }
}

#[test]
fn dump_trace_writes_the_replayed_inputs() {
    let p = std::env::temp_dir().join(format!("scangen-bench-trace-{}.bin", std::process::id()));
    let o = scangen(&["bench", "--trace", "1000", "--dump-trace", p.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b = std::fs::read(&p).unwrap();
    let _ = std::fs::remove_file(&p);
    assert_eq!(b.len(), 1000 * 40, "1000 records of scan_iface::Inputs (40 bytes)");
    // Byte 28 of a record is `rst` (after five u32 and four u16): the trace starts with a reset edge, and only that.
    assert_eq!(b[28], 1);
    assert!(b.chunks(40).skip(1).all(|r| r[28] == 0));
}

#[test]
fn an_overlap_batch_out_of_range_is_refused_by_name() {
    for b in ["0", "65537"] {
        let o = scangen(&["bench", "--cycles", "1000", "--trace", "1000", "--reps", "1", "--overlap-batch", b]);
        assert!(!o.status.success(), "--overlap-batch {b} was accepted");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains("--overlap-batch") && e.contains("1..=65536"), "{e}");
    }
}
