//! Solvers for Anguilla graphs: linear solvers (faer dense and sparse), nonlinear solvers for
//! implicit operations, SQP on clarabel QPs, and Levenberg–Marquardt least squares.
//!
//! - `optimize`: optimization problems from graph marks, SQP, run histories and hot starts.
#![warn(missing_docs)]

mod optimize;

pub use optimize::{
    ConstraintSpec, Control, EvaluationKind, EvaluationRecord, Functions, Gradients, GraphFunctions, History,
    Iteration, Observer, OptimizeError, Outcome, Problem, ProblemSpec, ScaledGradients, ScaledValues, SqpOptions,
    SqpReport, Status, Values, VariableSpec, constraints_json, error_kind_name, evaluation_from_json, evaluation_json,
    iteration_json, rebuild_error, sqp, summary_json, variables_json, write_atomic,
};
