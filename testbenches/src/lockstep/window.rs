//! The mismatch waveform: a bounded set of cycle windows around mismatches, written as a VCD (inputs, both
//! models' outputs) with a GTKWave save file that puts each `rtl.X` next to its `golden.X`.
//!
//! Bounds, whatever the run length:
//! * the first window holds up to [`WINDOW`] clean cycles before the first mismatch, the mismatch and the
//!   [`WINDOW`] cycles after it (mismatching or not);
//! * a mismatch after a window has closed opens the next window, at most [`LATER_WINDOWS`] of them, each with up
//!   to [`WINDOW`] cycles before it (never reaching back into the previous window) and [`WINDOW`] after it;
//! * after that no cycle is kept: later mismatching cycles are only counted ([`Windows::uncaptured`]);
//! * the VCD stops at [`VCD_MAX_BYTES`] (the cycles left out are counted in [`WaveSummary::truncated_cycles`]).
//!
//! So memory is at most `(1 + LATER_WINDOWS) * (2 * WINDOW + 1)` snapshots plus a `WINDOW`-deep history ring.
//!
//! Time base: one cycle is 40 ns (25 MHz) under `$timescale 1 ns`. The inputs of edge c are applied at
//! 40c ns with `clk` low, `clk` rises at 40c + 20 ns and the outputs after edge c change there.

use std::io::Write;
use std::path::{Path, PathBuf};

use scan_iface::{Inputs, Outputs, INPUT_PORTS, OUTPUT_PORTS};

/// Cycles kept either side of a mismatch that opens a window.
pub const WINDOW: usize = 64;
/// Windows opened by mismatches after the first window has closed.
pub const LATER_WINDOWS: usize = 3;
/// Largest number of snapshots ever held: every window at its largest.
pub const MAX_SNAPS: usize = (1 + LATER_WINDOWS) * (2 * WINDOW + 1);
/// Size cap of the mismatch VCD in bytes; the writer stops before a cycle that could exceed it.
pub const VCD_MAX_BYTES: u64 = 4 << 20;
/// Nanoseconds per clock cycle (25 MHz) in the waveform.
pub const CYCLE_NS: u64 = 40;

/// The inputs of one edge and both models' outputs after it.
#[derive(Clone, Copy, Debug)]
pub struct Snap {
    pub cycle: u64,
    pub inputs: Inputs,
    pub dut: Outputs,
    pub reference: Outputs,
}

/// The windows of one run (see the module documentation for the bounds).
#[derive(Debug)]
pub struct Windows {
    /// Clean cycles since the last window closed, at most [`WINDOW`]: inputs and the (equal) outputs, once; a
    /// fixed ring (one slot write per clean cycle, no allocation, no per-cycle length bookkeeping of a deque).
    history: Box<[(u64, Inputs, Outputs); WINDOW]>,
    /// Next slot of `history` to write.
    head: usize,
    /// Entries of `history` in use (the newest `held` ones before `head`).
    held: usize,
    windows: Vec<Vec<Snap>>,
    /// Last cycle of the open window, if one is open.
    open_until: Option<u64>,
    uncaptured: u64,
}

impl Default for Windows {
    fn default() -> Self {
        Windows::new()
    }
}

impl Windows {
    pub fn new() -> Windows {
        Windows {
            history: Box::new([(0, Inputs::default(), Outputs::default()); WINDOW]),
            head: 0,
            held: 0,
            windows: Vec::with_capacity(1 + LATER_WINDOWS),
            open_until: None,
            uncaptured: 0,
        }
    }

    /// A cycle at which both models agree.
    #[inline]
    pub fn clean(&mut self, cycle: u64, inputs: &Inputs, o: &Outputs) {
        if self.open_until.is_some() {
            self.push(Snap { cycle, inputs: *inputs, dut: *o, reference: *o });
        } else if self.windows.len() <= LATER_WINDOWS {
            self.history[self.head] = (cycle, *inputs, *o);
            self.head = (self.head + 1) % WINDOW;
            self.held = (self.held + 1).min(WINDOW);
        }
    }

