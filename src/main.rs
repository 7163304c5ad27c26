//! The `anguilla` command: one subcommand per job (CLI.md). Each parses its arguments, calls the
//! library and prints; `cli` holds the commands, their arguments and the exit codes.

mod cli;

use anguilla::models::bench::CountingAllocator;
use clap::Parser;
use clap::error::ErrorKind;
use std::io::Write;
use std::process::ExitCode;

/// Counts heap allocations, so that `anguilla bench` can report them per run.
#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator::new();

/// Heap allocations made by this process so far.
fn allocations() -> u64 {
    ALLOCATOR.allocations()
}

/// One line for a usage error: clap's message without its usage block and help hint.
fn usage_message(e: &clap::Error) -> String {
    if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
        return "a subcommand is required (the list is in --help)".into();
    }
    let text = e.render().to_string();
    let kept: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:"))
        .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
        .collect();
    let line = kept.join(" ");
    line.strip_prefix("error: ").unwrap_or(&line).to_string()
}

fn main() -> ExitCode {
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let parsed = match cli::Cli::try_parse_from(&args) {
        Ok(parsed) => parsed,
        Err(e) if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) => e.exit(),
        Err(e) => {
            let message = cli::run_dir::one_line(&usage_message(&e));
            cli::run_dir::record_usage_error(&args, &message);
            let _ = writeln!(std::io::stderr(), "error: {message}");
            return ExitCode::from(cli::EXIT_USAGE);
        }
    };
    match cli::run(parsed) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line, whatever the message carries; nothing to do if stderr is gone.
            let _ = writeln!(std::io::stderr(), "error: {}", cli::run_dir::one_line(&e.message));
            ExitCode::from(e.code)
        }
    }
}
