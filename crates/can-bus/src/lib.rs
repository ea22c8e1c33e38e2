//! The CAN link of the scan generator (issue 13): the position transmitter `can_tx` (rtl/can/can_tx.v, contract
//! rtl/CAN_SPEC.md) as a golden model ([`node`]), its Verilated RTL ([`rtl`]), a bit-level decoder that checks
//! every frame's CRC with the `crc` crate ([`decoder`]), a wired-AND bus with a second node and fault injection
//! ([`bus`]), the robot controller's receiver ([`controller`]) and the position-frame layout ([`frame`]).

pub mod bus;
pub mod controller;
pub mod decoder;
pub mod frame;
pub mod link;

pub mod node;
pub mod rtl;
pub mod timing;

pub use bus::{Bus, Faults, Segment};
pub use controller::{ControllerRx, PositionUpdate, RxStats};
pub use decoder::{decode, encode, DecodeError, Decoded};
pub use frame::{Frame, PositionFrame};
pub use link::{CanLink, LinkReport, NodeModel};
pub use node::{CanInputs, CanNodeModel, CanOutputs, ErrorState, Node};
pub use timing::{BitTiming, TimingError};
