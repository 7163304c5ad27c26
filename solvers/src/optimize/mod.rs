//! Optimization: problems built from a graph's marks (or closures), SQP with damped BFGS on
//! clarabel QP subproblems, and run histories that can be resumed.
//!
//! - `spec`, `functions`: problem definitions, evaluation records, and the model behind them.
//! - `problem`: [`Problem`] — scaling, caching by design point, evaluation counts, replay.
//! - `sqp`: [`sqp`] — the optimizer, its options, statuses and per-iteration observer.
//! - `history`: JSON-lines run histories, hot-start replay, atomic summaries.
//! - `subproblem`, `linesearch`: the SQP step (ordinary or elastic QP) and its line search.
//! - `qp`, `bfgs`: dense QPs (clarabel plus active-set polish) and the Hessian update.

mod bfgs;
mod error;
mod functions;
mod history;
mod linesearch;
mod problem;
mod qp;
mod spec;
mod sqp;
mod subproblem;

pub use error::OptimizeError;
pub use functions::{Functions, GraphFunctions, PrepareFn};
pub use history::{
    History, check_sizes, constraints_json, evaluation_from_json, evaluation_json, iteration_json, summary_json,
    variables_json,
};
pub use problem::Problem;
pub use spec::{
    ConstraintSpec, EvaluationKind, EvaluationRecord, Gradients, Outcome, ProblemSpec, ScaledGradients, ScaledValues,
    Values, VariableSpec, error_kind_name, rebuild_error,
};
pub use sqp::{Control, Iteration, Observer, SqpOptions, SqpReport, Status, sqp};
