//! The CAN node of the XEM3010 board top (issue 13 part 5) end to end: the host queues position frames over the
//! FX2 (CAN_FRAME packets, more than the node's 8-deep queue holds, so host_rx's hold-until-room path runs), the
//! board's CAN_TX pin goes onto a wired-AND bus with a second node (can-bus's golden node, which ACKs), CAN_RX
//! is the bus level, and a monitor samples the bus at mid-bit and decodes every frame with can-bus's bit-level
//! decoder (destuffing, CRC-15 checked by the `crc` crate). Every queued frame must arrive once, in order, ACKed,
//! with its fields; CAN_STATUS must then report them sent and no error.

use board_proto::{self as proto, CanStatus, Packet};
use board_sim::Board;
use can_bus::frame::status;
use can_bus::{decode, CanInputs, CanNodeModel, Decoded, Frame, Node, PositionFrame};

/// Clocks per bit at the node's reset timing (CAN_SPEC section 2: 1 + TSEG1 19 + TSEG2 5 at BRP 1 = 1 Mbit/s
/// at 25 MHz).
const BIT: u64 = 25;

/// The bus: the board, the second node, the wire and a mid-bit monitor.
struct CanBus {
    board: Board,
    peer: Node,
    peer_tx: bool,
    wire: bool,
    clock: u64,
    /// Clock of the current segment's SOF, and its sampled bits.
    seg: Option<(u64, Vec<bool>)>,
    idle_run: u64,
    frames: Vec<Result<Decoded, can_bus::DecodeError>>,
}

impl CanBus {
    fn new() -> CanBus {
        let mut peer = Node::new();
        let o = peer.step(&CanInputs { rst: 1, rx: 1, ..Default::default() });
        let mut board = Board::new().unwrap();
        board.run(16); // the board's power-up reset chain
        let mut bus = CanBus {
            board,
            peer,
            peer_tx: o.tx != 0,
            wire: true,
            clock: 0,
            seg: None,
            idle_run: 0,
            frames: Vec::new(),
        };
        // Both nodes join the bus after 11 recessive bits (bus integration, CAN_SPEC): a frame the board started
        // while the second node still integrates would get no ACK.
        for _ in 0..12 * BIT {
            bus.step();
        }
        bus
    }

    fn step(&mut self) {
        self.board.set_can_rx(self.wire);
        self.board.step();
        self.peer_tx = self.peer.step(&CanInputs::idle(self.wire)).tx != 0;
        self.wire = self.board.can_tx() && self.peer_tx;
        self.clock += 1;
        match &mut self.seg {
            None => {
                if !self.wire {
                    self.seg = Some((self.clock, Vec::new()));
                }
            }
            Some((start, bits)) => {
                if (self.clock - *start) % BIT == BIT / 2 {
                    bits.push(self.wire);
                    self.idle_run = if self.wire { self.idle_run + 1 } else { 0 };
                    assert!(bits.len() < 1024, "bus segment longer than any frame plus error frames");
                    if self.idle_run >= 11 {
                        let (_, bits) = self.seg.take().unwrap();
                        self.frames.push(decode(&bits));
                        self.idle_run = 0;
                    }
                }
            }
        }
    }
}

fn position(k: u8) -> PositionFrame {
    PositionFrame {
        pattern: k % 3,
        x_nm: 1000.0 * k as f64 - 4321.5625,
        y_nm: -250.125 * k as f64 + 77.0,
        seq: k,
        status: if k % 4 == 3 { status::LOST } else { status::VALID },
    }
}

#[test]
fn host_queued_position_frames_come_out_on_can_tx_once_in_order_with_crc() {
    const N: u8 = 12;
    let mut bus = CanBus::new();
    let queued: Vec<Frame> = (0..N).map(|k| position(k).encode().unwrap()).collect();
    for f in &queued {
        bus.board.host_write(&proto::encode_can_frame(f.id, f.dlc, f.data_word()).unwrap());
    }
    // 12 frames of at most ~135 bits plus 3 intermission bits each, with margin.
    let limit = N as u64 * 160 * BIT;
    while bus.frames.len() < N as usize && bus.clock < limit {
        bus.step();
    }
    assert_eq!(bus.frames.len(), N as usize, "frames on the bus after {} clocks", bus.clock);
    for (k, (got, want)) in bus.frames.iter().zip(&queued).enumerate() {
        let d = got.as_ref().unwrap_or_else(|e| panic!("frame {k}: {e}"));
        assert!(d.acked && !d.rtr && !d.last_eof_dominant, "frame {k}: {d:?}");
        assert_eq!(&d.frame, want, "frame {k}");
        let p = PositionFrame::decode(&d.frame).unwrap();
        assert_eq!(p, position(k as u8), "frame {k} position fields");
    }
    // The second node received them all; the board reports them sent, nothing left, no error counted.
    let peer = bus.peer.step(&CanInputs::idle(bus.wire));
    assert_eq!(peer.rxok_cnt, N as u16);
    bus.board.host_write(&proto::encode_can_status_req());
    let mut d = proto::Decoder::default();
    let mut st: Option<CanStatus> = None;
    for _ in 0..20 {
        for _ in 0..1000 {
            bus.step();
        }
        d.push_words(&bus.board.host_read());
        for p in d.drain() {
            match p.unwrap_or_else(|e| panic!("{e}")) {
                Packet::CanStatus(c) => st = Some(c),
                other => panic!("unexpected packet {other:?}"),
            }
        }
        if st.is_some() {
            break;
        }
    }
    let st = st.expect("CAN_STATUS reply");
    assert_eq!((st.seq, st.state, st.tec, st.rec, st.q_level), (0, 0, 0, 0, 0), "{st:?}");
    assert_eq!(
        (st.txok, st.ovf, st.rej, st.arb, st.bit, st.ack, st.stuff, st.form, st.crc),
        (N as u16, 0, 0, 0, 0, 0, 0, 0, 0)
    );
    assert_eq!(st.busoff, 0);
    assert_eq!(bus.board.fx2().errors(), 0, "{:?}", bus.board.fx2().messages());
}
