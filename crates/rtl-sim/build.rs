//! Verilates `rtl/*.v` (top `scan_core`) through `vl-bind` (crates/vl-bind): the port structs and the C++ shim
//! are generated from Verilator's model header, each model is one -O3 translation unit with its shim, and
//! everything goes into one static library.
//!
//! * Verilator: `VERILATOR_ROOT` (its `bin/verilator`) or `PATH`, >= 5.006; the version is read from the
//!   runtime's `verilated_config.h` (also for the PyPI wheel, whose `--version` has no number) and exported as
//!   `VL_BIND_VERILATOR_VERSION` (`rtl_sim::VERILATOR_VERSION`).
//! * The RTL directory is `<workspace>/rtl`, or `SCAN_RTL_DIR` if set (used to run the test-suite against a
//!   deliberately broken copy of the RTL). Every RTL file is a `rerun-if-changed` input.
//! * Models of the default build: `scan_core_fast` (no tracing code: the model of every run that writes no
//!   waveform, and of the plain C++ loop) and `scan_core_traced` (`--trace`, chosen when a waveform is asked
//!   for), both C++ -O3 with -fno-semantic-interposition.
//! * Features (all off by default, so that the normal build and every mutant rebuild pay for two models only):
//!   - `variants`: four more models, traced, each its own translation unit at -O1: `x_unique` (default depths,
//!     `--x-assign unique --x-initial unique`, for seeded random reset values), `depth_min` / `depth_max` (the
//!     three FIFO depths at 2 / 64, also X-unique) and `fault_credit` (X-unique, `+define+SCAN_FAULT_CREDIT`: one
//!     result credit too many, so that the RTL invariant check must fire);
//!   - `coverage`: the default model is ONE traced model with Verilator line and toggle coverage, C++ -O0
//!     (`make coverage-rtl`; toggle coverage makes ~5.5 MB of C++, many minutes at -O1);
//!   - `fst`: every traced model traces FST instead of VCD (Verilator generates one trace format per model).

use std::env;
use std::fmt::Write as _;
use std::fs;
use std::path::PathBuf;

use vl_bind::{Build, Model, TraceFormat, Verilator};

fn fail(msg: &str) -> ! {
    eprintln!("\nerror: {msg}\n");
    panic!("{msg}");
}

