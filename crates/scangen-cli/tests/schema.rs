//! Every command's `--json` document validates against its documented schema, docs/schema/<command>.schema.json
//! (JSON Schema draft 2020-12), on short runs; and the schemas are strict enough to catch what issue 15 was
//! about (a missing `schema_version`, an undocumented key, a positional array where a labelled object belongs).

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn schema(command: &str) -> Value {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/schema").join(format!("{command}.schema.json"));
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn validator(command: &str) -> jsonschema::Validator {
    let s = schema(command);
    jsonschema::meta::validate(&s).unwrap_or_else(|e| panic!("{command}.schema.json is not a valid schema: {e}"));
    jsonschema::draft202012::new(&s).unwrap_or_else(|e| panic!("{command}.schema.json: {e}"))
}

fn errors(v: &jsonschema::Validator, doc: &Value) -> Vec<String> {
    v.iter_errors(doc).map(|e| format!("{} at {}", e, e.instance_path)).collect()
}

fn out_dir(name: &str) -> String {
    let d = std::env::temp_dir().join(format!("scangen-schema-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d.to_str().unwrap().to_string()
}

/// Run `scangen <args> --json`, check the exit status and validate stdout against `command`'s schema.
fn validated(command: &str, args: &[&str]) -> Value {
    let o = Command::new(env!("CARGO_BIN_EXE_scangen")).args(args).arg("--json").output().expect("run scangen");
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    assert!(o.stderr.is_empty() || !String::from_utf8_lossy(&o.stderr).contains('\r'), "a progress bar in a pipe");
    let doc: Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    let errs = errors(&validator(command), &doc);
    assert!(errs.is_empty(), "{args:?} does not follow {command}.schema.json:\n{}", errs.join("\n"));
    assert_eq!(doc["command"], command);
    assert_eq!(doc["schema_version"], 1);
    doc
}

#[test]
fn cosim_single_and_covered_seed_ranges() {
    validated("cosim", &["cosim", "--cycles", "20000", "--seed", "3"]);
    let j = validated("cosim", &["cosim", "--cycles", "5000", "--seeds", "1..3", "--coverage", "--jobs", "1"]);
    assert_eq!(j["runs"].as_array().unwrap().len(), 2);
}

#[test]
fn scan_and_bench() {
    validated("scan", &["scan", "--mode", "both", "--n", "16"]);
    let j = validated("bench", &["bench", "--cycles", "1000", "--trace", "1000", "--reps", "1"]);
    // The ids are the schema's (validated); their order and completeness are `tests/bench_cli.rs`'s to check.
    let ids: std::collections::BTreeSet<&str> =
        j["rows"].as_array().unwrap().iter().map(|r| r["id"].as_str().unwrap()).collect();
    assert_eq!(ids.len(), j["rows"].as_array().unwrap().len(), "one row per id");
}

#[test]
fn errmap_track_crlb() {
    let o = out_dir("errmap");
    validated(
        "errmap",
        &["errmap", "--golden-only", "--grid", "3", "--repeats", "2", "--target-stderr-nm", "0", "--out", &o],
    );
    let o = out_dir("track");
    validated(
        "track",
        &["track", "--golden-only", "--duration-ms", "20", "--sweep", "100", "--refine", "0", "--out", &o],
    );
    let o = out_dir("crlb");
    let j = validated(
        "crlb",
        &[
            "crlb",
            "--golden-only",
            "--currents",
            "50",
            "--updates",
            "2",
            "--oracle-pairs",
            "1",
            "--mc-draws",
            "10",
            "--out",
            &o,
        ],
    );
    assert!(j["points"][0]["crlb_nm"]["x"].as_f64().unwrap() > 0.0, "labelled x/y, not [x, y]");
}

#[test]
fn square_rotate_image() {
    let o = out_dir("square");
    let j = validated(
        "square",
        &["square", "--golden-only", "--side-um", "2", "--edge-ms", "10", "--seed", "4", "--out", &o],
    );
    let bc = &j["brightness_contrast"];
    assert!(bc["drift_at_end"]["detector_gain_factor"].is_number() && bc["firmware_final"]["contrast"].is_number());
    assert!(bc["final_rel_err"]["pmax"].is_number());
    let o = out_dir("rotate");
    validated(
        "rotate",
        &[
            "rotate",
            "--golden-only",
            "--rate-dps",
            "1440",
            "--turns",
            "0.2",
            "--sweep",
            "2000",
            "--refine",
            "0",
            "--sweep-ms",
            "10",
            "--out",
            &o,
        ],
    );
    let o = out_dir("image");
    validated(
        "image",
        &["image", "--fov-um", "200", "--roi", "4096,4096,12288,12288", "--width", "32", "--height", "16", "--out", &o],
    );
}

#[test]
fn acquire_single_run_and_sweep() {
    let o = out_dir("acquire");
    let j = validated("acquire", &["acquire", "--golden-only", "--seed", "2", "--out", &o]);
    assert_eq!(j["figures"].as_array().unwrap().len(), 6, "three figures, PNG and SVG each");
    validated("acquire", &["acquire", "--golden-only", "--seeds", "2..3"]);
}

/// The schemas catch the faults issue 15 listed: each mutation of a valid document must be rejected.
#[test]
fn the_schemas_reject_undocumented_and_positional_layouts() {
    let o = out_dir("square-mut");
    let good = validated("square", &["square", "--golden-only", "--side-um", "2", "--edge-ms", "10", "--out", &o]);
    let v = validator("square");
    type Mutation = (&'static str, fn(&mut Value));
    let mutations: [Mutation; 4] = [
        ("no schema_version", |d| {
            d.as_object_mut().unwrap().remove("schema_version");
        }),
        ("an undocumented key", |d| d["surprise"] = 1.into()),
        ("drift_at_end as a positional array", |d| {
            d["brightness_contrast"]["drift_at_end"] = serde_json::json!([0.1, 0.2, 1.0])
        }),
        ("another command's name", |d| d["command"] = "track".into()),
    ];
    for (what, mutate) in mutations {
        let mut d = good.clone();
        mutate(&mut d);
        assert!(!errors(&v, &d).is_empty(), "the square schema accepted {what}");
    }
    let v = validator("bench");
    let doc = serde_json::json!({"schema_version": 1, "command": "bench", "cycles": 1000, "trace": 1000, "reps": 1,
        "seed": 1, "mismatching_cycles": 0, "rows": [{"id": "plain C++ Verilator loop (ceiling)", "loop": "x",
        "seconds": 1.0, "cycles_per_second": 1.0, "ratio_to_plain_cpp": 1.0}]});
    assert!(!errors(&v, &doc).is_empty(), "a bench row keyed by a sentence was accepted");
}

/// One schema per command, each named after it.
#[test]
fn every_command_has_a_schema() {
    for c in ["cosim", "scan", "bench", "errmap", "track", "crlb", "square", "rotate", "acquire", "image"] {
        let s = schema(c);
        assert_eq!(s["$schema"], "https://json-schema.org/draft/2020-12/schema", "{c}");
        validator(c);
    }
}
