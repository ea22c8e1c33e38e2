//! The generator's checks on small Verilog fixtures (tests/fixtures/*.v), with the installed Verilator: every
//! bad input is an error naming the file, port or setting, raised before any C++ is compiled; and the choice of
//! the one-eval edge (vl_bind::edge), which must refuse every design it cannot prove safe.

use std::path::PathBuf;

use vl_bind::{Build, EdgeEval, Error, Model, TraceFormat, Verilator};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

/// A build with its own output directory (tests run in parallel).
fn build(tag: &str) -> (Build, PathBuf) {
    static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let k = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let v = Verilator::find().expect("Verilator for the tests");
    let mut b = Build::new(v);
    let dir = std::env::temp_dir().join(format!("vl-bind-test-{}-{tag}-{k}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    b.out_dir(&dir);
    (b, dir)
}

fn verilate(top: &str, m: Model) -> Result<vl_bind::Verilated, Error> {
    let (b, dir) = build(top);
    let r = b.verilate(&m);
    let _ = std::fs::remove_dir_all(dir);
    r
}

fn model(top: &str) -> Model {
    Model::new(top, top).file(fixture(&format!("{top}.v")))
}

#[test]
fn ports_are_classified_and_laid_out_by_size() {
    let v = verilate("good", model("good").strip_port_suffixes()).unwrap();
    assert_eq!((v.clock.as_str(), v.reset.as_str(), v.reset_active_low), ("clk", "rst_n", true));
    let src = v.rust_source(TraceFormat::Vcd);
    let fields = |s: &str| -> Vec<String> {
        let body = &src[src.find(&format!("pub struct {s} {{")).unwrap()..];
        let body = &body[..body.find("\n}").unwrap()];
        body.lines()
            .skip(1)
            .filter_map(|l| l.trim().strip_prefix("pub "))
            .map(|l| l.trim_end_matches(',').to_string())
            .collect()
    };
    // Inputs: no clock; 4-byte, 2-byte, then 1-byte fields, each group in declaration order; 4 + 2 + 3 = 9
    // bytes, padded to 12.
    assert_eq!(fields("Inputs"), ["x: u32", "b: u16", "rst_n: u8", "a: u8", "bus: u8", "_pad: [u8; 3]"]);
    // Outputs: 48 bits in a u64, then 14 bits in u16, then the 1-bit output and the inout: 12 bytes, padded to 16.
    assert_eq!(fields("Outputs"), ["acc: u64", "d: u16", "v: u8", "bus: u8", "_pad: [u8; 4]"]);
    assert!(src.contains("pub const RESET_ACTIVE_LOW: bool = true;"));
    assert!(src.contains(&format!("pub const VERILATOR_VERSION: &str = \"{}\";", v.version)));
}

#[test]
fn a_top_without_clock_or_reset_is_an_error() {
    let e = verilate("no_clock", model("no_clock")).unwrap_err().to_string();
    assert!(e.contains("top `no_clock`") && e.contains("no clock input"), "{e}");
    let e = verilate("no_reset", model("no_reset")).unwrap_err().to_string();
    assert!(e.contains("top `no_reset`") && e.contains("no reset input"), "{e}");
    let e = verilate("two_clocks", model("two_clocks")).unwrap_err().to_string();
    assert!(e.contains("clk_a, clk_b") && e.contains("Model::clock"), "{e}");
    assert!(verilate("two_clocks", model("two_clocks").clock("clk_a")).is_ok());
    let e = verilate("no_reset", model("no_reset").reset("rst")).unwrap_err().to_string();
    assert!(e.contains("`rst` is not a port of `no_reset`") && e.contains("inputs: clk, a"), "{e}");
    let e = verilate("good", model("good").clock("a_i")).unwrap_err().to_string();
    assert!(e.contains("`a_i` must be a 1-bit input"), "{e}");
}

#[test]
fn unsupported_port_types_are_named() {
    let e = verilate("unpacked", model("unpacked")).unwrap_err();
    assert!(matches!(&e, Error::UnsupportedPort { port, .. } if port == "arr"), "{e}");
    assert!(e.to_string().contains("unpacked array"), "{e}");
    let e = verilate("wide", model("wide")).unwrap_err();
    assert!(matches!(&e, Error::UnsupportedPort { port, .. } if port == "w"), "{e}");
    assert!(e.to_string().contains("70 bits"), "{e}");
}

#[test]
fn missing_files_and_bad_settings_are_named() {
    let e = verilate("good", model("good").file("/nonexistent/rtl/core.v")).unwrap_err().to_string();
    assert!(e.contains("source file `/nonexistent/rtl/core.v` does not exist"), "{e}");
    let e = verilate("good", model("good").include_dir("/nonexistent/inc")).unwrap_err().to_string();
    assert!(e.contains("include directory `/nonexistent/inc`"), "{e}");
    let e = verilate("good", model("good").period_ns(7)).unwrap_err().to_string();
    assert!(e.contains("period_ns") && e.contains("even"), "{e}");
    let e = verilate("good", Model::new("good", "bad-name").file(fixture("good.v"))).unwrap_err().to_string();
    assert!(e.contains("`bad-name` is not a C identifier"), "{e}");
    let e = verilate("good", model("good").checksum_ports(&["nope"])).unwrap_err().to_string();
    assert!(e.contains("checksum_ports") && e.contains("`nope`"), "{e}");
    // A syntax error is Verilator's own message, under the model's name.
    let e = verilate("good", Model::new("absent_top", "absent_top").file(fixture("good.v"))).unwrap_err().to_string();
    assert!(e.contains("Verilator failed on model `absent_top`"), "{e}");
}

#[test]
fn one_eval_edge_only_for_a_design_triggered_by_the_rising_clock_alone() {
    let edge = |top: &str, m: Model| verilate(top, m).unwrap().edge;
    // Rising-edge processes and combinational logic of inputs only: one eval.
    let e = edge("good", model("good"));
    assert!(matches!(&e, EdgeEval::One { prev } if prev.contains("clk")), "{e:?}");
    assert_eq!(e.evals(), 1);
    // The unused second clock input is data the design never reads.
    assert_eq!(edge("two_clocks", model("two_clocks").clock("clk_a")).evals(), 1);
    // Generated module constants say which.
    let src = verilate("good", model("good")).unwrap().rust_source(TraceFormat::Vcd);
    assert!(src.contains("pub const EDGE_EVALS: u32 = 1;"), "{src}");
    // A falling-edge process, an asynchronous reset, the clock read as data: two evals, with the reason.
    let e = edge("both_edges", model("both_edges"));
    assert!(matches!(&e, EdgeEval::Two { why } if why.contains("@(negedge clk)")), "{e:?}");
    let e = edge("async_reset", model("async_reset").reset("rst"));
    assert!(matches!(&e, EdgeEval::Two { why } if why.contains("rst")), "{e:?}");
    let e = edge("clock_data", model("clock_data"));
    assert!(matches!(&e, EdgeEval::Two { why } if why.contains("reads the clock `clk` as data")), "{e:?}");
    // Traced models dump both half cycles; the builder can refuse the one-eval edge.
    let e = edge("good", model("good").traced(true));
    assert!(matches!(&e, EdgeEval::Two { why } if why.contains("traced")), "{e:?}");
    let e = edge("good", model("good").one_eval_edge(false));
    assert!(matches!(&e, EdgeEval::Two { why } if why.contains("one_eval_edge(false)")), "{e:?}");
    let src = verilate("good", model("good").one_eval_edge(false)).unwrap().rust_source(TraceFormat::Vcd);
    assert!(src.contains("pub const EDGE_EVALS: u32 = 2;"), "{src}");
}
