//! The `anguilla` command: one subcommand per job (CLI.md). Each parses its arguments, calls the
//! library and prints; `cli` holds the commands, their arguments and the exit codes.

mod cli;

use anguilla::models::bench::CountingAllocator;
use clap::Parser;
use std::io::Write;
use std::process::ExitCode;

/// Counts heap allocations, so that `anguilla bench` can report them per run.
#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator::new();

/// Heap allocations made by this process so far.
fn allocations() -> u64 {
    ALLOCATOR.allocations()
}

fn main() -> ExitCode {
    // Usage errors exit with code 2 from here (clap), `--help` and `--version` with 0.
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line, whatever the message carries; nothing to do if stderr is gone.
            let line = e.message.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join("; ");
            let _ = writeln!(std::io::stderr(), "error: {line}");
            ExitCode::from(e.code)
        }
    }
}
