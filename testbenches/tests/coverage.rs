//! Functional coverage of the default regression (`harness = false`: the summary is printed on every run, not
//! only on failure). Runs every random stream of `scan_testbench::regression` and the directed corners in
//! lockstep, prints each point's hits with its SPEC section, and fails unless all runs are clean and every
//! cover point is hit (100 %).

use scan_testbench::regression::run_all;

fn main() {
    // The libtest arguments that matter here: this binary has one test, named `coverage`.
    let mut filters = Vec::new();
    let (mut exact, mut list, mut ignored) = (false, false, false);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--list" => list = true,
            "--exact" => exact = true,
            "--ignored" => ignored = true,
            "--test-threads" | "--skip" | "--color" | "--format" | "--logfile" | "-Z" => {
                args.next();
            }
            _ if a.starts_with('-') => {}
            _ => filters.push(a),
        }
    }
    if list {
        println!("coverage: test");
        return;
    }
    let selected = filters.is_empty()
        || filters.iter().any(|f| if exact { f == "coverage" } else { "coverage".contains(f.as_str()) });
    if ignored || !selected {
        println!("test result: ok. 0 passed; 0 failed; 0 ignored; 0 measured; 1 filtered out");
        return;
    }
    let t0 = std::time::Instant::now();
    let (runs, total) = run_all(scan_testbench::cycles_scale());
    let mut failed = false;
    for (name, report, cov) in &runs {
        println!("{name}: {} cycles, clean: {}, {} points hit", report.cycles, report.passed(), cov.summary().hit);
        if !report.passed() {
            eprintln!("{report}");
            failed = true;
        }
    }
    println!("cover points of the default regression ({:.1} s):", t0.elapsed().as_secs_f64());
    print!("{}", total.report());
    let s = total.summary();
    println!("edges sampled: {}; monitor/counter disagreements: {}", total.edges, total.monitor_disagreements());
    if total.monitor_disagreements() != 0 {
        eprintln!("FAILED: the monitor's SAT/BADTASK inference disagreed with the port counters");
        failed = true;
    }
    if !s.missed.is_empty() {
        eprintln!("FAILED: {} cover points missed: {}", s.missed.len(), s.missed.join(", "));
        failed = true;
    }
    if failed {
        std::process::exit(1);
    }
    println!("test result: ok. coverage 100 % ({} of {})", s.hit, s.cover_points);
}
