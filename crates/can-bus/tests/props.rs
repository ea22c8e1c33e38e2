//! Properties of the link (golden node on the bus, decoded by the independent decoder): every queued frame
//! arrives once, in order, with a good CRC, or its repeat is explained by the one CAN case that repeats a frame;
//! bus off always recovers.

use can_bus::{BitTiming, Bus, Faults, Frame, Node};
use proptest::prelude::*;

fn frames() -> impl Strategy<Value = Vec<Frame>> {
    prop::collection::vec((0x100u16..0x800, prop::collection::vec(any::<u8>(), 0..=8)), 1..16).prop_map(|v| {
        let mut out: Vec<Frame> = Vec::new();
        for (id, data) in v {
            let mut f = Frame::new(id, &data).unwrap();
            // Consecutive frames differ, so that a repeat on the wire is recognisable.
            if out.last() == Some(&f) {
                f.id ^= 1;
            }
            out.push(f);
        }
        out
    })
}

fn timing() -> BitTiming {
    BitTiming { brp: 1, tseg1: 4, tseg2: 3, sjw: 1 }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn every_frame_arrives_once_in_order(
        frames in frames(),
        p_bit in 0.0f64..0.5,
        p_last in 0.0f64..0.5,
        p_noack in 0.0f64..0.3,
        p_compete in 0.0f64..0.4,
        seed in any::<u64>(),
    ) {
        let faults = Faults {
            p_bit_error: p_bit,
            p_last_eof: p_last,
            p_no_ack: p_noack,
            p_compete,
            compete_ids: vec![0x010, 0x0F0],
            seed,
        };
        let mut bus = Bus::new(Node::new(), timing(), faults);
        let mut next = 0;
        let mut segs = Vec::new();
        let limit = 8 * 1400 * (frames.len() as u64 + 2) * 4;
        while bus.clock() < limit {
            if next < frames.len() && bus.dut_outputs().q_level < 8 {
                bus.queue(&frames[next]);
                next += 1;
            }
            bus.step();
            if bus.dut_outputs().txok_cnt as usize == frames.len() && bus.dut_outputs().mode == 1 {
                break;
            }
        }
        segs.extend(bus.take_segments());
        let o = *bus.dut_outputs();
        prop_assert_eq!(o.txok_cnt as usize, frames.len(), "not all sent: {:?}", o);
        prop_assert_eq!(o.ovf_cnt, 0);
        // The DUT's frames as receivers accepted them (the peer sends ids below 0x100).
        let mut got = Vec::new();
        let mut expected_repeats = 0;
        for s in &segs {
            if let Ok(d) = &s.result {
                if d.frame.id >= 0x100 {
                    got.push(d.frame);
                    // The two cases where receivers accept and the transmitter sends again: a dominant last EOF
                    // bit, or an unacknowledged frame from an error-passive transmitter (its error flag is
                    // recessive).
                    if d.last_eof_dominant || !d.acked {
                        expected_repeats += 1;
                    }
                }
            }
        }
        let mut collapsed = got.clone();
        collapsed.dedup();
        prop_assert_eq!(&collapsed, &frames);
        prop_assert_eq!(got.len() - collapsed.len(), expected_repeats);
    }

    #[test]
    fn bus_off_recovers(seed in any::<u64>()) {
        let mut bus = Bus::new(Node::new(), timing(), Faults { p_bit_error: 1.0, seed, ..Default::default() });
        let mut off = None;
        for _ in 0..600_000u64 {
            if bus.dut_outputs().q_level < 8 {
                bus.queue(&Frame::new(0x7FF, &[0xFF; 8]).unwrap());
            }
            bus.step();
            let o = *bus.dut_outputs();
            if o.state == 2 && off.is_none() {
                off = Some(bus.clock());
            }
            if off.is_some() && o.state != 2 {
                prop_assert_eq!((o.tec, o.rec), (0, 0));
                prop_assert!(bus.clock() - off.unwrap() >= 128 * 11 * 8);
                return Ok(());
            }
        }
        prop_assert!(false, "no bus off and recovery in 600k clocks (bus off at {:?})", off);
    }
}
