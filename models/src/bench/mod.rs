//! The fixed benchmark workloads of BENCHMARKS.md, shared by `anguilla bench` and the
//! `benches/` targets, each producing the JSON record BENCHMARKS.md fixes.
//!
//! A workload that does not exist yet reports itself as `not_available` with the reason. To add
//! one: a file `bN.rs` with its options, report and `run_bN`, a variant of [`BenchRecord`], and
//! its arm in [`run_benchmark`].

mod b0;
mod b1;
mod b2;
mod b3;
mod b4;
mod b5;
mod counting;

pub use b0::{B0Graph, B0Options, B0Report, build_b0, run_b0};
pub use b1::{B1Graph, B1Options, B1Report, build_b1, parse_b1_sizes, reference_energy, run_b1_size};
pub use b2::{B2Options, B2Report, b2_problem, run_b2};
pub use b3::{B3Graph, B3Options, B3Report, b3_implicit_options, build_b3, negative_laplacian, run_b3};
pub use b4::{B4Record, HS_PROBLEMS, HsProblem, hs_problem, run_b4, run_b4_problem};
pub use b5::{B5Graph, B5Options, B5Report, build_b5, run_b5};
pub use counting::CountingAllocator;

use crate::error::ModelError;
use serde::Serialize;
use std::fmt;
use std::str::FromStr;

/// Returns the number of heap allocations made so far, from a counting global allocator the
/// binary installs (for example [`CountingAllocator`]); workloads report differences of it.
pub type AllocationCounter = fn() -> u64;

/// One of the fixed benchmarks of BENCHMARKS.md.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Benchmark {
    /// Per-node overhead of a compiled program.
    B0,
    /// Neo-Hookean energy and gradient from fine-grained operations.
    B1,
    /// Nearly incompressible cantilever: FEM solve and adjoint.
    B2,
    /// Implicit-operation adjoint cost and factorization reuse (Bratu).
    B3,
    /// SQP on Hock–Schittkowski problems.
    B4,
    /// Unsteady panel method.
    B5,
    /// End-to-end co-design.
    B6,
}

impl Benchmark {
    /// Every benchmark, in order.
    pub const ALL: [Benchmark; 7] =
        [Benchmark::B0, Benchmark::B1, Benchmark::B2, Benchmark::B3, Benchmark::B4, Benchmark::B5, Benchmark::B6];

    /// The name, `"B0"` … `"B6"`.
    pub fn name(self) -> &'static str {
        match self {
            Benchmark::B0 => "B0",
            Benchmark::B1 => "B1",
            Benchmark::B2 => "B2",
            Benchmark::B3 => "B3",
            Benchmark::B4 => "B4",
            Benchmark::B5 => "B5",
            Benchmark::B6 => "B6",
        }
    }
}

impl fmt::Display for Benchmark {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A benchmark name that is not `B0` … `B6`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown benchmark '{0}' (expected B0 … B6)")]
pub struct UnknownBenchmark(pub String);

impl FromStr for Benchmark {
    type Err = UnknownBenchmark;
    /// Parses `B0` … `B6`, ignoring case.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Benchmark::ALL
            .into_iter()
            .find(|b| b.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| UnknownBenchmark(s.to_string()))
    }
}

/// Settings shared by every workload.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// The workload size, read by each benchmark in its own way (B0: elements per value, a
    /// positive integer; 1 means scalars; B3: interior grid points per side, default 320);
    /// `None` for the default size.
    pub size: Option<String>,
    /// The allocation counter of the running binary.
    pub allocations: AllocationCounter,
    /// B5: solver steps per actuation cycle (`--steps-per-cycle`; `None` for 30).
    pub steps_per_cycle: Option<usize>,
    /// B5: cycles from rest (`--cycles`; `None` for 1).
    pub cycles: Option<usize>,
    /// B5: carried states the reverse sweep stores at once (`--checkpoints`; `None` for 64).
    pub checkpoints: Option<usize>,
}

impl Default for BenchOptions {
    /// Default sizes, no allocation counter (it reads 0).
    fn default() -> Self {
        BenchOptions { size: None, allocations: || 0, steps_per_cycle: None, cycles: None, checkpoints: None }
    }
}

/// A benchmark that cannot run yet, as a record.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NotAvailable {
    /// The benchmark's name.
    pub bench: &'static str,
    /// Always `"not_available"`.
    pub status: &'static str,
    /// Why.
    pub reason: &'static str,
}

