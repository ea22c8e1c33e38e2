//! Host protocol tests of the Verilated XEM3010 board top, in Rust beside the Icarus testbench
//! (testbenches/verilog/board/tb_xem3010.v): packets in over the FX2 slave-FIFO model, RESULT and PIXEL packets
//! out, checked against the golden model of the core (scan-golden) run on the same tasks with the same analog
//! chain; the FX2 model counts every bus protocol violation, and each test requires none.

use std::collections::VecDeque;

use board_proto::{self as proto, Packet, Status};
use board_sim::Board;
use scan_golden::Golden;
use scan_iface::{HwTask, Inputs, Pixel, ResultRecord, ScanCoreModel, MODE_IMAGE, MODE_TRACK, REG_DELAY};

/// The analog chain: ADC code as a function of the DAC codes (a ramp-like image with structure in y).
fn adc_of(x: u16, y: u16) -> u16 {
    (x.wrapping_mul(5) ^ (y >> 1)) & 0x3FFF
}

/// The board adds PIN_LATENCY = 2 edges to the core's DAC -> ADC loop: the core's adc_i at edge m is the analog
/// chain's answer to the core's DAC output after edge m - 3 (after m - 1 without the pin registers).
const LOOP_LAG: usize = 3;
/// Beam delay D = PIN_LATENCY with no analog lag of its own: every sample belongs to its pixel's position, so
/// the results do not depend on the gaps between lines (which differ between the board and the golden run).
const DELAY: u32 = 2;

fn line(id: u8, x: u32, dx: i32, n: u16, avg: u8, mode: u8) -> HwTask {
    HwTask {
        x: x << 14,
        y: (200 + id as u32 * 3) << 14,
        dx: (dx as i64 & 0x0FFF_FFFF) as u32,
        dy: 0,
        n,
        avg,
        settle: 8,
        thresh: 4000,
        id,
        mode,
        cont: false,
    }
}

/// The golden model of the core on `tasks` (after a DELAY write), with the board's analog loop lag; results and
/// pixels in output order.
fn golden(tasks: &[HwTask], cycles: u64) -> (Vec<ResultRecord>, Vec<Pixel>) {
    let mut g = Golden::new();
    let mut dac: VecDeque<(u16, u16)> = std::iter::repeat_n((0, 0), LOOP_LAG).collect();
    let mut pending: VecDeque<HwTask> = tasks.iter().copied().collect();
    let (mut res, mut pix) = (Vec::new(), Vec::new());
    let mut prev = g.outputs();
    for e in 0..cycles {
        let (x, y) = dac[0];
        let mut i = Inputs { adc: adc_of(x, y), res_ready: 1, pix_ready: 1, ..Inputs::default() };
        let mut offered = false;
        match e {
            0..=1 => i.rst = 1,
            2 => {
                i.reg_we = 1;
                i.reg_addr = REG_DELAY;
                i.reg_wdata = DELAY;
            }
            _ => {
                if let Some(t) = pending.front() {
                    i = i.with_task(t);
                    offered = true;
                }
            }
        }
        let accepted = offered && prev.task_ready != 0;
        prev = g.step(&i);
        if accepted {
            pending.pop_front();
        }
        dac.pop_front();
        dac.push_back((prev.dac_x, prev.dac_y));
        res.extend(ResultRecord::from_outputs(&prev));
        pix.extend(Pixel::from_outputs(&prev));
    }
    assert!(pending.is_empty(), "golden run too short for the tasks");
    (res, pix)
}

fn board() -> Board {
    let mut b = Board::new().unwrap();
    b.set_adc(adc_of);
    b
}

/// Run the board until `want` RESULT packets (and no more pixels) arrived or `max` cycles; decode everything.
fn collect(b: &mut Board, max: u64, want: usize) -> (Vec<ResultRecord>, Vec<Pixel>, Vec<Status>) {
    let mut d = proto::Decoder::default();
    let (mut res, mut pix, mut st) = (Vec::new(), Vec::new(), Vec::new());
    let mut idle = 0;
    for _ in 0..max / 100 {
        b.run(100);
        let w = b.host_read();
        idle = if w.is_empty() { idle + 1 } else { 0 };
        d.push_words(&w);
        for p in d.drain() {
            match p.unwrap_or_else(|e| panic!("{e}")) {
                Packet::Result(r) => res.push(r),
                Packet::Pixel(p) => pix.push(p),
                Packet::Status(s) => st.push(s),
                Packet::CanStatus(c) => panic!("CAN_STATUS nobody asked for: {c:?}"),
            }
        }
        // Done: every result in, and 20 us without a word (PKTEND fires after 10 us idle).
        if res.len() >= want && idle > 5 {
            break;
        }
    }
    (res, pix, st)
}

fn assert_no_bus_errors(b: &Board) {
    assert_eq!(b.fx2().errors(), 0, "FX2 protocol violations: {:?}", b.fx2().messages());
}