    /// Consecutive clean cycles from `first`: the same as [`Windows::clean`] for each of them in turn, but with
    /// no window open only the last [`WINDOW`] of them are written into the ring (the earlier ones would be
    /// overwritten by them), so a long clean run costs a copy of at most [`WINDOW`] entries.
    pub fn clean_run(&mut self, first: u64, inputs: &[Inputs], outs: &[Outputs]) {
        debug_assert_eq!(inputs.len(), outs.len());
        let mut k = 0;
        while k < inputs.len() && self.open_until.is_some() {
            self.clean(first + k as u64, &inputs[k], &outs[k]);
            k += 1;
        }
        if self.windows.len() > LATER_WINDOWS || k == inputs.len() {
            return;
        }
        // Skipped entries are the ones the last WINDOW writes overwrite: the ring as after writing them all.
        let skip = (inputs.len() - k).saturating_sub(WINDOW);
        self.head = (self.head + skip) % WINDOW;
        self.held = (self.held + skip).min(WINDOW);
        for j in k + skip..inputs.len() {
            self.clean(first + j as u64, &inputs[j], &outs[j]);
        }
    }

    /// A cycle at which the models disagree.
    #[cold]
    pub fn mismatch(&mut self, cycle: u64, inputs: &Inputs, d: &Outputs, r: &Outputs) {
        let snap = Snap { cycle, inputs: *inputs, dut: *d, reference: *r };
        if self.open_until.is_some() {
            self.push(snap);
        } else if self.windows.len() <= LATER_WINDOWS {
            let mut w = Vec::with_capacity(2 * WINDOW + 1);
            let first = (self.head + WINDOW - self.held) % WINDOW;
            w.extend((0..self.held).map(|k| {
                let (cycle, inputs, o) = self.history[(first + k) % WINDOW];
                Snap { cycle, inputs, dut: o, reference: o }
            }));
            self.held = 0;
            self.windows.push(w);
            self.open_until = Some(cycle + WINDOW as u64);
            self.push(snap);
        } else {
            self.uncaptured += 1;
        }
    }

    /// Append to the open window; close it after its last cycle.
    fn push(&mut self, s: Snap) {
        let w = self.windows.last_mut().expect("a window is open");
        w.push(s);
        if Some(s.cycle) == self.open_until {
            self.open_until = None;
        }
    }

    /// The windows so far, in cycle order (the last one may still be open).
    pub fn windows(&self) -> &[Vec<Snap>] {
        &self.windows
    }

    /// Snapshots held (at most [`MAX_SNAPS`]).
    pub fn snaps(&self) -> usize {
        self.windows.iter().map(Vec::len).sum()
    }

    /// Snapshots plus history entries held: everything this struct keeps per cycle.
    pub fn held(&self) -> usize {
        self.snaps() + self.held
    }

    /// Mismatching cycles that fell in no window.
    pub fn uncaptured(&self) -> u64 {
        self.uncaptured
    }

    /// The snapshot of the first mismatching cycle.
    pub fn first_mismatch(&self) -> Option<&Snap> {
        self.windows.first()?.iter().find(|s| s.dut != s.reference)
    }
}

/// What [`write`] put on disk.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WaveSummary {
    pub vcd: PathBuf,
    /// The GTKWave save file next to it.
    pub gtkw: PathBuf,
    pub windows: usize,
    /// Cycles written to the VCD.
    pub cycles: usize,
    /// Cycles of the windows left out because of [`VCD_MAX_BYTES`].
    pub truncated_cycles: usize,
    /// Size of the VCD in bytes.
    pub bytes: u64,
}

/// A writer that counts the bytes that went through it.
struct Counting<W: Write> {
    inner: W,
    bytes: u64,
}

impl<W: Write> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// The hierarchical VCD scope names: `lockstep.inputs.*`, `lockstep.rtl.*` (device), `lockstep.golden.*`
/// (reference).
pub const TOP: &str = "lockstep";
pub const SCOPE_INPUTS: &str = "inputs";
pub const SCOPE_DUT: &str = "rtl";
pub const SCOPE_REF: &str = "golden";

fn range(width: u32) -> Option<vcd::ReferenceIndex> {
    (width > 1).then_some(vcd::ReferenceIndex::Range(width as i32 - 1, 0))
}

