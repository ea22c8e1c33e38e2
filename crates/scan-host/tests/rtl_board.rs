//! Target of issue 13 part 4: the host protocol round trip through the Verilated board top (xem3010_top with
//! the FX2 slave-FIFO model) in lockstep (the core inside the board compared with its golden model every clock):
//! records and pixel lines bit-identical to the core's golden model driven directly with the same tasks, 0
//! mismatching cycles, and a lockstep check that does fail, at the cycle, on a tampered port; a corrupted byte
//! in the transport is caught; the board agrees with the golden board.
#![cfg(feature = "rtl")]

mod common;

use std::time::Duration;

use common::{direct, PositionSource};
use scan_host::{BoardSim, BoardTransport, Corrupt, GoldenBoard, HostError, HostLink, RtlBoard, ScanOptions};
use scan_iface::{BeamPlanner, HwTask, Inputs, Outputs, ScanTask};

/// The host link over the Verilated board in lockstep.
fn rtl() -> HostLink<BoardTransport<RtlBoard, PositionSource>> {
    HostLink::new(BoardTransport::new(RtlBoard::new().unwrap(), PositionSource, true).unwrap())
}

/// Rows of a raster, TRACK|IMAGE (ids 0, 1, ...), planned from the parked beam.
fn raster(rows: u32, n: u32, avg: u32) -> Vec<HwTask> {
    let mut p = BeamPlanner::new();
    (0..rows)
        .map(|r| {
            let y = 9000.0 - 23.0 * r as f64;
            let t =
                ScanTask::line((1500.0, y), (1500.0 + 5.5 * n as f64, y + 40.0), n, avg, 30, 6000, r as u8, 3).unwrap();
            p.plan(&t).unwrap()
        })
        .collect()
}

#[test]
fn round_trip_through_the_board_top_is_bit_identical_to_the_golden_core() {
    let rows = raster(8, 64, 8);
    let (want_res, want_pix) = direct(&rows, 0, &mut PositionSource, 1_000_000);
    assert_eq!((want_res.len(), want_pix.len()), (8, 8 * 64));
    let mut l = rtl();
    let s = l.status(Duration::from_millis(1)).unwrap();
    assert_eq!((s.seq, s.pin_latency, s.proto_version, s.bad_headers), (0, 2, 2, 0));
    l.set_delay(s.pin_latency as u32).unwrap();
    let lines = l.scan_lines(&rows, &ScanOptions::default()).unwrap();
    for (k, line) in lines.iter().enumerate() {
        assert!(line.complete && line.missing == 0, "row {k}: {} missing", line.missing);
        let want: Vec<u16> = want_pix.iter().filter(|p| p.id == k as u8).map(|p| p.value).collect();
        assert_eq!(line.values, want, "row {k}");
    }
    assert_eq!(l.read_results(8, Duration::from_millis(1)).unwrap(), want_res);
    let s = l.status(Duration::from_millis(1)).unwrap();
    assert_eq!(
        (s.seq, s.busy, s.delay, s.cnt_pixdrop, s.cnt_badtask, s.cnt_cfgerr, s.bad_headers),
        (1, false, 2, 0, 0, 0, 0)
    );
    // Every board clock of the run compared the board's core with the golden model, none differed (a
    // difference is an error of the transport and would have failed a call above).
    let t = l.transport();
    assert_eq!(t.lockstep(), Some(t.cycles()));
    assert!(t.cycles() > 8 * 64 * 8, "{}", t.cycles());
}

/// The RTL board with one of its core's ports as shown to the lockstep check tampered with on one clock.
struct Tamper {
    board: RtlBoard,
    clocks: u64,
    at: u64,
    what: fn(&mut Inputs, &mut Outputs),
}

impl BoardSim for Tamper {
    fn clock(&mut self, adc: u16) -> Result<(u16, u16), scan_host::TransportError> {
        self.clocks += 1;
        self.board.clock(adc)
    }
    fn ep2_write(&mut self, bytes: &[u8]) -> usize {
        self.board.ep2_write(bytes)
    }
    fn ep6_read(&mut self, buf: &mut [u8]) -> usize {
        self.board.ep6_read(buf)
    }
    fn core_ports(&self) -> Option<(Inputs, Outputs)> {
        let (mut i, mut o) = self.board.core_ports()?;
        if self.clocks == self.at {
            (self.what)(&mut i, &mut o);
        }
        Some((i, o))
    }
    fn name(&self) -> &'static str {
        "tampered xem3010_top"
    }
}

/// Run a 2-row raster in lockstep with `what` applied at board clock `at`; the error of the run.
fn tampered(at: u64, what: fn(&mut Inputs, &mut Outputs)) -> String {
    let b = Tamper { board: RtlBoard::new().unwrap(), clocks: 0, at, what };
    let mut l = HostLink::new(BoardTransport::new(b, PositionSource, true).unwrap());
    l.set_delay(2).unwrap();
    let r = l.scan_lines(&raster(2, 64, 8), &ScanOptions::default()).map(|_| ());
    let cycles = l.transport().cycles();
    match r {
        Err(e) => e.to_string(),
        Ok(()) => panic!("a tampered lockstep passed ({cycles} clocks)"),
    }
}

#[test]
fn the_lockstep_check_fails_at_the_tampered_cycle() {
    // An output bit of the core flipped on clock 900 (inside the first row): reported at that clock, that port.
    let e = tampered(900, |_, o| o.dac_x ^= 1);
    assert!(e.contains("after board clock 900: dac_x_o board"), "{e}");
    // The golden model fed a different ADC code on one clock of the first row's averaging: it integrates it, and
    // the difference shows on a later clock, in a pixel or record port.
    let e = tampered(900, |i, _| i.adc ^= 0x100);
    let at: u64 = e.split("after board clock ").nth(1).and_then(|r| r.split(':').next()).unwrap().parse().unwrap();
    assert!(at > 900, "{e}");
    assert!(e.contains("pix_value_o") || e.contains("res_sw_o") || e.contains("res_sv_o"), "{e}");
}

