//! The fixed benchmark workloads of BENCHMARKS.md, shared by `anguilla bench` and the
//! `benches/` targets, each producing the JSON record BENCHMARKS.md fixes.
//!
//! A workload that does not exist yet reports itself as `not_available` with the reason. To add
//! one: a file `bN.rs` with its options, report and `run_bN`, a variant of [`BenchRecord`], and
//! its arm in [`run_benchmark`].

mod b0;
mod b1;
mod b4;
mod counting;

pub use b0::{B0Graph, B0Options, B0Report, build_b0, run_b0};
pub use b1::{B1Graph, B1Options, B1Report, build_b1, parse_b1_sizes, reference_energy, run_b1_size};
pub use b4::{B4Record, HS_PROBLEMS, HsProblem, hs_problem, run_b4, run_b4_problem};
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
    /// positive integer; 1 means scalars); `None` for the default size.
    pub size: Option<String>,
    /// The allocation counter of the running binary.
    pub allocations: AllocationCounter,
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
    /// B4's record of one problem.
    B4(B4Record),
    /// A benchmark that does not exist yet.
    NotAvailable(NotAvailable),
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
            emit(&BenchRecord::B0(run_b0(&b0, options.allocations)?));
            return Ok(());
        }
        Benchmark::B1 => {
            let mut b1 = B1Options::default();
            if let Some(size) = &options.size {
                b1.sizes = parse_b1_sizes(size)?;
            }
            for size in b1.sizes {
                emit(&BenchRecord::B1(run_b1_size(size, b1.repetitions)?));
            }
            return Ok(());
        }
        Benchmark::B2 => "the hyperelastic FEM structure model and the Newton solver do not exist yet",
        Benchmark::B3 => "implicit operations with a Newton solver and sparse factorizations do not exist yet",
        Benchmark::B4 => {
            if let Some(size) = &options.size {
                return Err(ModelError::InvalidOption {
                    option: "--size".into(),
                    message: format!("B4 has one fixed size (the twelve problems), got '{size}'"),
                });
            }
            return run_b4(&mut |r| emit(&BenchRecord::B4(r)));
        }
        Benchmark::B5 => "the fluid model does not exist yet",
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
        let options = BenchOptions { size: None, allocations: || 0 };
        let mut records = Vec::new();
        run_benchmark(Benchmark::B5, &options, &mut |r| records.push(r.clone())).unwrap();
        let line = serde_json::to_string(&records[0]).unwrap();
        assert_eq!(line, r#"{"bench":"B5","status":"not_available","reason":"the fluid model does not exist yet"}"#);
    }

    #[test]
    fn a_bad_size_is_an_invalid_option() {
        let options = BenchOptions { size: Some("20x10x10".into()), allocations: || 0 };
        let e = run_benchmark(Benchmark::B0, &options, &mut |_| {}).unwrap_err();
        assert!(e.to_string().starts_with("--size: B0 takes"), "{e}");
    }
}
