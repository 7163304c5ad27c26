//! Benchmark B0 of BENCHMARKS.md (per-node overhead of a compiled program), run with
//! `cargo bench --bench b0`; prints the same JSON line as `anguilla bench B0`.

use anguilla::models::bench::{BenchOptions, Benchmark, CountingAllocator, run_benchmark};
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator::new();

fn allocations() -> u64 {
    ALLOCATOR.allocations()
}

fn main() -> ExitCode {
    let options = BenchOptions { size: None, allocations, ..BenchOptions::default() };
    let result = run_benchmark(Benchmark::B0, &options, &mut |record| match serde_json::to_string(record) {
        Ok(line) => println!("{line}"),
        Err(e) => eprintln!("error: cannot write the JSON: {e}"),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: B0: {e}");
            ExitCode::FAILURE
        }
    }
}
