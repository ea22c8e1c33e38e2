//! Scenario files: a TOML text to a [`SquareConfig`], every key checked against its range.

use nanorobot::RobotConfig;
use serde::Deserialize;

use super::config::{Drift, DriftStep, PathSpec};
use super::{SquareConfig, FIELD_MARGIN_NM};
use crate::rig::{ExpError, Preset};

// ----- scenario files ----------------------------------------------------------------------------------------

/// A number for a message: at most 6 decimals, trailing zeros dropped (16.2, not 16.200000000000003).
fn short(v: f64) -> String {
    if !v.is_finite() {
        return v.to_string();
    }
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// A scenario file that could not be used: names the source, and the key with its allowed range where a value
/// was wrong.
#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioError {
    /// TOML syntax, an unknown key, or a value of the wrong type: the TOML parser's message (with line and
    /// column).
    Parse { source: String, message: String },
    /// A value out of its range.
    Value { source: String, key: String, value: String, allowed: String },
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ScenarioError::Parse { source, message } => write!(f, "scenario {source}: {}", message.trim_end()),
            ScenarioError::Value { source, key, value, allowed } => {
                write!(f, "scenario {source}: `{key}` = {value}: allowed {allowed}")
            }
        }
    }
}

impl std::error::Error for ScenarioError {}

