//! Verilates `rtl/*.v` (top `scan_core`) and compiles the generated model, the Verilator runtime and the C shim
//! (`csrc/shim.cpp`) into one static library.
//!
//! * Verilator is found through `VERILATOR_ROOT` (its `bin/verilator`) or `PATH`; it must be 5.006 or newer.
//! * The RTL directory is `<workspace>/rtl`, or `SCAN_RTL_DIR` if set (used to run the test-suite against a
//!   deliberately broken copy of the RTL).
//! * Every RTL file is a `rerun-if-changed` input, so Rust-only edits never re-verilate.
//! * The generated model is compiled as one translation unit at -O3 with -fno-semantic-interposition: measured to
//!   be the difference between ~0.6 and ~0.9 of a plain C++ main loop (see ARCHITECTURE.md).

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

fn main() {
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").unwrap());
    let out = PathBuf::from(env::var("OUT_DIR").unwrap());
    let rtl = env::var("SCAN_RTL_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| manifest.join("../../rtl").canonicalize().expect("rtl/ directory"));
    println!("cargo:rerun-if-env-changed=SCAN_RTL_DIR");
    println!("cargo:rerun-if-env-changed=VERILATOR_ROOT");
    println!("cargo:rerun-if-changed=csrc/shim.cpp");
    println!("cargo:rerun-if-changed=csrc/shim.h");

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

    let mdir = out.join("verilated");
    let _ = fs::remove_dir_all(&mdir);
    let mut cmd = Command::new(&verilator);
    cmd.args(["--cc", "--trace", "--trace-structs", "-O3", "--x-assign", "fast", "--x-initial", "fast"])
        .args(["--no-timing", "-Wno-fatal", "-Wno-lint", "-Wno-style"])
        .args(["--top-module", "scan_core", "--prefix", "Vscan_core"])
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
            "verilator failed on {}:\n{}{}",
            rtl.display(),
            String::from_utf8_lossy(&st.stdout),
            String::from_utf8_lossy(&st.stderr)
        ));
    }

    // One translation unit: the generated model plus the shim that steps it.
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
    writeln!(unity, "#include \"{}\"", manifest.join("csrc/shim.cpp").display()).unwrap();
    let unity_path = out.join("scan_core_unity.cpp");
    fs::write(&unity_path, unity).unwrap();

    cc::Build::new()
        .cpp(true)
        .file(&unity_path)
        // The runtime does not survive a unity build (template specialisations); it is not on the hot path.
        .file(include.join("verilated.cpp"))
        .file(include.join("verilated_vcd_c.cpp"))
        .file(include.join("verilated_threads.cpp"))
        .include(&include)
        .include(include.join("vltstd"))
        .include(&mdir)
        .include(manifest.join("csrc"))
        .flag("-std=c++17")
        .opt_level(3)
        .flag("-fno-semantic-interposition")
        .flag("-fvisibility=hidden")
        .flag_if_supported("-Wno-unused-parameter")
        .flag_if_supported("-Wno-unused-variable")
        .flag_if_supported("-Wno-unused-but-set-variable")
        .flag_if_supported("-Wno-shadow")
        .flag_if_supported("-Wno-sign-compare")
        .define("VM_TRACE", "1")
        .define("VM_TRACE_VCD", "1")
        .define("VL_THREADED", "1")
        .warnings(false)
        .compile("scan_core_verilated");
    println!("cargo:rustc-link-lib=pthread");
}
