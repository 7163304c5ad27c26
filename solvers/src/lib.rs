//! Solvers for Anguilla graphs: linear solvers (faer dense and sparse), nonlinear solvers for
//! implicit operations, SQP on clarabel QPs, and Levenberg–Marquardt least squares.
//!
//! - `linear`: faer sparse LU / Cholesky and dense LU behind the graph's `LinearSolver` trait.
//! - `nonlinear`: Newton with line search and bounds, Gauss–Seidel / Jacobi over blocks, and
//!   bracketed scalar search behind the graph's `NonlinearSolver` trait.
//! - `implicit`: one-line `ImplicitOptions` (Newton and automatic linear solves) for
//!   implicit operations.
//! - `optimize`: optimization problems from graph marks, SQP, run histories and hot starts.
//! - `least_squares`: Levenberg–Marquardt with bounds, covariance and identifiability.
#![warn(missing_docs)]

mod implicit;
mod least_squares;
mod linear;
mod nonlinear;
mod optimize;

pub use implicit::{implicit_options, implicit_options_using, implicit_options_with};
pub use least_squares::{
    ClosureResiduals, EvaluationLog, FitStatistics, GraphResiduals, Identifiability, LmIteration, LmObserver,
    LmOptions, LmReport, LmStop, MultiStartRun, RecordingResiduals, Residuals, fit_statistics, levenberg_marquardt,
    lm_iteration_json, lm_summary_json, multi_start, spread_starts,
};
pub use linear::{DENSE_FILL_MAX_N, DENSE_THRESHOLD, FaerLinearSolver, linear_solver};
pub use nonlinear::{
    BlockOptions, BoundEnforcement, Bracket, BracketOptions, BracketedSearch, GaussSeidel, Jacobi, LineSearch, Newton,
    NewtonOptions,
};
pub use optimize::{
    ConstraintSpec, Control, EvaluationKind, EvaluationRecord, Functions, Gradients, GraphFunctions, History,
    Iteration, Observer, OptimizeError, Outcome, PrepareFn, Problem, ProblemSpec, ScaledGradients, ScaledValues,
    SqpOptions, SqpReport, Status, Values, VariableSpec, check_sizes, constraints_json, error_kind_name,
    evaluation_from_json, evaluation_json, iteration_json, rebuild_error, sqp, summary_json, variables_json,
};