/// The most bytes one cycle can add to the VCD: two timestamps, the clock twice, and every variable once
/// (`b<bits> <id>\n`, ids at most 3 characters for our < 8000 variables), plus the window marker.
fn max_cycle_bytes(vars: usize, bits: u64) -> u64 {
    2 * 22 + 2 * 5 + bits + vars as u64 * 6 + 8
}

/// Write the windows to `vcd_path` (and the GTKWave save file with extension `.gtkw` next to it). Value changes
/// only: a variable is written when it differs from the previous cycle written, and in full at each window's
/// first cycle. `mismatch_ports` (port names) are put first and highlighted in the save file.
pub fn write(vcd_path: &Path, windows: &[Vec<Snap>], mismatch_ports: &[&str]) -> std::io::Result<WaveSummary> {
    write_capped(vcd_path, windows, mismatch_ports, VCD_MAX_BYTES)
}

/// [`write`] with a size cap of `max_bytes` instead of [`VCD_MAX_BYTES`] (the file never exceeds it, provided
/// the header fits).
pub fn write_capped(
    vcd_path: &Path,
    windows: &[Vec<Snap>],
    mismatch_ports: &[&str],
    max_bytes: u64,
) -> std::io::Result<WaveSummary> {
    use vcd::{TimescaleUnit, Value, VarType};
    if let Some(d) = vcd_path.parent() {
        std::fs::create_dir_all(d)?;
    }
    let file = std::io::BufWriter::new(std::fs::File::create(vcd_path)?);
    let mut w = vcd::Writer::new(Counting { inner: file, bytes: 0 });
    w.timescale(1, TimescaleUnit::NS)?;
    w.add_module(TOP)?;
    let clk = w.add_wire(1, "clk")?;
    let cyc = w.add_var(VarType::Wire, 64, "cycle", range(64))?;
    let mism = w.add_wire(1, "mismatch")?;
    let win = w.add_var(VarType::Wire, 8, "window", range(8))?;
    w.add_module(SCOPE_INPUTS)?;
    let ins: Vec<_> =
        INPUT_PORTS.iter().map(|(n, wd, _)| w.add_var(VarType::Wire, *wd, n, range(*wd))).collect::<Result<_, _>>()?;
    w.upscope()?;
    let mut outs = [Vec::new(), Vec::new()];
    for (scope, ids) in [SCOPE_DUT, SCOPE_REF].into_iter().zip(&mut outs) {
        w.add_module(scope)?;
        for p in OUTPUT_PORTS {
            ids.push(w.add_var(VarType::Wire, p.width, p.name, range(p.width))?);
        }
        w.upscope()?;
    }
    w.upscope()?;
    w.enddefinitions()?;

    let bits =
        |v: u64, width: u32| (0..width).rev().map(move |b| if (v >> b) & 1 == 1 { Value::V1 } else { Value::V0 });
    let vars = INPUT_PORTS.len() + 2 * OUTPUT_PORTS.len() + 4;
    let all_bits = INPUT_PORTS.iter().map(|p| p.1 as u64).sum::<u64>()
        + 2 * OUTPUT_PORTS.iter().map(|p| p.width as u64).sum::<u64>()
        + 64
        + 8
        + 2;
    let per_cycle = max_cycle_bytes(vars, all_bits);
    let total: usize = windows.iter().map(Vec::len).sum();
    let mut written = 0usize;
    'windows: for (k, snaps) in windows.iter().enumerate() {
        let mut prev: Option<&Snap> = None;
        for s in snaps {
            if w.writer().bytes + per_cycle > max_bytes {
                break 'windows;
            }
            let t = CYCLE_NS * s.cycle;
            w.timestamp(t)?;
            w.change_scalar(clk, Value::V0)?;
            if prev.is_none() {
                w.change_vector(win, bits(k as u64, 8))?;
            }
            for ((_, wd, get), id) in INPUT_PORTS.iter().zip(&ins) {
                let v = get(&s.inputs);
                if prev.is_none_or(|p| get(&p.inputs) != v) {
                    w.change_vector(*id, bits(v, *wd))?;
                }
            }
            w.timestamp(t + CYCLE_NS / 2)?;
            w.change_scalar(clk, Value::V1)?;
            w.change_vector(cyc, bits(s.cycle, 64))?;
            let m = s.dut != s.reference;
            if prev.is_none_or(|p| (p.dut != p.reference) != m) {
                w.change_scalar(mism, if m { Value::V1 } else { Value::V0 })?;
            }
            for (p, (a, b)) in OUTPUT_PORTS.iter().zip(outs[0].iter().zip(&outs[1])) {
                for (id, o, po) in [(a, &s.dut, prev.map(|x| &x.dut)), (b, &s.reference, prev.map(|x| &x.reference))] {
                    let v = (p.get)(o);
                    if po.is_none_or(|po| (p.get)(po) != v) {
                        w.change_vector(*id, bits(v, p.width))?;
                    }
                }
            }
            prev = Some(s);
            written += 1;
        }
    }
    w.flush()?;
    let bytes = w.writer().bytes;
    drop(w);

    let gtkw = vcd_path.with_extension("gtkw");
    std::fs::write(&gtkw, gtkw_text(vcd_path, windows, mismatch_ports))?;
    Ok(WaveSummary {
        vcd: vcd_path.to_path_buf(),
        gtkw,
        windows: windows.len(),
        cycles: written,
        truncated_cycles: total - written,
        bytes,
    })
}

