//! What the lockstep costs on the Verilated board: the same host round trip (a raster of TRACK|IMAGE lines
//! through `HostLink` over `BoardTransport<RtlBoard>`) with the core inside the board compared with its golden
//! model every clock and without, alternated, best of `REPS` each; prints ns per board clock and the ratio.
//!
//! `cargo run --release -p scan-host --example lockstep_cost [rows] [reps]` (defaults 40 rows of 64 pixels, A = 8,
//! 5 repetitions). Deterministic input (no seed: the ADC is a hash of the DAC position).

use std::time::{Duration, Instant};

use scan_host::{BoardTransport, HostLink, RtlBoard, ScanOptions};
use scan_iface::{AdcSource, BeamPlanner, HwTask, ScanTask};

struct PositionSource;

impl AdcSource for PositionSource {
    fn sample(&mut self, x: u16, y: u16) -> u16 {
        let h = (x as u32).wrapping_mul(2_654_435_761) ^ (y as u32).wrapping_mul(40_503);
        ((h >> 7) & 0x3fff) as u16
    }
}

fn raster(rows: u32) -> Vec<HwTask> {
    let mut p = BeamPlanner::new();
    (0..rows)
        .map(|r| {
            let y = 9000.0 - 23.0 * r as f64;
            let t = ScanTask::line((1500.0, y), (1852.0, y + 40.0), 64, 8, 30, 6000, r as u8, 3).unwrap();
            p.plan(&t).unwrap()
        })
        .collect()
}

/// One round trip; (board clocks, wall time, clocks compared).
fn run(rows: &[HwTask], lockstep: bool) -> (u64, Duration, Option<u64>) {
    let t0 = Instant::now();
    let mut l = HostLink::new(BoardTransport::new(RtlBoard::new().unwrap(), PositionSource, lockstep).unwrap());
    l.set_delay(2).unwrap();
    let lines = l.scan_lines(rows, &ScanOptions::default()).unwrap();
    assert!(lines.iter().all(|l| l.complete && l.missing == 0));
    let wall = t0.elapsed();
    (l.transport().cycles(), wall, l.transport().lockstep())
}

fn main() {
    let mut args = std::env::args().skip(1).map(|a| a.parse::<u32>().expect("rows and reps are integers"));
    let rows = raster(args.next().unwrap_or(40));
    let reps = args.next().unwrap_or(5).max(1);
    let (mut best_off, mut best_on) = (Duration::MAX, Duration::MAX);
    let (mut cyc_off, mut cyc_on, mut compared) = (0, 0, None);
    for _ in 0..reps {
        let (c, w, _) = run(&rows, false);
        (cyc_off, best_off) = (c, best_off.min(w));
        let (c, w, k) = run(&rows, true);
        (cyc_on, best_on, compared) = (c, best_on.min(w), k);
    }
    let ns = |w: Duration, c: u64| w.as_nanos() as f64 / c as f64;
    println!("rows {} x 64 px, A = 8, best of {reps}", rows.len());
    println!("lockstep off: {cyc_off} board clocks, {:.1} ns/clock", ns(best_off, cyc_off));
    println!(
        "lockstep on:  {cyc_on} board clocks ({} compared), {:.1} ns/clock",
        compared.unwrap(),
        ns(best_on, cyc_on)
    );
    println!("ratio on/off: {:.3}", ns(best_on, cyc_on) / ns(best_off, cyc_off));
}
