//! The lockstep checker itself must be able to fail: a reference model that differs from the device in one
//! port at one cycle is caught, reported with cycle, port, both values, seed and replay command, and a VCD
//! window is written.

use std::collections::BTreeMap;

use scan_golden::Golden;
use scan_iface::{Inputs, Outputs, ScanCoreModel, OUTPUT_PORTS};
use scan_testbench::lockstep::window::{write_capped, LATER_WINDOWS, MAX_SNAPS, VCD_MAX_BYTES, WINDOW};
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
    // 40 ns per cycle under a 1 ns timescale: the edge of cycle c is at 40c + 20.
    assert!(body.contains("$timescale 1 ns $end"), "timescale");
    assert!(*stamps.first().unwrap() < 40 * first.cycle && *stamps.last().unwrap() > 40 * first.cycle + 20);
    assert!(stamps.contains(&(40 * first.cycle + 20)));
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

/// The golden model with bit 0 of `dac_x_o` flipped at the cycles `flip` selects (cycle 0 is the reset edge
/// that `Cosim::new` applies).
struct FlipDac {
    g: Golden,
    cycle: u64,
    flip: fn(u64) -> bool,
}

impl ScanCoreModel for FlipDac {
    fn step(&mut self, i: &Inputs) -> Outputs {
        let mut o = self.g.step(i);
        if (self.flip)(self.cycle) {
            o.dac_x ^= 1;
        }
        self.cycle += 1;
        o
    }
    fn outputs(&self) -> Outputs {
        self.g.outputs()
    }
}