#[test]
fn a_corrupted_byte_in_the_transport_is_caught() {
    let rows = raster(2, 16, 8);
    let (_, want_pix) = direct(&rows, 0, &mut PositionSource, 1_000_000);
    let want: Vec<u16> = want_pix.iter().map(|p| p.value).collect();
    // After the 18-byte STATUS: the first row's pixels (6 bytes each); flip bit 3 of pixel 5's value low byte.
    let t = BoardTransport::new(RtlBoard::new().unwrap(), PositionSource, false).unwrap();
    let mut l = HostLink::new(Corrupt::new(t, vec![(18 + 5 * 6 + 4, 0x08)]));
    l.status(Duration::from_millis(1)).unwrap();
    l.set_delay(2).unwrap();
    let lines = l.scan_lines(&rows, &ScanOptions::default()).unwrap();
    assert_eq!(l.transport().pending_faults(), 0);
    let got: Vec<u16> = lines.iter().flat_map(|l| l.values.clone()).collect();
    let diff: Vec<usize> = (0..want.len()).filter(|&i| got[i] != want[i]).collect();
    assert_eq!(diff, vec![5]);
    // A corrupted header byte (the second pixel's type nibble: 0xA2 -> 0xA6) is a decode error at its offset.
    let t = BoardTransport::new(RtlBoard::new().unwrap(), PositionSource, false).unwrap();
    let mut l = HostLink::new(Corrupt::new(t, vec![(18 + 6 + 1, 0x04)]));
    l.status(Duration::from_millis(1)).unwrap();
    match l.scan_lines(&rows, &ScanOptions::default()) {
        Err(HostError::Decode(e)) => assert_eq!((e.offset, e.field), (24, "header type [11:8]"), "{e}"),
        other => panic!("{other:?}"),
    }
}

/// The Verilated board and the golden board (the README's host path in Rust) give the same packets for the
/// same host words, including a pixel stream too fast for the link (PIXDROP) and host garbage.
#[test]
fn board_top_and_golden_board_agree_packet_for_packet() {
    fn run<B: BoardSim>(b: B) -> (Vec<scan_host::PixelLine>, Vec<scan_iface::ResultRecord>, scan_host::Status) {
        let mut l = HostLink::new(BoardTransport::new(b, PositionSource, false).unwrap());
        scan_host::Transport::send(l.transport_mut(), &[0x34, 0x12]).unwrap(); // a bad header, counted
        l.set_delay(2).unwrap();
        let rows = raster(4, 48, 8);
        let lines = l.scan_lines(&rows, &ScanOptions::default()).unwrap();
        let res = l.read_results(4, Duration::from_millis(1)).unwrap();
        (lines, res, l.status(Duration::from_millis(1)).unwrap())
    }
    let (la, ra, sa) = run(RtlBoard::new().unwrap());
    let (lb, rb, sb) = run(GoldenBoard::new());
    assert_eq!(la, lb);
    assert_eq!(ra, rb);
    assert_eq!(sa, sb);
    assert_eq!(sa.bad_headers, 1);
}

#[test]
fn pixel_stream_beyond_the_link_rate_is_counted_not_lost_silently() {
    // A = 1: a pixel per cycle needs 3 words per cycle; the PHY moves one word every two cycles.
    let rows = raster(2, 200, 1);
    let mut l = rtl();
    l.set_delay(2).unwrap();
    let lines = l.scan_lines(&rows, &ScanOptions::default()).unwrap();
    let missing: usize = lines.iter().map(|l| l.missing).sum();
    assert!(missing > 200, "{missing}");
    let res = l.read_results(2, Duration::from_millis(1)).unwrap();
    assert!(res.iter().all(|r| r.flags & scan_iface::RFLAG_PIXDROP != 0));
    let s = l.status(Duration::from_millis(1)).unwrap();
    assert_eq!(s.cnt_pixdrop as usize, missing);
}

#[test]
fn refinement_fields_reach_the_host_bit_identical_to_the_golden_core() {
    // In lockstep: the core inside the board top is compared with its golden model on every clock as well.
    common::refinement_round_trip(RtlBoard::new().unwrap());
}

#[test]
fn a_corrupted_refinement_word_is_caught() {
    // One TRACK line refined; its RESULT follows the 18-byte STATUS (it is the only packet: TRACK only). Flip a
    // bit of p15 (F[15:0], byte 2 * 16 of the packet): only the check word can tell, and it does.
    let cfg = common::refine_config();
    let mut p = BeamPlanner::new();
    let t = ScanTask::line((2500.0, 5000.0), (2788.0, 5020.0), 64, 8, 25, 6000, 9, 1).unwrap();
    let row = p.plan(&t).unwrap();
    let t = BoardTransport::new(RtlBoard::new().unwrap(), PositionSource, false).unwrap();
    let mut l = HostLink::new(Corrupt::new(t, vec![(18 + 2 * 16, 0x04)]));
    l.status(Duration::from_millis(1)).unwrap();
    l.set_delay(2).unwrap();
    l.set_refine(&cfg).unwrap();
    l.submit_planned(&row).unwrap();
    match l.read_results(1, Duration::from_millis(1)) {
        Err(HostError::Decode(e)) => {
            assert_eq!((e.offset, e.field), (18 + 2 * 20, "RESULT p19 check word"), "{e}");
        }
        other => panic!("a corrupted refinement word was not caught: {other:?}"),
    }
    assert_eq!(l.transport().pending_faults(), 0, "the fault was applied");
}
