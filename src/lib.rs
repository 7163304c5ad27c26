//! Anguilla: a computational-graph framework for multidisciplinary design optimization, and the
//! soft eel-robot co-design built on it. This crate is the command-line program; it re-exports
//! the library crates so that examples and tests can use one name.
//!
//! - [`graph`]: the expression graph, operation trait, derivatives and compiled programs.
//! - [`ops`]: the standard operation library.
//! - [`solvers`]: linear/nonlinear solvers, SQP, Levenberg–Marquardt.
//! - [`models`]: geometry, structure, benchmarks and the other disciplines.

pub use anguilla_graph as graph;
pub use anguilla_models as models;
pub use anguilla_ops as ops;
pub use anguilla_solvers as solvers;

/// The README's Rust example, compiled and run by `cargo test`.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeExample;

/// The code blocks of the model author's guide, compiled and run by `cargo test --doc` (each
/// includes the discipline of `examples/new_discipline/`).
#[cfg(doctest)]
#[doc = include_str!("../docs/model-authors.md")]
struct ModelAuthorsGuide;
