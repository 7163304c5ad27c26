//! The conventions every command with `--out DIR` follows (CLI.md, "Conventions"), in one
//! place so that a new command inherits them instead of copying them:
//!
//! - [`run_in`] opens `--out` (creating it), takes an advisory lock on `DIR/.anguilla.lock` so
//!   that a second run on the same directory is refused with one line naming the lock, and
//!   runs the command's body with a [`RunDir`].
//! - Results are written through [`RunDir::write`] into a staging directory inside `DIR` and
//!   moved in (one rename each) only when the body succeeds; on error the directory is left as
//!   it was found, plus `error.txt` holding the one-line message. Files a run must keep live
//!   for `--resume` (a history, a checkpoint) are written in place through [`RunDir::path`].
//! - [`provenance`] is the `{"version", "command", "seed"}` object every JSON file carries.
//! - [`log_line`] writes progress and log lines to stderr only when it is a terminal.
//! - [`CommonArgs`] holds `--threads N`, which every command accepts.
//! - [`one_line`] folds a message into the single stderr line and `error.txt` line.

use super::CliError;
use anguilla::models::io::write_atomic;
use serde_json::{Value, json};
use std::fs::File;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

/// The lock file every run takes inside its `--out`.
pub const LOCK_FILE: &str = ".anguilla.lock";
/// The file holding the message of a failed run.
pub const ERROR_FILE: &str = "error.txt";
/// Prefix of the staging directories inside `--out` (one per running process).
const STAGING_PREFIX: &str = ".staging-";
/// The longest message written (a CSV cell of megabytes is cut, not echoed whole).
const MAX_MESSAGE_CHARS: usize = 600;

/// Flags every command accepts.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct CommonArgs {
    /// Threads for the parallel parts of the work (default 1: bitwise reproducible). Commands
    /// without parallel work accept it and run on one thread.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub threads: usize,
}

impl CommonArgs {
    /// The thread count, checked.
    ///
    /// # Errors
    /// `--threads 0`.
    pub fn threads(&self) -> Result<usize, CliError> {
        if self.threads == 0 {
            return Err(CliError::error("--threads: must be at least 1"));
        }
        Ok(self.threads)
    }
}

/// `{"version", "command", "seed"}`: the program's version, the command line as typed with the
/// program named `anguilla` (not the path it was started from), and the seed of its random
/// numbers (0 when it draws none).
pub fn provenance(seed: u64) -> Value {
    let mut command = String::from("anguilla");
    for a in std::env::args().skip(1) {
        command.push(' ');
        command.push_str(&a);
    }
    json!({"version": env!("CARGO_PKG_VERSION"), "command": command, "seed": seed})
}

/// Whether progress and log lines are shown (stderr is a terminal).
pub fn stderr_is_terminal() -> bool {
    std::io::stderr().is_terminal()
}

/// Writes a progress or log line to stderr when it is a terminal; nothing otherwise.
pub fn log_line(line: &str) {
    if stderr_is_terminal() {
        let _ = writeln!(std::io::stderr(), "{line}");
    }
}

/// The machine's physical memory in bytes (`MemTotal` of `/proc/meminfo`), when it can be
/// read: the ceiling of any memory budget a user passes.
pub fn physical_memory_bytes() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// `message` as one line: its lines joined with "; ", cut to a readable length (the cut is
/// marked with the number of characters left out).
pub fn one_line(message: &str) -> String {
    let line = message.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join("; ");
    let n = line.chars().count();
    if n <= MAX_MESSAGE_CHARS {
        return line;
    }
    let head: String = line.chars().take(MAX_MESSAGE_CHARS).collect();
    format!("{head}… ({} more characters)", n - MAX_MESSAGE_CHARS)
}

/// An open `--out` directory, locked for this run, with its staging area.
#[derive(Debug)]
pub struct RunDir {
    out: PathBuf,
    staging: PathBuf,
    staged: Vec<String>,
    /// Held for the lifetime of the run; the lock is released when the file is closed.
    _lock: File,
}

