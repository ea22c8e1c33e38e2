//! The host library over the golden board (the core's golden model behind the README's host path): tasks,
//! register writes and status requests in, records and pixel lines out, compared with the golden core driven
//! directly; corrupted bytes in the transport are caught.

mod common;

use std::time::Duration;

use common::{direct, PositionSource};
use scan_host::{BoardTransport, Corrupt, GoldenBoard, HostError, HostLink, ScanOptions, Transport, Wait};
use scan_iface::{BeamPlanner, HwTask, ScanTask, MODE_IMAGE, MODE_TRACK};

type Link = HostLink<BoardTransport<GoldenBoard, PositionSource>>;

fn link() -> Link {
    HostLink::new(BoardTransport::new(GoldenBoard::new(), PositionSource, true).unwrap())
}

/// Rows of a small raster, TRACK|IMAGE, planned from the parked beam (ids 0, 1, ...).
fn raster(rows: u32, n: u32, avg: u32) -> Vec<HwTask> {
    let mut p = BeamPlanner::new();
    (0..rows)
        .map(|r| {
            let y = 3000.0 + 17.0 * r as f64;
            let t = ScanTask::line((2000.0, y), (2000.0 + 3.0 * n as f64, y), n, avg, 20, 5000, r as u8, 3).unwrap();
            p.plan(&t).unwrap()
        })
        .collect()
}

#[test]
fn status_reports_delay_pin_latency_and_sequence() {
    let mut l = link();
    let s0 = l.status(Duration::from_micros(50)).unwrap();
    assert_eq!((s0.seq, s0.busy, s0.delay, s0.pin_latency, s0.proto_version), (0, false, 0, 2, 2));
    l.set_delay(37).unwrap();
    let s1 = l.status(Duration::from_micros(50)).unwrap();
    assert_eq!((s1.seq, s1.delay, s1.cnt_cfgerr), (1, 37, 0));
    // DELAY = 64 is refused by the host library before the wire ...
    assert!(matches!(l.set_delay(64), Err(HostError::Setting { field: "delay", .. })));
    // ... and a raw write of it is refused by the core (CFGERR).
    l.write_reg(0, 64).unwrap();
    let s2 = l.status(Duration::from_micros(50)).unwrap();
    assert_eq!((s2.seq, s2.delay, s2.cnt_cfgerr), (2, 37, 1));
}

#[test]
fn records_and_pixel_lines_equal_the_direct_golden_core() {
    // A = 8: the pixel stream (3 words per pixel) stays inside the host path's rate (README "Throughput").
    let rows = raster(6, 40, 8);
    let (want_res, want_pix) = direct(&rows, 0, &mut PositionSource, 1_000_000);
    assert_eq!(want_res.len(), 6);
    assert_eq!(want_pix.len(), 6 * 40);
    let mut l = link();
    // The board's pins add 2 cycles to the loop: D = 0 + 2.
    l.set_delay(2).unwrap();
    let lines = l.scan_lines(&rows, &ScanOptions::default()).unwrap();
    for (k, line) in lines.iter().enumerate() {
        assert!(line.complete && line.missing == 0, "row {k}: {line:?}");
        let want: Vec<u16> = want_pix.iter().filter(|p| p.id == k as u8).map(|p| p.value).collect();
        assert_eq!(line.values, want, "row {k}");
    }
    let got = l.read_results(6, Duration::from_millis(1)).unwrap();
    assert_eq!(got, want_res);
    assert!(l.transport().lockstep().unwrap() > 1000);
}

#[test]
fn a_pixel_stream_faster_than_the_link_drops_counted_pixels() {
    // A = 1: a pixel per cycle, three words each: the core's pixel FIFO overflows by its rule (PIXDROP).
    let rows = raster(3, 60, 1);
    let mut l = link();
    l.set_delay(2).unwrap();
    let lines = l.scan_lines(&rows, &ScanOptions::default()).unwrap();
    let missing: usize = lines.iter().map(|l| l.missing).sum();
    assert!(missing > 0);
    let res = l.read_results(3, Duration::from_millis(1)).unwrap();
    assert!(res.iter().all(|r| r.flags & scan_iface::RFLAG_PIXDROP != 0));
    let s = l.status(Duration::from_micros(100)).unwrap();
    assert_eq!(s.cnt_pixdrop as usize, missing);
    assert_ne!(s.err & scan_iface::ERR_PIXDROP, 0);
}

#[test]
fn wrong_delay_changes_the_image() {
    // The comparison above can fail: D = 0 on the board pairs each pixel with the wrong samples.
    let rows = raster(2, 40, 2);
    let (_, want_pix) = direct(&rows, 0, &mut PositionSource, 1_000_000);
    let mut l = link();
    let lines = l.scan_lines(&rows, &ScanOptions::default()).unwrap();
    let got: Vec<u16> = lines.iter().flat_map(|l| l.values.clone()).collect();
    let want: Vec<u16> = want_pix.iter().map(|p| p.value).collect();
    assert_ne!(got, want);
}

