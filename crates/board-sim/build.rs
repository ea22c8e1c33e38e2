//! Verilates the XEM3010 board top (`rtl/board/xem3010_top.v` with `rtl/*.v`) inside the simulation wrapper
//! `rtl/xem3010_sim.v` (it resolves the FX2 data bus, see there) through vl-bind; the top holds the CAN node
//! `rtl/can/can_tx.v`. One model at C++ -O1 (the board
//! runs protocol tests, not long experiments: -O1 halves the build time of -O3), untraced unless the `trace`
//! feature is on.

use std::env;
use std::fs;
use std::path::PathBuf;

use vl_bind::{Build, Model, Verilator};

fn fail(msg: &str) -> ! {
    eprintln!("\nerror: {msg}\n");
    panic!("{msg}");
}

fn main() {
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").unwrap());
    let rtl = manifest.join("../../rtl").canonicalize().expect("rtl/ directory");
    let vfiles = |d: &PathBuf| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = fs::read_dir(d)
            .unwrap_or_else(|e| fail(&format!("cannot read {}: {e}", d.display())))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "v"))
            .collect();
        v.sort();
        v
    };
    let mut files = vec![rtl.join("lint.vlt")];
    files.extend(vfiles(&rtl));
    files.extend(vfiles(&rtl.join("board")));
    files.extend(vfiles(&rtl.join("can")));
    files.push(manifest.join("rtl/xem3010_sim.v"));
    let board = |name: &str| {
        Model::new("xem3010_sim", name)
            .files(&files)
            .include_dir(&rtl)
            .include_dir(rtl.join("board"))
            .verilator_args(["-O3", "--x-assign", "fast", "--x-initial", "fast"])
            .verilator_args(["--no-timing", "-Wno-fatal", "-Wno-lint", "-Wno-style"])
            .clock("clk1_i")
            .reset_active_low("button_n_i")
            .period_ns(40)
            .stop_message_prefix("SCAN_ASSERT")
            .cpp_opt_level(1)
    };
    let v = Verilator::find().unwrap_or_else(|e| fail(&e.to_string()));
    let mut b = Build::new(v);
    b.model(board("xem3010").traced(env::var_os("CARGO_FEATURE_TRACE").is_some()));
    b.runtime_opt_level(1);
    b.compile("xem3010_verilated").unwrap_or_else(|e| fail(&e.to_string()));
}
