//! The timing diagrams of `rtl/SPEC.md` section 10, read from the document itself and checked cell by cell on
//! the RTL's ports (and the golden model's position register and transform set for the internal rows), with
//! the lockstep comparing RTL and golden model every cycle. A diagram edited in SPEC.md is re-checked here; a
//! row this test does not know fails it, so nothing drawn goes unchecked except the `state` row (the engine
//! state is not observable; the `position` row next to it pins it down).

mod common;

use common::{raw_task, Tb};
use scan_iface::*;
use scan_testbench::source::FnSource;

const SPEC: &str = include_str!("../../rtl/SPEC.md");
/// Width of the label column and of each cell in the diagrams.
const LABEL: usize = 12;
const CELL: usize = 5;

/// One diagram: its rows as (label, cells), one cell per edge 0, 1, ...; an empty cell makes no claim.
struct Diagram {
    n: usize,
    rows: Vec<(String, Vec<String>)>,
}

impl Diagram {
    fn read(n: u32) -> Diagram {
        let sec = &SPEC[SPEC.find("## 10. Timing diagrams").unwrap()..SPEC.find("## 11.").unwrap()];
        let title = format!("**Diagram {n}.");
        let body = &sec[sec.find(&title).unwrap_or_else(|| panic!("SPEC section 10 has no {title}"))..];
        let open = body.find("```\n").unwrap() + 4;
        let close = open + body[open..].find("```").unwrap();
        let mut rows = Vec::new();
        let mut ncols = 0;
        for line in body[open..close].lines() {
            let label = line[..LABEL.min(line.len())].trim().to_string();
            let mut cells = Vec::new();
            let mut k = 0;
            while LABEL + CELL * k < line.len() {
                let a = LABEL + CELL * k;
                let cell = &line[a..(a + CELL).min(line.len())];
                assert!(line.as_bytes()[a - 1] == b' ', "diagram {n}, row `{label}`: cell {k} is not aligned");
                cells.push(cell.trim().to_string());
                k += 1;
            }
            if label == "edge" {
                for (k, c) in cells.iter().enumerate() {
                    assert_eq!(c, &k.to_string(), "diagram {n}: edge row");
                }
                ncols = cells.len();
            }
            rows.push((label, cells));
        }
        assert!(ncols > 0, "diagram {n}: no edge row");
        for (label, cells) in &rows {
            assert!(cells.len() <= ncols, "diagram {n}, row `{label}`: more cells than edges");
        }
        Diagram { n: n as usize, rows }
    }

    fn row(&self, label: &str) -> Option<&[String]> {
        self.rows.iter().find(|(l, _)| l == label).map(|(_, c)| c.as_slice())
    }

    /// Non-empty cells of a row as (edge, text).
    fn cells(&self, label: &str) -> Vec<(u64, &str)> {
        self.row(label)
            .map(|c| c.iter().enumerate().filter(|(_, s)| !s.is_empty()).map(|(e, s)| (e as u64, s.as_str())).collect())
            .unwrap_or_default()
    }
}

/// A value unique to each edge, so that which ADC code a pixel took is visible in its value.
fn by_edge(e: u64) -> u16 {
    (100 + (e * 37) % 9000) as u16
}

/// A testbench run of one diagram: the outputs and the golden model's position and transform set per edge.
struct Run {
    tb: Tb,
    /// The pop edge (edge 0 of the diagram).
    j: u64,
    /// Integer part of the held x position and whether the transform set is the identity, after each edge.
    held: Vec<(u16, bool)>,
}

impl Run {
    fn new(name: &str, tasks: &[HwTask], setup: &[(u8, u32)], commit_at: Option<u64>, delay: u32) -> Run {
        let mut tb = Tb::new(name, FnSource::new(by_edge));
        let mut held = vec![(0, true)];
        let step = |tb: &mut Tb, held: &mut Vec<(u16, bool)>| {
            tb.step();
            let g = &tb.c.ls.reference;
            held.push(((g.position().0.to_bits() >> 14) as u16, g.xf_active() == scan_golden::XfSet::IDENTITY));
        };
        if delay != 0 {
            tb.reg(REG_DELAY, delay);
            step(&mut tb, &mut held);
        }
        for &(a, d) in setup {
            tb.reg(a, d);
            step(&mut tb, &mut held);
        }
        step(&mut tb, &mut held);
        for t in tasks {
            tb.task(*t);
        }
        while tb.c.drv.log.tasks.is_empty() {
            step(&mut tb, &mut held);
        }
        let j = tb.accepted(0) + 1;
        if let Some(c) = commit_at {
            tb.c.drv.push_reg(scan_testbench::driver::RegWrite { at_cycle: j + c, addr: REG_XF_COMMIT, data: 1 });
        }
        for _ in 0..60 {
            step(&mut tb, &mut held);
        }
        Run { tb, j, held }
    }

