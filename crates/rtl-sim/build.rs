//! Verilates `rtl/*.v` (top `scan_core`) and compiles the generated models, the Verilator runtime and the C shim
//! (`csrc/`) into one static library.
//!
//! * Verilator is found through `VERILATOR_ROOT` (its `bin/verilator`) or `PATH`; it must be 5.006 or newer.
//! * The RTL directory is `<workspace>/rtl`, or `SCAN_RTL_DIR` if set (used to run the test-suite against a
//!   deliberately broken copy of the RTL).
//! * Every RTL file is a `rerun-if-changed` input, so Rust-only edits never re-verilate.
//! * The default model is compiled as one translation unit at -O3 with -fno-semantic-interposition: measured to
//!   be the difference between ~0.6 and ~0.9 of a plain C++ main loop (see ARCHITECTURE.md).
//! * Features (all off by default, so that the normal build and every mutant rebuild pay for one model only):
//!   - `variants`: four more models, each its own translation unit at -O1: `x-unique` (default depths,
//!     `--x-assign unique --x-initial unique`, for seeded random reset values), `depth-min` / `depth-max` (the
//!     three FIFO depths at 2 / 64, also X-unique) and `fault-credit` (X-unique, `+define+SCAN_FAULT_CREDIT`: one
//!     result credit too many, so that the RTL invariant check must fire);
//!   - `coverage`: the default model carries Verilator line and toggle coverage (-O1; `make coverage-rtl`);
//!   - `fst`: every model traces FST instead of VCD (Verilator generates one trace format per model).

use std::env;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

const MIN_VERSION: (u32, u32) = (5, 6);

fn fail(msg: &str) -> ! {
    eprintln!("\nerror: {msg}\n");
    panic!("{msg}");
}

fn find_verilator() -> PathBuf {
    if let Ok(root) = env::var("VERILATOR_ROOT") {
        let p = Path::new(&root).join("bin").join("verilator");
        if p.exists() {
            return p;
        }
    }
    if let Ok(path) = env::var("PATH") {
        for dir in env::split_paths(&path) {
            let p = dir.join("verilator");
            if p.is_file() {
                return p;
            }
        }
    }
    fail(
        "Verilator not found: rtl-sim needs Verilator >= 5.006 on PATH or in $VERILATOR_ROOT/bin. \
         On Debian/Ubuntu: `apt-get install verilator` (or run `make deps`).",
    );
}

fn parse_version(s: &str) -> Option<(u32, u32)> {
    // "Verilator 5.006 2023-01-22 rev (Debian 5.006-3)"
    let v = s.split_whitespace().nth(1)?;
    let mut it = v.split('.');
    let major = it.next()?.parse().ok()?;
    let minor = it.next()?.chars().take_while(|c| c.is_ascii_digit()).collect::<String>().parse().ok()?;
    Some((major, minor))
}

/// One Verilated model of scan_core.
struct Model {
    /// Variant name as the Rust side knows it (`rtl_sim::Variant`), a C identifier.
    id: &'static str,
    /// Extra Verilator arguments (X handling, parameters, defines, coverage).
    args: Vec<String>,
}

