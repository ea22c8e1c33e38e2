//! Soak: position frames through the link with injected errors; every frame delivered once, in order.
//! Golden model: 100 000 frames (8 tq per bit, the protocol is the same at any bit length); RTL in lockstep:
//! 2 000 frames at the default 1 Mbit/s timing. SCAN_CAN_SOAK_FRAMES overrides the golden count.

use can_bus::link::NodeModel;
use can_bus::{BitTiming, CanLink, Faults};

fn soak(model: NodeModel, timing: BitTiming, frames: u64, seed: u64) -> can_bus::LinkReport {
    let faults = Faults {
        p_bit_error: 0.05,
        p_last_eof: 0.2,
        p_no_ack: 0.01,
        p_compete: 0.05,
        compete_ids: vec![0x050, 0x400],
        seed,
    };
    let mut link = CanLink::new(model, timing, faults, 25e6, 0);
    // One position every 150 bit times: the bus is about 75 % loaded, retransmissions queue up behind.
    let period = timing.clocks_per_bit() as u64 * 150;
    let mut delivered = Vec::new();
    for k in 0..frames {
        let pattern = (k % 2) as u8;
        let x = (k as f64 * 0.37).sin() * 8000.0;
        let y = (k as f64 * 0.11).cos() * 8000.0;
        let got = link.send(1000 + k * period, pattern, x, y, 1).unwrap();
        delivered.extend(got.into_iter().map(|u| (u.position.pattern, u.position.seq, u.position.x_nm)));
    }
    let end = 1000 + frames * period + 1_000_000;
    delivered.extend(
        link.advance_to(end).unwrap().into_iter().map(|u| (u.position.pattern, u.position.seq, u.position.x_nm)),
    );
    // In order, each once: pattern p's k-th delivery is its k-th frame.
    let mut count = [0u64; 2];
    for &(p, seq, x) in &delivered {
        let k = count[p as usize];
        assert_eq!(seq, (k % 256) as u8, "pattern {p}: delivery {k} has seq {seq}");
        let n = 2 * k + p as u64;
        let want = ((n as f64 * 0.37).sin() * 8000.0 * 16.0).round() / 16.0;
        assert_eq!(x, want, "frame {n}");
        count[p as usize] += 1;
    }
    assert_eq!(delivered.len() as u64, frames);
    let r = link.report();
    assert_eq!((r.frames, r.lost, r.duplicated, r.in_flight), (frames, 0, 0, 0), "{r:?}");
    r
}

#[test]
fn soak_golden_1e5_frames() {
    let n = std::env::var("SCAN_CAN_SOAK_FRAMES").ok().and_then(|v| v.parse().ok()).unwrap_or(100_000);
    let r = soak(NodeModel::Golden, BitTiming { brp: 1, tseg1: 4, tseg2: 3, sjw: 1 }, n, 42);
    // Errors were injected and recovered from: the counters must show it.
    assert!(r.rejected + r.crc_errors > n / 100, "{r:?}");
    assert!(r.repeats_dropped > 0, "{r:?}");
    eprintln!("golden soak: {n} frames, {r:?}");
}

#[test]
fn soak_rtl_lockstep_2000_frames() {
    let r = soak(NodeModel::RtlLockstep, BitTiming::default(), 2_000, 7);
    assert!(r.lockstep_cycles > 2_000 * 100 * 25);
    assert!(r.rejected + r.crc_errors > 0, "{r:?}");
    eprintln!("lockstep soak: 2000 frames, {r:?}");
}
