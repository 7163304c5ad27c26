//! `anguilla bench`: runs the fixed benchmark workloads of BENCHMARKS.md and prints one JSON
//! object per line.

use super::{CliError, print_line};
use anguilla::models::bench::{BenchOptions, Benchmark, run_benchmark};
use clap::Args;

/// Arguments of `anguilla bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// B0 … B6 (any case), or all (every one in order). B6 runs `codesign --parametrization
    /// multilevel` at its defaults in a scratch directory (minutes).
    #[arg(value_name = "NAME", value_parser = parse_selection)]
    pub name: Selection,
    /// Workload size, read by each benchmark in its own way (B0: elements per value, default 1
    /// = scalars).
    #[arg(long)]
    pub size: Option<String>,
    /// B5: solver steps per actuation cycle (default 30).
    #[arg(long, value_name = "S")]
    pub steps_per_cycle: Option<usize>,
    /// B5: actuation cycles from rest (default 1).
    #[arg(long, value_name = "C")]
    pub cycles: Option<usize>,
    /// B5: carried states the reverse sweep of the march stores at once (default 64).
    #[arg(long, value_name = "K")]
    pub checkpoints: Option<usize>,
    /// `--threads`.
    #[command(flatten)]
    pub common: super::run_dir::CommonArgs,
}

/// Which benchmarks to run.
#[derive(Clone, Debug)]
pub enum Selection {
    /// One benchmark.
    One(Benchmark),
    /// Every benchmark, in order.
    All,
}

fn parse_selection(text: &str) -> Result<Selection, String> {
    if text.eq_ignore_ascii_case("all") {
        return Ok(Selection::All);
    }
    text.parse().map(Selection::One).map_err(|_: anguilla::models::bench::UnknownBenchmark| {
        format!("unknown benchmark '{text}' (expected B0 … B6 or all)")
    })
}

/// Runs the selected benchmarks, printing each record as it is produced.
///
/// # Errors
/// Exit code 1 when a workload fails or `--size` does not fit it.
pub fn run(args: BenchArgs) -> Result<(), CliError> {
    args.common.threads()?;
    let selected = match args.name {
        Selection::One(b) => vec![b],
        Selection::All => Benchmark::ALL.to_vec(),
    };
    let options = BenchOptions {
        size: args.size,
        allocations: crate::allocations,
        steps_per_cycle: args.steps_per_cycle,
        cycles: args.cycles,
        checkpoints: args.checkpoints,
    };
    for bench in selected {
        if bench == Benchmark::B6 {
            print_line(&super::codesign::bench_b6()?.to_string())?;
            continue;
        }
        let mut printed = Ok(());
        run_benchmark(bench, &options, &mut |record| {
            if printed.is_ok() {
                printed = serde_json::to_string(record)
                    .map_err(|e| CliError::error(format!("{bench}: cannot write the JSON: {e}")))
                    .and_then(|line| print_line(&line));
            }
        })
        .map_err(|e| CliError::error(format!("{bench}: {e}")))?;
        printed?;
    }
    Ok(())
}
