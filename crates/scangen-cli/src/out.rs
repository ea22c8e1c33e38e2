//! Output places: the `--out DIR` folder every file-writing command uses, single output files (`--vcd`,
//! `--report`), and errors that name the path.
//!
//! Every command checks all the files it is going to write *before* it starts its run: an existing file is
//! refused unless `--force` (a global option) is given, so a long run never ends in a refusal and nothing is
//! overwritten silently.

use std::path::{Path, PathBuf};

use crate::ui;

/// An output folder: `--out DIR`, or `out/<command>/` by default; created.
#[derive(Clone, Debug)]
pub struct OutDir {
    dir: PathBuf,
}

impl OutDir {
    /// Create the folder and check that none of `files` exists in it (unless `--force`).
    pub fn prepare(out: Option<&Path>, command: &str, files: &[&str]) -> Result<OutDir, String> {
        let dir = out.map(Path::to_path_buf).unwrap_or_else(|| Path::new("out").join(command));
        std::fs::create_dir_all(&dir).map_err(|e| format!("--out {}: cannot create the folder: {e}", dir.display()))?;
        if !dir.is_dir() {
            return Err(format!("--out {}: not a folder", dir.display()));
        }
        let d = OutDir { dir };
        for f in files {
            fresh(&d.dir.join(f), "--out")?;
        }
        Ok(d)
    }

    /// The path of `name` in the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// Refuse `path` if it exists (unless `--force`); `opt` is the option that named it, for the message.
pub fn fresh(path: &Path, opt: &str) -> Result<(), String> {
    if path.exists() && !ui::globals().force {
        return Err(format!("{opt}: {} exists; give --force to overwrite it, or choose another place", path.display()));
    }
    Ok(())
}

/// A single output file (`--vcd`, `--report`): refused if it exists (unless `--force`), its folder created.
pub fn fresh_file(path: &Path, opt: &str) -> Result<(), String> {
    fresh(path, opt)?;
    if path.is_dir() {
        return Err(format!("{opt} {}: is a folder, not a file", path.display()));
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|e| format!("{opt} {}: cannot create the folder {}: {e}", path.display(), parent.display()))?;
    }
    Ok(())
}

/// Name the path in an IO error.
pub fn io_at(path: &Path) -> impl FnOnce(std::io::Error) -> String + '_ {
    move |e| format!("{}: {e}", path.display())
}