    fn out(&self, e: u64) -> &Outputs {
        self.tb.out(self.j + e)
    }
}

/// Check the rows of diagram `d` that `run` can be checked against; `sym` maps a position symbol to its x code,
/// `suffix` selects the variant rows (`"dac B"` etc.).
fn check(d: &Diagram, run: &Run, sym: &dyn Fn(&str) -> u16, suffix: &str, avg: u32) {
    let n = d.n;
    let label = |l: &str| if suffix.is_empty() { l.to_string() } else { format!("{l} {suffix}") };
    for (e, c) in d.cells(&label("dac")) {
        assert_eq!(run.out(e).dac_x, sym(c), "diagram {n}, {}, edge {e}: `{c}`", label("dac"));
    }
    for (e, c) in d.cells(&label("position")) {
        assert_eq!(run.held[(run.j + e) as usize].0, sym(c), "diagram {n}, {}, edge {e}: `{c}`", label("position"));
    }
    for (row, get) in [
        ("res_valid", (|o: &Outputs| o.res_valid as u64) as fn(&Outputs) -> u64),
        ("busy", |o| o.busy as u64),
        ("pix_valid", |o| o.pix_valid as u64),
        ("pix_index", |o| o.pix_index as u64),
    ] {
        for (e, c) in d.cells(row) {
            assert_eq!(get(run.out(e)), c.parse::<u64>().unwrap(), "diagram {n}, {row}, edge {e}");
        }
    }
    for (e, c) in d.cells("active set") {
        let identity = match c {
            "old" => true,
            "new" => false,
            _ => panic!("diagram {n}: active set `{c}`"),
        };
        assert_eq!(run.held[(run.j + e) as usize].1, identity, "diagram {n}, active set, edge {e}");
    }
    // adc used: sample k pairs with the code captured at that edge; pixel i is the floored mean of its A codes.
    let used = d.cells("adc used");
    if !used.is_empty() {
        let mut codes = vec![0u64; used.len()];
        for &(e, c) in &used {
            let k: usize = c.strip_prefix('a').unwrap().parse().unwrap();
            codes[k] = by_edge(run.j + e) as u64;
        }
        let p: Vec<u64> = codes.chunks(1 << avg).map(|c| c.iter().sum::<u64>() >> avg).collect();
        // The record (threshold 0): sv = sum p_i, sw = sum i p_i, pmin / pmax; at the first res_valid.
        let first = (0..60).find(|&e| run.out(e).res_valid == 1).expect("a record");
        let r = ResultRecord::from_outputs(run.out(first)).unwrap();
        assert_eq!(r.sv as u64, p.iter().sum::<u64>(), "diagram {n}: sv from the adc used row");
        assert_eq!(r.sw, p.iter().enumerate().map(|(i, v)| i as u64 * v).sum::<u64>(), "diagram {n}: sw");
        assert_eq!((r.pmin as u64, r.pmax as u64), (*p.iter().min().unwrap(), *p.iter().max().unwrap()));
        // pixel done: pixel i complete at f; the record is pushed at f(last)+4; an IMAGE pixel at f+1.
        let done = d.cells("pixel done");
        assert_eq!(done.len(), p.len(), "diagram {n}: one pixel done cell per pixel");
        let f_last = done.last().unwrap().0;
        assert_eq!(first, f_last + 4, "diagram {n}: record at f+4");
        for (i, &(f, c)) in done.iter().enumerate() {
            assert_eq!(c, format!("p{i}"), "diagram {n}: pixel done order");
            if d.row("pix_valid").is_some() {
                let o = run.out(f + 1);
                assert_eq!((o.pix_valid, o.pix_index as usize, o.pix_value as u64), (1, i, p[i]), "pixel {i} at f+1");
            }
        }
    }
    for (l, _) in &d.rows {
        let known = ["edge", "state", "reg write", "adc used", "pixel done", "active set"];
        let checked = ["dac", "position", "res_valid", "busy", "pix_valid", "pix_index"];
        assert!(
            known.contains(&l.as_str()) || checked.iter().any(|c| l == c || l.starts_with(&format!("{c} "))),
            "diagram {n}: row `{l}` is not checked by this test"
        );
    }
}

fn task(x: f64, dx: f64, n: u16, avg: u8, settle: u16, mode: u8) -> HwTask {
    HwTask { mode, ..raw_task(x, 300.0, dx, 0.0, n, avg, settle, 0) }
}