/// What a scenario says about itself.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScenarioInfo {
    pub name: Option<String>,
    pub description: Option<String>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Option<String>,
    description: Option<String>,
    preset: Option<String>,
    seed: Option<u64>,
    golden_only: Option<bool>,
    lead_in_ms: Option<f64>,
    settle_ms: Option<f64>,
    corner_tolerance_nm: Option<f64>,
    final_tolerance_nm: Option<f64>,
    align_axes: Option<bool>,
    predict_lines: Option<bool>,
    square: Option<ScSquare>,
    path: Option<ScPath>,
    drift: Option<ScDrift>,
    robot: Option<ScRobot>,
    brightness_contrast: Option<ScBc>,
    init: Option<ScInit>,
    slip: Option<ScSlip>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScInit {
    method: Option<String>,
    start_um: Option<[f64; 2]>,
    recover: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScSlip {
    at_ms: f64,
    dx_um: Option<f64>,
    dy_um: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScSquare {
    side_um: Option<f64>,
    edge_ms: Option<f64>,
    origin_um: Option<[f64; 2]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScPath {
    start_um: [f64; 2],
    waypoints: Vec<ScWaypoint>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScWaypoint {
    to_um: [f64; 2],
    ms: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScDrift {
    enabled: Option<bool>,
    brightness_per_s: Option<f64>,
    contrast_per_s: Option<f64>,
    gain_per_s: Option<f64>,
    gain_sine_amplitude: Option<f64>,
    gain_sine_period_s: Option<f64>,
    step_at_ms: Option<f64>,
    step_brightness: Option<f64>,
    step_contrast: Option<f64>,
    step_gain_factor: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScRobot {
    ideal: Option<bool>,
    step_length_nm: Option<f64>,
    max_frequency_hz: Option<f64>,
    latency_us: Option<f64>,
    step_noise_rel: Option<f64>,
    cable_bias_nm_per_step: Option<[f64; 2]>,
    slip_probability_per_step: Option<f64>,
    slip_max_nm: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScBc {
    enabled: Option<bool>,
    filter: Option<f64>,
    reference_lines: Option<u32>,
}

impl SquareConfig {
    /// The configuration a TOML scenario describes; `source` names it in errors (e.g. the file name). Every
    /// key is optional; missing ones keep the values of [`SquareConfig::new`]`(preset, 1)`. Keys (units in the
    /// names):
    ///
    /// ```toml
    /// name = "..."; description = "..."
    /// preset = "tungsten"          # tungsten | noisy | clean
    /// seed = 1
    /// golden_only = false
    /// lead_in_ms = 10.0            # 3 ..= 10000
    /// settle_ms = 20.0             # 0 ..= 10000
    /// corner_tolerance_nm = 150.0  # per-edge duration; final_tolerance_nm = 20.0 for the total time
    /// align_axes = true; predict_lines = true
    /// [square]                     # either [square] ...
    /// side_um = 16.0               # > 0, the square and its scan lines inside the field
    /// edge_ms = 50.0               # > 0 ..= 100000
    /// origin_um = [-8.0, -8.0]     # first corner; default: centred
    /// [path]                       # ... or [path] with waypoints (not both)
    /// start_um = [-6.0, -6.0]
    /// waypoints = [{ to_um = [6.0, -6.0], ms = 40.0 }, ...]
    /// [drift]                      # enabled = false: none; else Drift's fields (defaults: Drift::default)
    /// brightness_per_s = 0.04; contrast_per_s = -0.02; gain_per_s = 0.0
    /// gain_sine_amplitude = 0.05; gain_sine_period_s = 0.4
    /// step_at_ms = 20.0; step_brightness = 0.02; step_contrast = -0.01; step_gain_factor = 1.0
    /// [robot]                      # ideal = true starts from RobotConfig::ideal()
    /// step_length_nm = 100.0; max_frequency_hz = 5000.0; latency_us = 80.0; step_noise_rel = 0.1
    /// cable_bias_nm_per_step = [3.0, -4.0]; slip_probability_per_step = 0.001; slip_max_nm = 40.0
    /// [brightness_contrast]
    /// enabled = true; filter = 0.05; reference_lines = 10
    /// [init]                       # where the ring is at the start
    /// method = "truth"             # truth | image (the work cell; the firmware finds the tool and its ring)
    /// start_um = [120.0, -340.0]   # image: the tool's reference point (stage); default random from the seed
    /// recover = true               # image: recover from a lost pattern by images and resume
    /// [slip]                       # a forced robot slip at path time at_ms
    /// at_ms = 100.0; dx_um = 2.5; dy_um = 0.0   # each -20 ..= 20 um
    /// ```
    pub fn from_scenario(text: &str, source: &str) -> Result<(SquareConfig, ScenarioInfo), ScenarioError> {
        let src = source.to_string();
        let f: ScenarioFile =
            toml::from_str(text).map_err(|e| ScenarioError::Parse { source: src.clone(), message: e.to_string() })?;
        let bad = |key: &str, value: String, allowed: String| ScenarioError::Value {
            source: src.clone(),
            key: key.to_string(),
            value,
            allowed,
        };
        let num = |key: &str, v: f64, lo: f64, hi: f64, lo_open: bool| -> Result<f64, ScenarioError> {
            let ok = v.is_finite() && (if lo_open { v > lo } else { v >= lo }) && v <= hi;
            if ok {
                Ok(v)
            } else {
                Err(bad(
                    key,
                    short(v),
                    format!("{} {} v ..= {}", short(lo), if lo_open { "<" } else { "<=" }, short(hi)),
                ))
            }
        };
        let preset = match &f.preset {
            Some(p) => p
                .parse::<Preset>()
                .map_err(|_| bad("preset", format!("\"{p}\""), "\"tungsten\", \"noisy\" or \"clean\"".into()))?,
            None => Preset::Tungsten,
        };
        let mut cfg = SquareConfig::new(preset, f.seed.unwrap_or(1));
        if let Some(g) = f.golden_only {
            cfg.golden_only = g;
        }
        if let Some(v) = f.lead_in_ms {
            cfg.lead_in_ms = num("lead_in_ms", v, 3.0, 10_000.0, false)?;
        }
        if let Some(v) = f.settle_ms {
            cfg.settle_ms = num("settle_ms", v, 0.0, 10_000.0, false)?;
        }
        if let Some(v) = f.corner_tolerance_nm {
            cfg.corner_tolerance_nm = num("corner_tolerance_nm", v, 0.0, 1e5, true)?;
        }
        if let Some(v) = f.final_tolerance_nm {
            cfg.final_tolerance_nm = num("final_tolerance_nm", v, 0.0, 1e5, true)?;
        }
        if let Some(a) = f.align_axes {
            cfg.align_axes = a;
        }
        if let Some(a) = f.predict_lines {
            cfg.predict_lines = a;
        }
        let lim_um = cfg.vertex_limit_nm() / 1000.0;
        let inside = |key: String, p: [f64; 2]| -> Result<(f64, f64), ScenarioError> {
            if p.iter().all(|v| v.is_finite() && v.abs() <= lim_um) {
                Ok((p[0] * 1000.0, p[1] * 1000.0))
            } else {
                Err(bad(
                    &key,
                    format!("[{}, {}]", p[0], p[1]),
                    format!(
                        "each coordinate within +-{} um (the field less half a scan line and {FIELD_MARGIN_NM} nm)",
                        short(lim_um)
                    ),
                ))
            }
        };
        match (f.square, f.path) {
            (Some(_), Some(_)) => {
                return Err(bad(
                    "path",
                    "given together with [square]".into(),
                    "either [square] or [path], not both".into(),
                ))
            }
            (Some(s), None) => {
                let side_um = s.side_um.unwrap_or(16.0);
                num("square.side_um", side_um, 0.0, 2.0 * lim_um, true)?;
                let edge_ms = num("square.edge_ms", s.edge_ms.unwrap_or(50.0), 0.0, 100_000.0, true)?;
                let origin_nm = match s.origin_um {
                    Some(o) => {
                        let o_nm = inside("square.origin_um".into(), o)?;
                        inside("square.origin_um + side_um".into(), [o[0] + side_um, o[1] + side_um])?;
                        Some(o_nm)
                    }
                    None => None,
                };
                cfg.path = PathSpec::Square { origin_nm, side_nm: side_um * 1000.0, edge_s: edge_ms * 1e-3 };
            }
            (None, Some(p)) => {
                let start_nm = inside("path.start_um".into(), p.start_um)?;
                if p.waypoints.is_empty() || p.waypoints.len() > 10_000 {
                    return Err(bad(
                        "path.waypoints",
                        format!("{} waypoints", p.waypoints.len()),
                        "1 ..= 10000 waypoints".into(),
                    ));
                }
                let mut wps = Vec::with_capacity(p.waypoints.len());
                for (i, w) in p.waypoints.iter().enumerate() {
                    let to = inside(format!("path.waypoints[{i}].to_um"), w.to_um)?;
                    let ms = num(&format!("path.waypoints[{i}].ms"), w.ms, 0.0, 100_000.0, true)?;
                    wps.push((to, ms * 1e-3));
                }
                cfg.path = PathSpec::Waypoints { start_nm, waypoints: wps };
            }
            (None, None) => {}
        }
        if let Some(d) = f.drift {
            if d.enabled == Some(false) {
                cfg.drift = Drift::none();
            }
            let dr = &mut cfg.drift;
            if let Some(v) = d.brightness_per_s {
                dr.brightness_per_s = num("drift.brightness_per_s", v, -1.0, 1.0, false)?;
            }
            if let Some(v) = d.contrast_per_s {
                dr.contrast_per_s = num("drift.contrast_per_s", v, -1.0, 1.0, false)?;
            }
            if let Some(v) = d.gain_per_s {
                dr.gain_per_s = num("drift.gain_per_s", v, -1.0, 1.0, false)?;
            }
            if let Some(v) = d.gain_sine_amplitude {
                dr.gain_sine_amplitude = num("drift.gain_sine_amplitude", v, 0.0, 0.5, false)?;
            }
            if let Some(v) = d.gain_sine_period_s {
                dr.gain_sine_period_s = num("drift.gain_sine_period_s", v, 0.0, 1e4, true)?;
            }
            let any_step = d.step_brightness.is_some() || d.step_contrast.is_some() || d.step_gain_factor.is_some();
            match (d.step_at_ms, any_step) {
                (Some(at), _) => {
                    dr.step = Some(DriftStep {
                        at_s: num("drift.step_at_ms", at, 0.0, 1e8, false)? * 1e-3,
                        brightness: num("drift.step_brightness", d.step_brightness.unwrap_or(0.0), -1.0, 1.0, false)?,
                        contrast: num("drift.step_contrast", d.step_contrast.unwrap_or(0.0), -1.0, 1.0, false)?,
                        gain_factor: num(
                            "drift.step_gain_factor",
                            d.step_gain_factor.unwrap_or(1.0),
                            0.1,
                            10.0,
                            false,
                        )?,
                    })
                }
                (None, true) => {
                    return Err(bad(
                        "drift.step_at_ms",
                        "missing".into(),
                        "a path time >= 0 ms when a step_* key is given".into(),
                    ))
                }
                (None, false) => {}
            }
        }
        if let Some(r) = f.robot {
            if r.ideal == Some(true) {
                cfg.robot = RobotConfig::ideal();
            }
            let rb = &mut cfg.robot;
            if let Some(v) = r.step_length_nm {
                rb.step_length_nm = num("robot.step_length_nm", v, 0.0, 1e6, true)?;
            }
            if let Some(v) = r.max_frequency_hz {
                rb.max_frequency_hz = num("robot.max_frequency_hz", v, 0.0, 1e6, true)?;
            }
            if let Some(v) = r.latency_us {
                rb.latency_s = num("robot.latency_us", v, 0.0, 1e6, false)? * 1e-6;
            }
            if let Some(v) = r.step_noise_rel {
                rb.step_noise_rel = num("robot.step_noise_rel", v, 0.0, 1.0, false)?;
            }
            if let Some(v) = r.cable_bias_nm_per_step {
                for (k, x) in v.iter().enumerate() {
                    num(&format!("robot.cable_bias_nm_per_step[{k}]"), *x, -1e4, 1e4, false)?;
                }
                rb.cable_bias_nm_per_step = v;
            }
            if let Some(v) = r.slip_probability_per_step {
                rb.slip_probability_per_step = num("robot.slip_probability_per_step", v, 0.0, 1.0, false)?;
            }
            if let Some(v) = r.slip_max_nm {
                rb.slip_max_nm = num("robot.slip_max_nm", v, 0.0, 1e5, false)?;
            }
        }
        if let Some(b) = f.brightness_contrast {
            if let Some(e) = b.enabled {
                cfg.bc.enabled = e;
            }
            if let Some(v) = b.filter {
                cfg.bc.filter = num("brightness_contrast.filter", v, 0.0, 1.0, true)?;
            }
            if let Some(v) = b.reference_lines {
                if !(1..=1000).contains(&v) {
                    return Err(bad("brightness_contrast.reference_lines", v.to_string(), "1 ..= 1000 lines".into()));
                }
                cfg.bc.reference_lines = v;
            }
        }
        if let Some(i) = f.init {
            match i.method.as_deref() {
                None | Some("truth") => {
                    if i.start_um.is_some() {
                        return Err(bad("init.start_um", "given".into(), "only with init.method = \"image\"".into()));
                    }
                }
                Some("image") => {
                    let half = sem_sim::SceneConfig::workcell().half_range_nm() / 1000.0;
                    let start_nm = match i.start_um {
                        Some(p) => {
                            if !p.iter().all(|v| v.is_finite() && v.abs() <= half) {
                                return Err(bad(
                                    "init.start_um",
                                    format!("[{}, {}]", p[0], p[1]),
                                    format!("each coordinate within +-{half} um (the working range)"),
                                ));
                            }
                            Some((p[0] * 1000.0, p[1] * 1000.0))
                        }
                        None => None,
                    };
                    cfg.init = super::Init::Image {
                        acq: Box::new(scan_firmware::acquire::AcquireConfig::indirect()),
                        start_nm,
                    };
                }
                Some(m) => return Err(bad("init.method", format!("\"{m}\""), "\"truth\" or \"image\"".into())),
            }
            if let Some(r) = i.recover {
                cfg.recover = r;
            }
        }
        if let Some(sl) = f.slip {
            let at = num("slip.at_ms", sl.at_ms, 0.0, 1e8, false)?;
            let dx = num("slip.dx_um", sl.dx_um.unwrap_or(0.0), -20.0, 20.0, false)?;
            let dy = num("slip.dy_um", sl.dy_um.unwrap_or(0.0), -20.0, 20.0, false)?;
            cfg.slip = Some(super::Slip { at_s: at * 1e-3, dx_nm: dx * 1000.0, dy_nm: dy * 1000.0 });
        }
        // Whatever the keys could not check alone (e.g. the drift's gain over the run's length).
        cfg.validate().map_err(|e| match e {
            ExpError::Setting { field, value, allowed } => bad(field, value, allowed),
            e => ScenarioError::Parse { source: src.clone(), message: e.to_string() },
        })?;
        Ok((cfg, ScenarioInfo { name: f.name, description: f.description }))
    }
}
