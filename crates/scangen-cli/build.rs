//! Build facts for `scangen --version`: the git revision of the checkout and the Verilator version the RTL model
//! is built with (the same Verilator rtl-sim's build finds: `$VERILATOR_ROOT/bin/verilator`, else `PATH`).

use std::path::PathBuf;
use std::process::Command;

fn run(cmd: &mut Command) -> Option<String> {
    let o = cmd.output().ok()?;
    o.status.success().then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn main() {
    let rev = run(Command::new("git").args(["rev-parse", "--short=12", "HEAD"]));
    let dirty = run(Command::new("git").args(["status", "--porcelain", "--untracked-files=no"]))
        .map(|s| !s.is_empty())
        .unwrap_or(false);
    let rev = match rev {
        Some(r) if dirty => format!("{r}-dirty"),
        Some(r) => r,
        None => "unknown (not built from a git checkout)".into(),
    };
    println!("cargo:rustc-env=SCANGEN_GIT_REV={rev}");
    if let Some(gd) = run(Command::new("git").args(["rev-parse", "--absolute-git-dir"])) {
        let gd = PathBuf::from(gd);
        for f in ["HEAD", "logs/HEAD", "index"] {
            if gd.join(f).exists() {
                println!("cargo:rerun-if-changed={}", gd.join(f).display());
            }
        }
    }
    let verilator = std::env::var_os("VERILATOR_ROOT")
        .map(|r| PathBuf::from(r).join("bin").join("verilator"))
        .unwrap_or_else(|| PathBuf::from("verilator"));
    let v = run(Command::new(&verilator).arg("--version")).unwrap_or_else(|| "Verilator not found".into());
    println!("cargo:rustc-env=SCANGEN_VERILATOR={v}");
    println!("cargo:rerun-if-env-changed=VERILATOR_ROOT");
    println!("cargo:rerun-if-env-changed=PATH");
    println!("cargo:rerun-if-changed=build.rs");
}
