//! Nonlinear solvers for implicit operations, implementing the graph crate's
//! [`NonlinearSolver`](anguilla_graph::NonlinearSolver) over a
//! [`NonlinearSystem`](anguilla_graph::NonlinearSystem):
//!
//! - [`Newton`]: Newton's method with Armijo backtracking on `‖R‖²`, bounds, absolute and
//!   relative tolerances, recovery from trial points where the residual fails;
//! - [`GaussSeidel`] and [`Jacobi`]: block iterations over `blocks()`, Newton steps on each
//!   diagonal block (optional Aitken relaxation for Gauss–Seidel);
//! - [`BracketedSearch`]: vectorized bracketing for independent scalar equations.
//!
//! All of them record `‖R‖₂` at the start and after each iteration, send an
//! [`IterationLog`](anguilla_graph::IterationLog) per iteration to `SolveContext::log`, print a
//! table to stderr when `verbose`, and fail with a typed
//! [`SolveFailure`](anguilla_graph::SolveFailure) (reason, iterations, history, worst residual
//! entries, detail) rather than returning an unconverged state. Warm starting is the caller's:
//! each solve starts from the `y` it is given.

mod block;
mod bracket;
mod common;
mod line_search;
mod newton;
mod params;

pub use block::{GaussSeidel, Jacobi};
pub use bracket::BracketedSearch;
pub use newton::Newton;
pub use params::{BlockOptions, BoundEnforcement, Bracket, BracketOptions, LineSearch, NewtonOptions};
