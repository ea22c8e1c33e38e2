//! The parameter error and the range checks shared by the configuration ([`crate::SemConfig`]), the specimen
//! patterns and the scene. Its own module so that `config` and `specimen` both depend on it and not on each other.

/// A parameter outside its allowed range; names the field (a path such as `patterns[1].ring.outer_diameter_nm`),
/// the rejected value and the allowed range with its unit.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("invalid SEM parameter `{field}` = {value}: allowed {allowed}")]
pub struct ConfigError {
    /// The offending field.
    pub field: String,
    /// Its value.
    pub value: f64,
    /// The allowed range and unit.
    pub allowed: String,
}

impl ConfigError {
    pub(crate) fn new(field: String, value: f64, allowed: String) -> Self {
        Self { field, value, allowed }
    }
}

/// Whether `v` passes [`check_range`] with these bounds.
#[inline]
pub(crate) fn in_range(v: f64, lo: f64, hi: f64) -> bool {
    v.is_finite() && v >= lo && v <= hi
}

pub(crate) fn check_range(field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if in_range(v, lo, hi) {
        Ok(())
    } else {
        Err(ConfigError::new(field.to_string(), v, format!("{lo} ..= {hi} {unit} (finite)")))
    }
}

pub(crate) fn check_yield(field: &str, v: f64) -> Result<(), ConfigError> {
    check_range(field, v, 0.0, 100.0, "detected electrons per primary electron")
}
