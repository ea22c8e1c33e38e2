//! Simulated SEM (being written).
