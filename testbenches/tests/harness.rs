//! The lockstep checker itself must be able to fail: a reference model that differs from the device in one
//! port at one cycle is caught, reported with cycle, port, both values, seed and replay command, and a VCD
//! window is written.

use scan_golden::Golden;
use scan_iface::{Inputs, Outputs, ScanCoreModel};
use scan_testbench::source::SyntheticSource;
use scan_testbench::stimulus::StreamConfig;
use scan_testbench::{drive_random, Cosim, RunInfo};

/// The golden model with one deliberate bug: from cycle `at` on, `res_sv` is off by one whenever a result is
/// valid.
struct Broken {
    g: Golden,
    cycle: u64,
    at: u64,
}

impl ScanCoreModel for Broken {
    fn step(&mut self, i: &Inputs) -> Outputs {
        let mut o = self.g.step(i);
        if self.cycle >= self.at && o.res_valid != 0 {
            o.res_sv ^= 1;
        }
        self.cycle += 1;
        o
    }
    fn outputs(&self) -> Outputs {
        self.g.outputs()
    }
}

#[test]
fn a_divergence_is_reported_with_everything_needed_to_debug_it() {
    let info = RunInfo { name: "harness_selftest".into(), seed: 77, replay: "replay-command-here".into() };
    let dir = std::env::temp_dir().join("scan-harness-selftest");
    let _ = std::fs::remove_dir_all(&dir);
    let mut c =
        Cosim::new(Golden::new(), Broken { g: Golden::new(), cycle: 0, at: 5000 }, SyntheticSource::new(77, 2), info);
    c.ls.set_vcd_dir(Some(dir.clone()));
    drive_random(&mut c, StreamConfig::default(), 77, 20_000);
    let r = c.finish();
    assert!(!r.passed());
    let first = r.first().unwrap();
    assert_eq!(first.port, "res_sv_o");
    assert!(first.cycle >= 5000);
    assert_eq!(first.dut ^ first.reference, 1);
    let text = r.to_string();
    for needle in ["first divergence: cycle", "res_sv_o", "seed: 77", "replay: replay-command-here", ".vcd"] {
        assert!(text.contains(needle), "report lacks `{needle}`:\n{text}");
    }
    let vcd = r.vcd.clone().unwrap().unwrap();
    let body = std::fs::read_to_string(&vcd).unwrap();
    assert!(body.contains("$var wire 32") && body.contains("res_sv_o") && body.contains("golden"), "VCD lacks signals");
    // The window must be parseable by the vcd crate and hold cycles on both sides of the divergence.
    let mut parser = vcd::Parser::new(std::io::BufReader::new(std::fs::File::open(&vcd).unwrap()));
    let header = parser.parse_header().unwrap();
    assert!(header.find_var(&["lockstep", "rtl", "res_sv_o"]).is_some());
    let stamps: Vec<u64> = parser
        .filter_map(|cmd| match cmd.unwrap() {
            vcd::Command::Timestamp(t) => Some(t),
            _ => None,
        })
        .collect();
    assert!(*stamps.first().unwrap() < 2 * first.cycle && *stamps.last().unwrap() > 2 * first.cycle);
}

#[test]
fn identical_models_pass() {
    let info = RunInfo { name: "harness_identical".into(), seed: 5, replay: String::new() };
    let mut c = Cosim::new(Golden::new(), Golden::new(), SyntheticSource::new(5, 1), info);
    drive_random(&mut c, StreamConfig::default(), 5, 50_000);
    let r = c.finish();
    assert!(r.passed(), "{r}");
    assert!(r.vcd.is_none());
}
