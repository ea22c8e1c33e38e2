//! Errors: each names the offending field or argument and the range it must lie in.

/// A [`RobotConfig`](crate::RobotConfig) field out of its range (or not finite).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// `field` = `value` is not in `range`.
    #[error("robot config: {field} = {value} is outside {range}")]
    OutOfRange {
        /// Name of the field, as spelt in [`RobotConfig`](crate::RobotConfig).
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// The allowed range, in words.
        range: &'static str,
    },
}

/// A rejected actuation command or time argument. The robot's state is unchanged when one is returned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// `field` = `value` is not in `range` (amplitude above 1, negative or too high frequency, NaN, ...).
    #[error("actuation command: {field} = {value} is outside {range}")]
    OutOfRange {
        /// Name of the field or argument (`amplitudes[1]`, `frequency_hz`, `t_s`, `px`, ...).
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// The allowed range, in words (with the configured limit where one applies).
        range: String,
    },
    /// A time argument earlier than the robot allows.
    #[error("{what}: t = {t_s} s is earlier than {earliest_s} s")]
    TimeOrder {
        /// Which call and rule: `advance_to` (time never runs backwards) or `command` (commands in time order,
        /// and their effect time not before the robot's present time).
        what: &'static str,
        /// The rejected time.
        t_s: f64,
        /// The earliest time accepted.
        earliest_s: f64,
    },
}
