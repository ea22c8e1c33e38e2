//! Host library of the XEM3010 board top (`rtl/board/xem3010_top.v`): the PC side of the FX2 slave-FIFO packet
//! protocol of `rtl/board/README.md` ("Word protocol").
//!
//! * [`proto`]: encoding of TASK / REG_WRITE / STATUS_REQ packets (EP2) and a streaming decoder of RESULT /
//!   PIXEL / STATUS packets (EP6) with errors that give the byte offset, the field and its allowed values.
//! * [`Transport`]: a byte pipe to the two endpoints (send; receive with a poll or a timeout; a clock).
//!   Implementations: [`cosim::BoardTransport`] (the board top co-simulated cycle by cycle through its Verilator
//!   binding, with an FX2 model on its slave-FIFO pins) and, behind the cargo feature `usb`, [`usb::UsbTransport`]
//!   (rusb bulk transfers to a real FX2 running slave-FIFO firmware; **untested on hardware**).
//! * [`HostLink`]: the client API: submit validated tasks ([`scan_iface::ScanTask`] through a
//!   [`scan_iface::BeamPlanner`]: an invalid task never reaches the wire), write registers and the transform,
//!   read results, pixel lines and status.
//!
//! ```
//! use scan_host::proto::{encode_task, Decoder, Packet};
//! use scan_iface::{BeamPlanner, ScanTask, Start, TaskSpec, Pos, Incr, MODE_TRACK};
//!
//! let spec = TaskSpec {
//!     start: Start::Jump { x: Pos::from_num(1000), y: Pos::from_num(2000), settle: 10 },
//!     dx: Incr::from_num(1), dy: Incr::ZERO, n: 64, avg: 4, thresh: 100, id: 7, mode: MODE_TRACK,
//! };
//! let hw = BeamPlanner::new().plan(&ScanTask::new(spec).unwrap()).unwrap();
//! let words = encode_task(&hw).unwrap();
//! assert_eq!(words[0], 0xA10C); // TASK, 12 payload words
//! assert_eq!(words[12] >> 8, 7); // the id in p11[15:8]
//!
//! // A PIXEL packet as the FPGA sends it (little-endian words): id 7, last, index 3, value 0x1234.
//! let mut d = Decoder::new();
//! d.push(&[0x07, 0xA2, 0x03, 0x80, 0x34, 0x12]);
//! match d.next_packet() {
//!     Some(Ok(Packet::Pixel(p))) => assert_eq!((p.id, p.last, p.index, p.value), (7, true, 3, 0x1234)),
//!     other => panic!("{other:?}"),
//! }
//! ```

pub mod cosim;
pub mod golden_board;
pub mod link;
pub mod proto;
#[cfg(feature = "rtl")]
pub mod rtl_board;
pub mod transport;
#[cfg(feature = "usb")]
pub mod usb;

pub use cosim::{BoardSim, BoardTransport};
pub use golden_board::GoldenBoard;
pub use link::{HostError, HostLink, PixelLine, ScanOptions};
pub use proto::{DecodeError, EncodeError, Packet, Status};
#[cfg(feature = "rtl")]
pub use rtl_board::RtlBoard;
pub use transport::{Corrupt, Transport, TransportError, Wait};
