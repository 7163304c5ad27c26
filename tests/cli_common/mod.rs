//! Helpers shared by the command-line tests: the built binary, a fresh scratch directory,
//! running a command, reading JSON, and listing an output folder.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `anguilla` binary of this build.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_anguilla"))
}

/// An empty scratch directory `anguilla-<prefix>-<pid>-<name>` under the system temp dir.
pub fn tmp(prefix: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("anguilla-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `cmd` to completion.
pub fn run(cmd: &mut Command) -> Output {
    cmd.output().expect("run anguilla")
}

/// The JSON file at `path`.
pub fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The advisory lock file every run with `--out` keeps in its directory.
pub const LOCK_FILE: &str = ".anguilla.lock";

/// The file names in `dir`, sorted, without the lock file (anything else, hidden temporary
/// or staging names included, is listed).
pub fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != LOCK_FILE)
        .collect();
    v.sort();
    v
}
