//! The subcommands of `anguilla` (CLI.md), one file each with its clap `Args` and a
//! `run(args) -> Result<(), CliError>`, and the error type that carries the exit code.
//!
//! To add a command: a file with `FooArgs` (flattening [`run_dir::CommonArgs`] for
//! `--threads`) and `run`, a variant of [`Command`], and its arm in [`run`]. A command with
//! `--out DIR` runs its body in [`run_dir::run_in`], which locks the directory, stages the
//! results and moves them in on success, or leaves the directory as it was plus `error.txt`;
//! JSON files carry [`run_dir::provenance`]; progress goes through [`run_dir::log_line`]
//! (quiet when stderr is not a terminal). Commands print results to stdout with
//! [`print_line`] and return errors as [`CliError`]; `main` prints the message as one line on
//! stderr and exits with its code.

mod bench;
mod calibrate;
mod codesign;
mod discover;
mod expr;
mod geometry;
mod measured;
mod optimize;
mod predict;
mod problem_file;
pub mod run_dir;
mod simulate;
mod simulate_flow;
mod simulate_swim;
mod swim_output;
mod swim_settings;

use clap::{Parser, Subcommand};
use std::fmt;
use std::io::Write;

/// Exit code: the command failed (bad input, failed model).
pub const EXIT_ERROR: u8 = 1;
/// Exit code: a usage error (unknown flag, missing argument, malformed value).
pub const EXIT_USAGE: u8 = 2;
/// Exit code: `optimize` stopped without converging (its summary is still written).
pub const EXIT_NOT_CONVERGED: u8 = 3;

/// Computational-graph framework for multidisciplinary design optimization, and the soft
/// eel-robot co-design built on it.
///
/// Results go to stdout (JSON where stated), messages to stderr. Exit codes: 0 done, 1 error,
/// 2 usage, 3 an optimization that did not converge.
#[derive(Debug, Parser)]
#[command(name = "anguilla", version)]
pub struct Cli {
    /// The job to do.
    #[command(subcommand)]
    pub command: Command,
}

/// One subcommand per job.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Evaluate an expression at a point, with its gradient and optionally its Hessian (JSON).
    Expr(expr::ExprArgs),
    /// Run a fixed benchmark workload of BENCHMARKS.md (one JSON object per line).
    Bench(bench::BenchArgs),
    /// Evaluate the eel geometry for a design: geometry.json, module.vtu, body_panels.vtu and
    /// cross_sections.svg in --out.
    Geometry(geometry::GeometryArgs),
    /// Minimize a problem file's objective under its constraints (SQP), or fit its
    /// least-squares section (Levenberg-Marquardt); history and summary in --out.
    Optimize(optimize::OptimizeArgs),
    /// Run a virtual experiment: the module's bending curve, a coupon stress–stretch curve or
    /// the potential flow about a rigid body.
    Simulate(simulate::SimulateArgs),
    /// Fit a material law to measured coupon data: parameters, 95% intervals, RMSE and the
    /// parameter combinations the data cannot see (calibration.json, fit.svg in --out).
    Calibrate(calibrate::CalibrateArgs),
    /// What does the baseline get wrong, which extension explains it, and the held-out gain
    /// (report.json, report.md and plots in --out).
    Discover(discover::DiscoverArgs),
    /// Evaluate a discovery report's model at new rows (CSV with a predicted column on stdout).
    Predict(predict::PredictArgs),
    /// The eel robot's control co-design (the paper's Table II): SQP on the whole chain for the
    /// baseline control and the chosen parametrization; summary, history, report.md and plots
    /// in --out.
    Codesign(codesign::CodesignArgs),
}

/// Runs the chosen subcommand.
///
/// # Errors
/// The subcommand's error, with its exit code.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Expr(args) => expr::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Geometry(args) => geometry::run(args),
        Command::Optimize(args) => optimize::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Discover(args) => discover::run(args),
        Command::Predict(args) => predict::run(args),
        Command::Codesign(args) => codesign::run(args),
    }
}

/// A failed command: the exit code and the message `main` prints as one line on stderr.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CliError {
    /// The process exit code ([`EXIT_ERROR`] or [`EXIT_NOT_CONVERGED`]; usage errors are clap's).
    pub code: u8,
    /// What went wrong, naming the file and line, the column, the operation or the parameter.
    pub message: String,
}

impl CliError {
    /// An error with exit code 1.
    pub fn error(message: impl Into<String>) -> Self {
        CliError { code: EXIT_ERROR, message: message.into() }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for CliError {}

/// Writes one line to stdout and flushes it (so lines appear as they are produced).
///
/// # Errors
/// When stdout cannot be written (a closed pipe), as an error rather than a panic.
pub fn print_line(line: &str) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")
        .and_then(|()| out.flush())
        .map_err(|e| CliError::error(format!("cannot write to stdout: {e}")))
}