#[test]
fn validated_submit_plans_continue_tasks_and_refuses_a_path_off_the_dac() {
    let mut l = link();
    let a = ScanTask::line((100.0, 100.0), (200.0, 100.0), 10, 1, 0, 0, 1, MODE_TRACK).unwrap();
    let hw = l.submit(&a).unwrap();
    assert_eq!(hw.id, 1);
    let off = ScanTask::new(scan_iface::TaskSpec {
        start: scan_iface::Start::Continue,
        dx: scan_iface::Incr::from_num(-50),
        dy: scan_iface::Incr::ZERO,
        n: 10,
        avg: 1,
        thresh: 0,
        id: 2,
        mode: MODE_TRACK,
    })
    .unwrap();
    // From x = 200 going -50 per sample for 10 samples leaves the DAC range: refused, nothing sent.
    assert!(matches!(l.submit(&off), Err(HostError::Task(_))));
    assert_eq!(l.read_results(1, Duration::from_millis(1)).unwrap()[0].id, 1);
    let s = l.status(Duration::from_micros(100)).unwrap();
    assert_eq!((s.cnt_badtask, s.bad_headers), (0, 0));
}

#[test]
fn bad_raw_tasks_never_reach_the_wire() {
    let mut l = link();
    let good = raster(1, 4, 1)[0];
    for (t, field) in [
        (HwTask { n: 0, ..good }, "n"),
        (HwTask { avg: 15, ..good }, "avg"),
        (HwTask { thresh: 16384, ..good }, "thresh"),
        (HwTask { mode: 0, ..good }, "mode"),
        (HwTask { x: 1 << 28, ..good }, "x"),
    ] {
        match l.submit_planned(&t) {
            Err(HostError::Encode(e)) => assert_eq!(e.field, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    assert_eq!(l.transport().pending_out(), 0);
}

#[test]
fn host_garbage_is_counted_by_the_board() {
    let mut l = link();
    l.transport_mut().send(&[0x34, 0x12, 0xff, 0xaf]).unwrap(); // 0x1234 (bad sync), 0xAFFF (bad opcode)
    let s = l.status(Duration::from_micros(50)).unwrap();
    assert_eq!(s.bad_headers, 2);
}

fn corrupt_link(faults: Vec<(u64, u8)>) -> HostLink<Corrupt<BoardTransport<GoldenBoard, PositionSource>>> {
    let t = BoardTransport::new(GoldenBoard::new(), PositionSource, true).unwrap();
    HostLink::new(Corrupt::new(t, faults))
}

#[test]
fn a_corrupted_pixel_value_byte_changes_the_image() {
    let rows = raster(2, 10, 1);
    let (_, want_pix) = direct(&rows, 0, &mut PositionSource, 100_000);
    let want: Vec<u16> = want_pix.iter().map(|p| p.value).collect();
    // EP6 stream: STATUS (18 bytes) answered first, then the rows' packets. Packets of TRACK|IMAGE rows are
    // PIXELs (6 bytes) and one RESULT (22 bytes) per row; flip bit 0 of the 3rd pixel's value low byte.
    let mut l = corrupt_link(vec![(18 + 2 * 6 + 4, 0x01)]);
    l.set_delay(2).unwrap();
    l.status(Duration::from_micros(50)).unwrap();
    let lines = l.scan_lines(&rows, &ScanOptions::default()).unwrap();
    assert_eq!(l.transport().pending_faults(), 0);
    let got: Vec<u16> = lines.iter().flat_map(|l| l.values.clone()).collect();
    let diff: Vec<usize> = (0..want.len()).filter(|&i| got[i] != want[i]).collect();
    assert_eq!(diff, vec![2], "exactly the corrupted pixel differs");
    assert_eq!(got[2] ^ want[2], 1);
}

#[test]
fn a_corrupted_header_byte_is_a_decode_error_at_its_offset() {
    let rows = raster(1, 10, 1);
    // The high byte of the first pixel's header (stream offset 18 + 1): 0xA2 -> 0x52, a bad sync nibble.
    let mut l = corrupt_link(vec![(19, 0xf0)]);
    l.status(Duration::from_micros(50)).unwrap();
    match l.scan_lines(&rows, &ScanOptions::default()) {
        Err(HostError::Decode(e)) => {
            assert_eq!(e.offset, 18);
            assert_eq!(e.field, "header sync nibble [15:12]");
            assert_eq!(e.value >> 12, 0x5);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn poll_without_time_does_not_advance_the_board() {
    let mut l = link();
    l.request_status().unwrap();
    let t = l.transport().now();
    assert_eq!(l.poll(Wait::Poll).unwrap(), 0);
    assert_eq!(l.transport().now(), t);
    // The reply (9 words) arrives within a few microseconds of board time.
    let mut packets = 0;
    while packets == 0 && l.transport().now() < t + Duration::from_micros(20) {
        packets += l.poll(Wait::Timeout(Duration::from_micros(1))).unwrap();
    }
    assert_eq!(packets, 1);
    assert_eq!(l.take_status().map(|s| s.seq), Some(0));
    let _ = MODE_IMAGE;
}

#[test]
fn refinement_fields_reach_the_host_bit_identical_to_the_golden_core() {
    common::refinement_round_trip(GoldenBoard::new());
}
