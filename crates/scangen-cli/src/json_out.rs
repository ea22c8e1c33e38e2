//! The JSON documents the commands print with `--json`: every one carries `schema_version` and `command`, and
//! follows `docs/schema/<command>.schema.json` (JSON Schema draft 2020-12; `tests/schema.rs` validates each
//! command's output against its schema).
//!
//! Conventions: quantities carry their unit in the key (`_nm`, `_ms`, `_hz` ...); a pair or triple of values is
//! an object with labelled members (`{"x": .., "y": ..}`), never a positional array; a value that could not be
//! computed (NaN) is `null`.

use serde_json::Value;

/// Version of the document layout; bumped when a key changes meaning or disappears.
pub const SCHEMA_VERSION: u32 = 1;

/// `body` with `schema_version` and `command` set.
pub fn document(command: &str, mut body: Value) -> Value {
    if let Value::Object(m) = &mut body {
        m.insert("schema_version".into(), SCHEMA_VERSION.into());
        m.insert("command".into(), command.into());
    }
    body
}

/// Print the document of `command` to stdout.
pub fn print(command: &str, body: Value) -> Result<(), serde_json::Error> {
    println!("{}", serde_json::to_string_pretty(&document(command, body))?);
    Ok(())
}

/// An (x, y) pair as a labelled object; NaN becomes null.
pub fn xy(x: f64, y: f64) -> Value {
    serde_json::json!({"x": crate::cmd_plot::num(x), "y": crate::cmd_plot::num(y)})
}
