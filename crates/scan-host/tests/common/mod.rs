//! Shared test helpers: a memoryless ADC source and the core's golden model driven directly (no board, no
//! host path), the reference the board paths are compared with.
#![allow(dead_code)]

use std::time::Duration;

use scan_golden::Golden;
use scan_host::{BoardSim, BoardTransport, HostLink, ScanOptions};
use scan_iface::{AdcSource, BeamPlanner, HwTask, Inputs, Pixel, RefineConfig, ResultRecord, ScanCoreModel, ScanTask};
use scan_iface::{REG_DELAY, RFLAG_PIXDROP};

/// A code that depends on the DAC position alone (no lag, no noise, no state), so that pixel values and records
/// depend only on where the beam is when each sample is taken, not on when a task entered the core.
pub struct PositionSource;

impl AdcSource for PositionSource {
    fn sample(&mut self, x: u16, y: u16) -> u16 {
        let h = (x as u32).wrapping_mul(2_654_435_761) ^ (y as u32).wrapping_mul(40_503);
        ((h >> 7) & 0x3fff) as u16
    }
}

/// The golden core alone: DELAY = `delay`, the tasks fed as the task FIFO accepts them, results and pixels
/// popped every cycle, ADC from `src` on the core's own DAC outputs; runs until idle with everything popped.
pub fn direct(
    tasks: &[HwTask],
    delay: u32,
    src: &mut dyn AdcSource,
    max_cycles: u64,
) -> (Vec<ResultRecord>, Vec<Pixel>) {
    direct_with_regs(&[], tasks, delay, src, max_cycles)
}

/// [`direct`] with register writes `regs` (address, data) applied one per cycle after DELAY, before any task.
pub fn direct_with_regs(
    regs: &[(u8, u32)],
    tasks: &[HwTask],
    delay: u32,
    src: &mut dyn AdcSource,
    max_cycles: u64,
) -> (Vec<ResultRecord>, Vec<Pixel>) {
    let mut g = Golden::new();
    let mut o = g.step(&Inputs { rst: 1, ..Inputs::default() });
    o = g.step(&Inputs {
        reg_we: 1,
        reg_addr: REG_DELAY,
        reg_wdata: delay,
        adc: src.sample(o.dac_x, o.dac_y),
        ..Inputs::default()
    });
    assert_eq!(o.delay as u32, delay);
    for &(addr, data) in regs {
        let adc = src.sample(o.dac_x, o.dac_y);
        o = g.step(&Inputs { reg_we: 1, reg_addr: addr, reg_wdata: data, adc, ..Inputs::default() });
    }
    assert_eq!(o.cnt_cfgerr, 0, "a register write of the direct run was refused");
    let (mut res, mut pix) = (Vec::new(), Vec::new());
    let mut next = 0;
    for cyc in 0..max_cycles {
        let mut inp = Inputs { adc: src.sample(o.dac_x, o.dac_y), res_ready: 1, pix_ready: 1, ..Inputs::default() };
        if next < tasks.len() {
            inp = inp.with_task(&tasks[next]);
        }
        if let Some(r) = ResultRecord::from_outputs(&o) {
            res.push(r);
        }
        if let Some(p) = Pixel::from_outputs(&o) {
            pix.push(p);
        }
        if next < tasks.len() && o.task_ready != 0 {
            next += 1;
        }
        o = g.step(&inp);
        if next == tasks.len() && o.busy == 0 && o.res_valid == 0 && o.pix_valid == 0 && cyc > 8 {
            return (res, pix);
        }
    }
    panic!("the direct golden run did not finish in {max_cycles} cycles");
}

/// A refinement setup: K = 5 candidates, base pixel 0; f_j large and positive (30000 ..= 32767: F of a
/// 64-pixel line is beyond 2^32, so every word of the 40-bit field carries bits), g_j negative (-30000 ..= -1:
/// G < 0, the sign bits on the wire); entries from fixed integer sequences.
pub fn refine_config() -> RefineConfig {
    let t = (0..256i32)
        .map(|j| ((30000 + (j * 7919 + 13) % 2768) as i16, (-1 - (j * 104_729 + 7) % 30000) as i16))
        .collect();
    RefineConfig::new(5, 0, t).unwrap()
}

/// Issue 11/13: the refinement fields over the host protocol. The template is loaded through REG_WRITE packets
/// 0xE/0xF and the unit enabled (0xD) by [`HostLink::set_refine`]; then 4 TRACK|IMAGE lines with A = 8 >= K = 5
/// (refined) and one with A = 4 < K (not refined: the CoG only). The records decoded on the host must equal,
/// bit for bit, the records of the core's golden model driven directly with the same register writes and tasks;
/// the refined ones must carry non-trivial sums (so the check cannot pass on zeros).
pub fn refinement_round_trip<B: BoardSim>(board: B) {
    let cfg = refine_config();
    let mut p = BeamPlanner::new();
    let rows: Vec<HwTask> = (0..5u32)
        .map(|r| {
            let y = 5000.0 + 31.0 * r as f64;
            let avg = if r == 4 { 4 } else { 8 };
            let t =
                ScanTask::line((2500.0, y), (2500.0 + 4.5 * 64.0, y + 20.0), 64, avg, 25, 6000, r as u8, 3).unwrap();
            p.plan(&t).unwrap()
        })
        .collect();
    let (want_res, want_pix) = direct_with_regs(&cfg.writes(), &rows, 0, &mut PositionSource, 1_000_000);
    assert_eq!((want_res.len(), want_pix.len()), (5, 5 * 64));
    assert!(want_res[..4].iter().all(|r| r.refine.ok && r.refine.f != 0 && r.refine.g != 0 && r.refine.p > 0));
    assert!(want_res[..4].iter().all(|r| r.refine.g < 0 && r.refine.f >> 32 != 0), "G < 0, F beyond 32 bits");
    assert!(want_res.iter().any(|r| r.refine.k < 0), "a negative k* on the wire");
    assert_eq!(want_res[4].refine, Default::default(), "A = 4 < K = 5: not refined");
    let lockstep = board.core_ports().is_some();
    let mut l = HostLink::new(BoardTransport::new(board, PositionSource, lockstep).unwrap());
    l.set_delay(2).unwrap();
    l.set_refine(&cfg).unwrap();
    let lines = l.scan_lines(&rows, &ScanOptions::default()).unwrap();
    for (k, line) in lines.iter().enumerate() {
        assert!(line.complete && line.missing == 0, "row {k}: {} missing", line.missing);
        let want: Vec<u16> = want_pix.iter().filter(|p| p.id == k as u8).map(|p| p.value).collect();
        assert_eq!(line.values, want, "row {k}");
    }
    let got = l.read_results(5, Duration::from_millis(1)).unwrap();
    assert_eq!(got, want_res);
    assert!(got.iter().all(|r| r.flags & RFLAG_PIXDROP == 0));
    let s = l.status(Duration::from_millis(1)).unwrap();
    assert_eq!((s.cnt_cfgerr, s.busy), (0, false), "every REF_* write accepted");
}