fn flip_cosim(name: &str, flip: fn(u64) -> bool) -> (Cosim<SyntheticSource, Golden, FlipDac>, std::path::PathBuf) {
    let info = RunInfo { name: name.into(), seed: 9, replay: String::new() };
    let dir = std::env::temp_dir().join(format!("scan-harness-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut c =
        Cosim::new(Golden::new(), FlipDac { g: Golden::new(), cycle: 0, flip }, SyntheticSource::new(9, 1), info);
    c.ls.set_vcd_dir(Some(dir.clone()));
    (c, dir)
}

/// Per cycle written in the VCD: (timestamp of its edge, `lockstep.mismatch`, `lockstep.window`,
/// `rtl.dac_x_o`, `golden.dac_x_o`), read back with the vcd crate (values carried over between changes).
type CycleValues = BTreeMap<u64, (u64, u64, u64, u64, u64)>;

fn read_cycles(path: &std::path::Path) -> (vcd::Header, CycleValues) {
    let mut p = vcd::Parser::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let h = p.parse_header().unwrap();
    let id = |path: &[&str]| h.find_var(path).unwrap_or_else(|| panic!("no {path:?}")).code;
    let (cyc, mism, win) = (id(&["lockstep", "cycle"]), id(&["lockstep", "mismatch"]), id(&["lockstep", "window"]));
    let (rtl, gold) = (id(&["lockstep", "rtl", "dac_x_o"]), id(&["lockstep", "golden", "dac_x_o"]));
    let val = |v: &vcd::Vector| v.iter().fold(0u64, |a, b| a << 1 | (b == vcd::Value::V1) as u64);
    let mut cur: BTreeMap<vcd::IdCode, u64> = BTreeMap::new();
    let mut t = 0;
    let mut out = BTreeMap::new();
    let snapshot = |t: u64, cur: &BTreeMap<vcd::IdCode, u64>, out: &mut BTreeMap<u64, _>| {
        if let Some(c) = cur.get(&cyc) {
            if t == 40 * c + 20 {
                out.insert(*c, (t, cur[&mism], cur[&win], cur[&rtl], cur[&gold]));
            }
        }
    };
    for cmd in p {
        match cmd.unwrap() {
            vcd::Command::Timestamp(n) => {
                snapshot(t, &cur, &mut out);
                t = n;
            }
            vcd::Command::ChangeVector(i, v) => {
                cur.insert(i, val(&v));
            }
            vcd::Command::ChangeScalar(i, v) => {
                cur.insert(i, (v == vcd::Value::V1) as u64);
            }
            _ => {}
        }
    }
    snapshot(t, &cur, &mut out);
    (h, out)
}

/// Mismatches at 5000 and 5030 (both in the first window), 9000 (second window), 9100 (third, whose history
/// starts after the second window's end), 20000 (fourth) and 30000, 30001 (no window left: not captured).
fn sporadic(c: u64) -> bool {
    [5000, 5030, 9000, 9100, 20000, 30000, 30001].contains(&c)
}

#[test]
fn the_waveform_holds_the_windows_around_the_mismatches() {
    let (mut c, dir) = flip_cosim("harness_windows", sporadic);
    drive_random(&mut c, StreamConfig::default(), 9, 40_000);
    let w = c.ls.windows();
    let ranges: Vec<(u64, u64)> =
        w.windows().iter().map(|s| (s.first().unwrap().cycle, s.last().unwrap().cycle)).collect();
    // Each window: up to 64 cycles before its mismatch (not reaching into the previous window), 64 after.
    let w64 = WINDOW as u64;
    assert_eq!(
        ranges,
        [(5000 - w64, 5000 + w64), (9000 - w64, 9000 + w64), (9000 + w64 + 1, 9100 + w64), (20000 - w64, 20000 + w64)]
    );
    for s in w.windows() {
        assert!(s.windows(2).all(|p| p[1].cycle == p[0].cycle + 1), "a window is contiguous");
        for x in s {
            assert_eq!(x.dut != x.reference, sporadic(x.cycle), "cycle {}", x.cycle);
        }
    }
    assert_eq!(w.uncaptured(), 2);
    let r = c.finish();
    assert_eq!((r.mismatching_cycles, r.uncaptured_mismatches, r.windows), (7, 2, 1 + LATER_WINDOWS));
    assert_eq!(r.first().unwrap().cycle, 5000);
    assert!(r.to_string().contains("mismatching cycles not captured in any waveform window: 2"), "{r}");

    // The VCD holds exactly those cycles, at 40 ns per cycle, with the mismatch marker and both values.
    let wave = r.wave.clone().unwrap();
    assert_eq!((wave.windows, wave.truncated_cycles), (4, 0));
    let (header, cycles) = read_cycles(&wave.vcd);
    let expect: Vec<u64> = ranges.iter().flat_map(|&(a, b)| a..=b).collect();
    assert_eq!(cycles.keys().copied().collect::<Vec<_>>(), expect);
    assert_eq!(wave.cycles, expect.len());
    for (&cy, &(_, m, win, rtl, gold)) in &cycles {
        assert_eq!(m == 1, sporadic(cy), "mismatch marker at cycle {cy}");
        assert_eq!(rtl ^ gold, sporadic(cy) as u64, "dac_x_o at cycle {cy}");
        assert_eq!(win as usize, ranges.iter().position(|&(a, b)| (a..=b).contains(&cy)).unwrap());
    }
    assert_eq!(cycles[&4936].0, 40 * 4936 + 20);

    // The GTKWave save file names only signals of the VCD, and puts each golden.X right after its rtl.X,
    // the mismatching port (dac_x_o) first and highlighted.
    let gtkw = std::fs::read_to_string(&wave.gtkw).unwrap();
    assert!(gtkw.contains(&format!("[dumpfile] \"{}\"", wave.vcd.display())));
    let sigs: Vec<&str> = gtkw.lines().filter(|l| l.starts_with("lockstep.")).collect();
    for s in &sigs {
        let name = s.split('[').next().unwrap();
        let path: Vec<&str> = name.split('.').collect();
        let var = header.find_var(&path).unwrap_or_else(|| panic!("{s} is not in the VCD"));
        let range = if var.size > 1 { format!("[{}:0]", var.size - 1) } else { String::new() };
        assert_eq!(*s, format!("{name}{range}"));
    }
    for p in OUTPUT_PORTS {
        let i = sigs.iter().position(|s| s.split('[').next() == Some(&format!("lockstep.rtl.{}", p.name))).unwrap();
        assert_eq!(sigs[i + 1].split('[').next().unwrap(), format!("lockstep.golden.{}", p.name));
    }
    let pairs: Vec<&str> = sigs.iter().copied().filter(|s| s.starts_with("lockstep.rtl.")).collect();
    assert_eq!(pairs[0], "lockstep.rtl.dac_x_o[13:0]");
    let lines: Vec<&str> = gtkw.lines().collect();
    let i = lines.iter().position(|l| *l == "lockstep.rtl.dac_x_o[13:0]").unwrap();
    assert_eq!(lines[i - 1], "@23", "the mismatching pair is highlighted");

    // The size cap: with a 40 kB cap the writer stops before the cycle that could cross it and says how many
    // window cycles it left out.
    let capped = dir.join("capped.vcd");
    let s = write_capped(&capped, c.ls.windows().windows(), &["dac_x_o"], 40_000).unwrap();
    let bytes = std::fs::metadata(&capped).unwrap().len();
    assert!(bytes <= 40_000 && bytes == s.bytes, "{bytes}");
    assert!(s.truncated_cycles > 0 && s.cycles + s.truncated_cycles == expect.len(), "{s:?}");
    assert_eq!(read_cycles(&capped).1.keys().copied().collect::<Vec<_>>(), expect[..s.cycles]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run that diverges on every cycle from cycle 1000 on, 10 M cycles long: the waveform stays a few windows,
/// its memory stays bounded all along, and the file is small.
#[test]
fn a_long_divergence_keeps_the_waveform_bounded() {
    let (mut c, dir) = flip_cosim("harness_long_divergence", |c| c >= 1000);
    let cycles = 10_000_000u64;
    let mut max_held = 0;
    for _ in 0..100 {
        drive_random(&mut c, StreamConfig::default(), 9, cycles / 100);
        max_held = max_held.max(c.ls.windows().held());
    }
    assert!(max_held <= MAX_SNAPS, "held {max_held} > {MAX_SNAPS}");
    let snaps = c.ls.windows().snaps();
    // First window 936..=1064, then three windows of 65 mismatching cycles each (no clean history between).
    assert_eq!(snaps, 129 + 3 * 65);
    let r = c.finish();
    assert_eq!(r.mismatching_cycles, c.ls.cycles() - 1000);
    assert_eq!(r.uncaptured_mismatches, r.mismatching_cycles - (65 + 3 * 65));
    let wave = r.wave.clone().unwrap();
    let bytes = std::fs::metadata(&wave.vcd).unwrap().len();
    assert_eq!(bytes, wave.bytes);
    // Far under the 10 MB the issue allows, and under the cap (which is itself below 10 MB).
    const _: () = assert!(VCD_MAX_BYTES < 10_000_000);
    assert!(bytes <= VCD_MAX_BYTES, "VCD of {bytes} bytes");
    assert_eq!((wave.cycles, wave.truncated_cycles), (snaps, 0));
    assert!(r.to_string().contains(&format!("not captured in any waveform window: {}", r.uncaptured_mismatches)));
    eprintln!("10 M-cycle divergence: {} snapshots held, VCD {bytes} bytes", snaps);
    let _ = std::fs::remove_dir_all(&dir);
}