#[test]
fn tasks_over_fx2_give_the_golden_results_and_pixels() {
    let tasks = [
        line(0x11, 1000, 1 << 14, 32, 3, MODE_TRACK | MODE_IMAGE),
        line(0x22, 3000, 2 << 14, 48, 3, MODE_TRACK | MODE_IMAGE),
        line(0x33, 9000, -(3 << 14), 16, 4, MODE_TRACK),
        line(0x44, 500, 1 << 13, 24, 3, MODE_IMAGE),
    ];
    let mut b = board();
    b.run(8); // power-up reset chain
    b.host_write(&proto::encode_reg_write(REG_DELAY, DELAY).unwrap());
    for t in &tasks {
        b.host_write(&proto::encode_task(t).unwrap());
    }
    let (res, pix, _) = collect(&mut b, 200_000, 3);
    assert_no_bus_errors(&b);
    let (gres, gpix) = golden(&tasks, 40_000);
    assert_eq!(gres.len(), 3, "three TRACK lines");
    assert_eq!(gpix.len(), 32 + 48 + 24, "pixels of the IMAGE lines");
    assert_eq!(res, gres, "RESULT packets = the golden model's result records");
    assert_eq!(pix, gpix, "PIXEL packets = the golden model's pixel stream");
    // STATUS: the DELAY write arrived, nothing refused or dropped, the board constants.
    b.host_write(&proto::encode_status_req());
    let (_, _, st) = collect(&mut b, 20_000, 0);
    assert_eq!(st.len(), 1);
    let s = st[0];
    assert_eq!((s.seq, s.delay, s.busy, s.err), (0, DELAY as u8, false, 0));
    assert_eq!((s.cnt_pixdrop, s.cnt_badtask, s.cnt_cfgerr, s.bad_headers), (0, 0, 0, 0));
    assert_eq!((s.pin_latency, s.proto_version), (2, 2));
    assert_no_bus_errors(&b);
}

#[test]
fn a_host_that_stops_reading_loses_no_result() {
    // 80 short TRACK lines (880 result words, more than EP6's two 256-word buffers, the PHY's 32-word transmit
    // FIFO and the core's result FIFO hold); the host reads nothing for 30 000 cycles: EP6 fills, the FPGA must
    // stop writing (no write into a full EP6), the core's result-credit rule stalls the tasks; then every result
    // arrives, in order.
    let tasks: Vec<HwTask> = (0..80).map(|k| line(k as u8, 2000 + 100 * k, 1 << 14, 8, 0, MODE_TRACK)).collect();
    let mut b = board();
    b.run(8);
    b.host_write(&proto::encode_reg_write(REG_DELAY, DELAY).unwrap());
    for t in &tasks {
        b.host_write(&proto::encode_task(t).unwrap());
    }
    b.set_host_reading(false);
    b.run(30_000);
    let (committed, open) = b.fx2().ep6_pending();
    assert!(!b.fx2().flagb(), "EP6 must be full while the host does not read ({committed} packets, {open} words)");
    assert_eq!((committed, open), (2, 0), "two full 256-word packets wait");
    let words_in = b.fx2().counts().1;
    assert_no_bus_errors(&b);
    b.run(10_000);
    assert_eq!(b.fx2().counts().1, words_in, "no EP6 write while it is full");
    b.set_host_reading(true);
    let (res, _, _) = collect(&mut b, 400_000, 80);
    assert_no_bus_errors(&b);
    let (gres, _) = golden(&tasks, 60_000);
    assert_eq!(res.len(), 80);
    assert_eq!(res, gres);
}

#[test]
fn bad_headers_are_counted_and_skipped() {
    let mut b = board();
    b.run(8);
    // Garbage (wrong sync nibble; unknown opcode; TASK header with a wrong length), then a valid request.
    b.host_write(&[0x1234, 0xA700, 0xA105]);
    b.host_write(&proto::encode_status_req());
    b.host_write(&proto::encode_status_req());
    let (_, _, st) = collect(&mut b, 20_000, 0);
    assert_no_bus_errors(&b);
    assert_eq!(st.len(), 2, "{st:?}");
    assert_eq!((st[0].seq, st[1].seq), (0, 1), "sequence numbers count up");
    assert_eq!(st[1].bad_headers, 3);
}

#[test]
fn the_push_button_resets_the_board() {
    let mut b = board();
    b.run(8);
    b.host_write(&proto::encode_reg_write(REG_DELAY, DELAY).unwrap());
    b.host_write(&proto::encode_status_req());
    let (_, _, st) = collect(&mut b, 20_000, 0);
    assert_eq!(st.last().map(|s| s.delay), Some(DELAY as u8));
    b.set_button(true);
    b.run(10);
    assert_eq!(b.pins().led_n_o & (1 << 3), 0, "LED 3 (reset) lit while the button is held");
    b.set_button(false);
    b.run(10);
    b.host_write(&proto::encode_status_req());
    let (_, _, st) = collect(&mut b, 20_000, 0);
    assert_eq!(st.len(), 1);
    assert_eq!((st[0].seq, st[0].delay), (0, 0), "reset clears the delay register and the sequence number");
    assert_no_bus_errors(&b);
}
