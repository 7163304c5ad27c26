//! B0 of BENCHMARKS.md: the per-node overhead of a compiled program — a chain of cheap
//! elementwise operations on scalars (or tiny arrays), compiled once and run many times.

use super::AllocationCounter;
use crate::error::ModelError;
use anguilla_graph::{Array, Graph, GraphError, Program, VarId};
use anguilla_ops::{atan, cos, exp, mul, sin, sub, tanh};
use serde::Serialize;
use std::time::Instant;

/// Options of the B0 workload.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct B0Options {
    /// Operations in the graph (default 10⁴).
    pub nodes: usize,
    /// Elements of every value: 1 for scalars (shape `[]`), otherwise a 1-d array (default 1).
    pub elements: usize,
    /// Timed runs, split into `batches` equal batches (default 2000; rounded up to a multiple of
    /// `batches`).
    pub runs: usize,
    /// Batches the runs are timed in; `ns_per_node` is the median over batches (default 20).
    pub batches: usize,
}

impl Default for B0Options {
    fn default() -> Self {
        B0Options { nodes: 10_000, elements: 1, runs: 2_000, batches: 20 }
    }
}

/// The B0 graph: inputs `x` and `y` and the output of the chain.
#[derive(Clone, Debug)]
pub struct B0Graph {
    /// The graph.
    pub graph: Graph,
    /// First input (the workload sets it in [0.5, 1]).
    pub x: VarId,
    /// Second input (the workload sets it in [0, 1]).
    pub y: VarId,
    /// The last value of the chain.
    pub output: VarId,
}

/// Builds the B0 chain: `nodes` operations, each one elementwise operation applied to the
/// previous value, cycling through sin, ·x, +y, tanh, exp, −y, atan, cos.
///
/// Every operation reads an input leaf or the previous value (none is constant, so the
/// compiled program runs all of them), and the cycle keeps values within [−2, 3] for
/// x ∈ [0.5, 1] and y ∈ [0, 1], so a run never meets a domain error or overflow.
///
/// # Errors
/// [`ModelError::InvalidOption`] when `nodes` or `elements` is 0; graph errors from the
/// builders otherwise (none are expected).
pub fn build_b0(nodes: usize, elements: usize) -> Result<B0Graph, ModelError> {
    if nodes == 0 || elements == 0 {
        return Err(ModelError::InvalidOption {
            option: "b0".into(),
            message: format!("needs at least one node and one element, got {nodes} nodes of {elements} elements"),
        });
    }
    let mut g = Graph::new();
    let value = |v: f64| if elements == 1 { Array::scalar(v) } else { Array::filled([elements], v) };
    let x = g.input_with("x", value(0.9));
    let y = g.input_with("y", value(0.3));
    let mut v = x;
    for k in 0..nodes {
        v = step(&mut g, k % 8, v, x, y)?;
    }
    Ok(B0Graph { graph: g, x, y, output: v })
}

fn step(g: &mut Graph, kind: usize, v: VarId, x: VarId, y: VarId) -> Result<VarId, GraphError> {
    match kind {
        0 => sin(g, v),
        1 => mul(g, v, x),
        2 => anguilla_graph::add(g, v, y),
        3 => tanh(g, v),
        4 => exp(g, v),
        5 => sub(g, v, y),
        6 => atan(g, v),
        _ => cos(g, v),
    }
}

/// What B0 measured: the JSON line of BENCHMARKS.md plus the batch layout and the fastest
/// batch.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct B0Report {
    /// Always `"B0"`.
    pub bench: &'static str,
    /// Operations a run executes.
    pub nodes: usize,
    /// Timed runs.
    pub runs: usize,
    /// Median over batches of wall time per run and operation, in nanoseconds.
    pub ns_per_node: f64,
    /// Heap allocations during the timed runs (input updates included) divided by the runs;
    /// the target is 0.
    pub allocations_per_run: f64,
    /// Elements of every value (1 = scalars).
    pub elements: usize,
    /// Batches the runs were timed in.
    pub batches: usize,
    /// The fastest batch's wall time per run and operation, in nanoseconds.
    pub ns_per_node_min: f64,
}