/// One JSON record (one output line) of a benchmark, with the field names BENCHMARKS.md fixes.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum BenchRecord {
    /// B0's measurement.
    B0(B0Report),
    /// One mesh size of B1.
    B1(B1Report),
    /// B2's measurement.
    B2(B2Report),
    /// B3's measurement.
    B3(B3Report),
    /// B4's record of one problem.
    B4(B4Record),
    /// B5's measurement.
    B5(B5Report),
    /// A benchmark that does not exist yet.
    NotAvailable(NotAvailable),
}

/// The memory a `--size` may imply (bytes, estimated): a larger workload is refused before
/// anything is allocated.
pub const BENCH_MEMORY_BUDGET_BYTES: f64 = 8.0 * 1024.0 * 1024.0 * 1024.0;
/// Estimated bytes per hexahedral cell of B1/B2 (element tangents, assembly and factor).
const BYTES_PER_HEX_CELL: f64 = 20e3;
/// Estimated bytes per unknown of B3's grid (matrix, factor and work arrays).
const BYTES_PER_GRID_UNKNOWN: f64 = 2e3;

/// Refuses a workload whose estimated memory exceeds [`BENCH_MEMORY_BUDGET_BYTES`].
fn check_memory(bench: &str, options: &BenchOptions, bytes: f64) -> Result<(), ModelError> {
    if bytes.is_finite() && bytes <= BENCH_MEMORY_BUDGET_BYTES {
        return Ok(());
    }
    Err(ModelError::InvalidOption {
        option: "--size".into(),
        message: format!(
            "{bench} at size '{}' needs about {:.3e} GiB of memory, more than the {} GiB a benchmark may use",
            options.size.as_deref().unwrap_or("default"),
            bytes / 1024f64.powi(3),
            BENCH_MEMORY_BUDGET_BYTES / 1024f64.powi(3)
        ),
    })
}