fn main() {
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").unwrap());
    let out = PathBuf::from(env::var("OUT_DIR").unwrap());
    let rtl = env::var("SCAN_RTL_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| manifest.join("../../rtl").canonicalize().expect("rtl/ directory"));
    println!("cargo:rerun-if-env-changed=SCAN_RTL_DIR");
    println!("cargo:rerun-if-env-changed=VERILATOR_ROOT");
    for f in ["shim.cpp", "shim.h", "shim_common.h", "shim_model.inc", "vl_hooks.h"] {
        println!("cargo:rerun-if-changed=csrc/{f}");
    }
    let variants = env::var_os("CARGO_FEATURE_VARIANTS").is_some();
    let coverage = env::var_os("CARGO_FEATURE_COVERAGE").is_some();
    let fst = env::var_os("CARGO_FEATURE_FST").is_some();

    let mut sources: Vec<PathBuf> = fs::read_dir(&rtl)
        .unwrap_or_else(|e| fail(&format!("cannot read RTL directory {}: {e}", rtl.display())))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "v"))
        .collect();
    sources.sort();
    if !sources.iter().any(|p| p.file_name().is_some_and(|n| n == "scan_core.v")) {
        fail(&format!("{} has no scan_core.v", rtl.display()));
    }
    for s in &sources {
        println!("cargo:rerun-if-changed={}", s.display());
    }

    let verilator = find_verilator();
    let vout = Command::new(&verilator)
        .arg("--version")
        .output()
        .unwrap_or_else(|e| fail(&format!("cannot run {}: {e}", verilator.display())));
    let vstr = String::from_utf8_lossy(&vout.stdout).to_string();
    match parse_version(&vstr) {
        Some(v) if v >= MIN_VERSION => {}
        Some(v) => fail(&format!(
            "{} is version {}.{:03}; rtl-sim needs Verilator >= {}.{:03}",
            verilator.display(),
            v.0,
            v.1,
            MIN_VERSION.0,
            MIN_VERSION.1
        )),
        None => fail(&format!("cannot parse Verilator version from `{}`", vstr.trim())),
    }
    let root = env::var("VERILATOR_ROOT").ok().map(PathBuf::from).unwrap_or_else(|| {
        let o = Command::new(&verilator).arg("--getenv").arg("VERILATOR_ROOT").output().expect("verilator --getenv");
        PathBuf::from(String::from_utf8_lossy(&o.stdout).trim())
    });
    let include = root.join("include");
    if !include.join("verilated.h").exists() {
        fail(&format!("Verilator runtime headers not found in {}", include.display()));
    }

    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let x_unique = ["--x-assign", "unique", "--x-initial", "unique"];
    let mut primary_args = s(&["--x-assign", "fast", "--x-initial", "fast"]);
    if coverage {
        primary_args.extend(s(&["--coverage-line", "--coverage-toggle"]));
    }
    let mut extra: Vec<Model> = Vec::new();
    if variants {
        extra.push(Model { id: "x_unique", args: s(&x_unique) });
        for (id, d) in [("depth_min", 2), ("depth_max", 64)] {
            let mut a = s(&x_unique);
            for p in ["TASK_DEPTH", "RES_DEPTH", "PIX_DEPTH"] {
                a.push(format!("-G{p}={d}"));
            }
            extra.push(Model { id, args: a });
        }
        let mut a = s(&x_unique);
        a.push("+define+SCAN_FAULT_CREDIT".into());
        extra.push(Model { id: "fault_credit", args: a });
    }

    let trace_flag = if fst { "--trace-fst" } else { "--trace" };
    let verilate = |id: &str, args: &[String]| -> (PathBuf, String) {
        let prefix = if id == "default" { "Vscan_core".to_string() } else { format!("Vsc_{id}") };
        let mdir = out.join(format!("verilated_{id}"));
        let _ = fs::remove_dir_all(&mdir);
        let mut cmd = Command::new(&verilator);
        cmd.args(["--cc", trace_flag, "--trace-structs", "-O3"])
            .args(args)
            .args(["--no-timing", "-Wno-fatal", "-Wno-lint", "-Wno-style"])
            .args(["--top-module", "scan_core", "--prefix", &prefix])
            .arg("-Mdir")
            .arg(&mdir)
            .arg(format!("-I{}", rtl.display()));
        let vlt = rtl.join("lint.vlt");
        if vlt.exists() {
            println!("cargo:rerun-if-changed={}", vlt.display());
            cmd.arg(&vlt);
        }
        cmd.args(&sources);
        let st = cmd.output().unwrap_or_else(|e| fail(&format!("cannot run verilator: {e}")));
        if !st.status.success() {
            fail(&format!(
                "verilator ({id}) failed on {}:\n{}{}",
                rtl.display(),
                String::from_utf8_lossy(&st.stdout),
                String::from_utf8_lossy(&st.stderr)
            ));
        }
        // One translation unit per model: the generated code plus the shim's per-model half.
        let mut gen: Vec<PathBuf> = fs::read_dir(&mdir)
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "cpp"))
            .collect();
        gen.sort();
        let mut unity = String::new();
        for g in &gen {
            writeln!(unity, "#include \"{}\"", g.display()).unwrap();
        }
        writeln!(unity, "#include \"{}\"", mdir.join(format!("{prefix}.h")).display()).unwrap();
        writeln!(
            unity,
            "#define SC_MODEL {prefix}\n#define SC_FACTORY sc_factory_{id}\n#define SC_FACTORY_T ScCore_{id}"
        )
        .unwrap();
        writeln!(unity, "#include \"{}\"", manifest.join("csrc/shim_model.inc").display()).unwrap();
        let unity_path = out.join(format!("scan_core_{id}_unity.cpp"));
        fs::write(&unity_path, unity).unwrap();
        (unity_path, format!("SC_VARIANT({id}, sc_factory_{id})\n"))
    };

    let (primary_unity, mut list) = verilate("default", &primary_args);
    let mut extra_units = Vec::new();
    for m in &extra {
        let (u, l) = verilate(m.id, &m.args);
        extra_units.push(u);
        list.push_str(&l);
    }
    fs::write(out.join("sc_variants.inc"), &list).unwrap();
    let names: Vec<&str> = std::iter::once("default").chain(extra.iter().map(|m| m.id)).collect();
    fs::write(
        out.join("variants.rs"),
        format!(
            "/// Models compiled into this build, in `sc_new` index order.\npub const BUILT: &[&str] = &{names:?};\n"
        ),
    )
    .unwrap();

    let base = |opt: u32| {
        let mut b = cc::Build::new();
        b.cpp(true)
            .include(&include)
            .include(include.join("vltstd"))
            .include(manifest.join("csrc"))
            .include(&out)
            .flag("-std=c++17")
            .flag("-include")
            .flag(manifest.join("csrc/vl_hooks.h").to_str().unwrap())
            .opt_level(opt)
            .flag("-fno-semantic-interposition")
            .flag("-fvisibility=hidden")
            .flag_if_supported("-Wno-unused-parameter")
            .flag_if_supported("-Wno-unused-variable")
            .flag_if_supported("-Wno-unused-but-set-variable")
            .flag_if_supported("-Wno-shadow")
            .flag_if_supported("-Wno-sign-compare")
            .define("VM_TRACE", "1")
            .define(if fst { "VM_TRACE_FST" } else { "VM_TRACE_VCD" }, "1")
            .define("SC_TRACE_FST", if fst { "1" } else { "0" })
            .define("SC_COVERAGE", if coverage { "1" } else { "0" })
            .define("VL_THREADED", "1")
            .define("VL_USER_STOP", "1")
            .warnings(false);
        if coverage {
            b.define("VM_COVERAGE", "1");
        }
        b
    };

    // The variants: -O1 (they run short tests; -O3 would add ~40 s each to the build).
    let mut objects = Vec::new();
    if !extra_units.is_empty() {
        let mut b = base(1);
        b.debug(false);
        for u in &extra_units {
            b.file(u);
        }
        objects = b.compile_intermediates();
    }

    // Coverage: -O0. Toggle coverage makes ~5.5 MB of C++ (per-bit checks), which at -O1 takes many minutes.
    let mut b = base(if coverage { 0 } else { 3 });
    if coverage {
        b.debug(false);
    }
    b.file(&primary_unity)
        .file(manifest.join("csrc/shim.cpp"))
        // The runtime does not survive a unity build (template specialisations); it is not on the hot path.
        .file(include.join("verilated.cpp"))
        .file(include.join("verilated_threads.cpp"));
    if fst {
        b.file(include.join("verilated_fst_c.cpp"));
    } else {
        b.file(include.join("verilated_vcd_c.cpp"));
    }
    if coverage {
        b.file(include.join("verilated_cov.cpp"));
    }
    b.objects(&objects).compile("scan_core_verilated");
    println!("cargo:rustc-link-lib=pthread");
    if fst {
        println!("cargo:rustc-link-lib=z");
    }
}
