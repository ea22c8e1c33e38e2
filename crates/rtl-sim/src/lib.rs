//! RTL binding (being written).
