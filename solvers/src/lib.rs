//! Solvers for Anguilla graphs: linear solvers (faer dense and sparse), nonlinear solvers for
//! implicit operations, SQP on clarabel QPs, and Levenberg–Marquardt least squares.
//!
//! - `linear`: faer sparse LU / Cholesky and dense LU behind the graph's `LinearSolver` trait.
//! - `nonlinear`: Newton with line search and bounds, Gauss–Seidel / Jacobi over blocks, and
//!   bracketed scalar search behind the graph's `NonlinearSolver` trait.
#![warn(missing_docs)]

mod linear;
mod nonlinear;

pub use linear::{DENSE_FILL_MAX_N, DENSE_THRESHOLD, FaerLinearSolver, linear_solver};
pub use nonlinear::{
    BlockOptions, BoundEnforcement, Bracket, BracketOptions, BracketedSearch, GaussSeidel, Jacobi, LineSearch, Newton,
    NewtonOptions,
};
