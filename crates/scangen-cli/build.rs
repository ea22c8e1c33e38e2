//! Build facts for `scangen --version`: the git revision of the checkout (the Verilator version comes from
//! `rtl_sim::VERILATOR_VERSION`, read by vl-bind from the runtime the models were built with).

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
    println!("cargo:rerun-if-changed=build.rs");
}