#[test]
fn diagram_1_jump_settle_stepping_final_step() {
    let d = Diagram::read(1);
    let mut run = Run::new("spec_diagram_1", &[task(1000.0, 2.0, 3, 0, 2, MODE_TRACK)], &[], None, 0);
    let sym = |c: &str| match c {
        "R" => 0,
        "S" => 1000,
        "E" => 1006,
        s => 1000 + 2 * s[1..].parse::<u16>().unwrap(),
    };
    check(&d, &run, &sym, "", 0);
    run.tb.assert_lockstep();
}

#[test]
fn diagram_2_delayed_sampling_and_result() {
    let d = Diagram::read(2);
    let mut run = Run::new("spec_diagram_2", &[task(2000.0, 3.0, 2, 0, 0, MODE_TRACK)], &[], None, 2);
    assert_eq!(run.out(0).delay, 2);
    let sym = |c: &str| match c {
        "R" => 0,
        "E" => 2006,
        s => 2000 + 3 * s[1..].parse::<u16>().unwrap(),
    };
    check(&d, &run, &sym, "", 0);
    run.tb.assert_lockstep();
}

#[test]
fn diagram_3_averaging_and_pixel_stream() {
    let d = Diagram::read(3);
    let mut run = Run::new("spec_diagram_3", &[task(500.0, 1.0, 2, 1, 0, MODE_TRACK | MODE_IMAGE)], &[], None, 0);
    let sym = |c: &str| match c {
        "R" => 0,
        "E" => 504,
        s => 500 + s[1..].parse::<u16>().unwrap(),
    };
    check(&d, &run, &sym, "", 1);
    run.tb.assert_lockstep();
}

#[test]
fn diagram_4_back_to_back_tasks() {
    let d = Diagram::read(4);
    let a = task(100.0, 1.0, 3, 0, 0, MODE_TRACK);
    // B: non-continue, settle 1, N = 2, from 900 by 4.
    let b = task(900.0, 4.0, 2, 0, 1, MODE_TRACK);
    let mut run = Run::new("spec_diagram_4b", &[a, b], &[], None, 0);
    let sym_b = |c: &str| match c {
        "R" => 0,
        "B:S" => 900,
        "B:E" => 908,
        s if s.starts_with("A:s") => 100 + s[3..].parse::<u16>().unwrap(),
        s if s.starts_with("B:s") => 900 + 4 * s[3..].parse::<u16>().unwrap(),
        s => panic!("`{s}`"),
    };
    check(&d, &run, &sym_b, "B", 0);
    run.tb.assert_lockstep();
    // C: continue, N = 2, by 5 from A's final step 103 (its start and settle are ignored).
    let c = HwTask { cont: true, settle: 7, ..task(5000.0, 5.0, 2, 0, 0, MODE_TRACK) };
    let mut run = Run::new("spec_diagram_4c", &[a, c], &[], None, 0);
    let sym_c = |s: &str| match s {
        "R" => 0,
        "C:E" => 113,
        s if s.starts_with("A:s") => 100 + s[3..].parse::<u16>().unwrap(),
        s if s.starts_with("C:s") => 103 + 5 * s[3..].parse::<u16>().unwrap(),
        s => panic!("`{s}`"),
    };
    check(&d, &run, &sym_c, "C", 0);
    run.tb.assert_lockstep();
}

#[test]
fn diagram_5_transform_commit_while_scanning() {
    let d = Diagram::read(5);
    let commit: Vec<u64> = d.cells("reg write").iter().map(|&(e, c)| (c == "C").then_some(e).unwrap()).collect();
    assert_eq!(commit.len(), 1);
    // The new set: identity matrix, offset x +100 (shadow write long before the commit).
    let mut run =
        Run::new("spec_diagram_5", &[task(1000.0, 2.0, 8, 0, 0, MODE_TRACK)], &[(REG_XF_OX, 100)], Some(commit[0]), 0);
    let position = |c: &str| match c {
        "R" => 0,
        "E" => 1016,
        s => 1000 + 2 * s[1..].trim_end_matches('\'').parse::<u16>().unwrap(),
    };
    // On the DAC: sk is the old (identity) code, sk' the new one (+100). The held positions are untransformed.
    let dac = |c: &str| position(c) + if c.ends_with('\'') { 100 } else { 0 };
    let pos_only = Diagram { n: d.n, rows: d.rows.iter().filter(|(l, _)| l != "dac").cloned().collect() };
    check(&pos_only, &run, &position, "", 0);
    let dac_only =
        Diagram { n: d.n, rows: d.rows.iter().filter(|(l, _)| l == "dac" || l == "edge").cloned().collect() };
    check(&dac_only, &run, &dac, "", 0);
    run.tb.assert_lockstep();
}