/// Runs one benchmark, passing each record to `emit` as it is produced (some benchmarks
/// produce one per problem).
///
/// # Errors
/// [`ModelError::InvalidOption`] for a `size` the benchmark cannot read; errors of the
/// workload's model otherwise.
pub fn run_benchmark(
    bench: Benchmark,
    options: &BenchOptions,
    emit: &mut dyn FnMut(&BenchRecord),
) -> Result<(), ModelError> {
    let reason = match bench {
        Benchmark::B0 => {
            let mut b0 = B0Options::default();
            if let Some(size) = &options.size {
                b0.elements =
                    size.parse().ok().filter(|&n: &usize| n > 0).ok_or_else(|| ModelError::InvalidOption {
                        option: "--size".into(),
                        message: format!(
                            "B0 takes the number of elements per value (a positive integer), got '{size}'"
                        ),
                    })?;
            }
            // Every node of the chain holds a value (and its tape entries) of `elements` numbers.
            check_memory("B0", options, 64.0 * b0.nodes as f64 * b0.elements as f64)?;
            emit(&BenchRecord::B0(run_b0(&b0, options.allocations)?));
            return Ok(());
        }
        Benchmark::B1 => {
            let mut b1 = B1Options::default();
            if let Some(size) = &options.size {
                b1.sizes = parse_b1_sizes(size)?;
            }
            for [a, b, c] in &b1.sizes {
                check_memory("B1", options, BYTES_PER_HEX_CELL * *a as f64 * *b as f64 * *c as f64)?;
            }
            for size in b1.sizes {
                emit(&BenchRecord::B1(run_b1_size(size, b1.repetitions)?));
            }
            return Ok(());
        }
        Benchmark::B2 => {
            let mut b2 = B2Options::default();
            if let Some(size) = &options.size {
                let cells: Vec<usize> = size.split('x').filter_map(|v| v.parse().ok()).filter(|&n| n > 0).collect();
                b2.cells = <[usize; 3]>::try_from(cells).map_err(|_| ModelError::InvalidOption {
                    option: "--size".into(),
                    message: format!("B2 takes the cells as NXxNYxNZ (default 40x8x8), got '{size}'"),
                })?;
            }
            let [a, b, c] = b2.cells;
            check_memory("B2", options, BYTES_PER_HEX_CELL * a as f64 * b as f64 * c as f64)?;
            emit(&BenchRecord::B2(run_b2(&b2)?));
            return Ok(());
        }
        Benchmark::B3 => {
            let mut b3 = B3Options::default();
            if let Some(size) = &options.size {
                b3.n = size.parse().ok().filter(|&n: &usize| n > 0).ok_or_else(|| ModelError::InvalidOption {
                    option: "--size".into(),
                    message: format!("B3 takes the interior grid points per side (a positive integer), got '{size}'"),
                })?;
            }
            // n² unknowns of a five-point Laplacian and its sparse factor.
            check_memory("B3", options, BYTES_PER_GRID_UNKNOWN * b3.n as f64 * b3.n as f64)?;
            emit(&BenchRecord::B3(run_b3(&b3)?));
            return Ok(());
        }
        Benchmark::B4 => {
            if let Some(size) = &options.size {
                return Err(ModelError::InvalidOption {
                    option: "--size".into(),
                    message: format!("B4 has one fixed size (the twelve problems), got '{size}'"),
                });
            }
            return run_b4(&mut |r| emit(&BenchRecord::B4(r)));
        }
        Benchmark::B5 => {
            if let Some(size) = &options.size {
                return Err(ModelError::InvalidOption {
                    option: "--size".into(),
                    message: format!(
                        "B5 is sized by --steps-per-cycle S and --cycles C (the mesh is fixed), got '{size}'"
                    ),
                });
            }
            let defaults = B5Options::default();
            let b5 = B5Options {
                steps_per_cycle: options.steps_per_cycle.unwrap_or(defaults.steps_per_cycle),
                cycles: options.cycles.unwrap_or(defaults.cycles),
                checkpoints: options.checkpoints.unwrap_or(defaults.checkpoints),
                ..defaults
            };
            emit(&BenchRecord::B5(run_b5(&b5)?));
            return Ok(());
        }
        Benchmark::B6 => "the eel co-design does not exist yet",
    };
    emit(&BenchRecord::NotAvailable(NotAvailable { bench: bench.name(), status: "not_available", reason }));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_ignoring_case() {
        for b in Benchmark::ALL {
            assert_eq!(b.name().parse::<Benchmark>(), Ok(b));
            assert_eq!(b.name().to_lowercase().parse::<Benchmark>(), Ok(b));
        }
        assert_eq!("B7".parse::<Benchmark>(), Err(UnknownBenchmark("B7".into())));
    }

    #[test]
    fn missing_workloads_say_so() {
        let options = BenchOptions::default();
        let mut records = Vec::new();
        run_benchmark(Benchmark::B6, &options, &mut |r| records.push(r.clone())).unwrap();
        let line = serde_json::to_string(&records[0]).unwrap();
        assert_eq!(line, r#"{"bench":"B6","status":"not_available","reason":"the eel co-design does not exist yet"}"#);
    }

    #[test]
    fn b5_takes_steps_and_cycles_not_a_size() {
        let options = BenchOptions { size: Some("456".into()), ..BenchOptions::default() };
        let e = run_benchmark(Benchmark::B5, &options, &mut |_| panic!("nothing runs")).unwrap_err();
        assert!(e.to_string().starts_with("--size: B5 is sized by --steps-per-cycle"), "{e}");
        let options = BenchOptions { cycles: Some(0), ..BenchOptions::default() };
        let e = run_benchmark(Benchmark::B5, &options, &mut |_| panic!("nothing runs")).unwrap_err();
        assert!(e.to_string().starts_with("--cycles"), "{e}");
    }

    #[test]
    fn b3_reads_its_grid_size() {
        let options = BenchOptions { size: Some("12".into()), ..BenchOptions::default() };
        let mut records = Vec::new();
        run_benchmark(Benchmark::B3, &options, &mut |r| records.push(r.clone())).unwrap();
        let BenchRecord::B3(r) = &records[0] else { panic!("a B3 record: {records:?}") };
        assert_eq!(r.states, 144);
        let options = BenchOptions { size: Some("-3".into()), ..BenchOptions::default() };
        let e = run_benchmark(Benchmark::B3, &options, &mut |_| {}).unwrap_err();
        assert!(e.to_string().starts_with("--size: B3 takes the interior grid points per side"), "{e}");
    }

    #[test]
    fn a_size_beyond_the_memory_budget_is_refused_before_allocating() {
        for (bench, size) in
            [(Benchmark::B0, "100000000000"), (Benchmark::B1, "100000x100000x100000"), (Benchmark::B3, "4000000000")]
        {
            let options = BenchOptions { size: Some(size.into()), ..BenchOptions::default() };
            let e = run_benchmark(bench, &options, &mut |_| panic!("nothing runs")).unwrap_err();
            assert!(e.to_string().contains("GiB of memory"), "{bench}: {e}");
        }
    }

    #[test]
    fn a_bad_size_is_an_invalid_option() {
        let options = BenchOptions { size: Some("20x10x10".into()), ..BenchOptions::default() };
        let e = run_benchmark(Benchmark::B0, &options, &mut |_| {}).unwrap_err();
        assert!(e.to_string().starts_with("--size: B0 takes"), "{e}");
    }
}