/// The GTKWave name of a variable: scopes joined by dots, and `[msb:0]` for a vector (as the VCD declares it).
fn gtkw_name(scope: &[&str], name: &str, width: u32) -> String {
    let mut s = scope.join(".");
    s.push('.');
    s.push_str(name);
    if width > 1 {
        s.push_str(&format!("[{}:0]", width - 1));
    }
    s
}

/// The GTKWave save file: the clock, cycle, mismatch and window markers, then for every output port its
/// `rtl` (device) and `golden` (reference) signal adjacent (mismatching ports first, highlighted), then the
/// inputs. Flags: `@28` binary, `@22` hexadecimal, `@23` hexadecimal highlighted, `@24` decimal.
pub fn gtkw_text(vcd_path: &Path, windows: &[Vec<Snap>], mismatch_ports: &[&str]) -> String {
    use std::fmt::Write as _;
    let mut t = String::new();
    let _ = writeln!(t, "[*] lockstep mismatch window: each rtl.X (device) above its golden.X (reference)");
    let _ = writeln!(t, "[dumpfile] \"{}\"", vcd_path.display());
    let start = windows.first().and_then(|w| w.first()).map_or(0, |s| s.cycle * CYCLE_NS);
    let _ = writeln!(t, "[timestart] {start}");
    let _ = writeln!(t, "[size] 1600 1000");
    let _ = writeln!(t, "[treeopen] {TOP}.");
    let _ = writeln!(t, "@28");
    for n in ["clk", "mismatch"] {
        let _ = writeln!(t, "{TOP}.{n}");
    }
    let _ = writeln!(t, "@24");
    let _ = writeln!(t, "{}", gtkw_name(&[TOP], "cycle", 64));
    let _ = writeln!(t, "{}", gtkw_name(&[TOP], "window", 8));
    let mut ports: Vec<_> = OUTPUT_PORTS.iter().filter(|p| mismatch_ports.contains(&p.name)).collect();
    ports.extend(OUTPUT_PORTS.iter().filter(|p| !mismatch_ports.contains(&p.name)));
    let mut flag = "";
    for p in ports {
        let f = match (p.width, mismatch_ports.contains(&p.name)) {
            (1, false) => "@28",
            (1, true) => "@29",
            (_, false) => "@22",
            (_, true) => "@23",
        };
        if f != flag {
            let _ = writeln!(t, "{f}");
            flag = f;
        }
        for scope in [SCOPE_DUT, SCOPE_REF] {
            let _ = writeln!(t, "{}", gtkw_name(&[TOP, scope], p.name, p.width));
        }
    }
    let _ = writeln!(t, "@200");
    let _ = writeln!(t, "-inputs");
    flag = "@200";
    for (n, wd, _) in INPUT_PORTS {
        let f = if *wd == 1 { "@28" } else { "@22" };
        if f != flag {
            let _ = writeln!(t, "{f}");
            flag = f;
        }
        let _ = writeln!(t, "{}", gtkw_name(&[TOP, SCOPE_INPUTS], n, *wd));
    }
    t
}