/// Runs B0: builds and compiles the chain once, then times `runs` runs, each after setting
/// new input values (alternating between two points), and counts the heap allocations the
/// runs make with `allocations`.
///
/// # Errors
/// [`ModelError::InvalidOption`] for zero nodes, elements, runs or batches; evaluation errors
/// from the program (none are expected).
pub fn run_b0(options: &B0Options, allocations: AllocationCounter) -> Result<B0Report, ModelError> {
    if options.batches == 0 || options.runs == 0 {
        return Err(ModelError::InvalidOption {
            option: "b0".into(),
            message: format!(
                "needs at least one run and one batch, got {} runs in {} batches",
                options.runs, options.batches
            ),
        });
    }
    let b = build_b0(options.nodes, options.elements)?;
    let mut program = Program::compile(&b.graph, &[b.output])?;
    let nodes = program.n_steps();
    let per_batch = options.runs.div_ceil(options.batches);
    let runs = per_batch * options.batches;
    let xs = [vec![0.9; options.elements], vec![0.6; options.elements]];
    let ys = [vec![0.3; options.elements], vec![0.8; options.elements]];
    let mut batch_ns = Vec::with_capacity(options.batches);

    let before = allocations();
    for _ in 0..options.batches {
        let start = Instant::now();
        for r in 0..per_batch {
            program.set(b.x, &xs[r % 2])?;
            program.set(b.y, &ys[r % 2])?;
            program.run()?;
        }
        batch_ns.push(start.elapsed().as_nanos() as f64);
    }
    let allocated = allocations() - before;

    batch_ns.sort_by(f64::total_cmp);
    let mid = batch_ns.len() / 2;
    let median = if batch_ns.len() % 2 == 1 { batch_ns[mid] } else { 0.5 * (batch_ns[mid - 1] + batch_ns[mid]) };
    let per_node = |ns: f64| ns / (per_batch * nodes) as f64;
    Ok(B0Report {
        bench: "B0",
        nodes,
        runs,
        ns_per_node: per_node(median),
        allocations_per_run: allocated as f64 / runs as f64,
        elements: options.elements,
        batches: options.batches,
        ns_per_node_min: per_node(batch_ns[0]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicU64, Ordering};

    #[test]
    fn the_chain_has_the_requested_nodes_and_stays_finite() {
        for elements in [1, 3] {
            let b = build_b0(1003, elements).unwrap();
            let mut program = Program::compile(&b.graph, &[b.output]).unwrap();
            assert_eq!(program.n_steps(), 1003);
            for (x, y) in [(0.5, 0.0), (1.0, 1.0), (0.5, 1.0), (1.0, 0.0)] {
                program.set(b.x, &vec![x; elements]).unwrap();
                program.set(b.y, &vec![y; elements]).unwrap();
                program.run().unwrap();
                assert!(program.get(b.output).unwrap().iter().all(|v| v.is_finite() && v.abs() <= 3.0));
            }
        }
    }

    #[test]
    fn zero_sizes_are_refused() {
        assert!(matches!(build_b0(0, 1), Err(ModelError::InvalidOption { .. })));
        let options = B0Options { batches: 0, ..B0Options::default() };
        assert!(matches!(run_b0(&options, || 0), Err(ModelError::InvalidOption { .. })));
    }

    #[test]
    fn the_report_counts_runs_in_whole_batches() {
        let options = B0Options { nodes: 64, runs: 10, batches: 4, ..B0Options::default() };
        // A counter that advances by one per reading: the runs "allocated" once.
        static READINGS: AtomicU64 = AtomicU64::new(0);
        let r = run_b0(&options, || READINGS.fetch_add(1, Ordering::Relaxed)).unwrap();
        assert_eq!((r.nodes, r.runs, r.batches), (64, 12, 4));
        assert_eq!(r.allocations_per_run, 1.0 / 12.0);
        assert!(r.ns_per_node.is_finite() && r.ns_per_node >= r.ns_per_node_min);
    }
}