impl RunDir {
    /// Creates `out` if missing and locks it for this process.
    ///
    /// # Errors
    /// A directory that cannot be created, or one in use by another run (the message names
    /// the lock file).
    pub fn open(out: &Path) -> Result<RunDir, CliError> {
        std::fs::create_dir_all(out)
            .map_err(|e| CliError::error(format!("--out {}: cannot create the directory: {e}", out.display())))?;
        let lock_path = out.join(LOCK_FILE);
        let lock =
            std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(&lock_path).map_err(|e| {
                CliError::error(format!("--out {}: cannot open the lock file: {e}", lock_path.display()))
            })?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(CliError::error(format!(
                    "--out {}: in use by another run (it holds the lock {})",
                    out.display(),
                    lock_path.display()
                )));
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(CliError::error(format!(
                    "--out {}: cannot lock {}: {e}",
                    out.display(),
                    lock_path.display()
                )));
            }
        }
        // Staging directories of runs that were killed: nobody else holds the lock, so they
        // are nobody's.
        if let Ok(entries) = std::fs::read_dir(out) {
            for entry in entries.flatten() {
                if entry.file_name().to_string_lossy().starts_with(STAGING_PREFIX) {
                    let _ = std::fs::remove_dir_all(entry.path());
                }
            }
        }
        let staging = out.join(format!("{STAGING_PREFIX}{}", std::process::id()));
        Ok(RunDir { out: out.to_path_buf(), staging, staged: Vec::new(), _lock: lock })
    }

    /// The `--out` directory itself, for the files a run keeps live as it goes (a history
    /// appended per iteration, a checkpoint for `--resume`); everything else goes through
    /// [`write`](Self::write).
    pub fn path(&self) -> &Path {
        &self.out
    }

    /// Where a result called `name` is staged, for writers that take a path (the file must be
    /// written there before the run ends; it moves into `--out` on success). A name may lie in
    /// a subdirectory (`frames/swim_0000.vtu`); the subdirectory is created in `--out` when the
    /// results move in.
    ///
    /// # Errors
    /// The staging directory cannot be created.
    pub fn staged_path(&mut self, name: &str) -> Result<PathBuf, CliError> {
        let parent = self.staging.join(name).parent().map(Path::to_path_buf).unwrap_or_else(|| self.staging.clone());
        std::fs::create_dir_all(&parent)
            .map_err(|e| CliError::error(format!("{}: cannot create: {e}", parent.display())))?;
        if !self.staged.iter().any(|n| n == name) {
            self.staged.push(name.to_string());
        }
        Ok(self.staging.join(name))
    }

    /// Stages the result `name` (it moves into `--out` when the run succeeds).
    ///
    /// # Errors
    /// The file cannot be written (the message names it as it will be in `--out`).
    pub fn write(&mut self, name: &str, contents: impl AsRef<[u8]>) -> Result<(), CliError> {
        let path = self.staged_path(name)?;
        write_atomic(&path, contents.as_ref())
            .map_err(|e| CliError::error(format!("{}: cannot write: {e}", self.out.join(name).display())))
    }

    /// Moves every staged result into `--out` and removes the `error.txt` of an earlier failed
    /// run. Called by [`run_in`] after a successful body; a body may call it earlier (before
    /// printing its result) and go on staging.
    ///
    /// # Errors
    /// A rename that fails.
    pub fn commit(&mut self) -> Result<(), CliError> {
        for name in std::mem::take(&mut self.staged) {
            let to = self.out.join(&name);
            if let Some(parent) = to.parent() {
                std::fs::create_dir_all(parent)
                    .map_err(|e| CliError::error(format!("{}: cannot create: {e}", parent.display())))?;
            }
            std::fs::rename(self.staging.join(&name), &to)
                .map_err(|e| CliError::error(format!("{}: cannot move into place: {e}", to.display())))?;
        }
        let _ = std::fs::remove_dir_all(&self.staging);
        match std::fs::remove_file(self.out.join(ERROR_FILE)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(CliError::error(format!("{}: cannot remove: {e}", self.out.join(ERROR_FILE).display())))
            }
            _ => Ok(()),
        }
    }

    /// Drops what was staged and writes `error.txt` with the message (one line).
    pub fn fail(&mut self, error: &CliError) {
        let _ = std::fs::remove_dir_all(&self.staging);
        self.staged.clear();
        let _ = write_atomic(&self.out.join(ERROR_FILE), format!("{}\n", one_line(&error.message)).as_bytes());
    }
}

/// Runs a command's `body` in `--out`: opens and locks the directory, and on success moves
/// the staged results in; on error leaves the directory as it was plus `error.txt`.
///
/// # Errors
/// The body's error (after `error.txt` is written), or the directory's (unusable or locked;
/// then nothing is written).
pub fn run_in<T>(out: &Path, body: impl FnOnce(&mut RunDir) -> Result<T, CliError>) -> Result<T, CliError> {
    let mut dir = RunDir::open(out)?;
    let result = body(&mut dir).and_then(|v| dir.commit().map(|()| v));
    if let Err(e) = &result {
        dir.fail(e);
    }
    result
}

/// Writes `error.txt` for a usage error when the command line names `--out DIR` (and the
/// directory is not in use by another run).
pub fn record_usage_error(args: &[std::ffi::OsString], message: &str) {
    let mut out = None;
    for (k, a) in args.iter().enumerate() {
        let a = a.to_string_lossy();
        if a == "--out" {
            out = args.get(k + 1).map(PathBuf::from);
        } else if let Some(v) = a.strip_prefix("--out=") {
            out = Some(PathBuf::from(v));
        }
    }
    if let Some(out) = out
        && let Ok(mut dir) = RunDir::open(&out)
    {
        dir.fail(&CliError { code: super::EXIT_USAGE, message: message.to_string() });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_messages_are_cut_to_one_readable_line() {
        assert_eq!(one_line("a\n\n  b \n"), "a; b");
        let long = "x".repeat(10_000_000);
        let line = one_line(&long);
        assert!(line.len() < 1000, "{}", line.len());
        assert!(line.ends_with(&format!("({} more characters)", 10_000_000 - MAX_MESSAGE_CHARS)));
    }

    #[test]
    fn a_failed_body_leaves_the_directory_as_it_was_plus_error_txt() {
        let out = std::env::temp_dir().join(format!("anguilla-run-dir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        run_in(&out, |d| d.write("a.txt", "first")).unwrap();
        let r: Result<(), _> = run_in(&out, |d| {
            d.write("a.txt", "second")?;
            Err(CliError::error("bad\ninput"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "first");
        assert_eq!(std::fs::read_to_string(out.join(ERROR_FILE)).unwrap(), "bad; input\n");
        // A second lock on the same directory is refused while the first is held.
        let held = RunDir::open(&out).unwrap();
        let refused = RunDir::open(&out).unwrap_err();
        assert!(refused.message.contains(LOCK_FILE), "{}", refused.message);
        drop(held);
        run_in(&out, |d| d.write("a.txt", "third")).unwrap();
        assert!(!out.join(ERROR_FILE).exists());
        let names: Vec<String> =
            std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        assert!(names.iter().all(|n| n == "a.txt" || n == LOCK_FILE), "{names:?}");
        let _ = std::fs::remove_dir_all(&out);
    }
}
