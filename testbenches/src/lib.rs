//! Lockstep harness (being written).
