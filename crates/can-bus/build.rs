//! Verilates `rtl/can/can_tx.v` and compiles it with the shim `csrc/can_shim.cpp` into `libcan_tx_verilated.a`.
//! The Verilator runtime (verilated.cpp) is not compiled here: it comes from `rtl-sim`'s library, which this
//! crate depends on, so that a binary linking both models holds one runtime. This is a hand-written minimal shim
//! (one model, no trace); see ARCHITECTURE.md.

use std::env;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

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
    fail("Verilator not found: can-bus needs Verilator >= 5.006 on PATH or in $VERILATOR_ROOT/bin (apt-get install verilator)");
}

fn main() {
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").unwrap());
    let out = PathBuf::from(env::var("OUT_DIR").unwrap());
    let rtl = manifest.join("../../rtl/can").canonicalize().expect("rtl/can directory");
    let src = rtl.join("can_tx.v");
    println!("cargo:rerun-if-changed={}", src.display());
    println!("cargo:rerun-if-changed=csrc/can_shim.cpp");
    println!("cargo:rerun-if-env-changed=VERILATOR_ROOT");
    let verilator = find_verilator();
    let root = env::var("VERILATOR_ROOT").ok().map(PathBuf::from).unwrap_or_else(|| {
        let o = Command::new(&verilator).arg("--getenv").arg("VERILATOR_ROOT").output().expect("verilator --getenv");
        PathBuf::from(String::from_utf8_lossy(&o.stdout).trim())
    });
    let include = root.join("include");
    let mdir = out.join("verilated_can_tx");
    let _ = fs::remove_dir_all(&mdir);
    let st = Command::new(&verilator)
        .args(["--cc", "-O3", "--x-assign", "fast", "--x-initial", "fast", "--no-timing", "-Wno-fatal"])
        .args(["--top-module", "can_tx", "--prefix", "Vcan_tx", "-Mdir"])
        .arg(&mdir)
        .arg(&src)
        .output()
        .unwrap_or_else(|e| fail(&format!("cannot run verilator: {e}")));
    if !st.status.success() {
        fail(&format!(
            "verilator failed on {}:\n{}{}",
            src.display(),
            String::from_utf8_lossy(&st.stdout),
            String::from_utf8_lossy(&st.stderr)
        ));
    }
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
    writeln!(unity, "#include \"{}\"", manifest.join("csrc/can_shim.cpp").display()).unwrap();
    let unity_path = out.join("can_tx_unity.cpp");
    fs::write(&unity_path, unity).unwrap();
    cc::Build::new()
        .cpp(true)
        .include(&include)
        .include(include.join("vltstd"))
        .include(&mdir)
        .flag("-std=c++17")
        .opt_level(3)
        .flag("-fvisibility=hidden")
        .define("VM_TRACE", "0")
        .define("VL_THREADED", "1")
        .define("VL_USER_STOP", "1")
        .warnings(false)
        .file(&unity_path)
        .compile("can_tx_verilated");
}
