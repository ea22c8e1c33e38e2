//! Errors of the trajectory controller and the brightness/contrast tracker.

/// A rejected configuration, path or control input. Nothing changes state when one is returned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// `field` = `value` is outside `range` (or not finite).
    #[error("{field} = {value} is outside {range}")]
    OutOfRange {
        /// Name of the field or argument.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// The allowed range, in words.
        range: &'static str,
    },
    /// Control iterations must come with strictly increasing times.
    #[error("control update at t = {t_s} s is not after the previous one at {previous_s} s")]
    TimeNotIncreasing {
        /// The rejected time.
        t_s: f64,
        /// The previous iteration's time.
        previous_s: f64,
    },
    /// A path segment does not start where the previous one ended.
    #[error("path segment {index} starts at ({x_nm}, {y_nm}) nm, not at the previous segment's end")]
    Discontinuous {
        /// Index of the offending segment.
        index: usize,
        /// Its start, x.
        x_nm: f64,
        /// Its start, y.
        y_nm: f64,
    },
    /// A path needs at least one segment.
    #[error("a path needs at least one segment")]
    EmptyPath,
}

/// A line's extreme pixels that the brightness/contrast tracker refuses; b and c stay as they were.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BcError {
    /// A pixel value is NaN or infinite.
    #[error("brightness/contrast update: {which} = {value} is not finite")]
    NonFinite {
        /// `brightest` or `darkest`.
        which: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The brightest pixel is not above the darkest: no contrast to measure (f would be undefined or negative).
    #[error("brightness/contrast update: brightest {brightest} <= darkest {darkest}, no span to measure")]
    NoSpan {
        /// p_b.
        brightest: f64,
        /// p_d.
        darkest: f64,
    },
}
