//! The board's word protocol: the `board-proto` crate (rtl/board/README.md, "Word protocol"), re-exported here
//! as the host library's codec. It is one crate of its own so that board-sim's tests use the same codec
//! (scan-host depends on board-sim through its `rtl` feature, so board-sim cannot depend on scan-host).

pub use board_proto::*;