fn main() {
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").unwrap());
    let out = PathBuf::from(env::var("OUT_DIR").unwrap());
    let rtl = env::var("SCAN_RTL_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| manifest.join("../../rtl").canonicalize().expect("rtl/ directory"));
    println!("cargo:rerun-if-env-changed=SCAN_RTL_DIR");
    let variants = env::var_os("CARGO_FEATURE_VARIANTS").is_some();
    let coverage = env::var_os("CARGO_FEATURE_COVERAGE").is_some();
    let fst = env::var_os("CARGO_FEATURE_FST").is_some();

    let mut sources: Vec<PathBuf> = fs::read_dir(&rtl)
        .unwrap_or_else(|e| fail(&format!("cannot read RTL directory {}: {e}", rtl.display())))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "v"))
        .collect();
    sources.sort();
    if !sources.iter().any(|p| p.file_name().is_some_and(|n| n == "scan_core.v")) {
        fail(&format!("{} has no scan_core.v", rtl.display()));
    }
    let vlt = rtl.join("lint.vlt");
    if vlt.exists() {
        sources.insert(0, vlt);
    }

    let verilator = Verilator::find().unwrap_or_else(|e| fail(&e.to_string()));
    let core = |name: &str, x: &[&str]| {
        Model::new("scan_core", name)
            .files(&sources)
            .include_dir(&rtl)
            .verilator_args(["-O3"])
            .verilator_args(x.iter().copied())
            .verilator_args(["--no-timing", "-Wno-fatal", "-Wno-lint", "-Wno-style"])
            .clock("clk_i")
            .reset("rst_i")
            .strip_port_suffixes()
            .period_ns(40)
            .stop_message_prefix("SCAN_ASSERT")
            .checksum_ports(&["dac_x_o", "dac_y_o", "res_sw_o", "res_valid_o", "pix_value_o", "busy_o"])
    };
    let fast = ["--x-assign", "fast", "--x-initial", "fast"];
    let x_unique = ["--x-assign", "unique", "--x-initial", "unique"];
    // (model name, rtl_sim::Variant name, traced)
    let mut list: Vec<(&str, &str, bool)> = Vec::new();
    let mut b = Build::new(verilator);
    b.trace_format(if fst { TraceFormat::Fst } else { TraceFormat::Vcd });
    if coverage {
        b.model(core("scan_core_cov", &fast).traced(true).coverage(true).cpp_opt_level(0));
        b.runtime_opt_level(0);
        list.push(("scan_core_cov", "default", true));
    } else {
        b.model(core("scan_core_fast", &fast).cpp_opt_level(3));
        b.model(core("scan_core_traced", &fast).traced(true).cpp_opt_level(3));
        b.runtime_opt_level(3);
        list.push(("scan_core_fast", "default", false));
        list.push(("scan_core_traced", "default", true));
    }
    if variants {
        b.model(core("sc_x_unique", &x_unique).traced(true).cpp_opt_level(1));
        for (id, d) in [("sc_depth_min", 2), ("sc_depth_max", 64)] {
            let mut m = core(id, &x_unique).traced(true).cpp_opt_level(1);
            for p in ["TASK_DEPTH", "RES_DEPTH", "PIX_DEPTH"] {
                m = m.param(p, d);
            }
            b.model(m);
        }
        b.model(core("sc_fault_credit", &x_unique).define("SCAN_FAULT_CREDIT", None).traced(true).cpp_opt_level(1));
        list.push(("sc_x_unique", "x_unique", true));
        list.push(("sc_depth_min", "depth_min", true));
        list.push(("sc_depth_max", "depth_max", true));
        list.push(("sc_fault_credit", "fault_credit", true));
    }
    b.compile("scan_core_verilated").unwrap_or_else(|e| fail(&e.to_string()));

    // models.rs: the generated modules, their layout checks against scan-iface, the Kind enum (one per model)
    // and a macro that runs an expression with the module of a Kind in scope (direct calls, no vtable).
    let mut s = String::new();
    for (m, _, _) in &list {
        writeln!(
            s,
            "#[allow(dead_code, clippy::all)]\npub mod {m} {{\n    include!(concat!(env!(\"OUT_DIR\"), \"/{m}.rs\"));\n}}\n\
             {m}::assert_inputs_layout!(scan_iface::Inputs, {m}::Inputs);\n{m}::assert_outputs_layout!(scan_iface::Outputs, {m}::Outputs);\n"
        )
        .unwrap();
    }
    let camel = |m: &str| m.split('_').map(|w| w[..1].to_uppercase() + &w[1..]).collect::<String>();
    writeln!(
        s,
        "/// One Verilated model of this build.\n#[derive(Clone, Copy, Debug, PartialEq, Eq)]\npub enum Kind {{"
    )
    .unwrap();
    for (m, _, _) in &list {
        writeln!(s, "    {},", camel(m)).unwrap();
    }
    writeln!(
        s,
        "}}\n\n/// (kind, variant name, traced), in build order.\npub const MODELS: &[(Kind, &str, bool)] = &["
    )
    .unwrap();
    for (m, v, t) in &list {
        writeln!(s, "    (Kind::{}, {v:?}, {t}),", camel(m)).unwrap();
    }
    writeln!(
        s,
        "];\n\nmacro_rules! with_model {{\n    ($kind:expr, $m:ident => $body:expr) => {{\n        match $kind {{"
    )
    .unwrap();
    for (m, _, _) in &list {
        writeln!(s, "            $crate::models::Kind::{} => {{\n                use $crate::models::{m} as $m;\n                $body\n            }}", camel(m)).unwrap();
    }
    writeln!(s, "        }}\n    }};\n}}\npub(crate) use with_model;").unwrap();
    fs::write(out.join("models.rs"), s).unwrap();
}
