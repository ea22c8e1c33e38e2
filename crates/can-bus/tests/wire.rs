//! The golden node on the bus against the independent decoder and the reference encoder.

use can_bus::node::flag;
use can_bus::{BitTiming, Bus, CanNodeModel, DecodeError, ErrorState, Faults, Frame, Node};

fn run_until_idle<M: CanNodeModel>(bus: &mut Bus<M>, max: u64) {
    let end = bus.clock() + max;
    while bus.clock() < end {
        bus.step();
        if bus.dut_outputs().q_level == 0 && bus.dut_outputs().mode == 1 {
            break;
        }
    }
}

#[test]
fn one_frame_matches_the_reference_encoding() {
    let t = BitTiming::default();
    let mut bus = Bus::new(Node::new(), t, Faults::default());
    let f = Frame::new(0x123, &[0x11, 0x22, 0x33]).unwrap();
    bus.queue(&f);
    run_until_idle(&mut bus, 400_000);
    let segs = bus.take_segments();
    assert_eq!(segs.len(), 1, "{segs:?}");
    let d = segs[0].result.as_ref().unwrap();
    assert_eq!(d.frame, f);
    assert!(d.acked, "the second node must ACK");
    assert!(!d.last_eof_dominant);
    // Stuffed length on the wire = the reference encoder's (SOF .. EOF) + 3 intermission bits seen by the monitor.
    assert_eq!(segs[0].raw_bits, can_bus::encode(&f, true).len() + 3);
    let o = *bus.dut_outputs();
    assert_eq!((o.txok_cnt, o.tec, o.rec, o.q_level), (1, 0, 0, 0));
    assert_eq!(bus.peer.step(&can_bus::CanInputs::idle(true)).rxok_cnt, 1);
}

#[test]
fn frames_go_in_order_and_back_to_back() {
    let t = BitTiming::for_bitrate(25_000_000, 1_000_000, 0.8).unwrap();
    let mut bus = Bus::new(Node::new(), t, Faults::default());
    let frames: Vec<Frame> = (0..8).map(|k| Frame::new(0x200 + k, &[k as u8; 8]).unwrap()).collect();
    for f in &frames {
        bus.queue(f);
        bus.step();
    }
    assert_eq!(bus.dut_outputs().q_level, 8);
    run_until_idle(&mut bus, 2_000_000);
    let got: Vec<Frame> = bus.take_segments().iter().map(|s| s.result.as_ref().unwrap().frame).collect();
    assert_eq!(got, frames);
}

#[test]
fn withheld_ack_counts_and_passive_exception() {
    // No ACK ever: each attempt is an ACK error, TEC + 8 until error passive (128), then no more increments
    // (ISO 11898-1 exception), the frame is retried forever, the node never goes bus off.
    let faults = Faults { p_no_ack: 1.0, ..Default::default() };
    let mut bus = Bus::new(Node::new(), BitTiming::default(), faults);
    bus.queue(&Frame::new(0x10, &[1]).unwrap());
    for _ in 0..25 * 160 * 40 {
        bus.step();
    }
    let o = *bus.dut_outputs();
    assert_eq!(o.tec, 128);
    assert_eq!(o.error_state(), ErrorState::Passive);
    assert!(o.ack_cnt >= 17, "ack errors {}", o.ack_cnt);
    assert_eq!(o.q_level, 1);
    assert_eq!(o.txok_cnt, 0);
}

#[test]
fn overflow_and_too_long_are_flagged_and_counted() {
    let mut n = Node::new();
    let mut i = can_bus::CanInputs::idle(true);
    i.rst = 1;
    n.step(&i);
    for k in 0..10u16 {
        n.step(&can_bus::CanInputs::idle(false).with_frame(&Frame::new(k, &[]).unwrap()));
    }
    let mut long = Frame::new(1, &[0; 8]).unwrap();
    long.dlc = 9;
    let o = n.step(&can_bus::CanInputs::idle(false).with_frame(&long));
    assert_eq!(o.q_level, 8);
    assert_eq!(o.ovf_cnt, 2);
    assert_eq!(o.rej_cnt, 1);
    assert_eq!(o.flags, flag::OVF | flag::DLCERR);
    let bad = can_bus::CanInputs {
        cfg_we: 1,
        cfg: BitTiming { brp: 1, tseg1: 2, tseg2: 2, sjw: 1 }.to_reg(),
        ..can_bus::CanInputs::idle(true)
    };
    let o = n.step(&bad);
    assert_eq!(o.rej_cnt, 2);
    assert_eq!(o.flags & flag::CFGERR, flag::CFGERR);
    let o = n.step(&can_bus::CanInputs { flags_clr: 1, ..can_bus::CanInputs::idle(true) });
    assert_eq!(o.flags, 0);
    assert_eq!(o.ovf_cnt, 2, "counters survive a flag clear");
}

#[test]
fn forced_bit_errors_are_never_accepted_silently() {
    let faults = Faults { p_bit_error: 1.0, seed: 7, ..Default::default() };
    let mut bus = Bus::new(Node::new(), BitTiming::default(), faults);
    for k in 0..25 * 140 * 40 {
        if k % 1000 == 0 && bus.dut_outputs().q_level < 8 {
            bus.queue(&Frame::new(0x155, &[0xAA, 0x55]).unwrap());
        }
        bus.step();
    }
    let segs = bus.take_segments();
    assert!(segs.len() >= 20, "{} segments", segs.len());
    assert!(segs.iter().filter(|s| s.result.is_err()).count() >= 5);
    for s in &segs {
        // Every segment got one bit forced dominant; a decoded frame is possible only when that bit was
        // dominant anyway.
        if let Ok(d) = &s.result {
            let bits = can_bus::encode(&d.frame, true);
            let k = s.forced_bit.unwrap();
            // Within SOF .. EOF bit 6 the forced bit must have been dominant anyway (ACK slot included).
            if k <= d.accept_bit {
                assert!(!bits[k], "forced bit {k} was recessive but the frame decoded");
            }
        } else {
            let e = s.result.as_ref().unwrap_err();
            assert!(!matches!(e, DecodeError::NoSof { .. }), "{e}");
        }
    }
    let o = *bus.dut_outputs();
    assert!(o.bit_cnt + o.stuff_cnt > 0);
}
