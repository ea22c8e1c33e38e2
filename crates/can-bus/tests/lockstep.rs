//! RTL (Verilated rtl/can/can_tx.v) and golden model in lockstep on the bus: every output, every cycle.

use can_bus::rtl::Lockstep;
use can_bus::{BitTiming, Bus, CanInputs, CanNodeModel, Faults, Frame, PositionFrame};

fn run(timing: BitTiming, faults: Faults, cycles: u64, every: u64) -> Bus<Lockstep> {
    let mut bus = Bus::new(Lockstep::new(), timing, faults);
    let mut seq = 0u8;
    for k in 0..cycles {
        if k % every == 0 && bus.dut_outputs().q_level < 8 {
            let p = PositionFrame { pattern: (seq % 2), x_nm: seq as f64 * 3.25 - 100.0, y_nm: 77.0, seq, status: 1 };
            bus.queue(&p.encode().unwrap());
            seq = seq.wrapping_add(1);
        }
        bus.step();
        if let Some(m) = &bus.dut.mismatch {
            panic!("RTL and golden model differ at cycle {}: {m:?}", m.cycle);
        }
    }
    bus
}

#[test]
fn lockstep_clean_bus() {
    let bus = run(BitTiming::default(), Faults::default(), 400_000, 3_000);
    assert!(bus.dut_outputs().txok_cnt >= 100, "{:?}", bus.dut_outputs());
}

#[test]
fn lockstep_with_faults_arbitration_and_busoff() {
    // Bit errors, withheld ACKs, a competing node with higher and lower priority identifiers.
    let faults = Faults {
        p_bit_error: 0.3,
        p_last_eof: 0.1,
        p_no_ack: 0.1,
        p_compete: 0.3,
        compete_ids: vec![0x050, 0x300],
        seed: 11,
    };
    let bus = run(BitTiming::default(), faults, 1_500_000, 2_000);
    let o = bus.dut_outputs();
    assert!(o.arb_cnt > 0 && o.bit_cnt + o.stuff_cnt > 0 && o.ack_cnt > 0, "{o:?}");
    // Slow timing with brp 3 and resynchronisation-relevant SJW.
    let t = BitTiming { brp: 3, tseg1: 5, tseg2: 4, sjw: 2 };
    let faults = Faults { p_bit_error: 0.5, p_compete: 0.2, compete_ids: vec![0x0FF], seed: 3, ..Default::default() };
    run(t, faults, 600_000, 5_000);
    // SJW = TSEG2 (legal, CAN_SPEC section 2): after an early edge the sample point and the bit end can fall on
    // one tick, where the next RTR / DLC differ from the registered ones (the case can_tx's d_tx / d_end rely on).
    let t = BitTiming { brp: 1, tseg1: 5, tseg2: 2, sjw: 2 };
    let faults = Faults {
        p_bit_error: 0.4,
        p_no_ack: 0.1,
        p_compete: 0.3,
        compete_ids: vec![0x0FF, 0x050],
        seed: 9,
        ..Default::default()
    };
    run(t, faults, 600_000, 1_500);
}

#[test]
fn lockstep_busoff_and_recovery() {
    // Every frame disturbed: TEC climbs by 8 per error to bus off, then 128 x 11 recessive bits recover.
    let t = BitTiming { brp: 1, tseg1: 4, tseg2: 3, sjw: 1 };
    let mut bus = Bus::new(Lockstep::new(), t, Faults { p_bit_error: 1.0, seed: 5, ..Default::default() });
    let (mut busoff_at, mut recovered_at) = (None, None);
    for k in 0..400_000u64 {
        if bus.dut_outputs().q_level < 8 {
            bus.queue(&Frame::new(0x7FF, &[0xFF; 8]).unwrap());
        }
        bus.step();
        let o = *bus.dut_outputs();
        if o.state == 2 && busoff_at.is_none() {
            busoff_at = Some(k);
        }
        if busoff_at.is_some() && recovered_at.is_none() && o.state == 0 {
            assert_eq!((o.tec, o.rec), (0, 0));
            recovered_at = Some(k);
        }
        assert!(bus.dut.mismatch.is_none(), "{:?}", bus.dut.mismatch);
    }
    let (b, r) = (busoff_at.expect("bus off reached"), recovered_at.expect("bus off recovered"));
    // Recovery: 128 x 11 recessive bits of 8 clocks, at least (the bus is idle while the node is off).
    assert!(r - b >= 128 * 11 * 8, "recovered after {} clocks", r - b);
    assert!(bus.dut_outputs().busoff_cnt >= 1);
    let mut ls = Lockstep::new();
    // Bad configuration and queue writes straight at the ports, compared too.
    for i in [
        CanInputs { rst: 1, ..CanInputs::idle(true) },
        CanInputs { cfg_we: 1, cfg: 0x1FFFF, ..CanInputs::idle(true) },
        CanInputs { cfg_we: 1, cfg: 0, q_we: 1, q_dlc: 12, ..CanInputs::idle(true) },
        CanInputs { flags_clr: 1, ..CanInputs::idle(true) },
    ] {
        ls.step(&i);
    }
    assert!(ls.mismatch.is_none(), "{:?}", ls.mismatch);
    assert_eq!(ls.golden.step(&CanInputs::idle(true)).rej_cnt, 3);
}

#[test]
fn lockstep_every_dlc_with_faults() {
    // DLC 0..=8 in turn (position frames are all DLC 8): the frame geometry (data end, CRC, ACK slot) moves with
    // the DLC, in the transmitter and in the receiver of the second node's frames.
    let faults = Faults {
        p_bit_error: 0.2,
        p_no_ack: 0.1,
        p_compete: 0.3,
        compete_ids: vec![0x050, 0x300],
        seed: 21,
        ..Default::default()
    };
    let mut bus = Bus::new(Lockstep::new(), BitTiming::default(), faults);
    let mut n = 0usize;
    for k in 0..600_000u64 {
        if k % 1_500 == 0 && bus.dut_outputs().q_level < 8 {
            let data: Vec<u8> = (0..(n % 9) as u8).map(|b| b.wrapping_mul(37) ^ n as u8).collect();
            bus.queue(&Frame::new(0x120 + (n % 16) as u16, &data).unwrap());
            n += 1;
        }
        bus.step();
        if let Some(m) = &bus.dut.mismatch {
            panic!("RTL and golden model differ at cycle {}: {m:?}", m.cycle);
        }
    }
    let o = bus.dut_outputs();
    assert!(o.txok_cnt >= 100 && o.rxok_cnt > 0, "{o:?}");
}
