//! Optimization: problems built from a graph's marks (or closures), SQP with damped BFGS on
//! clarabel QP subproblems, and run histories that can be resumed.
//!
//! - `problem`: [`Problem`] — scaling, caching by design point, evaluation counts, replay.
//! - `sqp`: [`sqp`] — the optimizer, its options, statuses and per-iteration observer.
//! - `history`: JSON-lines run histories, hot-start replay, atomic summaries.
//! - `qp`, `bfgs`: the QP subproblem (clarabel plus active-set polish) and the Hessian update.

mod bfgs;
mod error;
mod history;
mod problem;
mod qp;
mod sqp;

pub use error::OptimizeError;
pub use history::{
    History, check_sizes, constraints_json, evaluation_from_json, evaluation_json, iteration_json, summary_json,
    variables_json, write_atomic,
};
pub use problem::{
    ConstraintSpec, EvaluationKind, EvaluationRecord, Functions, Gradients, GraphFunctions, Outcome, Problem,
    ProblemSpec, ScaledGradients, ScaledValues, Values, VariableSpec, error_kind_name, rebuild_error,
};
pub use sqp::{Control, Iteration, Observer, SqpOptions, SqpReport, Status, sqp};
